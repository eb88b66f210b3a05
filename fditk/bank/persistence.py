"""Saving and loading an observer bank: one ``.npz`` file (arrays plus JSON metadata,
no pickles), format ``fditk-observer-bank-1``."""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from fditk.bank.inputdyn import InputDynamics
from fditk.bank.rbf import RBFLattice
from fditk.errors import BankError
from fditk.io.files import atomic_write, check_output_path

__all__ = ["FORMAT", "save_bank", "load_bank", "fitted_state", "jsonable"]

FORMAT = "fditk-observer-bank-1"


def jsonable(d: dict) -> dict:
    """``d`` with arrays as lists, tuples as lists, NumPy scalars as Python numbers."""
    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, (np.integer,)):
            v = int(v)
        elif isinstance(v, (np.floating,)):
            v = float(v)
        out[k] = v
    return out


def strict(obj):
    """``obj`` with every non-finite float as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def save_bank(bank, path, force=False) -> Path:
    """Write a fitted bank to ``path`` (``.npz``); an existing file needs ``force=True``."""
    path = check_output_path(path, force=force)
    meta = {"format": FORMAT, "modes": bank.modes_,
            "y_names": bank.y_names_, "u_names": bank.u_names_,
            "params": jsonable(bank.params()),
            "lattice": None if bank.lattice_ is None else jsonable(bank.lattice_.to_dict()),
            "model_class": bank.model_class_,
            "oe_spec": None if bank.oe_spec_ is None else bank.oe_spec_.to_dict(),
            "model_selection": bank.model_selection_,
            "separability": bank.separability_,
            "fi_window": bank.T_, "tuning": bank.tuning_,
            "observer_gain_used": bank.gain_,
            "threshold_rule_used": bank.threshold_rule_,
            "threshold_margin_used": bank.threshold_margin_,
            "drift": bank.drift_, "loo_peaks": bank.loo_peaks_,
            "learning_used": bank.learning_, "adaptive_drift": bank.adaptive_drift_,
            "notes": bank.notes_, "hypotheses": bank.hypotheses_,
            "n_logs": {m: len(v) for m, v in bank.local_models_.items()},
            "sources": {m: [lm.source if lm is not None else "" for lm in v]
                        for m, v in bank.local_models_.items()}}
    arrays = {"y_center": bank.y_center_, "y_scale": bank.y_scale_,
              "u_scale": bank.u_scale_, "u_center": bank.u_center_,
              "input_delay": bank.input_dynamics_.delay,
              "input_lag": bank.input_dynamics_.lag,
              "correction_thresholds": bank.correction_thresholds_,
              "thresholds": bank.thresholds_}
    if bank.y_resolution_ is not None:
        arrays["y_resolution"] = bank.y_resolution_
    if bank.error_scale_ is not None:
        arrays["error_scale"] = bank.error_scale_
    if bank.component_thresholds_ is not None:
        arrays["component_thresholds"] = bank.component_thresholds_
    for i, m in enumerate(bank.modes_):
        arrays[f"W_{i}"] = bank.weights_[m]
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
                        **arrays)
    return atomic_write(path, buf.getvalue())


def load_bank(cls, path):
    """The bank saved at ``path`` (also files written before ``observer_gain`` was
    named, whose parameters call it ``a``)."""
    path = Path(path)
    meta, arrays = read_bank_file(path)
    try:
        return _build(cls, path, meta, arrays)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
        if isinstance(exc, BankError):
            raise
        raise BankError(f"{path}: not a consistent fditk observer bank ({type(exc).__name__}: "
                        f"{exc}); learn the bank again (fditk bank learn)") from None


#: The largest bank file (bytes unpacked) fditk reads: a bank is kilobytes to megabytes.
MAX_BANK_BYTES = 1 << 30
#: The arrays of a bank file besides ``W_<i>`` (one per mode).
_ARRAYS = ("y_center", "y_scale", "u_scale", "u_center", "input_delay", "input_lag",
           "correction_thresholds", "thresholds", "y_resolution", "error_scale",
           "component_thresholds")


def read_bank_file(path):
    """``(meta, arrays)`` of a bank file, checked at the door: a zip of ``.npy`` arrays (no
    pickles) of at most :data:`MAX_BANK_BYTES` unpacked, JSON metadata of the format
    :data:`FORMAT`, every array finite and of the shape the metadata implies.

    Raises
    ------
    BankError
        Naming the file and the field.
    """
    import tokenize
    import zipfile
    import zlib

    path = Path(path)
    if not path.is_file():
        raise BankError(f"{path}: no such file; make one with ObserverBank.save "
                        "(fditk bank learn)")
    try:
        with zipfile.ZipFile(path) as zf:
            size = sum(i.file_size for i in zf.infolist())
        if size > MAX_BANK_BYTES:
            raise BankError(f"{path}: unpacks to {size} bytes, more than a bank holds (at "
                            f"most {MAX_BANK_BYTES}); not an fditk observer bank")
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise BankError(f"{path}: not an fditk observer bank (no metadata 'meta')")
            meta = json.loads(bytes(z["meta"]).decode("utf-8"))
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except BankError:
        raise
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error,
            UnicodeDecodeError, NotImplementedError, RuntimeError, SyntaxError,
            tokenize.TokenError, MemoryError) as exc:
        # (a damaged .npy header is parsed by numpy as a Python literal: SyntaxError,
        # TokenError)
        raise BankError(f"{path}: not an fditk observer bank, or a damaged one "
                        f"({type(exc).__name__}: {exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise BankError(f"{path}: not an fditk observer bank (format "
                        f"{meta.get('format') if isinstance(meta, dict) else None!r})")
    _check_layout(path, meta, arrays)
    return meta, arrays


def _check_layout(path, meta, arrays):
    """The metadata's types and every array's dtype, shape and finiteness."""
    def bad(field, what):
        raise BankError(f"{path}: {field} {what}; the file is damaged or not written by "
                        "fditk: learn the bank again (fditk bank learn)")

    def names(key):
        v = meta.get(key)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or \
                len(set(v)) != len(v):
            bad(f"metadata {key!r}", f"= {str(v)[:80]} is not a list of distinct names")
        return v

    modes, ny, nu = names("modes"), len(names("y_names")), len(names("u_names"))
    if not modes:
        bad("metadata 'modes'", "is empty")
    for key in ("params", "n_logs"):
        if not isinstance(meta.get(key), dict):
            bad(f"metadata {key!r}", "is not a table")
    for key, v in arrays.items():
        if v.dtype.kind not in "fiu":
            bad(f"array {key!r}", f"has dtype {v.dtype}, not numbers")
        if key != "thresholds" and not np.all(np.isfinite(v)):    # named below, per mode
            k = int(np.argmax(~np.isfinite(np.ravel(v))))
            bad(f"array {key!r}", f"holds a non-finite value (NaN or infinite) at flat index "
                f"{k}")
    shapes = {"y_center": (ny,), "y_scale": (ny,), "u_scale": (nu,), "u_center": (nu,),
              "input_delay": (nu,), "input_lag": (nu,), "y_resolution": (ny,)}
    for key in ("y_center", "y_scale", "u_scale", "u_center", "thresholds"):
        if key not in arrays:
            bad(f"array {key!r}", "is missing")
    for key, shape in shapes.items():
        if key in arrays and arrays[key].shape != shape:
            bad(f"array {key!r}", f"has shape {arrays[key].shape}, not {shape}")
    for key in ("y_scale", "u_scale"):
        if np.any(arrays[key] <= 0):
            bad(f"array {key!r}", "holds a scale <= 0")
    extra = set(arrays) - set(_ARRAYS) - {f"W_{i}" for i in range(len(modes))}
    if extra:
        bad("arrays", f"{sorted(extra)} are not of a bank")
    shape = None
    for i, m in enumerate(modes):
        W = arrays.get(f"W_{i}")
        if W is None:
            bad(f"array 'W_{i}'", f"(the weights of mode {m!r}) is missing")
        if W.ndim != 2 or W.shape[1] != ny or (shape is not None and W.shape != shape):
            bad(f"array 'W_{i}'", f"(the weights of mode {m!r}) has shape {W.shape}, not "
                f"({shape[0] if shape else 'features'}, {ny})")
        shape = W.shape
    lat = meta.get("lattice")
    if lat is not None:
        if not isinstance(lat, dict):
            bad("metadata 'lattice'", "is not a table")
        for key in ("lo", "hi", "n", "width"):
            try:
                v = np.asarray(lat.get(key), dtype=float)
            except (TypeError, ValueError):
                bad(f"lattice {key!r}", f"= {str(lat.get(key))[:80]} is not numbers")
            if v.size == 0 or not np.all(np.isfinite(v)):
                bad(f"lattice {key!r}", f"= {np.asarray(v).tolist()} is not finite numbers "
                    "(the RBF centres)")
        lo, hi = np.atleast_1d(np.asarray(lat["lo"], float)), \
            np.atleast_1d(np.asarray(lat["hi"], float))
        n = np.atleast_1d(np.asarray(lat["n"], float))
        if lo.shape != hi.shape or np.any(n < 2) or np.any(n != np.round(n)) or \
                np.prod(np.broadcast_to(n, lo.shape)) > 10 ** 7 or float(lat["width"]) <= 0:
            bad("metadata 'lattice'", f"= {str(lat)[:120]} is not an RBF lattice (lo, hi of "
                "one length, n whole numbers >= 2, width > 0)")
        features = int(np.prod(np.broadcast_to(n, lo.shape))) * (1 + nu)
        if meta.get("model_class", "rbf") == "rbf" and shape[0] != features:
            bad("array 'W_0'", f"has {shape[0]} rows, but the lattice has {features} features "
                f"(neurons x (1 + {nu} inputs))")


def _build(cls, path, meta, arrays):
    """The bank of a checked file's metadata and arrays: its parameters, and the fitted
    attributes of :func:`fitted_state`, which the bank assigns as a fit does."""
    prm = dict(meta["params"])
    if "a" in prm:
        prm.setdefault("observer_gain", prm.pop("a"))
    prm["average_window"] = tuple(prm["average_window"])
    # parameters a file from before they existed does not name: what they meant then
    prm.setdefault("model_class", "rbf")
    prm.setdefault("fi_signal", "sum")
    prm.setdefault("T", "auto")
    bank = cls(**prm)
    from fditk.bank.params import check_params

    try:
        check_params(bank)
    except BankError as exc:
        raise BankError(f"{path}: {exc}; the file holds parameters fditk refuses: learn "
                        "the bank again (fditk bank learn)") from None
    try:
        state = fitted_state(meta, arrays, bank)
    except (TypeError, ValueError) as exc:
        raise BankError(f"{path}: the fitted values in its metadata are not numbers ({exc}); "
                        "learn the bank again (fditk bank learn)") from None
    _check_fitted(path, state)
    thr = np.asarray(state["thresholds_"], float)
    if thr.shape != (len(state["modes_"]) + len(state["hypotheses_"]),) or \
            not np.all(np.isfinite(thr) & (thr > 0)):
        raise BankError(f"{path}: thresholds {thr.tolist()} are not one finite, positive "
                        "value per mode; learn the bank again (fditk bank learn)")
    return bank._restore(state)


def _check_fitted(path, state):
    """The fitted FI window, observer gain, threshold margin and rule a file names."""
    from fditk._validation import check_choice, check_in_range
    from fditk.bank.thresholds import RULES

    fields = (("fi_window", "T_"), ("observer_gain_used", "observer_gain_"),
              ("threshold_margin_used", "threshold_margin_"))
    try:
        for key, name in fields:
            check_in_range(f"metadata {key!r}", state[name], error=BankError, low=0.0,
                           low_open=True)
        check_choice("metadata 'threshold_rule_used'", state["threshold_rule_"], RULES,
                     error=BankError)
    except BankError as exc:
        raise BankError(f"{path}: {exc}; the file is damaged or not written by fditk: learn "
                        "the bank again (fditk bank learn)") from None


def fitted_state(meta, arrays, params) -> dict:
    """``{name_: value}``: the fitted attributes of a bank file's metadata and arrays;
    ``params`` (the bank of the file's parameters) gives what a file written before a
    fitted attribute existed means by it (the FI window: ``T``, or 0.5 s for
    ``T="auto"`` before the window was tuned; the gain, rule and margin: the
    parameters).  ``settle_`` is left to the bank (:meth:`ObserverBank.settle_time`)."""
    m = len(meta["u_names"])
    modes = meta["modes"]
    T = params.T
    state = {
        "modes_": modes, "y_names_": meta["y_names"], "u_names_": meta["u_names"],
        "lattice_": None if meta["lattice"] is None else RBFLattice.from_dict(meta["lattice"]),
        "model_class_": meta.get("model_class", "rbf"),
        "oe_spec_": None, "oe_scores_": [], "oe_equations_": None, "error_scale_": None,
        "component_thresholds_": arrays.get("component_thresholds"),
        "model_selection_": meta.get("model_selection"),
        "separability_": meta.get("separability"),
        "tuning_": meta.get("tuning"),
        "T_": float(meta.get("fi_window", 0.5 if T == "auto" else T)),
        "observer_gain_": float(meta.get("observer_gain_used", params.observer_gain)),
        "threshold_rule_": meta.get("threshold_rule_used", params.threshold_rule),
        "threshold_margin_": float(meta.get("threshold_margin_used",
                                            params.threshold_margin)),
        "y_center_": arrays["y_center"], "y_scale_": arrays["y_scale"],
        "u_scale_": arrays["u_scale"], "u_center_": arrays["u_center"],
        "input_dynamics_": InputDynamics(arrays.get("input_delay", np.zeros(m)),
                                         arrays.get("input_lag", np.zeros(m))),
        "thresholds_": arrays["thresholds"],
        "y_resolution_": arrays.get("y_resolution"),
        "weights_": {md: arrays[f"W_{i}"] for i, md in enumerate(modes)},
        "drift_": meta["drift"], "loo_peaks_": meta["loo_peaks"],
        "learning_": meta["learning_used"], "adaptive_drift_": meta["adaptive_drift"],
        "notes_": meta["notes"], "hypotheses_": meta.get("hypotheses", []),
        "correction_thresholds_": arrays.get("correction_thresholds", np.zeros(0)),
        "local_models_": {md: [None] * k for md, k in meta["n_logs"].items()}}
    if state["model_class_"] == "oe":
        from fditk.bank.oe import OESpec

        state["oe_spec_"] = OESpec(**meta["oe_spec"])
        state["error_scale_"] = arrays["error_scale"]
    return state
