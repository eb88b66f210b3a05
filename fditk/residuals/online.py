"""One-sample-at-a-time residual: the recursion's step run in a control loop."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from fditk.errors import ResidualInputError
from fditk.residuals._inputs import KDT_LIMIT, as_state, gain_step_message
from fditk.residuals.recursion import theta_of

__all__ = ["OnlineResidual"]

_NAMES = ("t", "q", "dq", "tau")


class OnlineResidual:
    """One-sample-at-a-time residual for a control loop (same numbers as ``run``).

    Runs the generator's step function (:func:`fditk.residuals.recursion.step_function`,
    generated C on the C backend) through a CasADi ``Function.buffer()``, so a step
    costs about a microsecond of Python overhead rather than a per-call conversion.
    The method (``"trapezoid"`` or ``"euler"``) and gains are the generator's.

    A sample that cannot be used (a NaN or infinity, a wrong length, a time not after
    the previous one, a step ``dt`` with ``max(K) dt >= 2``, or values that overflow)
    raises :class:`~fditk.errors.ResidualInputError` *before* the observer state
    changes: the next valid sample continues as if the refused one had not been fed
    (its ``dt`` reaches back to the last accepted sample).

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
        self.nv = nv
        self.generator = generator
        self.method = generator.method
        f = generator.step_function
        if generator.backend == "c":
            f = ca.external(f.name(), str(generator.library))
        self._f = f
        self._buf, self._trigger = f.buffer()
        # inputs [q, dq, tau] and outputs [r, s_next, u_next] of the step in one buffer, so
        # a step checks them all with one dot product (finite unless a value is not)
        self._io = np.zeros(6 * nv)
        self._q, self._dq, self._tau, self._r_next, self._s_next, self._u_next = (
            self._io[i * nv:(i + 1) * nv] for i in range(6))
        self._ones = np.ones(6 * nv)
        self._s = np.zeros(nv)
        self._u = np.zeros(nv)
        self._dt = np.zeros(1)
        self._K = np.array(generator.K, dtype=float)
        self._kmax = float(np.max(self._K))
        self._theta = np.array([theta_of(self.method)])
        self._started = np.zeros(1)
        self.r = np.zeros(nv)
        for i, a in enumerate((self._q, self._dq, self._tau, self._s, self._u, self._dt,
                               self._K, self._theta, self._started)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self._r_next, self._s_next, self._u_next)):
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

        Raises
        ------
        ResidualInputError
            When ``s0`` is not ``nv`` finite numbers (the state is then unchanged).
        """
        if s0 is not None:
            s0 = as_state(s0, self.nv)
        self._t = None
        self._u[:] = 0.0
        if s0 is None:
            self._started[0] = 0.0
        else:
            self._s[:] = s0
            self._started[0] = 1.0

    def _refuse(self, t, q, dq, tau, converted=True) -> ResidualInputError:
        """The error for a sample that did not fit, was not finite or overflowed (slow path)."""
        for name, x in zip(_NAMES[1:], (q, dq, tau)):
            shape = np.shape(x)
            if shape != (self.nv,):
                return ResidualInputError(f"online residual: {name} must have {self.nv} "
                                          f"values (one per joint), got shape {shape}")
        if not converted:
            return ResidualInputError(f"online residual: q, dq and tau must be {self.nv} "
                                      f"numbers each, got {q!r}, {dq!r}, {tau!r}")
        for name, x in zip(_NAMES[1:], (self._q, self._dq, self._tau)):
            bad = np.flatnonzero(~np.isfinite(x))
            if bad.size:
                return ResidualInputError(
                    f"online residual: {name} has a non-finite value at column "
                    f"{int(bad[0])} ({x[bad[0]]}) at t={t}; the sample was refused and the "
                    "state kept: feed the next valid sample")
        return ResidualInputError(
            f"online residual: the residual overflowed at t={t} (largest input "
            f"{float(np.max(np.abs(self._io[:3 * self.nv]))):.3g}); the sample was refused "
            "and the state kept: check its values and units")

    def step(self, t: float, q, dq, tau) -> np.ndarray:
        """Feed one sample; returns the residual at ``t``.

        A sample that cannot be used is refused before the observer state changes, so
        the next valid sample continues as if it had not been fed.

        Parameters
        ----------
        t : float, s
            Finite, strictly greater than the previous accepted sample's time, and with
            ``max(K) * (t - t_prev) < 2``.
        q, dq, tau : (nv,) arrays
            Finite joint positions, velocities and commanded torques.

        Returns
        -------
        r : (nv,) array, N m
            A view, overwritten by the next accepted step (copy it to keep it).

        Raises
        ------
        ResidualInputError
            For a non-finite value (naming the array and column), a wrong length, ``t``
            not increasing, a step too long for the gain, or an overflow.
        """
        try:
            t = float(t)
            if len(q) != self.nv or len(dq) != self.nv or len(tau) != self.nv:
                raise ValueError
            self._q[:] = q
            self._dq[:] = dq
            self._tau[:] = tau
        except (TypeError, ValueError):
            if not isinstance(t, float):
                raise ResidualInputError(f"online residual: t must be a number (s), got "
                                         f"{t!r}") from None
            raise self._refuse(t, q, dq, tau, converted=False) from None
        if not math.isfinite(t):
            raise ResidualInputError(f"online residual: t is not finite ({t}); the sample was "
                                     "refused and the state kept")
        if self._t is None:
            dt = 0.0
        else:
            dt = t - self._t
            if not dt > 0.0:
                raise ResidualInputError(f"online residual: t must increase, got {t} after "
                                         f"{self._t}; the sample was refused")
            if self._kmax * dt >= KDT_LIMIT:
                raise ResidualInputError("online residual: " + gain_step_message(
                    self._kmax, dt, f"the step from t={self._t} to t={t}"))
        self._dt[0] = dt
        # the step writes only r_next, s_next, u_next: the state changes below, once the
        # sample and what it gives are known to be finite
        self._trigger()
        io = self._io
        if not math.isfinite(io.dot(self._ones)) and not np.isfinite(io).all():
            raise self._refuse(t, q, dq, tau)
        self.r[:] = self._r_next
        self._s[:] = self._s_next
        self._u[:] = self._u_next
        self._started[0] = 1.0
        self._t = t
        return self.r
