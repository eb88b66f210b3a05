"""The observer bank's parameters: their names and checks (raised before learning)."""
from __future__ import annotations

import numpy as np

from fditk.bank.hypotheses import KINDS, sensor_kinds
from fditk.bank.thresholds import RULES
from fditk.errors import BankError

__all__ = ["PARAMS", "check_params"]

#: Parameters an ObserverBank saves and reports (``input_dynamics`` apart).
PARAMS = ("n_centers", "max_neurons", "width", "region_margin", "observer_gain", "gamma",
          "sigma", "average_window", "T", "merge_rule", "threshold_margin", "settle",
          "extrapolation", "learning", "drift_tol", "ridge", "sensor_faults", "sensor_groups",
          "threshold_rule", "rbf_inputs")


def check_params(bank) -> None:
    """Raise :class:`BankError` naming the first bad parameter of ``bank``."""
    for name in ("observer_gain", "T", "threshold_margin", "width", "gamma", "sigma", "ridge",
                 "max_neurons"):
        v = np.atleast_1d(np.asarray(getattr(bank, name), float))
        if v.size not in (1, 2) or not (np.all(np.isfinite(v)) and np.all(v > 0)):
            raise BankError(f"ObserverBank: parameter {name}={getattr(bank, name)!r} must "
                            "be positive")
    if not (np.isfinite(bank.region_margin) and bank.region_margin >= 0):
        raise BankError(f"ObserverBank: region_margin={bank.region_margin!r} must be >= 0")
    aw = np.atleast_1d(np.asarray(bank.average_window, float))
    if aw.size != 2:
        raise BankError(f"ObserverBank: average_window={bank.average_window!r} must be "
                        "two fractions (t1, t2)")
    if bank.merge_rule not in ("excitation", "mean", "first"):
        raise BankError(f"ObserverBank: merge_rule={bank.merge_rule!r}; choose "
                        "'excitation', 'mean' or 'first'")
    w0, w1 = aw
    if not 0 <= w0 < w1 <= 1:
        raise BankError(f"ObserverBank: average_window={bank.average_window!r} must be "
                        "fractions 0 <= t1 < t2 <= 1 of each log")
    kinds = sensor_kinds(bank.sensor_faults)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise BankError(f"ObserverBank: sensor_faults={bank.sensor_faults!r}: unknown "
                        f"kind(s) {bad}; use 'offset', 'scale' or both "
                        "(sensor_faults=['offset', 'scale'])")
    if bank.sensor_groups is not None:
        if not kinds:
            raise BankError("ObserverBank: sensor_groups given without sensor_faults; "
                            "add sensor_faults='offset'")
        if isinstance(bank.sensor_groups, str) or any(
                isinstance(g, str) for g in bank.sensor_groups):
            raise BankError(f"ObserverBank: sensor_groups={bank.sensor_groups!r} must be "
                            "a list of lists of output names, e.g. [['x', 'z']]")
    if isinstance(bank.rbf_inputs, (list, tuple)) and \
            len(set(bank.rbf_inputs)) != len(bank.rbf_inputs):
        raise BankError(f"ObserverBank: rbf_inputs={bank.rbf_inputs!r} repeats an output")
    if bank.threshold_rule not in RULES:
        raise BankError(f"ObserverBank: threshold_rule={bank.threshold_rule!r}; choose "
                        "peak, quantile or robust")
    if bank.learning not in ("auto", "adaptive", "batch"):
        raise BankError(f"ObserverBank: learning={bank.learning!r}; choose auto, adaptive "
                        "or batch")
    if bank.backend not in ("auto", "c", "numpy"):
        raise BankError(f"ObserverBank: backend={bank.backend!r}; choose auto, c or numpy")
