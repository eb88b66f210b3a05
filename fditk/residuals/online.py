"""One-sample-at-a-time residual: the recursion's step run in a control loop.

On the C backend a step is one call of the generated library's ``fditk_residual_step``
through a small CPython extension (:func:`fditk.codegen.python_step_module`): the
arrays are read in place through the buffer protocol, the state lives in C and the C
step checks the sample (finite, time increasing, ``max(K) dt < 2``, no overflow) before
changing it, so nothing is allocated or copied per call (a few hundred nanoseconds).
Anything the fast path does not take (a list, another dtype, a refused sample) goes to
the Python code that converts it or raises the error naming the problem.  Without the
extension (no compiler or no Python headers) and on the CasADi backend the step runs
through a CasADi ``Function.buffer()``.
"""
from __future__ import annotations

import ctypes
import functools
import logging
import math
import weakref

import casadi as ca
import numpy as np

from fditk.errors import CodegenError, ResidualInputError
from fditk.residuals._inputs import KDT_LIMIT, as_state, gain_step_message
from fditk.residuals.recursion import theta_of

log = logging.getLogger("fditk")

#: Codes of fditk_residual.h the fast path hands to Python (1: convert the arguments).
_CONVERT, _NONFINITE, _TIME, _GAIN_STEP, _OVERFLOW = 1, -3, -4, -5, -6

__all__ = ["OnlineResidual"]

_NAMES = ("t", "q", "dq", "tau")


class OnlineResidual:
    """One-sample-at-a-time residual for a control loop (same numbers as ``run``).

    Runs the generator's step function (:func:`fditk.residuals.recursion.step_function`):
    on the C backend the generated ``fditk_residual_step`` called through the extension
    of :func:`fditk.codegen.python_step_module` (state in C, arrays read in place: well
    under a microsecond per call), else through a CasADi ``Function.buffer()``.  The
    method (``"trapezoid"`` or ``"euler"``) and gains are the generator's.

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
        self._K = np.array(generator.K, dtype=float)
        self._kmax = float(np.max(self._K))
        self.r = np.zeros(nv)
        self._c = None
        self._t = None
        if generator.backend == "c":
            try:
                self._init_c()
                return
            except (CodegenError, OSError, AttributeError) as exc:
                log.debug("online residual: no fast C step (%s); using the CasADi buffer", exc)
                self._c = None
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
        self._theta = np.array([theta_of(self.method)])
        self._started = np.zeros(1)
        for i, a in enumerate((self._q, self._dq, self._tau, self._s, self._u, self._dt,
                               self._K, self._theta, self._started)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self._r_next, self._s_next, self._u_next)):
            self._buf.set_res(i, memoryview(a))

    # ------------------------------------------------------------ C fast path
    def _init_c(self):
        """The state in C and ``self.step`` the extension's bound method (no Python frame)."""
        from fditk.codegen.build import python_step_module

        module = python_step_module()
        lib = ctypes.CDLL(str(self.generator.library))
        lib.fditk_residual_state_size.restype = ctypes.c_size_t
        lib.fditk_residual_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        lib.fditk_residual_reset.argtypes = [ctypes.c_void_p]
        lib.fditk_residual_start.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.fditk_residual_free.argtypes = [ctypes.c_void_p]
        lib.fditk_residual_info.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        st = ctypes.create_string_buffer(lib.fditk_residual_state_size())
        code = lib.fditk_residual_init(st, self._K.ctypes.data,
                                       1 if self.method == "trapezoid" else 0)
        if code:
            raise CodegenError(f"fditk_residual_init failed (code {code})")
        weakref.finalize(self, lib.fditk_residual_free, st)
        self._c = (lib, st)
        step = ctypes.cast(lib.fditk_residual_step, ctypes.c_void_p).value
        # the fallback holds the object weakly: no reference cycle through the extension
        fallback = functools.partial(_c_fallback, weakref.ref(self))
        self._stepper = module.Stepper(step, ctypes.addressof(st), self.nv, self.r, fallback,
                                       self._c)
        self.step = self._stepper.step

    def _c_info(self):
        """(started, previous time, state s) of the C state."""
        lib, st = self._c
        t_prev = ctypes.c_double(0.0)
        s = np.zeros(self.nv)
        started = lib.fditk_residual_info(st, ctypes.addressof(t_prev), s.ctypes.data)
        return started, t_prev.value, s

    @property
    def state(self) -> np.ndarray:
        """The integrator state ``s`` after the last sample, N m s (a copy)."""
        if self._c is not None:
            return self._c_info()[2]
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
        if self._c is not None:
            lib, st = self._c
            if s0 is None:
                lib.fditk_residual_reset(st)
            else:
                lib.fditk_residual_start(st, s0.ctypes.data)
            return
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


def _c_fallback(ref, code, t, q, dq, tau):
    """What the C fast path hands back: convert the arguments, or name the refusal."""
    self = ref()
    nv = self.nv
    if code == _CONVERT:
        try:
            t = float(t)
        except (TypeError, ValueError):
            raise ResidualInputError(f"online residual: t must be a number (s), got "
                                     f"{t!r}") from None
        arrays = []
        for name, x in zip(_NAMES[1:], (q, dq, tau)):
            shape = np.shape(x)
            if shape != (nv,):
                raise ResidualInputError(f"online residual: {name} must have {nv} values "
                                         f"(one per joint), got shape {shape}")
            try:
                arrays.append(np.ascontiguousarray(x, dtype=float))
            except (TypeError, ValueError):
                raise ResidualInputError(f"online residual: q, dq and tau must be {nv} "
                                         f"numbers each, got {q!r}, {dq!r}, {tau!r}") from None
        return self._stepper.step(t, *arrays)
    t = float(t)
    if code == _NONFINITE:
        if not math.isfinite(t):
            raise ResidualInputError(f"online residual: t is not finite ({t}); the sample "
                                     "was refused and the state kept")
        for name, x in zip(_NAMES[1:], (q, dq, tau)):
            x = np.asarray(x, dtype=float)
            bad = np.flatnonzero(~np.isfinite(x))
            if bad.size:
                raise ResidualInputError(
                    f"online residual: {name} has a non-finite value at column "
                    f"{int(bad[0])} ({x[bad[0]]}) at t={t}; the sample was refused and the "
                    "state kept: feed the next valid sample")
    _, t_prev, _ = self._c_info()
    if code == _TIME:
        raise ResidualInputError(f"online residual: t must increase, got {t} after "
                                 f"{t_prev}; the sample was refused")
    if code == _GAIN_STEP:
        raise ResidualInputError("online residual: " + gain_step_message(
            self._kmax, t - t_prev, f"the step from t={t_prev} to t={t}"))
    if code == _OVERFLOW:
        big = max(float(np.max(np.abs(np.asarray(x, dtype=float)))) for x in (q, dq, tau))
        raise ResidualInputError(
            f"online residual: the residual overflowed at t={t} (largest input {big:.3g}); "
            "the sample was refused and the state kept: check its values and units")
    raise CodegenError(f"the generated online step failed (code {code}): please report this")
