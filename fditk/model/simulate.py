"""Simulation of a robot plant (rigid bodies plus effects) under joint-space control.

Used to make logs with known faults and hidden effects.  The plant is the
robot's symbolic dynamics with its effects; with momentum ``p(q, dq)`` linear
in ``dq`` and ``dp/dt = a + tau_ext``,

    M_tot(q) ddq = a(q, dq, tau_applied) + tau_ext - (dp/dq) dq,   M_tot = dp/d(dq).

The controller is ``tau_cmd = tau_ff + Kp (q_ref - q) + Kd (dq_ref - dq)``,
evaluated at each sample as a digital controller does; the actuators apply
``tau_applied = scale * tau_cmd + tau_add``, held constant over the sample step
(zero-order hold, as are ``tau_ext`` and the other inputs); the state is integrated
with classic Runge-Kutta 4 (``substeps`` per step).  The plant and the integrator are
:func:`fditk.model.plant.robot_plant` and :func:`fditk.model.plant.rk4`, as in the FMU
exports.  The whole run is one CasADi ``mapaccum`` call.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from fditk.model.contact import contact_point as default_contact_point
from fditk.model.dynamics import SymbolicDynamics
from fditk.model.plant import forward_dynamics, rk4, robot_plant
from fditk.model.robots import Robot
from fditk.result import Result, report_folder, stacked_axes

__all__ = ["SimulationResult", "simulate", "forward_dynamics"]


@dataclass
class SimulationResult(Result):
    """A simulated log.

    Attributes
    ----------
    t : (n,) array, s
    q, dq : (n, nv) arrays
        Measured positions and velocities (with noise if asked).
    tau : (n, nv) array, N m
        Commanded torques (what a robot log records).
    tau_applied : (n, nv) array, N m
        Torques the actuators applied.
    tau_fault : (n, nv) array, N m
        ``tau_applied - tau + tau_ext``: what a residual on the nominal rigid-body
        model (without the plant's effects) should reconstruct through ``K/(s+K)``.
    q_true, dq_true : (n, nv) arrays
        Noise-free state.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    tau_fault: np.ndarray
    q_true: np.ndarray
    dq_true: np.ndarray
    joints: list = field(default_factory=list)

    def columns(self, extra=True) -> dict:
        """Columns of the standard log format (plus ``tau_applied_*``, ``tau_fault_*``)."""
        cols = {"t": self.t}
        for kind, arr in (("q", self.q), ("dq", self.dq), ("tau", self.tau)):
            for i, j in enumerate(self.joints):
                cols[f"{kind}_{j}"] = arr[:, i]
        if extra:
            for kind, arr in (("tau_applied", self.tau_applied), ("tau_fault", self.tau_fault)):
                for i, j in enumerate(self.joints):
                    cols[f"{kind}_{j}"] = arr[:, i]
        return cols

    def save(self, path, extra=True, digits=17):
        """Write the log CSV (``t, q_*, dq_*, tau_*`` and, with ``extra``, the truth)."""
        from fditk.io import write_csv
        return write_csv(path, self.columns(extra), digits)

    def _per_joint(self, arr, how) -> dict:
        if not self.t.size:
            return {j: None for j in self.joints}
        v = np.sqrt(np.mean(arr ** 2, axis=0)) if how == "rms" else np.max(np.abs(arr), axis=0)
        return {j: float(v[i]) for i, j in enumerate(self.joints)}

    def to_dict(self) -> dict:
        """JSON-ready summary: ``joints, samples, duration_s``, per joint the range of ``q``
        [rad or m], the RMS of ``tau`` and the RMS and peak of ``tau_fault`` [N m]."""
        from fditk.io.files import jsonable

        return jsonable({
            "joints": list(self.joints), "samples": int(self.t.size),
            "duration_s": float(self.t[-1] - self.t[0]) if self.t.size else 0.0,
            "q_range": {j: [float(self.q[:, i].min()), float(self.q[:, i].max())]
                        for i, j in enumerate(self.joints)} if self.t.size else {},
            "tau_rms": self._per_joint(self.tau, "rms"),
            "tau_fault_rms": self._per_joint(self.tau_fault, "rms"),
            "tau_fault_peak": self._per_joint(self.tau_fault, "peak")})

    def summary(self) -> str:
        """One line of context, then per joint the range of ``q`` and the torques."""
        d = self.to_dict()
        lines = [f"simulated {d['samples']} samples, {d['duration_s']:.3f} s",
                 f"{'joint':28s} {'q min':>9s} {'q max':>9s} {'tau RMS':>9s} "
                 f"{'fault RMS':>10s} {'fault peak':>11s}  [rad, N m]"]
        for j in self.joints:
            lo, hi = d["q_range"].get(j, [float("nan")] * 2)
            lines.append(f"{j:28s} {lo:9.4g} {hi:9.4g} {d['tau_rms'][j] or 0:9.4g} "
                         f"{d['tau_fault_rms'][j] or 0:10.4g} {d['tau_fault_peak'][j] or 0:11.4g}")
        return "\n".join(lines)

    def plot(self, ax=None) -> list:
        """Per joint the commanded torque (grey) and ``tau_fault`` (red), the torque a
        residual on the rigid-body model should reconstruct; ``ax``: ``nv`` Axes, one per
        joint, or one for all (default: a new figure).  Returns the lines."""
        nv = len(self.joints)
        axes = stacked_axes(ax, nv)
        artists = []
        for i, j in enumerate(self.joints):
            a = axes[i] if len(axes) == nv else axes[0]
            artists += a.plot(self.t, self.tau[:, i], lw=0.7, color="0.5", label=f"tau {j}")
            artists += a.plot(self.t, self.tau_fault[:, i], lw=0.8, color="tab:red",
                              label=f"tau_fault {j}")
            a.set_ylabel(f"{j}\n[N m]" if len(axes) == nv else "torque [N m]",
                         fontsize="small")
            a.grid(True, alpha=0.3)
        axes[0].legend(loc="upper right", fontsize="x-small")
        axes[0].set_title("commanded torque (grey) and the fault torque tau_fault (red)",
                          fontsize="small")
        axes[-1].set_xlabel("t [s]")
        return artists

    def report(self, folder, *, force: bool = False) -> Path:
        """Write ``simulation.png`` and ``report.html`` (the per-joint table and figure)
        into ``folder`` (:meth:`fditk.result.Result.report`)."""
        from fditk.report import Report

        d = self.to_dict()
        rep = Report(report_folder(folder, force), "Simulated log")
        rep.text(f"{d['samples']} samples over {d['duration_s']:.3f} s.")
        rep.table(["joint", "q min", "q max", "tau RMS [N m]", "tau_fault RMS [N m]",
                   "tau_fault peak [N m]"],
                  [[j, *d["q_range"].get(j, ["-", "-"]), d["tau_rms"][j],
                    d["tau_fault_rms"][j], d["tau_fault_peak"][j]] for j in self.joints])
        rep.plot(self.plot, "simulation", "commanded torque and fault torque per joint",
                 panels=len(self.joints))
        return rep.write()


def _per_sample(x, n, nv, name):
    if x is None:
        return np.zeros((n, nv))
    a = np.asarray(x, dtype=float)
    if a.ndim == 1 and a.shape == (nv,):
        a = np.broadcast_to(a, (n, nv))
    if a.shape != (n, nv):
        raise ValueError(f"{name} must have shape ({n}, {nv}) or ({nv},), got {a.shape}")
    return np.ascontiguousarray(a)


def simulate(robot: Robot, t, *, q0=None, dq0=None, q_ref=None, dq_ref=None, tau_ff=None,
             kp=0.0, kd=0.0, scale=None, tau_add=None, tau_ext=None, saturation=None,
             contact_frame=None, contact_force=None, contact_point=None, substeps=2,
             noise_q=0.0, noise_dq=0.0, rng=None) -> SimulationResult:
    """Simulate ``robot`` (its rigid bodies *and* effects) on the time grid ``t``.

    Parameters
    ----------
    robot : Robot
        The plant; its effects are the physics the plant has.
    t : (n,) array, s
        Sample times (non-uniform allowed).
    q0, dq0 : (nv,) arrays, optional
        Initial state (default ``q_ref[0]``, ``dq_ref[0]`` or zero).
    q_ref, dq_ref, tau_ff : (n, nv) arrays, optional
        Reference and feed-forward torque of the PD controller.
    kp, kd : float or (nv,) arrays
        PD gains [N m/rad, N m s/rad].
    scale : (n, nv) array, optional
        Actuator effectiveness (1 nominal, 0 total fault, 0.5 partial).
    tau_add : (n, nv) array, optional
        Torque added by the actuators (bias faults), N m.
    tau_ext : (n, nv) array, optional
        External joint torque (collision, disturbance), N m.
    saturation : (n, nv) array, optional
        Actuator torque limit [N m]: the applied torque is clipped to ±saturation
        (``inf`` where the actuator is healthy).
    contact_frame : str, optional
        Frame (link) where ``contact_force`` acts.
    contact_force : (n, 3) array, optional
        Force on ``contact_frame`` in world axes [N]; adds ``J^T F`` to the joints.
    contact_point : (3,) array, optional
        Where the force acts, in the frame's axes [m].  Default: the link's centre of
        mass (:func:`fditk.model.contact.contact_point`), as in the FMU plants and the
        collision isolation of :mod:`fditk.fdi` (this default used to be the frame's
        origin; pass ``contact_point=[0, 0, 0]`` for that).
    substeps : int
        RK4 steps per sample step (:func:`fditk.model.plant.rk4`).
    noise_q, noise_dq : float
        Standard deviation of white measurement noise on q [rad] and dq [rad/s].
    rng : int or numpy Generator, optional
    """
    t = np.asarray(t, dtype=float).ravel()
    n, nv = t.size, robot.nv
    if n < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must have at least 2 strictly increasing samples")
    q_ref = _per_sample(q_ref, n, nv, "q_ref")
    dq_ref = _per_sample(dq_ref, n, nv, "dq_ref")
    tau_ff = _per_sample(tau_ff, n, nv, "tau_ff")
    scale = _per_sample(np.ones(nv) if scale is None else scale, n, nv, "scale")
    tau_add = _per_sample(tau_add, n, nv, "tau_add")
    tau_ext = _per_sample(tau_ext, n, nv, "tau_ext")
    sat = _per_sample(np.full(nv, np.inf) if saturation is None else saturation, n, nv,
                      "saturation")
    sat = np.where(np.isfinite(sat), sat, 1e300)
    if (contact_frame is None) != (contact_force is None):
        raise ValueError("contact_frame and contact_force go together")
    Fc = np.zeros((n, 3)) if contact_force is None else np.asarray(contact_force, float)
    if Fc.shape != (n, 3):
        raise ValueError(f"contact_force must have shape ({n}, 3), got {Fc.shape}")
    kp = np.broadcast_to(np.asarray(kp, float), (nv,))
    kd = np.broadcast_to(np.asarray(kd, float), (nv,))
    q0 = q_ref[0] if q0 is None else np.asarray(q0, float)
    dq0 = dq_ref[0] if dq0 is None else np.asarray(dq0, float)

    if contact_frame is not None and contact_point is None:
        contact_point = default_contact_point(robot, contact_frame)
    dyn = SymbolicDynamics(robot)
    plant = robot_plant(robot, contact_link=contact_frame, contact_point=contact_point,
                        dyn=dyn)
    qr, dqr, ff, sc, ta, te, sa = (ca.SX.sym(nm, nv)
                                   for nm in ("qr", "dqr", "ff", "sc", "ta", "te", "sa"))
    fc = ca.SX.sym("fc", 3)
    ins = [qr, dqr, ff, sc, ta, te, sa, fc]
    h = ca.SX.sym("h")
    x = ca.SX.sym("x", 2 * nv)
    tc = ff + ca.DM(kp) * (qr - x[:nv]) + ca.DM(kd) * (dqr - x[nv:])
    tap = plant(x, tc, sc, ta, sa, te, fc)[1]
    ctrl = ca.Function("ctrl", [x, *ins], [tc, tap])
    # the command is sampled at the step's start and held (zero-order hold)
    xk = rk4(lambda _t, xx: plant(xx, tc, sc, ta, sa, te, fc)[0], x, h, substeps)
    step = ca.Function("step", [x, h, *ins], [xk, ca.vertcat(tc, tap)])
    sim = step.mapaccum("sim", n - 1, [0], [0])
    H = np.diff(t)[None, :]
    cols = [a[:-1].T for a in (q_ref, dq_ref, tau_ff, scale, tau_add, tau_ext, sat, Fc)]
    X, TT = sim(np.concatenate([q0, dq0]), H, *cols)
    X = np.hstack([np.concatenate([q0, dq0])[:, None], np.array(X)]).T
    TT = np.array(TT).T
    # torques at the last sample
    tc_last, tap_last = ctrl(X[-1], *(a[-1] for a in (q_ref, dq_ref, tau_ff, scale, tau_add,
                                                      tau_ext, sat, Fc)))
    tau = np.vstack([TT[:, :nv], np.array(tc_last).T])
    tau_applied = np.vstack([TT[:, nv:], np.array(tap_last).T])
    q_true, dq_true = X[:, :nv], X[:, nv:]
    if not np.all(np.isfinite(X)):
        raise RuntimeError("simulation diverged (non-finite state); lower the gains or the "
                           "time step, or raise substeps")
    rng = np.random.default_rng(rng)
    q = q_true + noise_q * rng.standard_normal(q_true.shape) if noise_q else q_true.copy()
    dq = dq_true + noise_dq * rng.standard_normal(dq_true.shape) if noise_dq else dq_true.copy()
    tau_contact = np.zeros((n, nv))
    if contact_frame is not None:
        Jc = dyn.point_jacobian(contact_frame, contact_point)
        fJ = ca.Function("J", [dyn.q], [Jc.T]).map(n)
        JT = np.array(fJ(q_true.T)).reshape(nv, n, 3)
        tau_contact = np.einsum("ikj,kj->ki", JT, Fc)
    return SimulationResult(t, q, dq, tau, tau_applied,
                            tau_applied - tau + tau_ext + tau_contact,
                            q_true, dq_true, robot.joint_names)
