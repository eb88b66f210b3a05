"""Generalized-momentum residual generator (De Luca & Mattone), batch and online.

With the generalized momentum ``p = M(q) dq`` (plus effect terms) and
``dp/dt = a(q, dq, tau) + tau_ext``, ``a = tau + f_effects - beta``,
``beta = g(q) - C(q, dq)^T dq``, the residual

    r = K [ ∫ (a + r) dt - p + p(0) ],    dr/dt = K (tau_ext - r)

estimates the torque acting on the joints that the model lacks: n decoupled
first-order filters ``K/(s + K)``.  For a log with samples ``k`` and steps
``dt_k = t_{k+1} - t_k`` (non-uniform allowed) the default discrete form is

    r_k = K (p_k - s_k),   s_{k+1} = s_k + dt_k (a_k + r_k),   s_0 = p_0.

``method="trapezoid"`` holds the commanded torque over each step (zero-order
hold, as a controller applies it) and integrates the state-dependent part
``h = a - tau`` and ``r`` with the trapezoidal rule (implicit in ``r_{k+1}``,
solved in closed form); its error is second order in the step instead of
``dt * d(beta)/dt / 2``.
"""
from __future__ import annotations

import ctypes
import warnings

import casadi as ca
import numpy as np

from fditk.codegen.build import CodegenError, build_library
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot
from fditk.residuals.recursion import scan

__all__ = ["MomentumResidual", "OnlineResidual", "ResidualResult"]

_METHODS = {"euler": 0, "trapezoid": 1}
_BACKENDS = ("auto", "c", "casadi")
_warned_fallback = False


def _c_identifier(name: str) -> str:
    out = "".join(ch if ch.isalnum() else "_" for ch in name)
    return out if out and not out[0].isdigit() else "r_" + out


def _as_2d(x, name, n=None, nv=None):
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


