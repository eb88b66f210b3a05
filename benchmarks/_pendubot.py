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
