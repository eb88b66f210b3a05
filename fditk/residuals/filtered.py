"""Second-order (filtered) momentum observer: the momentum residual followed by a first-order
low-pass stage, batch and online, the filter stage generated to C.

The momentum residual ``r`` (:class:`~fditk.residuals.momentum.MomentumResidual`, gain
``K1``) is ``K1/(s + K1)`` of the torque the model lacks, plus the measurement noise of the
velocities fed through the momentum ``p = M(q) dq`` *unfiltered* (``r = K1 (p - s)``): the
noise of ``r`` grows with ``K1`` and its spectrum is white above ``K1``.  A second stage

    dr_f/dt = K2 (r - r_f),      r_f = K1 K2 / ((s + K1)(s + K2)) tau_ext

rolls that noise off at -40 dB/decade while a step fault still reaches its full size (unit
DC gain): the second-order momentum observer of the literature (the deterministic form of
the Kalman-type momentum observer, whose steady-state gains are such a pair), which for the
same noise band reaches the threshold sooner than a first-order one of lower ``K1``.

The second stage is discretised exactly for a piecewise-linear ``r`` (first-order hold):
with ``a = exp(-K2 dt)``, ``r_f[k+1] = a r_f[k] + (1 - a) r[k+1] - (1 - a - K2 dt a)/(K2 dt)
(r[k+1] - r[k])``, ``r_f[0] = r[0]``.  Its CasADi step ``(rf, r0, r1, dt) -> rf_next`` is
compiled to C with :func:`fditk.codegen.compiled` (the virtual machine without a compiler,
same numbers); :meth:`FilteredMomentumResidual.online` runs both stages one sample at a
time with the same numbers as :meth:`~FilteredMomentumResidual.run`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import ResidualInputError
from fditk.model.robots import Robot
from fditk.residuals._inputs import as_gain

__all__ = ["FilteredMomentumResidual", "OnlineFilteredResidual", "filter_step_function",
           "lowpass"]


def filter_step_function(nv: int, name: str = "fditk_lowpass_step") -> ca.Function:
    """CasADi step of the second stage: ``(rf, r0, r1, dt, K2) -> rf_next`` (see module)."""
    rf, r0, r1, k2 = (ca.SX.sym(s, nv) for s in ("rf", "r0", "r1", "K2"))
    dt = ca.SX.sym("dt")
    x = k2 * dt
    a = ca.exp(-x)
    b = (1 - a - x * a) / x
    nxt = a * rf + (1 - a) * r1 - b * (r1 - r0)
    return ca.Function(name, [rf, r0, r1, dt, k2], [nxt], ["rf", "r0", "r1", "dt", "K2"],
                       ["rf_next"])


#: Largest decay ``K2 (t_k - t_s)`` inside one block of :func:`lowpass` (``exp(30)`` keeps
#: the block's scaled sums far from overflow and exact to rounding).
_BLOCK_DECAY = 30.0


def lowpass(t: np.ndarray, x: np.ndarray, gain) -> np.ndarray:
    """``gain/(s + gain)`` of ``x`` sampled at ``t`` (first-order hold, exact), ``x[0]`` start.

    The recursion ``y[k+1] = a_k y[k] + u_k`` (``a_k = exp(-gain dt_k)``, ``u_k`` the
    first-order-hold input term of the module docstring) is solved in closed form over
    blocks in which ``gain (t_k - t_s)`` stays below 30:
    ``y_k = exp(-(H_k - H_s)) (y_s + sum_{s <= i < k} u_i exp(H_{i+1} - H_s))``,
    ``H_k = gain (t_k - t_0)``; the same numbers as the step-by-step recursion to rounding.

    Parameters
    ----------
    t : (n,) array, s
    x : (n, m) array
    gain : float or (m,) array, 1/s

    Returns
    -------
    (n, m) array
    """
    x = np.asarray(x, float)
    x2 = x.reshape(len(t), -1)
    g = np.broadcast_to(np.asarray(gain, float), (x2.shape[1],))
    y = np.empty_like(x2)
    if len(t) == 0:
        return y.reshape(x.shape)
    y[0] = x2[0]
    h = np.diff(np.asarray(t, float))[:, None] * g            # (n - 1, m)
    a = np.exp(-h)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(h > 0, (1 - a - h * a) / np.maximum(h, 1e-300), 0.0)
    u = (1 - a) * x2[1:] - b * (x2[1:] - x2[:-1])
    H = np.vstack([np.zeros((1, h.shape[1])), np.cumsum(h, axis=0)])   # (n, m)
    top = H.max(axis=1)
    s = 0
    n = len(t)
    while s < n - 1:
        e = max(int(np.searchsorted(top, top[s] + _BLOCK_DECAY, side="right")) - 1, s + 1)
        rel = H[s + 1:e + 1] - H[s]                           # H_{i+1} - H_s, i = s..e-1
        acc = np.cumsum(u[s:e] * np.exp(rel), axis=0)
        y[s + 1:e + 1] = np.exp(-rel) * (y[s] + acc)
        s = e
    return y.reshape(x.shape)


def _lowpass_steps(t, x, gain):
    """The step-by-step recursion :func:`lowpass` solves in blocks (the reference the tests
    compare it with)."""
    x2 = np.asarray(x, float).reshape(len(t), -1)
    g = np.broadcast_to(np.asarray(gain, float), (x2.shape[1],))
    y = np.empty_like(x2)
    if len(t) == 0:
        return y
    y[0] = x2[0]
    dt = np.diff(np.asarray(t, float))
    for k in range(len(dt)):
        hk = g * dt[k]
        ak = np.exp(-hk)
        bk = np.where(hk > 0, (1 - ak - hk * ak) / np.maximum(hk, 1e-300), 0.0)
        y[k + 1] = ak * y[k] + (1 - ak) * x2[k + 1] - bk * (x2[k + 1] - x2[k])
    return y


class FilteredMomentumResidual:
    """Momentum residual ``K1/(s + K1)`` followed by ``K2/(s + K2)`` (second-order observer).

    Parameters
    ----------
    robot : Robot
    gain : float or (nv,) array, 1/s
        ``K1``, the momentum residual's gain.
    filter_gain : float or (nv,) array, 1/s
        ``K2``, the second stage's bandwidth (default ``K1``: critically damped).
    method, backend :
        As :class:`~fditk.residuals.momentum.MomentumResidual`.

    Attributes
    ----------
    residual : MomentumResidual
        The first stage.
    K, K2 : (nv,) arrays, 1/s
    """

    def __init__(self, robot: Robot, gain=50.0, filter_gain=None, *, method: str = "trapezoid",
                 backend: str = "auto"):
        from fditk.codegen import compiled
        from fditk.residuals.momentum import MomentumResidual

        self.robot = robot
        self.residual = MomentumResidual(robot, gain, method=method, backend=backend)
        self.nv = robot.nv
        self.K = self.residual.K
        self.K2 = as_gain(self.K if filter_gain is None else filter_gain, self.nv)
        self.method = method
        f = filter_step_function(self.nv)
        self.filter_step = (f if backend == "casadi" else
                            compiled([f], "fditk_lowpass_", strict=backend == "c")[0])

    def run(self, t, q, dq, tau) -> np.ndarray:
        """``(n, nv)`` filtered residual ``r_f`` [N m] of a log (see the module)."""
        r = self.residual.run(t, q, dq, tau)
        return self.filter(np.asarray(t, float), r)

    def filter(self, t, r) -> np.ndarray:
        """The second stage on a first-stage residual ``r`` ``(n, nv)`` (generated C)."""
        n = r.shape[0]
        out = np.empty_like(r)
        if n == 0:
            return out
        out[0] = r[0]
        dt = np.diff(t)
        if n > 1:
            # one call: the (generated C) step accumulated over the log
            acc = self.filter_step.mapaccum(n - 1)
            k2 = np.repeat(self.K2[:, None], n - 1, axis=1)
            out[1:] = np.asarray(acc(r[0], r[:-1].T, r[1:].T, dt[None, :], k2)).T
        return out

    def online(self) -> "OnlineFilteredResidual":
        """One-sample-at-a-time form (same numbers as :meth:`run`)."""
        return OnlineFilteredResidual(self)


class OnlineFilteredResidual:
    """Both stages one sample at a time; the second runs the (generated C) filter step.

    Parameters
    ----------
    generator : FilteredMomentumResidual
    """

    def __init__(self, generator: FilteredMomentumResidual):
        self.generator = generator
        self._first = generator.residual.online()
        self._f = generator.filter_step
        self._k2 = np.asarray(generator.K2, float)
        self._t = None
        self._r = None
        self._rf = None

    def step(self, t, q, dq, tau) -> np.ndarray:
        """Feed one sample; returns ``r_f`` ``(nv,)`` [N m]."""
        r = np.array(self._first.step(t, q, dq, tau), float).ravel()    # a copy
        if self._rf is None:
            self._rf = r.copy()
        else:
            dt = float(t) - self._t
            if not dt > 0:
                raise ResidualInputError(f"t={t}: not after the previous sample {self._t}")
            self._rf = np.asarray(self._f(self._rf, self._r, r, dt, self._k2), float).ravel()
        self._t, self._r = float(t), r
        return self._rf.copy()
