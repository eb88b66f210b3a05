"""Generalized-momentum residual generator (De Luca & Mattone), batch and online.

With the generalized momentum ``p = M(q) dq`` (plus effect terms) and
``dp/dt = a(q, dq, tau) + tau_ext``, ``a = tau + f_effects - beta``,
``beta = g(q) - C(q, dq)^T dq``, the residual

    r = K [ ∫ (a + r) dt - p + p(0) ],    dr/dt = K (tau_ext - r)

estimates the torque acting on the joints that the model lacks: n decoupled
first-order filters ``K/(s + K)``.  Its discrete form, for both methods, is the one
update of :mod:`fditk.residuals.recursion`, with ``h = a`` at zero torque:
``method="trapezoid"`` (the default) holds the commanded torque over each step and
integrates ``h + r`` with the trapezoidal rule (error second order in the step);
``method="euler"`` is ``r_k = K (p_k - s_k)``, ``s_{k+1} = s_k + dt_k (a_k + r_k)``,
``s_0 = p_0`` (error first order, ``dt * d(beta)/dt / 2``).

On the generated C (``backend="c"``) :meth:`MomentumResidual.run` evaluates the
ingredients ``p, a, h`` for blocks of samples at once (code emitted from the SX graph
in structure-of-arrays form, vectorised across samples; blocks of one log in parallel
threads), then runs the update, emitted from the same
:func:`~fditk.residuals.recursion.update`, as the sequential scan
(``fditk/codegen/csrc/fditk_residual.c``); the arrays are checked once, by that C code,
and not copied.  The online form runs the CasADi step of the update per sample.  The
CasADi virtual machine (``backend="casadi"``) evaluates the ingredients and runs the
NumPy form of the same update.
"""
from __future__ import annotations

import ctypes
import os
import warnings
from collections import OrderedDict

import casadi as ca
import numpy as np

from fditk.codegen.build import build_library
from fditk.errors import CodegenError, ResidualInputError, RobotModelError
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot
from fditk.residuals._inputs import (
    as_2d,
    as_gain,
    as_state,
    check_backend,
    check_log,
    first_nonfinite,
    overflow_error,
)
from fditk.residuals.online import OnlineResidual
from fditk.residuals.recursion import METHODS, scan, step_function, theta_of, update_function
from fditk.residuals.result import ResidualResult

__all__ = ["MomentumResidual", "OnlineResidual", "ResidualResult"]

#: method -> the C driver's method code (FDITK_EULER, FDITK_TRAPEZOID).
_C_METHODS = {"euler": 0, "trapezoid": 1}
#: The C driver's return codes (fditk_residual.h).
_C_CODES = {-1: "FDITK_ERR_MEMORY", -2: "FDITK_ERR_METHOD", -3: "FDITK_ERR_NONFINITE",
            -4: "FDITK_ERR_TIME", -5: "FDITK_ERR_GAIN_STEP", -6: "FDITK_ERR_OVERFLOW",
            -7: "FDITK_ERR_GAIN"}
_C_OVERFLOW = -6
#: Codes of an input the C driver refused (the Python check then names it).
_C_INPUT = (-3, -4, -5)
_F64 = np.dtype(np.float64)
_warned_fallback = False


def _as_threads(threads) -> int:
    """``threads`` as the C driver's count (0: all cores)."""
    if threads is None:
        return 0
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ResidualInputError(f"threads must be a positive integer or None (all cores), "
                                 f"got {threads!r}")
    return int(threads)


def _c_identifier(name: str) -> str:
    out = "".join(ch if ch.isalnum() else "_" for ch in name)
    return out if out and not out[0].isdigit() else "r_" + out


#: The symbolic pieces of the residuals built in this process, by the robot's
#: fingerprint (a diagnosis builds the same robot's residual at several gains: the gain
#: is an input of the generated code, the graphs do not depend on it).
_GRAPHS: "OrderedDict[tuple, _Graphs]" = OrderedDict()
_GRAPHS_KEPT = 16
#: What else decides which library a build gives.
_BUILD_ENV = ("FDITK_CACHE_DIR", "XDG_CACHE_HOME", "HOME", "FDITK_CC", "FDITK_SIMD",
              "FDITK_SIMD_MATH")


class _Graphs:
    """One robot's residual graphs, and the libraries built from them and loaded, by the
    build's environment: ``(path, (size, mtime, inode) when loaded, ctypes library)`` (a
    library replaced or removed since is built and loaded anew)."""

    def __init__(self, robot, prefix):
        dyn = SymbolicDynamics(robot)
        h = ca.substitute(dyn.drift, dyn.tau, ca.SX.zeros(robot.nv))
        # common subexpressions merged (e.g. each sin(q_i) once): the same operations on
        # the same values, a quarter fewer instructions
        p, a, h = ca.cse([ca.densify(x) for x in (dyn.momentum, dyn.drift, h)])
        self.dynamics = dyn
        self.ingredients = ca.Function(prefix + "ingredients", [dyn.q, dyn.dq, dyn.tau],
                                       [p, a, h], ["q", "dq", "tau"], ["p", "a", "h"])
        self.step_function = step_function(prefix + "step", dyn.q, dyn.dq, dyn.tau, p, a, h)
        self.libraries = {}


