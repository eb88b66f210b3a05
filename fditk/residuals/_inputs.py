"""Input checks shared by the residual generators (time along axis 0)."""
from __future__ import annotations

import numpy as np

BACKENDS = ("auto", "c", "casadi")


def as_2d(x, name, n=None, nv=None) -> np.ndarray:
    """``x`` as a contiguous float ``(n, nv)`` array, or a ValueError naming the problem."""
    a = np.ascontiguousarray(np.asarray(x, dtype=float))
    if a.ndim == 1 and nv is not None and nv == 1 and n is not None and a.shape[0] == n:
        a = a.reshape(n, 1)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array (n_samples, n_joints), got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} has {a.shape[0]} samples but t has {n}")
    if nv is not None and a.shape[1] != nv:
        raise ValueError(f"{name} has {a.shape[1]} columns but the robot has {nv} joints")
    if not np.all(np.isfinite(a)):
        row, col = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} has a non-finite value at sample {row}, column {col}")
    return a


def as_times(t) -> np.ndarray:
    """``t`` as a contiguous float ``(n,)`` array, finite and strictly increasing."""
    t = np.ascontiguousarray(np.asarray(t, dtype=float).ravel())
    n = t.shape[0]
    if n and not np.all(np.isfinite(t)):
        raise ValueError(f"t has a non-finite value at sample {int(np.argmax(~np.isfinite(t)))}")
    if n > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise ValueError(f"t must be strictly increasing; sample {k} (t={float(t[k])}) does not "
                         f"follow sample {k - 1} (t={float(t[k - 1])})")
    return t


def as_gain(gain, nv) -> np.ndarray:
    """The diagonal of ``K`` as an ``(nv,)`` array of positive finite gains, 1/s."""
    try:
        K = np.broadcast_to(np.asarray(gain, dtype=float), (nv,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"gain must be a positive number or {nv} of them (1/s), "
                         f"got {gain!r}") from None
    if not np.all(np.isfinite(K)) or np.any(K <= 0):
        raise ValueError(f"gain must be positive and finite (1/s), got {gain!r}")
    return K


def check_backend(backend) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    return backend
