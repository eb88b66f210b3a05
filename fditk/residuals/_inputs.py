"""Input checks shared by the residual generators (time along axis 0).

The one place the residual room validates what the user gives: every problem is a
:class:`~fditk.errors.ResidualInputError` (a ``ValueError``) naming the parameter, the
sample and the column, and how to fix it.
"""
from __future__ import annotations

import math

import numpy as np

from fditk.errors import ResidualInputError

BACKENDS = ("auto", "c", "casadi")

#: ``max(K) * max(dt)`` at or above this is refused: the Euler pole ``1 - K dt`` leaves the
#: unit circle, the trapezoid pole ``(1 - K dt / 2) / (1 + K dt / 2)`` turns negative.
KDT_LIMIT = 2.0


def as_2d(x, name, n=None, nv=None) -> np.ndarray:
    """``x`` as a contiguous float ``(n, nv)`` array, or a ResidualInputError naming the problem."""
    try:
        a = np.ascontiguousarray(np.asarray(x, dtype=float))
    except (TypeError, ValueError):
        raise ResidualInputError(f"{name} must be an array of numbers (n_samples, n_joints), "
                                 f"got {type(x).__name__}") from None
    if a.ndim == 1 and nv is not None and nv == 1 and n is not None and a.shape[0] == n:
        a = a.reshape(n, 1)
    if a.ndim != 2:
        raise ResidualInputError(f"{name} must be a 2-D array (n_samples, n_joints), "
                                 f"got shape {a.shape}")
    if n is not None and a.shape[0] != n:
        raise ResidualInputError(f"{name} has {a.shape[0]} samples but t has {n}; give one "
                                 "row per sample")
    if nv is not None and a.shape[1] != nv:
        raise ResidualInputError(f"{name} has {a.shape[1]} columns but the robot has {nv} "
                                 "joints; give one column per joint")
    if not np.all(np.isfinite(a)):
        row, col = np.argwhere(~np.isfinite(a))[0]
        raise ResidualInputError(f"{name} has a non-finite value at sample {row}, column "
                                 f"{col} ({a[row, col]}); remove or interpolate that sample")
    return a


def as_times(t) -> np.ndarray:
    """``t`` as a contiguous float ``(n,)`` array, finite and strictly increasing."""
    try:
        t = np.ascontiguousarray(np.asarray(t, dtype=float).ravel())
    except (TypeError, ValueError):
        raise ResidualInputError(f"t must be an array of sample times (s), got "
                                 f"{type(t).__name__}") from None
    n = t.shape[0]
    if n and not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise ResidualInputError(f"t has a non-finite value at sample {k} ({t[k]}); remove "
                                 "or interpolate that sample")
    if n > 1 and np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise ResidualInputError(f"t must be strictly increasing; sample {k} (t={float(t[k])}) "
                                 f"does not follow sample {k - 1} (t={float(t[k - 1])})")
    return t


def as_gain(gain, nv) -> np.ndarray:
    """The diagonal of ``K`` as an ``(nv,)`` array of positive finite gains, 1/s."""
    try:
        K = np.broadcast_to(np.asarray(gain, dtype=float), (nv,)).copy()
    except (TypeError, ValueError):
        raise ResidualInputError(f"gain must be a positive number or {nv} of them (1/s), "
                                 f"got {gain!r}") from None
    bad = np.flatnonzero(~(np.isfinite(K) & (K > 0)))
    if bad.size:
        where = f" (column {int(bad[0])} is {K[bad[0]]})" if np.ndim(gain) else ""
        raise ResidualInputError(f"gain must be positive and finite (1/s), got {gain!r}{where}")
    return K


