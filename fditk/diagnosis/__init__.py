"""Model-discrepancy diagnosis: which physical effect the model lacks, how large, and the
error after adding it.

Modules: :mod:`~fditk.diagnosis.regressors` (effect candidates and their responses),
:mod:`~fditk.diagnosis.estimation` (the joint constrained least squares: bounds and
pseudo-inertia cones, Clarabel; block cross-validation),
:mod:`~fditk.diagnosis.statistics` (held-out and F tests, materiality, standard
deviations), :mod:`~fditk.diagnosis.selection` (greedy selection),
:mod:`~fditk.diagnosis.excitation` (what a log can show, decided before fitting),
:mod:`~fditk.diagnosis.refine`, :mod:`~fditk.diagnosis.notes`,
:mod:`~fditk.diagnosis.signals`, :mod:`~fditk.diagnosis.result`,
:mod:`~fditk.diagnosis.estimator` (:class:`Diagnosis`), :mod:`~fditk.diagnosis.api`
(:func:`diagnose_logs`) and :mod:`~fditk.diagnosis.report` (PNG and HTML from a result).
"""
from fditk.diagnosis.api import diagnose_logs, save_model_of
from fditk.diagnosis.estimator import DEFAULT_CANDIDATES, Diagnosis
from fditk.diagnosis.excitation import DiagnosisError
from fditk.diagnosis.report import write_report
from fditk.diagnosis.result import DiagnosisResult, FittedEffect
from fditk.diagnosis.signals import binned, cross_correlation

__all__ = ["Diagnosis", "FittedEffect", "DEFAULT_CANDIDATES", "DiagnosisResult", "DiagnosisError",
           "diagnose_logs", "save_model_of", "write_report", "binned", "cross_correlation"]

