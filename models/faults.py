"""Fault scenarios for a robot tracking an exciting trajectory: actuator faults and collisions
with a ground-truth schedule (for detection tests and benchmarks).

A fault is a dict: ``{"type": T, "joint": J, "start": s, "end": s, "value": v}`` with ``T``:

* ``"total"``: the actuator delivers nothing;
* ``"partial"``: it delivers ``value`` (e.g. 0.5) of the command;
* ``"bias"``: it adds ``value`` N m;
* ``"saturation"``: its torque is clipped to ±``value`` N m;
* ``"intermittent"``: total loss switching on and off every ``period`` s (default 0.1);
* ``"collision"``: a force ``value`` (3 values, N, world axes) on ``link``, at
  ``point`` (link frame; default the link's centre of mass).
"""
from __future__ import annotations

import numpy as np

from .excitation import effective_inertia, fourier_trajectory, inverse_dynamics

__all__ = ["fault_log", "FAULT_TYPES"]

FAULT_TYPES = ("total", "partial", "bias", "saturation", "intermittent", "collision")


def fault_log(robot, faults=(), *, duration=10.0, rate=1000.0, rng=0, noise_q=2e-5,
              noise_dq=5e-4, amplitude=0.5, bandwidth=30.0, t=None):
    """Simulate ``robot`` with the given faults; returns ``(SimulationResult, schedule)``.

    The plant equals the model (no hidden effects): what the residual sees is the
    faults plus measurement noise.  ``schedule`` is the list of faults with their
    ``joints`` (the joint, or for a collision the joints it acts on) filled in.
    """
    import fditk

    gen = np.random.default_rng(rng)
    if t is None:
        n = int(round(duration * rate)) + 1
        t = np.arange(n) / rate
    n, nv = len(t), robot.nv
    q, dq, ddq = fourier_trajectory(robot, t, rng=gen, amplitude=amplitude)
    ff = inverse_dynamics(robot, q, dq, ddq)
    mii = effective_inertia(robot, q)
    scale = np.ones((n, nv))
    tau_add = np.zeros((n, nv))
    sat = np.full((n, nv), np.inf)
    link, force, point = None, None, None
    schedule = []
    for f in faults:
        f = dict(f)
        typ = f["type"]
        if typ not in FAULT_TYPES:
            raise ValueError(f"unknown fault type {typ!r}; choose from {FAULT_TYPES}")
        on = (t >= f["start"]) & (t < f["end"])
        if typ == "collision":
            if link is not None and link != f["link"]:
                raise ValueError("one collision link per scenario")
            link = f["link"]
            # default None: simulate's default, the link's centre of mass
            point = None if f.get("point") is None else np.asarray(f["point"], float)
            force = np.zeros((n, 3)) if force is None else force
            force[on] = np.asarray(f["value"], float)
            fid = robot.model.getFrameId(link)
            pj = robot.model.frames[fid].parentJoint
            sup = [int(x) - 1 for x in robot.model.supports[pj] if int(x) > 0]
            f["joints"] = [robot.joint_names[i] for i in sup]
        else:
            i = robot.joint_index(f["joint"])
            f["joints"] = [f["joint"]]
            if typ == "total":
                scale[on, i] = 0.0
            elif typ == "partial":
                scale[on, i] = f["value"]
            elif typ == "bias":
                tau_add[on, i] = f["value"]
            elif typ == "saturation":
                sat[on, i] = f["value"]
            elif typ == "intermittent":
                period = f.get("period", 0.1)
                phase = np.floor((t - f["start"]) / period).astype(int) % 2 == 0
                scale[on & phase, i] = 0.0
        schedule.append(f)
    sim = fditk.simulate(robot, t, q0=q[0], dq0=dq[0], q_ref=q, dq_ref=dq, tau_ff=ff,
                         kp=bandwidth**2 * mii, kd=2 * bandwidth * mii, scale=scale,
                         tau_add=tau_add, saturation=sat, contact_frame=link,
                         contact_force=force, contact_point=point, noise_q=noise_q,
                         noise_dq=noise_dq, rng=gen)
    return sim, schedule