def as_state(s0, nv, name="s0") -> np.ndarray:
    """An initial integrator state as a finite ``(nv,)`` array, N m s."""
    try:
        a = np.asarray(s0, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ResidualInputError(f"{name} must be {nv} numbers (N m s), got {s0!r}") from None
    if a.shape[0] != nv:
        raise ResidualInputError(f"{name} has {a.shape[0]} columns but the robot has {nv} "
                                 "joints; give one integrator state per joint (N m s)")
    if not np.all(np.isfinite(a)):
        col = int(np.argmax(~np.isfinite(a)))
        raise ResidualInputError(f"{name} has a non-finite value at column {col} ({a[col]}); "
                                 "give a finite initial state or None (start at r = 0)")
    return a.copy()


def largest_gain(dt_max: float) -> float:
    """The largest gain, rounded down to 3 significant digits, with ``K dt_max < 2``, 1/s."""
    bound = KDT_LIMIT / dt_max
    step = 10.0 ** (math.floor(math.log10(bound)) - 2)
    g = math.floor(bound / step) * step
    if g * dt_max >= KDT_LIMIT:
        g -= step
    return float(f"{g:.3g}")


def gain_step_message(kmax: float, dt: float, where: str) -> str:
    """The refusal of ``kmax * dt >= 2`` (``where`` names the sample interval)."""
    return (f"gain {kmax:g} 1/s is too large for {where} ({dt:g} s): K dt = {kmax * dt:.3g} "
            f">= 2, where the discrete residual recursion diverges (euler) or oscillates "
            f"(trapezoid); the largest usable gain for this sampling is "
            f"{largest_gain(dt):g} 1/s (a residual filters well below 2 / dt; typically "
            f"K dt < 0.2): lower gain or resample the log")


def check_gain_step(K, t) -> None:
    """Refuse gains the discrete recursion cannot take at the sampling of ``t``.

    Parameters
    ----------
    K : (nv,) array, 1/s
    t : (n,) array, s
        Checked sample times (strictly increasing).

    Raises
    ------
    ResidualInputError
        When ``max(K) * max(dt) >= 2``: the Euler pole ``1 - K dt`` is then outside the
        unit circle and the trapezoid pole ``(1 - K dt/2) / (1 + K dt/2)`` negative.
    """
    if t.shape[0] < 2:
        return
    d = np.diff(t)
    k = int(np.argmax(d))
    kmax = float(np.max(K))
    if kmax * d[k] >= KDT_LIMIT:
        raise ResidualInputError(gain_step_message(
            kmax, float(d[k]), f"this log's largest sample interval (t[{k + 1}] - t[{k}])"))


def check_log(t, K, nv, **arrays) -> tuple:
    """The one check of a log before a residual run.

    Parameters
    ----------
    t : (n,) array, s
        Finite, strictly increasing.
    K : (nv,) array, 1/s
        Checked gains (:func:`as_gain`); ``max(K) * max(dt) < 2`` is required.
    nv : int
        Columns of every array.
    **arrays : (n, nv) arrays
        By name (``q``, ``dq``, ``tau``, ...), all finite.

    Returns
    -------
    tuple
        ``t`` and the arrays (in the order given) as contiguous float arrays.

    Raises
    ------
    ResidualInputError
    """
    t = as_times(t)
    n = t.shape[0]
    out = [as_2d(x, name, n, nv) for name, x in arrays.items()]
    check_gain_step(K, t)
    return (t, *out)


def check_backend(backend) -> str:
    if backend not in BACKENDS:
        raise ResidualInputError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    return backend


def first_nonfinite(*arrays) -> int | None:
    """The first row (sample) at which any of the ``(n, m)`` arrays is not finite, or None."""
    bad = None
    for a in arrays:
        rows = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        if rows.size and (bad is None or rows[0] < bad):
            bad = int(rows[0])
    return bad


def overflow_error(k: int, t, **inputs) -> ResidualInputError:
    """The error for a residual that became non-finite at sample ``k`` (finite ``inputs``)."""
    size = {name: float(np.max(np.abs(a[k]))) for name, a in inputs.items()}
    name = max(size, key=size.get)
    return ResidualInputError(
        f"the residual is not finite from sample {k} (t={float(t[k])} s): the model's "
        f"momentum or drift overflowed double precision there (largest input: |{name}| = "
        f"{size[name]:.3g}); check the log's values and units near that sample")
