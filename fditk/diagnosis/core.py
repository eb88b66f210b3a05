"""Old import path, kept because ``examples/pendubot_identify_detect.py`` (run by
``tests/test_models.py``) imports from it: use :mod:`fditk.diagnosis` instead."""
from fditk.diagnosis.estimator import DEFAULT_CANDIDATES, Diagnosis
from fditk.diagnosis.result import FittedEffect

__all__ = ["Diagnosis", "FittedEffect", "DEFAULT_CANDIDATES"]