class ResidualResult:
    """Residuals of a log, with the signals they came from.

    Attributes
    ----------
    t : (n,) array, s
    r : (n, nv) array, N m (N for prismatic joints)
    joints : list of str
    """

    def __init__(self, t, r, joints, gain):
        self.t = t
        self.r = r
        self.joints = list(joints)
        self.gain = gain

    @property
    def rms(self) -> dict:
        """RMS of each residual over the log, N m."""
        return {j: float(np.sqrt(np.mean(self.r[:, i] ** 2))) for i, j in enumerate(self.joints)}

    @property
    def peak(self) -> dict:
        """Largest absolute residual of each joint, N m."""
        return {j: float(np.max(np.abs(self.r[:, i]))) for i, j in enumerate(self.joints)}

    def plot(self, ax=None, **kwargs):
        """Plot the residuals against time; returns the line artists."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(8, 4))
        lines = ax.plot(self.t, self.r, **kwargs)
        for ln, j in zip(lines, self.joints):
            ln.set_label(f"r[{j}]")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("residual [N m]")
        ax.legend(loc="best", fontsize="small")
        ax.grid(True, alpha=0.3)
        return lines


class MomentumResidual:
    """Generalized-momentum residual generator built once from a robot model.

    Parameters
    ----------
    robot : Robot
        The model (with its effects) the residual is built on.
    gain : float or (nv,) array, 1/s
        Diagonal of ``K``; the residual filters ``tau_ext`` through ``K/(s + K)``.
    method : {"euler", "trapezoid"}
        Discretization of the integral (``"euler"`` is the documented default form).
    backend : {"auto", "c", "casadi"}
        ``"c"``: generated C (error if it cannot be built); ``"casadi"``: CasADi
        virtual machine; ``"auto"``: C, falling back to the virtual machine with one
        warning.

    Examples
    --------
    >>> robot = load_robot("panda")
    >>> gen = MomentumResidual(robot, gain=50.0)
    >>> r = gen.run(t, q, dq, tau)        # (n_samples, 7), N m
    """

    def __init__(self, robot: Robot, gain=50.0, *, method="euler", backend="auto"):
        if not isinstance(robot, Robot):
            raise TypeError(f"robot must be a fditk Robot (see fditk.load_robot), got {robot!r}")
        if method not in _METHODS:
            raise ValueError(f"method must be one of {list(_METHODS)}, got {method!r}")
        if backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {list(_BACKENDS)}, got {backend!r}")
        self.robot = robot
        self.nv = robot.nv
        K = np.broadcast_to(np.asarray(gain, dtype=float), (self.nv,)).copy()
        if not np.all(np.isfinite(K)) or np.any(K <= 0):
            raise ValueError(f"gain must be positive and finite (1/s), got {gain!r}")
        self.K = K
        self.method = method
        self.dynamics = SymbolicDynamics(robot)
        self.prefix = f"fditk_{_c_identifier(robot.name)}_"
        dyn = self.dynamics
        h = ca.substitute(dyn.drift, dyn.tau, ca.SX.zeros(self.nv))
        self.ingredients = ca.Function(
            self.prefix + "ingredients", [dyn.q, dyn.dq, dyn.tau], [dyn.momentum, dyn.drift, h],
            ["q", "dq", "tau"], ["p", "a", "h"])
        self.step_function = self._build_step()
        self._lib = None
        self._so = None
        self.backend = "casadi"
        if backend in ("auto", "c"):
            try:
                self._load_c()
                self.backend = "c"
            except (CodegenError, OSError) as exc:
                if backend == "c":
                    raise
                global _warned_fallback
                if not _warned_fallback:
                    warnings.warn(f"generated C unavailable ({exc}); using the CasADi virtual "
                                  "machine (same numbers, slower)", RuntimeWarning, stacklevel=2)
                    _warned_fallback = True

    # ------------------------------------------------------------- building
    def _build_step(self):
        nv = self.nv
        dyn = self.dynamics
        s = ca.SX.sym("s", nv)
        u = ca.SX.sym("u", nv)
        dt = ca.SX.sym("dt")
        K = ca.SX.sym("K", nv)
        started = ca.SX.sym("started")
        p, a = dyn.momentum, dyn.drift
        s_new = ca.if_else(started > 0, s + dt * u, p)
        r = K * (p - s_new)
        return ca.Function(self.prefix + "step",
                           [dyn.q, dyn.dq, dyn.tau, s, u, dt, K, started],
                           [r, s_new, a + r],
                           ["q", "dq", "tau", "s", "u", "dt", "K", "started"],
                           ["r", "s_next", "u_next"])

    def _load_c(self):
        so = build_library([self.ingredients, self.step_function], self.prefix, self.nv)
        lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        lib.fditk_residual_batch.argtypes = [dp, dp, dp, dp, ctypes.c_long, dp, ctypes.c_int,
                                             dp, dp]
        lib.fditk_residual_batch.restype = ctypes.c_int
        lib.fditk_ingredients_batch.argtypes = [dp, dp, dp, ctypes.c_long, dp, dp, dp]
        lib.fditk_ingredients_batch.restype = ctypes.c_int
        self._lib = lib
        self._so = so

    @property
    def library(self):
        """Path of the compiled shared library (None on the CasADi backend)."""
        return self._so

    # -------------------------------------------------------------- running
    def _check(self, t, q, dq, tau):
        t = np.ascontiguousarray(np.asarray(t, dtype=float).ravel())
        n = t.shape[0]
        if n and not np.all(np.isfinite(t)):
            raise ValueError(f"t has a non-finite value at sample {int(np.argmax(~np.isfinite(t)))}")
        if n > 1 and np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0)) + 1
            raise ValueError(f"t must be strictly increasing; sample {k} (t={float(t[k])}) does not "
                             f"follow sample {k - 1} (t={float(t[k - 1])})")
        q = _as_2d(q, "q", n, self.nv)
        dq = _as_2d(dq, "dq", n, self.nv)
        tau = _as_2d(tau, "tau", n, self.nv)
        return t, q, dq, tau

    def ingredients_batch(self, q, dq, tau):
        """Momentum ``p``, drift ``a`` and its state part ``h`` per sample: ``(n, nv)`` arrays."""
        n = np.asarray(q).shape[0]
        q = _as_2d(q, "q", n, self.nv)
        dq = _as_2d(dq, "dq", n, self.nv)
        tau = _as_2d(tau, "tau", n, self.nv)
        if self._lib is not None:
            out = [np.empty_like(q) for _ in range(3)]
            dp = ctypes.POINTER(ctypes.c_double)
            ret = self._lib.fditk_ingredients_batch(
                q.ctypes.data_as(dp), dq.ctypes.data_as(dp), tau.ctypes.data_as(dp), n,
                *(o.ctypes.data_as(dp) for o in out))
            if ret:
                raise RuntimeError(f"generated ingredients failed (code {ret})")
            return tuple(out)
        fm = self.ingredients.map(n)
        return tuple(np.array(x).T.copy() for x in fm(q.T, dq.T, tau.T))

    def run(self, t, q, dq, tau, *, s0=None) -> np.ndarray:
        """Residual of a whole log.

        Parameters
        ----------
        t : (n,) array, s
            Strictly increasing sample times (non-uniform allowed).
        q, dq, tau : (n, nv) arrays
            Joint positions [rad, m], velocities [rad/s, m/s] and commanded torques [N m, N].
        s0 : (nv,) array, optional
            Initial integrator state (default ``p_0``, so ``r_0 = 0``).

        Returns
        -------
        r : (n, nv) array, N m
        """
        t, q, dq, tau = self._check(t, q, dq, tau)
        n = t.shape[0]
        r = np.zeros((n, self.nv))
        if n == 0:
            return r
        if s0 is not None:
            s0 = np.ascontiguousarray(np.asarray(s0, dtype=float).reshape(self.nv))
        if self._lib is not None:
            dp = ctypes.POINTER(ctypes.c_double)
            ptr = (lambda a: a.ctypes.data_as(dp))
            ret = self._lib.fditk_residual_batch(
                ptr(t), ptr(q), ptr(dq), ptr(tau), n, ptr(self.K), _METHODS[self.method],
                ptr(s0) if s0 is not None else None, ptr(r))
            if ret:
                raise RuntimeError(f"generated residual failed (code {ret})")
            return r
        p, a, h = self.ingredients_batch(q, dq, tau)
        return scan(t, p, a, self.K, self.method, s0, h)

    def residual(self, t, q, dq, tau, **kwargs) -> ResidualResult:
        """Like :meth:`run`, returning a :class:`ResidualResult` (RMS, peaks, plot)."""
        return ResidualResult(np.asarray(t, float), self.run(t, q, dq, tau, **kwargs),
                              self.robot.joint_names, self.K)

    def online(self) -> "OnlineResidual":
        """A stateful object for one-sample-at-a-time use in a control loop."""
        return OnlineResidual(self)

    def as_control_system(self):
        """The residual dynamics ``dr/dt = K (tau_ext - r)`` as a python-control state space.

        Inputs ``tau_ext[<joint>]``, outputs ``r[<joint>]``; each channel is
        ``K_i / (s + K_i)``.
        """
        import control

        K = np.diag(self.K)
        names = self.robot.joint_names
        return control.ss(-K, K, np.eye(self.nv), np.zeros((self.nv, self.nv)),
                          inputs=[f"tau_ext[{j}]" for j in names],
                          outputs=[f"r[{j}]" for j in names],
                          states=[f"r[{j}]" for j in names], name="momentum_residual")


class OnlineResidual:
    """One-sample-at-a-time residual for a control loop (same numbers as ``run``).

    Uses the generator's step function (generated C where available) through a
    CasADi ``Function.buffer()``, so a step costs about a microsecond of Python
    overhead rather than a per-call conversion.

    Examples
    --------
    >>> online = gen.online()
    >>> for k in range(n):
    ...     r = online.step(t[k], q[k], dq[k], tau[k])
    """

    def __init__(self, generator: MomentumResidual):
        nv = generator.nv
        self.generator = generator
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
        self._K = generator.K.copy()
        self._started = np.zeros(1)
        self.r = np.zeros(nv)
        self._s_next = np.zeros(nv)
        self._u_next = np.zeros(nv)
        for i, a in enumerate((self._q, self._dq, self._tau, self._s, self._u, self._dt,
                               self._K, self._started)):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate((self.r, self._s_next, self._u_next)):
            self._buf.set_res(i, memoryview(a))
        self._t = None

    def reset(self):
        """Forget the past: the next sample starts a new residual at 0."""
        self._started[0] = 0.0
        self._t = None

    def step(self, t, q, dq, tau) -> np.ndarray:
        """Feed one sample; returns the residual at ``t`` (a view, copied on the next step)."""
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