def _graphs(robot, prefix) -> _Graphs:
    """The residual graphs of ``robot`` (built once per process)."""
    key = (robot.fingerprint(), prefix)
    if key in _GRAPHS:
        _GRAPHS.move_to_end(key)
    else:
        _GRAPHS[key] = _Graphs(robot, prefix)
        while len(_GRAPHS) > _GRAPHS_KEPT:
            _GRAPHS.popitem(last=False)
    return _GRAPHS[key]


def _stat(path):
    st = os.stat(path)
    return st.st_size, st.st_mtime_ns, st.st_ino


def _same_file(path, stat) -> bool:
    try:
        return _stat(path) == stat
    except OSError:
        return False


class MomentumResidual:
    """Generalized-momentum residual generator built once from a robot model.

    Parameters
    ----------
    robot : Robot
        The model (with its effects) the residual is built on.
    gain : float or (nv,) array, 1/s
        Diagonal of ``K``; the residual filters ``tau_ext`` through ``K/(s + K)``.
    method : {"trapezoid", "euler"}
        Discretization (:mod:`fditk.residuals.recursion`); ``"trapezoid"`` is the default.
    backend : {"auto", "c", "casadi"}
        ``"c"``: generated C (error if it cannot be built); ``"casadi"``: CasADi
        virtual machine; ``"auto"``: C, falling back to the virtual machine with one
        warning.
    threads : int, optional
        Threads of :meth:`run` on the C backend (blocks of samples in parallel, then the
        sequential scan); default the cores this process may use, 1 for this thread.  The
        numbers do not depend on it.

    Attributes
    ----------
    K : (nv,) array, 1/s
        The gains (also ``gain``).
    backend : {"c", "casadi"}
        What runs.
    ingredients : casadi.Function
        ``(q, dq, tau) -> (p, a, h)``.
    step_function : casadi.Function
        ``(q, dq, tau, s, u, dt, K, theta, started) -> (r, s_next, u_next)``, one step
        of the recursion (:func:`fditk.residuals.recursion.step_function`).

    Examples
    --------
    >>> robot = load_robot("panda")
    >>> gen = MomentumResidual(robot, gain=50.0)
    >>> r = gen.run(t, q, dq, tau)        # (n_samples, 7), N m
    """

    def __init__(self, robot: Robot, gain=50.0, *, method: str = "trapezoid",
                 backend: str = "auto", threads: int | None = None):
        if not isinstance(robot, Robot):
            raise RobotModelError(f"robot must be a fditk Robot (see fditk.load_robot), got "
                                  f"{robot!r}")
        theta_of(method)
        check_backend(backend)
        self.threads = _as_threads(threads)
        self.robot = robot
        self.nv = robot.nv
        self.K = as_gain(gain, self.nv)
        self.method = method
        self.prefix = f"fditk_{_c_identifier(robot.name)}_"
        self._graphs = _graphs(robot, self.prefix)
        self.dynamics = self._graphs.dynamics
        self.ingredients = self._graphs.ingredients
        self.step_function = self._graphs.step_function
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

    @property
    def gain(self) -> np.ndarray:
        """The diagonal of ``K``, 1/s (``(nv,)`` array)."""
        return self.K

    @property
    def theta(self) -> float:
        """Weight of the new sample in the update: 0 (euler) or 1/2 (trapezoid)."""
        return METHODS[self.method]

    # ------------------------------------------------------------- building
    def _load_c(self):
        env = tuple(os.environ.get(v) for v in _BUILD_ENV)
        known = self._graphs.libraries.get(env)
        if known is not None and _same_file(*known[:2]):
            self._so, self._lib = known[0], known[2]
            return
        so = build_library([self.ingredients, self.step_function], self.prefix, self.nv,
                           update=update_function(1))
        lib = ctypes.CDLL(str(so))
        dp = ctypes.POINTER(ctypes.c_double)
        vp = ctypes.c_void_p
        lib.fditk_residual_run.argtypes = [vp, vp, vp, vp, ctypes.c_long, vp, ctypes.c_int, vp,
                                           vp, ctypes.c_int, vp]
        lib.fditk_residual_run.restype = ctypes.c_int
        lib.fditk_residual_threads.restype = ctypes.c_int
        lib.fditk_residual_batch.argtypes = [dp, dp, dp, dp, ctypes.c_long, dp, ctypes.c_int,
                                             dp, dp]
        lib.fditk_residual_batch.restype = ctypes.c_int
        lib.fditk_ingredients_batch.argtypes = [dp, dp, dp, ctypes.c_long, dp, dp, dp]
        lib.fditk_ingredients_batch.restype = ctypes.c_int
        self._lib = lib
        self._so = so
        self._graphs.libraries[env] = (so, _stat(so), lib)

    @property
    def library(self):
        """Path of the compiled shared library (None on the CasADi backend)."""
        return self._so

    # -------------------------------------------------------------- running
    def _check(self, t, q, dq, tau):
        """The one check of a log for :meth:`run` (shapes, finiteness, gain vs sampling)."""
        return check_log(t, self.K, self.nv, q=q, dq=dq, tau=tau)

    def ingredients_batch(self, q, dq, tau):
        """Momentum ``p`` [N m s], drift ``a`` [N m] and its zero-torque part ``h`` per sample.

        Parameters
        ----------
        q, dq, tau : (n, nv) arrays

        Returns
        -------
        p, a, h : (n, nv) arrays
        """
        q = as_2d(q, "q", None, self.nv)
        n = q.shape[0]
        dq = as_2d(dq, "dq", n, self.nv)
        tau = as_2d(tau, "tau", n, self.nv)
        if self._lib is not None:
            out = [np.empty_like(q) for _ in range(3)]
            dp = ctypes.POINTER(ctypes.c_double)
            ret = self._lib.fditk_ingredients_batch(
                q.ctypes.data_as(dp), dq.ctypes.data_as(dp), tau.ctypes.data_as(dp), n,
                *(o.ctypes.data_as(dp) for o in out))
            if ret:
                raise CodegenError(f"the generated ingredients failed (code {ret})")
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
            Initial integrator state, N m s (default ``p_0``, so ``r_0 = 0``).

        Returns
        -------
        r : (n, nv) array, N m
            Always finite.

        Raises
        ------
        ResidualInputError
            A ``ValueError`` naming the problem: an array of the wrong shape or with a
            non-finite value (array, sample and column), ``t`` not strictly increasing, a
            gain the discrete recursion cannot take at this log's sampling
            (``max(K) * max(dt) >= 2``; the message gives the largest usable gain), or
            inputs so large that the residual overflows (the first such sample).
        """
        if s0 is not None:
            s0 = as_state(s0, self.nv)
        if self._lib is not None:
            return self._run_c(t, q, dq, tau, s0)
        t, q, dq, tau = self._check(t, q, dq, tau)
        n = t.shape[0]
        r = np.zeros((n, self.nv))
        if n == 0:
            return r
        p, a, h = self.ingredients_batch(q, dq, tau)
        with np.errstate(over="ignore", invalid="ignore"):
            r = scan(t, p, a, self.K, self.method, s0, h)
        k = first_nonfinite(p, a, h, r)
        if k is not None:
            raise overflow_error(k, t, q=q, dq=dq, tau=tau)
        return r

    def _run_c(self, t, q, dq, tau, s0):
        """:meth:`run` on the C backend: the arrays are checked once, by the C driver.

        Float64 C-contiguous arrays of the right shapes go to the C driver as they are (no
        copy); anything else is first checked and converted by :func:`check_log`.  A
        sample the driver refuses (non-finite, time, gain step) is named by
        :func:`check_log` with the same message as on the other backend.
        """
        nv = self.nv
        fast = (type(t) is np.ndarray and t.dtype == _F64 and t.ndim == 1
                and t.flags.c_contiguous)
        if fast:
            shape = (t.shape[0], nv)
            for x in (q, dq, tau):
                if not (type(x) is np.ndarray and x.dtype == _F64 and x.shape == shape
                        and x.flags.c_contiguous):
                    fast = False
                    break
        if not fast:
            t, q, dq, tau = self._check(t, q, dq, tau)
        n = t.shape[0]
        r = np.empty((n, nv))
        if n == 0:
            return r
        where = ctypes.c_long(0)      # per call: runs in other threads stay apart
        ret = self._lib.fditk_residual_run(
            t.ctypes.data, q.ctypes.data, dq.ctypes.data, tau.ctypes.data, n,
            self.K.ctypes.data, _C_METHODS[self.method],
            s0.ctypes.data if s0 is not None else None, r.ctypes.data, self.threads,
            ctypes.byref(where))
        if ret == 0:
            return r
        if ret in _C_INPUT:
            self._check(t, q, dq, tau)          # raises the message naming the sample
        if ret == _C_OVERFLOW:
            raise overflow_error(int(where.value), t, q=q, dq=dq, tau=tau)
        raise CodegenError(f"the generated residual failed (code {ret}, "
                           f"{_C_CODES.get(ret, 'CasADi')}) on inputs Python had checked: "
                           "please report this")

    def residual(self, t, q, dq, tau, **kwargs) -> ResidualResult:
        """Like :meth:`run`, returning a :class:`ResidualResult` (summary, JSON, plot)."""
        r = self.run(t, q, dq, tau, **kwargs)
        return ResidualResult(np.asarray(t, float), r, self.robot.joint_names, self.K,
                              self.method, robot=self.robot.name, backend=self.backend)

    def online(self) -> OnlineResidual:
        """A stateful object for one-sample-at-a-time use in a control loop (same method)."""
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
