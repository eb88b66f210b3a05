"""Fault detection and isolation on momentum residuals.

Rooms: :mod:`~fditk.fdi.thresholds` (thresholds from fault-free data, with the observer's
start-up left out and a floor at the actuators' torque resolution; ``T_set`` / ``T_reset``
filtering; the valid range of every parameter), :mod:`~fditk.fdi.detector` (events and their classification),
:mod:`~fditk.fdi.result` (:class:`DetectionResult`, :class:`IsolabilityResult`),
:mod:`~fditk.fdi.pipeline` (:func:`detect_log`, :func:`isolability_analysis`: one call per
question), :mod:`~fditk.fdi.report` (the HTML report), :mod:`~fditk.fdi.isolability`,
:mod:`~fditk.fdi.metrics` (scoring against a known fault schedule),
:mod:`~fditk.fdi.observer_design` (noise, observer bandwidth per joint, minimum detectable
fault),
:mod:`~fditk.fdi.adaptive` (thresholds that follow the model's error, spike filter),
:mod:`~fditk.fdi.sequential` (CUSUM change detection),
:mod:`~fditk.fdi.compensation` (the model's error learned on nominal runs: linear in
physical terms, or a table over the state), :mod:`~fditk.fdi.glr` (whitened GLR for a
pulse of known shape), :mod:`~fditk.fdi.bound` (the best any detector can do: the
minimum detectable pulse of a whitened matched filter on the nominal error),
:mod:`~fditk.fdi.auto` (the detector designed on the nominal logs by leave-one-log-out:
:func:`design_detector`, the default of ``fditk detect --nominal``).

"Isolation" means three different things here:

1. **Structural isolability** (:mod:`fditk.fdi.isolability`: :func:`structural_analysis`,
   :func:`isolation_matrix`): which faults the residuals at hand can tell apart *at all*,
   from the residual-fault signature table, before any data is seen.
2. **Isolation logic** (:class:`IsolationLogic`): mapping the binary pattern of
   thresholded residuals, sample by sample, through the isolation matrix to a fault
   (non-concurrent faults).
3. **Classification** (:class:`FaultDetector`): naming an event on the momentum residual
   an actuator fault (one joint) or a collision on a link (several joints that the link's
   contact Jacobian explains), with the contact force.
"""
from fditk.errors import NominalDataWarning
from fditk.fdi.compensation import ModelErrorCompensator, StateErrorTable
from fditk.fdi.adaptive import fit_envelope, spike_filter, threshold_features
from fditk.fdi.auto import AutoDesign, design_detector
from fditk.fdi.observer_design import (ObserverDesign, design_observer, estimate_noise,
                                      minimum_detectable_fault)
from fditk.fdi.bound import DetectabilityBound, bound_from_residuals, detectability_bound
from fditk.fdi.detector import AMBIGUOUS_BAYES_FACTOR, Event, FaultDetector
from fditk.fdi.identify import ChangeTracker, identify_events
from fditk.fdi.glr import PulseGLR, fit_ar, glr_statistic, pulse_signature, whiten
from fditk.fdi.isolability import (
                                   LECTURE_2R_SIGNATURES,
                                   IsolationLogic,
                                   isolation_matrix,
                                   robot_signatures,
                                   signatures_from_gains,
                                   structural_analysis,
)
from fditk.fdi.metrics import score_detections
from fditk.fdi.pipeline import detect_log, isolability_analysis
from fditk.fdi.report import detection_report
from fditk.fdi.result import DetectionResult, IsolabilityResult
from fditk.fdi.sequential import calibrate_cusum, cusum
from fditk.fdi.thresholds import DetectionError, Thresholds, calibrate_thresholds, hysteresis

__all__ = ["Event", "FaultDetector", "Thresholds", "calibrate_thresholds", "hysteresis",
           "NominalDataWarning", "DetectionError", "LECTURE_2R_SIGNATURES", "IsolationLogic",
           "isolation_matrix", "robot_signatures", "signatures_from_gains",
           "structural_analysis", "score_detections", "detect_log", "isolability_analysis",
           "detection_report", "DetectionResult", "IsolabilityResult",
           "design_observer", "ObserverDesign", "estimate_noise", "minimum_detectable_fault",
           "threshold_features", "fit_envelope", "spike_filter", "cusum", "calibrate_cusum",
           "ModelErrorCompensator",
           "PulseGLR", "fit_ar", "whiten", "pulse_signature", "glr_statistic", "StateErrorTable",
           "detectability_bound", "DetectabilityBound", "bound_from_residuals",
           "AMBIGUOUS_BAYES_FACTOR", "design_detector", "AutoDesign", "identify_events",
           "ChangeTracker"]
