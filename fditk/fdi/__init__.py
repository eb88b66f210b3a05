"""Fault detection and isolation: thresholds, the detector, structural isolability, metrics."""
from fditk.errors import NominalDataWarning
from fditk.fdi.detector import (
                                   Event,
                                   FaultDetector,
                                   Thresholds,
                                   calibrate_thresholds,
                                   hysteresis,
)
from fditk.fdi.isolability import (
                                   LECTURE_2R_SIGNATURES,
                                   IsolationLogic,
                                   isolation_matrix,
                                   signatures_from_gains,
                                   structural_analysis,
)
from fditk.fdi.metrics import score_detections

__all__ = ["Event", "FaultDetector", "Thresholds", "calibrate_thresholds", "hysteresis",
           "NominalDataWarning", "LECTURE_2R_SIGNATURES", "IsolationLogic", "isolation_matrix",
           "signatures_from_gains", "structural_analysis", "score_detections"]
