"""Thresholds from fault-free residuals, and the dynamic filtering (``T_set`` / ``T_reset``).

Rules (all overridable):

* **Thresholds** per residual from fault-free data: ``margin`` times the peak of
  ``|r|`` (``rule="peak"``, default ``margin=1.5``), or ``margin`` times a quantile
  (``rule="quantile"``, ``q=0.999``), never below ``floor``.  Optional second level
  (``collision_factor``) as libfranka's contact / collision pair.
* **Dynamic filtering** (De Luca's third Pendubot experiment): a residual must stay
  above its threshold for ``t_set`` before a fault is declared, and below it for
  ``t_reset`` before it is cleared.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from fditk.errors import DetectionError, NominalDataWarning

__all__ = ["Thresholds", "calibrate_thresholds", "hysteresis", "DetectionError",
           "NominalDataWarning"]




@dataclass
class Thresholds:
    """Per-joint thresholds [N m] and how they were obtained.

    Attributes
    ----------
    values : dict joint -> float
        First (contact) level, N m.
    rule : str
        Human-readable rule, e.g. ``"peak, margin 1.5"``.
    collision : dict joint -> float or None
        Second (collision) level [N m], if any.
    suspicious : list of dict
        Stretches of the nominal data that look like faults (see calibrate_thresholds).
    kind : {"peak", "quantile"} or None
        The rule's name.
    margin, q, floor : float or None
        The rule's margin, quantile (``rule="quantile"`` only) and smallest threshold [N m].
    collision_factor : float or None
    n_samples : int or None
        Number of fault-free samples the thresholds were set on.
    """

    values: dict
    rule: str
    collision: dict | None = None
    suspicious: list = field(default_factory=list)
    kind: str | None = None
    margin: float | None = None
    q: float | None = None
    floor: float | None = None
    collision_factor: float | None = None
    n_samples: int | None = None

    def array(self, joints) -> np.ndarray:
        """``(len(joints),)`` array of the thresholds of ``joints``, N m."""
        return np.array([self.values[j] for j in joints])

    def to_dict(self) -> dict:
        """The thresholds and what they are made of (strict JSON)."""
        return {"values": dict(self.values), "rule": self.kind, "margin": self.margin,
                "q": self.q, "floor": self.floor, "collision_factor": self.collision_factor,
                "collision": None if self.collision is None else dict(self.collision),
                "n_samples": self.n_samples, "suspicious": list(self.suspicious)}


def suspicious_message(suspicious: list) -> str:
    """The warning text for stretches of "fault-free" data that look like faults."""
    s = suspicious[0]
    return (f"the fault-free data does not look fault-free: on {s['joint']} the residual "
            f"averages {s['mean']:.3g} N m in [{s['start']:.3f}, {s['end']:.3f}] s, "
            f"{s['z']:.0f} robust SDs from the rest ({len(suspicious)} such stretches); "
            "thresholds set on it would hide that fault: choose a fault-free segment or log "
            "for the thresholds")


def calibrate_thresholds(t: np.ndarray, r: np.ndarray, joints: list, *, rule: str = "peak",
                         margin: float = 1.5, q: float = 0.999, floor: float = 1e-6,
                         collision_factor: float | None = None, blocks: int = 20,
                         z_limit: float = 8.0, warn: bool = True) -> Thresholds:
    """Thresholds from a fault-free residual, and a check that it is fault-free.

    Parameters
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m
        Residual of fault-free data.
    joints : list of str
        The ``nv`` joint names, column order of ``r``.
    rule : {"peak", "quantile"}
        ``margin * max|r|`` or ``margin * quantile(|r|, q)``.
    margin : float
        Factor > 0 on the peak (quantile).
    q : float
        Quantile in (0, 1] for ``rule="quantile"``.
    floor : float
        Smallest threshold [N m].
    collision_factor : float, optional
        Second level = factor * first level.
    blocks, z_limit : int, float
        The data is cut into ``blocks`` stretches; a stretch whose mean residual is more
        than ``z_limit`` robust standard deviations from the median of the stretch means
        is reported as suspicious (a fault in the "nominal" data) and warned about.
    warn : bool
        Issue a :class:`~fditk.errors.NominalDataWarning` for suspicious stretches.

    Returns
    -------
    Thresholds

    Raises
    ------
    DetectionError
        ``r`` of the wrong shape, fewer than 10 samples, an unknown ``rule`` or a
        non-positive ``margin``.
    """
    r = np.asarray(r, float)
    if r.ndim != 2 or r.shape[1] != len(joints):
        raise DetectionError(f"r must be (n, {len(joints)}), got {r.shape}")
    if r.shape[0] < 10:
        raise DetectionError(f"need at least 10 fault-free samples to set thresholds, got "
                             f"{r.shape[0]}")
    if not margin > 0:
        raise DetectionError(f"margin must be > 0, got {margin}")
    a = np.abs(r)
    if rule == "peak":
        thr = margin * a.max(axis=0)
    elif rule == "quantile":
        thr = margin * np.quantile(a, q, axis=0)
    else:
        raise DetectionError(f"rule must be 'peak' or 'quantile', got {rule!r}")
    thr = np.maximum(thr, floor)
    suspicious = []
    edges = np.linspace(0, r.shape[0], blocks + 1).astype(int)
    for i, j in enumerate(joints):
        means = np.array([r[edges[b]:edges[b + 1], i].mean() for b in range(blocks)])
        med = np.median(means)
        mad = 1.4826 * np.median(np.abs(means - med))
        spread = max(mad, 0.05 * np.std(r[:, i]), 1e-12)
        z = np.abs(means - med) / spread
        for b in np.flatnonzero(z > z_limit):
            suspicious.append({"joint": j, "start": float(t[edges[b]]),
                               "end": float(t[edges[b + 1] - 1]), "mean": float(means[b]),
                               "z": float(z[b])})
    if suspicious and warn:
        warnings.warn(suspicious_message(suspicious), NominalDataWarning, stacklevel=2)
    values = {j: float(v) for j, v in zip(joints, thr)}
    coll = ({j: float(v * collision_factor) for j, v in zip(joints, thr)}
            if collision_factor else None)
    text = f"{rule}, margin {margin}" + (f", q {q}" if rule == "quantile" else "")
    return Thresholds(values, text, coll, suspicious, kind=rule, margin=float(margin),
                      q=float(q) if rule == "quantile" else None, floor=float(floor),
                      collision_factor=None if collision_factor is None
                      else float(collision_factor), n_samples=int(r.shape[0]))


def hysteresis(t: np.ndarray, above: np.ndarray, t_set: float = 0.0,
               t_reset: float = 0.0) -> tuple[np.ndarray, list]:
    """Dynamic filtering of a boolean exceedance signal.

    Parameters
    ----------
    t : (n,) array, s
    above : (n,) bool array
        ``|r| > threshold``.
    t_set, t_reset : float, s
        Time the signal must stay above (below) before the fault is declared (cleared).

    Returns
    -------
    state : (n,) bool array
        True while a fault is declared.
    onsets : list of (k_start, k_declared)
        Sample where the exceedance began and where the fault was declared.
    """
    n = len(t)
    state = np.zeros(n, bool)
    onsets = []
    on = False
    run_start = None      # start of the current run of the opposite condition
    for k in range(n):
        if not on:
            if above[k]:
                if run_start is None:
                    run_start = k
                if t[k] - t[run_start] >= t_set - 1e-9:
                    on = True
                    onsets.append((run_start, k))
                    run_start = None
            else:
                run_start = None
        else:
            if not above[k]:
                if run_start is None:
                    run_start = k
                if t[k] - t[run_start] >= t_reset - 1e-9:
                    on = False
                    run_start = None
            else:
                run_start = None
        state[k] = on
    return state, onsets
