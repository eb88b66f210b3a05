"""The observer bank's parameters: their names and checks (raised before learning)."""
from __future__ import annotations

import numpy as np

from fditk._validation import in_range, is_real
from fditk.bank.hypotheses import KINDS, sensor_kinds
from fditk.bank.thresholds import RULES
from fditk.errors import BankError

__all__ = ["PARAMS", "check_params", "check_extrapolation"]

#: Parameters an ObserverBank saves and reports (``input_dynamics`` apart).
PARAMS = ("n_centers", "max_neurons", "width", "region_margin", "observer_gain", "gamma",
          "sigma", "average_window", "T", "merge_rule", "threshold_margin", "settle",
          "extrapolation", "learning", "drift_tol", "ridge", "sensor_faults", "sensor_groups",
          "threshold_rule", "rbf_inputs", "model_class", "fi_signal")


#: Positive, finite parameters and what they are (for the messages).
_POSITIVE = {"observer_gain": "observer gain a [1/s]",
             "T": "FI signal window [s]",
             "width": "Gaussian width (x centre spacing)", "gamma": "learning rate(s)",
             "sigma": "sigma-modification(s)", "ridge": "ridge factor",
             "drift_tol": "largest settled weight drift"}


def _real(name, value):
    """``value`` as a float array, or a BankError naming ``name``."""
    try:
        return np.atleast_1d(np.asarray(value, float))
    except (TypeError, ValueError):
        raise BankError(f"ObserverBank: parameter {name}={value!r} is not a number",
                        parameter=name) from None


def _is_count(v) -> bool:
    return is_real(v) and isinstance(v, (int, np.integer))


def check_extrapolation(value) -> float:
    """``extrapolation`` as a float in ``[0, 1]`` (a share of samples), else BankError."""
    v = _real("extrapolation", value)
    if v.size != 1 or not in_range(v, 0, 1):
        raise BankError(f"ObserverBank: parameter extrapolation={value!r} must be a share "
                        "of samples in [0, 1] (default 0.02: at most 2 % of the samples "
                        "outside the learned region)", parameter="extrapolation")
    return float(v[0])


