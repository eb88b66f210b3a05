"""The real DFKI pendubot runs and the identified model of their README (shared by the
detection benchmark, the example and the slow tests).

``model_parameters.yml`` gives the link inertias *about the joint axes* (I1, I2) while the
published URDF writes them as inertias about the centres of mass; :func:`identified_robot`
writes a URDF with ``I_com = I - m r^2`` and adds the identified rotor inertia
(``gr^2 Ir`` on each joint), viscous (b) and Coulomb (cf) friction as effects.
"""
from __future__ import annotations

import os
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DATA = (Path(os.environ.get("FDITK_SHARED", HERE.parents[1] / "shared")) / "data"
        / "dfki_pendubot")
RUNS = (1, 2, 3, 4, 5)


def data_folder(data=None) -> Path:
    d = Path(data) if data else DATA
    if not d.is_dir():
        d = Path("/work/shared/data/dfki_pendubot")
    return d


def parameters(data=None) -> dict:
    out = {}
    for line in (data_folder(data) / "model_parameters.yml").read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            out[k.strip()] = float(v)
    return out


def identified_robot(data=None, friction=True):
    """The pendubot with the identified parameters (see the module docstring)."""
    import fditk
    from fditk.model.effects import Armature, CoulombFriction, ViscousFriction

    d = data_folder(data)
    p = parameters(d)
    text = (d / "pendubot.urdf").read_text()
    for link, m, r, inertia in (("Link1", p["m1"], p["r1"], p["I1"]),
                                ("Link2", p["m2"], p["r2"], p["I2"])):
        ic = inertia - m * r ** 2
        block = re.search(rf'<link name="{link}">.*?</inertial>', text, re.S).group(0)
        new = re.sub(r'<inertia [^>]*/>', f'<inertia ixx="{ic!r}" ixy="0.0" ixz="0.0" '
                     f'iyy="{ic!r}" iyz="0.0" izz="{ic!r}" />', block)
        text = text.replace(block, new)
    with tempfile.TemporaryDirectory(prefix="fditk-pendubot-") as tmp:
        path = Path(tmp) / "pendubot_identified.urdf"
        path.write_text(text)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # the undeclared world link is repaired
            robot = fditk.load_robot(str(path))
    arm = p["gr"] ** 2 * p["Ir"]
    effects = [Armature("Joint1", inertia=arm), Armature("Joint2", inertia=arm)]
    if friction:
        effects += [ViscousFriction("Joint1", fv=p["b1"]), ViscousFriction("Joint2", fv=p["b2"]),
                    CoulombFriction("Joint1", fc=p["cf1"], v_scale=0.01),
                    CoulombFriction("Joint2", fc=p["cf2"], v_scale=0.01)]
    return robot.with_effects(*effects)


def load_run(robot, k, data=None):
    """``(RobotLog, pert)`` of run ``k``: ``pert`` the ``(n, 2)`` perturbation torques [N m]."""
    import fditk

    log = fditk.read_robot_log(data_folder(data) / f"pendubot_perturbed_0{k}.csv",
                               robot.joint_names)
    pert = np.column_stack([log.extra["pert_Joint1"], log.extra["pert_Joint2"]])
    return log, pert


def schedule_of(t, pert, joints, level=0.05):
    """Ground truth: one fault per pulse, where ``|pert|`` exceeds ``level`` N m."""
    sched = []
    for i, j in enumerate(joints):
        on = np.abs(pert[:, i]) > level
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            x = pert[a:b, i]
            sched.append({"type": "bias", "joints": [j], "start": float(t[a]),
                          "end": float(t[b - 1]), "value": float(x[np.argmax(np.abs(x))])})
    return sorted(sched, key=lambda f: f["start"])


#: Encoder resolution of the pendubot's joints [rad]: 14 bit (the smallest step in the logs,
#: 3.8147e-4 rad, is 2 pi / 16384 to 5 digits).
ENCODER_STEP = 2 * np.pi / 16384


def perfect_model_run(robot, log, *, substeps=4, kp=(40.0, 10.0), kd=(2.0, 0.5)):
    """A log of ``robot`` itself (fditk's RK4 on Pinocchio's ``crba`` and ``rnea`` with the
    model's armature and friction: the model is exact) following the real run ``log``: at the
    real time stamps, torque held between stamps, ``tau = tau_log + kp (q_log - q) + kd
    (dq_log - dq)`` (the PD keeps the open-loop swing-up on the real trajectory; the whole
    torque is logged, so the model knows it), encoder positions rounded to
    :data:`ENCODER_STEP` and velocities their backward differences, as on the robot.  The
    residual of such a log holds nothing but what the sensors add: the floor under any model
    error."""
    import dataclasses

    import pinocchio as pin

    from fditk.model.plant import rk4

    p = parameters()
    model = robot.model
    data = model.createData()
    arm = np.full(2, p["gr"] ** 2 * p["Ir"])
    fv, fc = np.array([p["b1"], p["b2"]]), np.array([p["cf1"], p["cf2"]])

    def acc(q, v, tau):
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T + np.diag(arm)
        b = pin.rnea(model, data, q, v, np.zeros(2))
        return np.linalg.solve(M, tau - fv * v - fc * np.tanh(v / 0.01) - b)

    t = np.asarray(log.t, float)
    x = np.concatenate([log.q[0], log.dq[0]]).astype(float)
    Q, T = np.zeros_like(log.q), np.zeros_like(log.tau)
    kp, kd = np.asarray(kp, float), np.asarray(kd, float)
    for i in range(len(t)):
        q, v = x[:2], x[2:]
        Q[i] = np.round(q / ENCODER_STEP) * ENCODER_STEP
        T[i] = log.tau[i] + kp * (log.q[i] - q) + kd * (log.dq[i] - v)
        if i + 1 < len(t):
            x = rk4(lambda _t, z, tau=T[i]: np.concatenate([z[2:], acc(z[:2], z[2:], tau)]),
                    x, t[i + 1] - t[i], substeps)
    dq = np.zeros_like(Q)
    dq[0] = log.dq[0]
    dq[1:] = np.diff(Q, axis=0) / np.diff(t)[:, None]
    return dataclasses.replace(log, q=Q, dq=dq, tau=T, extra={})
