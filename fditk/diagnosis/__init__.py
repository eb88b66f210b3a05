"""Model-discrepancy diagnosis: which physical effect the model lacks, how large, and the
error after adding it."""
from fditk.diagnosis.core import DEFAULT_CANDIDATES, Diagnosis, FittedEffect

__all__ = ["Diagnosis", "FittedEffect", "DEFAULT_CANDIDATES"]