def check_params(bank) -> None:
    """Raise :class:`BankError` naming the first bad parameter of ``bank``, its value and
    the valid range.

    Ranges: ``observer_gain``, ``T``, ``width``, ``ridge``, ``drift_tol`` finite and > 0;
    ``gamma``, ``sigma`` one or two such numbers; ``threshold_margin`` finite and >= 1
    (below 1 the threshold lies under the fault-free training signals, so the bank would
    alarm on its own training data); ``max_neurons`` an integer >= 2; ``n_centers`` None
    or integer(s) >= 2; ``region_margin`` finite and >= 0; ``extrapolation`` in
    ``[0, 1]``; ``settle`` None or finite and >= 0 [s].
    """
    for name, what in _POSITIVE.items():
        if name == "T" and bank.T == "auto":
            continue
        v = _real(name, getattr(bank, name))
        n_ok = (1, 2) if name in ("gamma", "sigma") else (1,)
        if v.size not in n_ok or not in_range(v, 0, low_open=True):
            raise BankError(f"ObserverBank: parameter {name}={getattr(bank, name)!r} must "
                            f"be {'one or two' if len(n_ok) == 2 else 'a'} finite, positive "
                            f"number{'s' if len(n_ok) == 2 else ''} ({what})" +
                            ("; or 'auto', chosen on the training logs" if name == "T" else ""),
                            parameter=name)
    m = _real("threshold_margin", bank.threshold_margin)
    if m.size != 1 or not in_range(m, 1):
        raise BankError(f"ObserverBank: parameter threshold_margin={bank.threshold_margin!r} "
                        "must be finite and >= 1 (the threshold is the margin times the "
                        "largest fault-free leave-one-out FI signal; below 1 the bank "
                        "alarms on fault-free data; default 1.2)", parameter="threshold_margin")
    if not _is_count(bank.max_neurons) or bank.max_neurons < 2:
        raise BankError(f"ObserverBank: parameter max_neurons={bank.max_neurons!r} must be "
                        "an integer >= 2 (the neuron budget of the automatic lattice; "
                        "default 300)", parameter="max_neurons")
    if bank.n_centers is not None:
        nc = np.atleast_1d(np.asarray(bank.n_centers, dtype=object))
        if nc.size == 0 or not all(_is_count(c) and c >= 2 for c in nc):
            raise BankError(f"ObserverBank: parameter n_centers={bank.n_centers!r} must be "
                            "an integer >= 2 (centres per lattice input) or one per input",
                            parameter="n_centers")
    check_extrapolation(bank.extrapolation)
    if bank.settle is not None:
        st = _real("settle", bank.settle)
        if st.size != 1 or not in_range(st, 0):
            raise BankError(f"ObserverBank: parameter settle={bank.settle!r} must be None "
                            "(T + 3 / observer_gain) or a finite time >= 0 s", parameter="settle")
    rm = _real("region_margin", bank.region_margin)
    if rm.size != 1 or not in_range(rm, 0):
        raise BankError(f"ObserverBank: parameter region_margin={bank.region_margin!r} must "
                        "be finite and >= 0 (a fraction of the training range)",
                        parameter="region_margin")
    aw = np.atleast_1d(np.asarray(bank.average_window, float))
    if aw.size != 2:
        raise BankError(f"ObserverBank: average_window={bank.average_window!r} must be "
                        "two fractions (t1, t2)", parameter="average_window")
    if bank.merge_rule not in ("excitation", "mean", "first"):
        raise BankError(f"ObserverBank: merge_rule={bank.merge_rule!r}; choose "
                        "'excitation', 'mean' or 'first'", parameter="merge_rule")
    w0, w1 = aw
    if not 0 <= w0 < w1 <= 1:
        raise BankError(f"ObserverBank: average_window={bank.average_window!r} must be "
                        "fractions 0 <= t1 < t2 <= 1 of each log", parameter="average_window")
    kinds = sensor_kinds(bank.sensor_faults)
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        raise BankError(f"ObserverBank: sensor_faults={bank.sensor_faults!r}: unknown "
                        f"kind(s) {bad}; use 'offset', 'scale' or both "
                        "(sensor_faults=['offset', 'scale'])", parameter="sensor_faults")
    if bank.sensor_groups is not None:
        if not kinds:
            raise BankError("ObserverBank: sensor_groups given without sensor_faults; "
                            "add sensor_faults='offset'", parameter="sensor_faults")
        if isinstance(bank.sensor_groups, str) or any(
                isinstance(g, str) for g in bank.sensor_groups):
            raise BankError(f"ObserverBank: sensor_groups={bank.sensor_groups!r} must be "
                            "a list of lists of output names, e.g. [['x', 'z']]",
                            parameter="sensor_groups")
    if isinstance(bank.rbf_inputs, (list, tuple)) and \
            len(set(bank.rbf_inputs)) != len(bank.rbf_inputs):
        raise BankError(f"ObserverBank: rbf_inputs={bank.rbf_inputs!r} repeats an output",
                        parameter="rbf_inputs")
    if bank.threshold_rule not in RULES:
        raise BankError(f"ObserverBank: threshold_rule={bank.threshold_rule!r}; choose "
                        "peak, quantile or robust", parameter="threshold_rule")
    if bank.learning not in ("auto", "adaptive", "batch"):
        raise BankError(f"ObserverBank: learning={bank.learning!r}; choose auto, adaptive "
                        "or batch", parameter="learning")
    if bank.model_class not in ("auto", "rbf", "oe"):
        raise BankError(f"ObserverBank: model_class={bank.model_class!r}; choose auto (the "
                        "training logs decide), rbf (the paper's dy/dt = f(y) + g(y) u) or oe "
                        "(output-error predictor from the input history)", parameter="model_class")
    if bank.fi_signal not in ("sum", "component"):
        raise BankError(f"ObserverBank: fi_signal={bank.fi_signal!r}; choose sum (one signal "
                        "per mode over the normalised outputs) or component (the paper's: one "
                        "signal and threshold per output)", parameter="fi_signal")
    if bank.model_class == "oe" and sensor_kinds(bank.sensor_faults):
        raise BankError("ObserverBank: sensor_faults need model_class='rbf' (the hypotheses "
                        "correct the RBF observer's state)", parameter="model_class")
    if bank.backend not in ("auto", "c", "numpy"):
        raise BankError(f"ObserverBank: backend={bank.backend!r}; choose auto, c or numpy",
                        parameter="backend")
