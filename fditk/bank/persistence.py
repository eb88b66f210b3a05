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

__all__ = ["FORMAT", "save_bank", "load_bank", "jsonable"]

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
            "model_class": getattr(bank, "model_class_", "rbf"),
            "oe_spec": None if getattr(bank, "oe_spec_", None) is None
            else bank.oe_spec_.to_dict(),
            "model_selection": getattr(bank, "model_selection_", None),
            "separability": getattr(bank, "separability_", None),
            "fi_window": bank.T_, "tuning": getattr(bank, "tuning_", None),
            "observer_gain_used": bank.gain_,
            "threshold_rule_used": getattr(bank, "threshold_rule_", bank.threshold_rule),
            "threshold_margin_used": getattr(bank, "threshold_margin_",
                                             bank.threshold_margin),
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
    if getattr(bank, "y_resolution_", None) is not None:
        arrays["y_resolution"] = bank.y_resolution_
    if getattr(bank, "error_scale_", None) is not None:
        arrays["error_scale"] = bank.error_scale_
    if getattr(bank, "component_thresholds_", None) is not None:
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
    if not path.is_file():
        raise BankError(f"{path}: no such file; make one with ObserverBank.save "
                        "(fditk bank learn)")
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            arrays = {k: z[k] for k in z.files if k != "meta"}
    except (OSError, ValueError, KeyError) as exc:
        raise BankError(f"{path}: not an fditk observer bank ({exc})") from None
    if meta.get("format") != FORMAT:
        raise BankError(f"{path}: not an fditk observer bank (format "
                        f"{meta.get('format')!r})")
    prm = dict(meta["params"])
    if "a" in prm:
        prm.setdefault("observer_gain", prm.pop("a"))
    prm["average_window"] = tuple(prm["average_window"])
    prm.setdefault("model_class", "rbf")
    prm.setdefault("fi_signal", "sum")
    bank = cls(**prm)
    bank.modes_ = meta["modes"]
    bank.y_names_ = meta["y_names"]
    bank.u_names_ = meta["u_names"]
    bank.lattice_ = None if meta["lattice"] is None else RBFLattice.from_dict(meta["lattice"])
    bank.model_class_ = meta.get("model_class", "rbf")
    if bank.model_class_ == "oe":
        from fditk.bank.oe import OESpec

        bank.oe_spec_ = OESpec(**meta["oe_spec"])
        bank.error_scale_ = arrays["error_scale"]
    if "component_thresholds" in arrays:
        bank.component_thresholds_ = arrays["component_thresholds"]
    bank.model_selection_ = meta.get("model_selection")
    bank.separability_ = meta.get("separability")
    bank.tuning_ = meta.get("tuning")
    if "fi_window" in meta:
        bank.fi_window_ = float(meta["fi_window"])
    bank.observer_gain_ = float(meta.get("observer_gain_used", bank.observer_gain))
    bank.threshold_rule_ = meta.get("threshold_rule_used", bank.threshold_rule)
    bank.threshold_margin_ = float(meta.get("threshold_margin_used", bank.threshold_margin))
    bank.y_center_ = arrays["y_center"]
    bank.y_scale_ = arrays["y_scale"]
    bank.u_scale_ = arrays["u_scale"]
    bank.u_center_ = arrays["u_center"]
    m = len(meta["u_names"])
    bank.input_dynamics_ = InputDynamics(arrays.get("input_delay", np.zeros(m)),
                                         arrays.get("input_lag", np.zeros(m)))
    bank.thresholds_ = arrays["thresholds"]
    if "y_resolution" in arrays:
        bank.y_resolution_ = arrays["y_resolution"]
    bank.weights_ = {m: arrays[f"W_{i}"] for i, m in enumerate(bank.modes_)}
    bank.drift_ = meta["drift"]
    bank.loo_peaks_ = meta["loo_peaks"]
    bank.learning_ = meta["learning_used"]
    bank.adaptive_drift_ = meta["adaptive_drift"]
    bank.notes_ = meta["notes"]
    bank.hypotheses_ = meta.get("hypotheses", [])
    bank.correction_thresholds_ = arrays.get("correction_thresholds", np.zeros(0))
    bank.local_models_ = {m: [None] * k for m, k in meta["n_logs"].items()}
    from fditk.bank.params import check_params

    try:
        check_params(bank)
    except BankError as exc:
        raise BankError(f"{path}: {exc}; the file holds parameters fditk refuses: learn "
                        "the bank again (fditk bank learn)") from None
    thr = np.asarray(bank.thresholds_, float)
    if thr.shape != (len(bank.modes_) + len(bank.hypotheses_),) or \
            not np.all(np.isfinite(thr) & (thr > 0)):
        raise BankError(f"{path}: thresholds {thr.tolist()} are not one finite, positive "
                        "value per mode; learn the bank again (fditk bank learn)")
    return bank
