"""Closed-loop co-simulation: an FMU plant stepped with fmpy, a Python controller, and the
momentum residual running online at every step, on a fault schedule.

Fault specs (CLI ``--fault``): ``KIND@TARGET:T0-T1[:VALUE]`` (:mod:`fditk.fmu.faults`) with

* ``actuator_loss@JOINT:8.0-9.0:0.5``: the actuator loses that fraction (1 = total);
* ``bias@JOINT:2-3:1.5``: adds 1.5 N m;
* ``collision@LINK:5-5.3:10,0,-5``: a force [N] on the FMU's contact link;
* ``sensor_bias@x:4-6:0.5``: the force sensor reads 0.5 N too much on x (y, z).

The parameters are checked before the run (:mod:`fditk.fmu.checks`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fditk.errors import EffectError, FMUError, ResidualInputError, SimulationError
from fditk.fmu.checks import (check_loop_step, check_plant_step, check_reference,
                              check_robot_matches, check_run)
from fditk.fmu.export import _ident
from fditk.fmu.faults import check_fault, check_faults, fault_inputs, parse_fault
from fditk.fmu.stepping import open_plant
from fditk.result import Result, report_folder, stacked_axes

__all__ = ["parse_fault", "check_fault", "check_faults", "check_run", "cosimulate",
           "CosimResult"]


def _diverged(tk, joints, q, dq, dt, substeps, faults, cause=None):
    """The error of a run whose plant state or online residual left the finite numbers."""
    bad = [f"{k}_{j}" for k, arr in (("q", q), ("dq", dq)) for j, v in zip(joints, arr)
           if not np.isfinite(v) or abs(v) > 1e150]
    what = f"the plant state {bad} is not finite" if bad else \
        f"the online residual refused the sample ({cause})"
    active = [f"{f['kind']}@{f['target']}" for f in faults if f["start"] <= tk < f["end"]]
    return SimulationError(
        f"the co-simulation diverged at t = {tk:.6g} s: {what}; lower the sample step "
        f"(now dt={dt:g} s) or raise the RK4 steps per sample (now substeps={substeps}), "
        "and check the model and the size of the faults"
        + (f" (active then: {active})" if active else ""), parameter=("dt", "substeps"))


@dataclass
class CosimResult(Result):
    """What a co-simulation recorded: the standard log plus the online residual.

    Attributes
    ----------
    t : (n,) array, s
    q, dq : (n, nv) arrays, rad, rad/s
        Measured joint positions and velocities (``dq`` with the measurement noise).
    tau : (n, nv) array, N m
        Commanded torques.
    tau_applied : (n, nv) array, N m
        Torques the faulty actuators applied.
    r : (n, nv) array, N m
        The online momentum residual.
    joints : list of str
    faults : list of dict
        The fault schedule (:func:`parse_fault` dicts).
    F_meas : (n, 3) array, N, optional
        The FMU's force sensor, if it has one.
    fmu : str
        The FMU co-simulated.
    controller : str
    method : str
        The residual's discretization (``"euler"`` or ``"trapezoid"``).
    gain : float, 1/s
        The residual gain ``K``.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    r: np.ndarray
    joints: list
    faults: list = field(default_factory=list)
    F_meas: np.ndarray | None = None
    fmu: str = ""
    controller: str = "pd"
    method: str = "trapezoid"
    gain: float = 50.0

    def columns(self) -> dict:
        """Columns of the standard log (``t, q_*, dq_*, tau_*``) plus ``tau_applied_*``,
        ``r_*`` and ``F_meas_*``."""
        cols = {"t": self.t}
        for kind, arr in (("q", self.q), ("dq", self.dq), ("tau", self.tau),
                          ("tau_applied", self.tau_applied), ("r", self.r)):
            for i, j in enumerate(self.joints):
                cols[f"{kind}_{j}"] = arr[:, i]
        if self.F_meas is not None:
            for i, a in enumerate("xyz"):
                cols[f"F_meas_{a}"] = self.F_meas[:, i]
        return cols

    def residual_rms(self) -> dict:
        """RMS of the online residual per joint [N m]."""
        return {j: float(np.sqrt(np.mean(self.r[:, i] ** 2)))
                for i, j in enumerate(self.joints)}

    def summary(self) -> str:
        """The text ``fditk cosim`` prints."""
        duration = float(self.t[-1] - self.t[0])
        lines = [f"co-simulated {self.fmu} for {duration:g} s ({self.t.size} steps), "
                 f"controller {self.controller}, residual {self.method}, faults: "
                 f"{[f['kind'] + '@' + f['target'] for f in self.faults]}"]
        for j, v in self.residual_rms().items():
            lines.append(f"  online residual RMS {j:24s} {v:.4f} N m")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The JSON of ``fditk cosim`` (strict: finite numbers only)."""
        from fditk.io.files import jsonable

        return jsonable({"fmu": str(self.fmu), "joints": list(self.joints),
                         "samples": int(self.t.size), "duration_s": float(self.t[-1]),
                         "faults": self.faults, "residual_rms": self.residual_rms(),
                         "method": self.method, "gain": np.asarray(self.gain, float).tolist(),
                         "controller": self.controller})

    def plot(self, ax=None) -> list:
        """The online residual and ``tau_applied - tau`` per joint; ``ax``: ``nv`` Axes,
        one per joint, or one for all (default: a new figure).  Returns the lines."""
        axes = stacked_axes(ax, len(self.joints))
        if len(axes) == 1 and len(self.joints) > 1:
            axes = axes * len(self.joints)
        lines = []
        for i, (a, j) in enumerate(zip(axes, self.joints)):
            lines += a.plot(self.t, self.tau_applied[:, i] - self.tau[:, i], color="0.6", lw=2,
                            label=f"applied - commanded {j}")
            lines += a.plot(self.t, self.r[:, i], label=f"online residual {j}")
            a.set_ylabel("[N m]")
        axes[-1].set_xlabel("t [s]")
        return lines

    def report(self, folder, *, force: bool = False) -> Path:
        """Write ``cosim.png`` and ``report.html`` (the fault schedule, the online
        residual's RMS per joint and the figure) into ``folder``
        (:meth:`fditk.result.Result.report`)."""
        from fditk.report import Report

        rep = Report(report_folder(folder, force), f"Co-simulation: {self.fmu}")
        rep.preformatted(self.summary())
        if self.faults:
            rep.table(["fault", "target", "start [s]", "end [s]", "value"],
                      [[f["kind"], f["target"], f["start"], f["end"], str(f.get("value", ""))]
                       for f in self.faults], "the fault schedule")
        rep.table(["joint", "online residual RMS [N m]"],
                  [[j, v] for j, v in self.residual_rms().items()])
        rep.plot(self.plot, "cosim", "the online residual and what the faulty actuators "
                 "added (applied - commanded, grey) per joint", panels=len(self.joints))
        return rep.write()


def cosimulate(fmu_path, robot=None, *, duration=10.0, dt=1e-3, controller="pd", faults=(),
               gain=50.0, reference=None, rng=0, bandwidth=20.0, noise_dq=0.0,
               method="trapezoid", substeps=2) -> CosimResult:
    """Run the FMU plant in closed loop with a controller and the online residual.

    Parameters
    ----------
    fmu_path : path
        An FMI 3.0 model-exchange FMU (fditk's) or an FMI 2.0 co-simulation FMU (another
        tool's, e.g. pythonfmu) with inputs ``tau_<joint>`` and outputs ``q_<joint>``,
        ``dq_<joint>``; ``scale_``/``bias_``/``F_x..z`` inputs enable the faults.
    robot : Robot, optional
        The controller's and residual's model (default: the model stored in the FMU).
    duration, dt : float, s
    controller : {"pd", "computed_torque"}
        PD with gravity and feed-forward of the reference, or computed torque.
    faults : sequence of dict or str
        Fault specs (:func:`parse_fault`).
    gain : float
        Residual gain K [1/s].
    reference : (q, dq, ddq) arrays, optional
        Each ``(n, nv)`` on the time grid [rad, rad/s, rad/s²].  Default: an exciting
        Fourier trajectory inside the joint limits.
    rng : int
        Seed of the default reference and of the measurement noise.
    bandwidth : float, rad/s
        Controller bandwidth: ``kp = bandwidth² m_i``, ``kd = 2 bandwidth m_i``.
    noise_dq : float, rad/s
        Standard deviation of white noise on the measured velocities.
    method : {"trapezoid", "euler"}
        Discretization of the residual generator
        (:class:`fditk.residuals.momentum.MomentumResidual`).
    substeps : int
        RK4 steps per sample of a model-exchange FMU (:meth:`FMUPlant.step`).

    Returns
    -------
    CosimResult

    Raises
    ------
    SimulationError
        A parameter out of range (:func:`check_run`), a ``dt`` the sampled controller
        or the plant's RK4 cannot take (:func:`check_loop_step`,
        :func:`check_plant_step`), or a run that diverges (the time and what to change).
    EffectError
        A fault that cannot act as given (:func:`parse_fault`, :func:`check_faults`).
    RobotModelError
        A model whose joints the FMU does not have.
    FMUError
        An FMU that cannot be read or run here.
    """
    from fditk.model.dynamics import SymbolicDynamics
    from fditk.model.trajectory import effective_inertia, fourier_trajectory
    from fditk.residuals.momentum import MomentumResidual

    check_run(duration, dt, gain, bandwidth=bandwidth, noise_dq=noise_dq, substeps=substeps,
              controller=controller, method=method)
    duration, dt = float(duration), float(dt)
    plant = open_plant(fmu_path)
    try:
        if robot is None:
            robot = plant.fditk_model()
            if robot is None:
                raise FMUError(f"{fmu_path}: not made by fditk, so it holds no robot model; "
                               "give the robot model it simulates (robot=ROBOT)",
                               parameter="robot")
        joints = robot.joint_names
        J = [_ident(j) for j in joints]
        nv = robot.nv
        check_robot_matches(plant, robot, joints, fmu_path)
        faults = check_faults(faults, duration, joints, has_force_input="F_x" in plant.vr,
                              contact_link=plant.contact_link(), links=robot.link_names(),
                              fmu=fmu_path)
        t = np.arange(0.0, duration + dt / 2, dt)
        n = t.size
        for f in faults:
            if not np.any((t >= f["start"]) & (t < f["end"])):
                raise EffectError(
                    f"fault {f['kind']}@{f['target']}: the window {f['start']:g}-{f['end']:g}"
                    f" s holds no sample time (dt={dt:g} s), so the fault would never act; "
                    "widen the window to at least one sample step, or lower dt", parameter="dt")
        if reference is None:
            q_r, dq_r, ddq_r = fourier_trajectory(robot, t, rng=rng, amplitude=0.4)
        else:
            q_r, dq_r, ddq_r = check_reference(reference, n, nv)
        idyn = SymbolicDynamics(robot).inverse_dynamics()
        m_eff = effective_inertia(robot, q_r, samples=20)
        kp, kd = bandwidth**2 * m_eff, 2 * bandwidth * m_eff
        # the loop per joint in accelerations: PD torques over the smallest effective
        # inertia, computed torque's gains as they are
        check_loop_step(dt, kp / m_eff if controller == "pd" else kp,
                        kd / m_eff if controller == "pd" else kd, controller, bandwidth)
        online = MomentumResidual(robot, gain, method=method).online()
        plant.set_initial(J, q_r[0], dq_r[0])        # model exchange: on the reference
        check_plant_step(plant, dt, substeps)
        Q, DQ, TAU, TAP, R = (np.zeros((n, nv)) for _ in range(5))
        has_ft = "F_meas_x" in plant.vr
        FM = np.zeros((n, 3)) if has_ft else None
        gen_noise = np.random.default_rng(rng)
        for k in range(n):
            qk, dqk = plant.read(J)
            if not (np.all(np.isfinite(qk)) and np.all(np.isfinite(dqk))):
                raise _diverged(t[k], joints, qk, dqk, dt, substeps, faults)
            dqm = dqk + (noise_dq * gen_noise.standard_normal(nv) if noise_dq else 0.0)
            if controller == "computed_torque":
                a = ddq_r[k] + kp * (q_r[k] - qk) + kd * (dq_r[k] - dqm)
                tau = np.array(idyn(qk, dqm, a)).ravel()
            else:
                tau = np.array(idyn(q_r[k], dq_r[k], ddq_r[k])).ravel() + kp * (q_r[k] - qk) \
                    + kd * (dq_r[k] - dqm)
            scale, bias, F, Fb = fault_inputs(faults, t[k], joints)
            plant.set([f"tau_{j}" for j in J], tau)
            if "scale_" + J[0] in plant.vr:
                plant.set([f"scale_{j}" for j in J], scale)
            elif np.any(scale != 1):
                # no effectiveness input: a loss is applied as the equivalent bias
                bias = bias + (scale - 1.0) * tau
            if "bias_" + J[0] in plant.vr:
                plant.set([f"bias_{j}" for j in J], bias)
            elif np.any(bias != 0):
                raise FMUError(f"{fmu_path}: has no bias_<joint> (or scale_<joint>) inputs "
                               "for actuator faults")
            if "F_x" in plant.vr:
                plant.set(["F_x", "F_y", "F_z"], F)
            if has_ft:
                plant.set(["Fbias_x", "Fbias_y", "Fbias_z"], Fb)
                FM[k] = plant.get(["F_meas_x", "F_meas_y", "F_meas_z"])
            try:
                R[k] = online.step(t[k], qk, dqm, tau)
            except ResidualInputError as exc:
                raise _diverged(t[k], joints, qk, dqk, dt, substeps, faults, exc) from None
            Q[k], DQ[k], TAU[k] = qk, dqm, tau
            TAP[k] = plant.get([f"tau_applied_{j}" for j in J]) if f"tau_applied_{J[0]}" in \
                plant.vr else scale * tau + bias
            if k + 1 < n:
                plant.step(t[k + 1] - t[k], substeps)
        return CosimResult(t, Q, DQ, TAU, TAP, R, joints, faults, FM, fmu=str(fmu_path),
                           controller=controller, method=method, gain=gain)
    finally:
        plant.close()
