"""One-sample-at-a-time residual: the recursion's step run in a control loop."""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.residuals.recursion import theta_of

__all__ = ["OnlineResidual"]


class OnlineResidual:
    """One-sample-at-a-time residual for a control loop (same numbers as ``run``).

    Runs the generator's step function (:func:`fditk.residuals.recursion.step_function`,
    generated C on the C backend) through a CasADi ``Function.buffer()``, so a step
    costs about a microsecond of Python overhead rather than a per-call conversion.
    The method (``"trapezoid"`` or ``"euler"``) and gains are the generator's.

    Parameters
    ----------
    generator : MomentumResidual
        Anything with ``step_function``, ``K``, ``method``, ``nv``, ``backend`` and
        ``library``.

    Examples
    --------
    >>> online = gen.online()
    >>> for k in range(n):
    ...     r = online.step(t[k], q[k], dq[k], tau[k])
    """

    def __init__(self, generator):
        nv = generator.nv
        self.generator = generator
        self.method = generator.method
        f = generator.step_function
        if generator.backend == "c":
            f = ca.external(f.name(), str(generator.library))
        self._f = f
        self._buf, self._trigger = f.buffer()
        self._q = np.zeros(nv)
        self._dq = np.zeros(nv)
        self._tau = np.zeros(nv)
        self._s = np.zeros(nv)
        self._u = np.zeros(nv)
        self._dt = np.zeros(1)
        self._K = np.array(generator.K, dtype=float)
        self._theta = np.array([theta_of(self.method)])
        self._started = np.zeros(1)
        self.r = np.zeros(nv)
        self._s_next = np.zeros(nv)
        self._u_next = np.zeros(nv)
        for i, a in enumerate((self._q, self._dq, self._tau, self._s, self._u, self._dt,
                               self._K, self._theta, self._started)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self.r, self._s_next, self._u_next)):
            self._buf.set_res(i, memoryview(a))
        self._t = None

    @property
    def state(self) -> np.ndarray:
        """The integrator state ``s`` after the last sample, N m s (a copy)."""
        return self._s.copy()

    def reset(self, s0=None):
        """Forget the past: the next sample starts a new residual.

        Parameters
        ----------
        s0 : (nv,) array, optional
            Initial integrator state, N m s (default the next sample's ``p``: ``r = 0``).
        """
        self._t = None
        self._u[:] = 0.0
        if s0 is None:
            self._started[0] = 0.0
        else:
            s0 = np.asarray(s0, dtype=float).reshape(self._s.shape)
            if not np.all(np.isfinite(s0)):
                raise ValueError("s0 must be finite")
            self._s[:] = s0
            self._started[0] = 1.0

    def step(self, t: float, q, dq, tau) -> np.ndarray:
        """Feed one sample; returns the residual at ``t``.

        Parameters
        ----------
        t : float, s
            Strictly greater than the previous sample's time.
        q, dq, tau : (nv,) arrays

        Returns
        -------
        r : (nv,) array, N m
            A view, overwritten by the next step (copy it to keep it).
        """
        if self._t is not None and not t > self._t:
            raise ValueError(f"online residual: t must increase, got {t} after {self._t}")
        self._q[:] = q
        self._dq[:] = dq
        self._tau[:] = tau
        self._dt[0] = 0.0 if self._t is None else t - self._t
        self._trigger()
        self._s[:] = self._s_next
        self._u[:] = self._u_next
        self._started[0] = 1.0
        self._t = t
        return self.r
