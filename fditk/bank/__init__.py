"""The learned observer bank of the soft-trunk paper: RBF identifier, merging, FI observers
and the decision rule.

Rooms: :mod:`~fditk.bank.core` (:class:`ObserverBank`, the estimator),
:mod:`~fditk.bank.learning` (local models, lattice, input dynamics),
:mod:`~fditk.bank.rbf` (the RBF lattice and eq. 11 merging),
:mod:`~fditk.bank.identifier` (the adaptive identifier, eq. 6-7, and batch least squares),
:mod:`~fditk.bank.selection` (which outputs the lattice reads),
:mod:`~fditk.bank.inputdyn` (dead time and lag of the inputs),
:mod:`~fditk.bank.observers` (eq. 12 and FI signals), :mod:`~fditk.bank.thresholds`
(leave-one-out), :mod:`~fditk.bank.hypotheses` (sensor offsets and scales),
:mod:`~fditk.bank.decision` (the decision rule), :mod:`~fditk.bank.online`
(:class:`OnlineBank`), :mod:`~fditk.bank.persistence` (``.npz``),
:mod:`~fditk.bank.result` (:class:`IsolationResult`), :mod:`~fditk.bank.report`
(PNG + HTML), :mod:`~fditk.bank.oe` (the output-error model class),
:mod:`~fditk.bank.selection_cv` (the class chosen by the training logs),
:mod:`~fditk.bank.tuning` (the FI window by leave-logs-out isolation runs),
:mod:`~fditk.bank.separability` (pairwise mode confusion on held-out training logs).
The IO-log readers live in :mod:`fditk.io.iolog`.
"""
from fditk.bank.core import ObserverBank
from fditk.bank.online import OnlineBank
from fditk.bank.report import isolation_report
from fditk.bank.result import IsolationResult, fi_statistics
from fditk.errors import BankError
from fditk.io.iolog import IOLog, read_io_log, read_training_dir

__all__ = ["BankError", "IOLog", "IsolationResult", "ObserverBank", "OnlineBank",
           "fi_statistics", "isolation_report", "read_io_log", "read_training_dir"]
