"""Excitation design closes the loop: diagnose -> confounded -> excite -> run -> diagnose.

On simulated robots whose plant is Pinocchio's own inverse dynamics (``pin.rnea``, with the
hidden effect written here, independently of fditk's effect classes), a user's motion
makes the diagnosis confound two effects; ``design_excitation`` (what ``fditk excite``
runs) designs a motion from the diagnosis JSON; the same plant run along it makes the
diagnosis name the hidden effect with its parameter.  Prints one row per case: what the
first diagnosis said, the criterion of the design vs a plain multi-sine, what the second
diagnosis said, the parameter error, and the times.

The plant: the log's ``q, dq`` follow the motion exactly (plus white measurement noise);
``tau`` is the torque the actuators are commanded to make the robot with the hidden effect
follow it (``tau_cmd = (rnea(q, dq, ddq) - f_hidden(dq)) / gain``), evaluated at the
middle of each sample step as a zero-order-hold controller applies it.

``python benchmarks/bench_excite.py [--fast]``
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field

import numpy as np

RATE = 1000.0          # Hz, of the logs
NOISE_Q, NOISE_DQ = 2e-5, 1e-3


def rnea_log(robot, t, q, dq, ddq, hidden, *, rng=0, path="sim.csv"):
    """A log of ``robot`` following ``q, dq, ddq`` (each ``(n, nv)``) with ``hidden`` physics.

    ``hidden``: ``{"coulomb": {joint: fc}, "viscous": {joint: fv}, "gain": {joint: g},
    "payload": (mass, com)}``; torques from ``pin.rnea`` at the step midpoints.
    """
    import pinocchio as pin

    from fditk.io import RobotLog

    m = pin.Model(robot.model)
    if "payload" in hidden:
        mass, com = hidden["payload"]
        j = m.njoints - 1
        m.inertias[j] = m.inertias[j] + pin.Inertia(float(mass), np.asarray(com, float),
                                                    np.zeros((3, 3)))
    d = m.createData()
    # the torque held over [t_k, t_k+1] is the one of the step's midpoint
    qm = np.vstack([0.5 * (q[1:] + q[:-1]), q[-1:]])
    dqm = np.vstack([0.5 * (dq[1:] + dq[:-1]), dq[-1:]])
    ddqm = np.vstack([0.5 * (ddq[1:] + ddq[:-1]), ddq[-1:]])
    tau = np.array([pin.rnea(m, d, robot.configuration(qm[k:k + 1])[0], dqm[k], ddqm[k])
                    for k in range(len(t))])
    names = list(robot.joint_names)
    for jn, fc in hidden.get("coulomb", {}).items():
        i = names.index(jn)
        tau[:, i] += fc * np.tanh(dqm[:, i] / 0.01)
    for jn, fv in hidden.get("viscous", {}).items():
        i = names.index(jn)
        tau[:, i] += fv * dqm[:, i]
    for jn, g in hidden.get("gain", {}).items():
        i = names.index(jn)
        tau[:, i] /= g
    gen = np.random.default_rng(rng)
    return RobotLog(np.asarray(t, float), q + NOISE_Q * gen.standard_normal(q.shape),
                    dq + NOISE_DQ * gen.standard_normal(dq.shape), tau, names, path=path)


def one_way(robot, t, joint, speed, rng=0):
    """A user's motion: every joint a small multi-sine, ``joint`` moving one way only."""
    from fditk.model.trajectory import fourier_trajectory

    return fourier_trajectory(robot, t, rng=rng, amplitude=0.5, monotonic=[joint], speed=speed)


def slow_constant_speed(robot, t, joint, speed, rng=0):
    """A user's motion: ``joint`` goes back and forth at one slow speed (a rounded
    triangle wave), the others a small multi-sine."""
    from fditk.model.trajectory import fourier_trajectory

    q, dq, ddq = fourier_trajectory(robot, t, rng=rng, amplitude=0.3)
    i = robot.joint_names.index(joint)
    w = 2 * np.pi * 0.1
    s = np.sin(w * t) / 0.05
    dq[:, i] = speed * np.tanh(s)
    ddq[:, i] = speed * (1 - np.tanh(s) ** 2) * w * np.cos(w * t) / 0.05
    q[:, i] = q[0, i] + np.concatenate([[0.0], np.cumsum(0.5 * (dq[1:, i] + dq[:-1, i])
                                                         * np.diff(t))])
    return q, dq, ddq


@dataclass
class Case:
    name: str
    robot: str
    motion: object                # (robot, t) -> q, dq, ddq
    hidden: dict
    effect: str                   # the label the second diagnosis must name
    parameter: str
    value: float
    candidates: tuple | None = None
    relative_to: float = 0.0      # the error is |est - true| / |true - relative_to|
    design: dict = field(default_factory=dict)


CASES = [
    Case("Coulomb vs gain, joint never reverses", "planar_2r",
         lambda r, t: one_way(r, t, "joint1", 0.02, rng=2), {"gain": {"joint1": 0.8}},
         "actuator_gain@joint1", "gain", 0.8, relative_to=1.0),
    Case("viscous vs Coulomb, slow joint", "planar_2r",
         lambda r, t: slow_constant_speed(r, t, "joint2", 0.2, rng=4),
         {"viscous": {"joint2": 3.0}}, "viscous_friction@joint2", "fv", 3.0),
    Case("Coulomb vs bias, UR5 joint that never reverses", "ur5",
         lambda r, t: one_way(r, t, "shoulder_lift_joint", 0.3, rng=11),
         {"coulomb": {"shoulder_lift_joint": 2.0}}, "coulomb_friction@shoulder_lift_joint",
         "fc", 2.0),
    Case("payload mass vs last-link mass", "planar_2r",
         lambda r, t: _frozen_last(r, t), {"payload": (1.5, [0.05, 0.0, 0.0])},
         "payload", "mass", 1.5,
         candidates=("viscous_friction", "coulomb_friction", "payload", "link_inertia")),
]


def _frozen_last(robot, t):
    """A user's motion in which the last joint hardly moves."""
    from fditk.model.trajectory import fourier_trajectory

    q, dq, ddq = fourier_trajectory(robot, t, rng=5, amplitude=0.6)
    q[:, -1] = q[0, -1] + 0.02 * np.sin(2 * np.pi * 0.1 * t)
    dq[:, -1] = 0.02 * 2 * np.pi * 0.1 * np.cos(2 * np.pi * 0.1 * t)
    ddq[:, -1] = -0.02 * (2 * np.pi * 0.1) ** 2 * np.sin(2 * np.pi * 0.1 * t)
    return q, dq, ddq


def estimate(result, label, parameter):
    """The reported ``parameter`` of the effect ``label`` in a diagnosis (None: not named)."""
    for f in result.effects:
        if f.effect.label == label:
            return float(f.effect.values[parameter])
    return None


def run_case(case, *, duration=20.0, harmonics=5, max_iter=150):
    """The loop for one case; returns a dict of what happened."""
    import fditk
    from fditk.design import EffectSpec, design_excitation, effects_from_diagnosis
    from fditk.diagnosis import diagnose_logs

    robot = fditk.load_robot(case.robot)
    t = np.arange(int(round(duration * RATE)) + 1) / RATE
    q, dq, ddq = case.motion(robot, t)
    log1 = rnea_log(robot, t, q, dq, ddq, case.hidden, rng=0, path="user.csv")
    t0 = time.perf_counter()
    d1 = diagnose_logs(robot, log1, candidates=case.candidates)
    t_d1 = time.perf_counter() - t0
    first = [f.effect.label + ("" if f.identifiable else "?") for f in d1.effects]
    data = json.loads(json.dumps(d1.to_dict()))
    effects, confounded = effects_from_diagnosis(data, robot)
    if case.effect not in [e.label for e in effects]:
        effects.append(EffectSpec.parse(case.effect, robot))
    t0, c0 = time.perf_counter(), time.process_time()
    des = design_excitation(robot, effects, confounded=confounded, duration=duration,
                            harmonics=harmonics, rate=RATE, max_iter=max_iter, **case.design)
    t_des, c_des = time.perf_counter() - t0, time.process_time() - c0
    log2 = rnea_log(robot, des.t, des.q, des.dq, des.ddq, case.hidden, rng=1, path="run.csv")
    t0 = time.perf_counter()
    d2 = diagnose_logs(robot, log2, candidates=case.candidates)
    t_d2 = time.perf_counter() - t0
    from fditk.design import InformationModel

    info = InformationModel(robot, effects)
    G_user = info.grams(q, dq, ddq)
    user_cos = {(a.label, b.label): info.cosine(G_user, effects.index(a), effects.index(b))
                for a, b in confounded}
    est1 = estimate(d1, case.effect, case.parameter)
    est = estimate(d2, case.effect, case.parameter)
    err = None if est is None else abs(est - case.value) / abs(case.value - case.relative_to)
    named = next((f for f in d2.effects if f.effect.label == case.effect), None)
    return {"case": case.name, "first": first, "first_estimate": est1,
            "confounded": [[a.label, b.label] for a, b in confounded], "user_cos": user_cos,
            "design": des, "second": [f.effect.label + ("" if f.identifiable else "?")
                                      for f in d2.effects],
            "estimate": est, "error": err,
            "passed": bool(err is not None and err <= 0.10 and named is not None
                           and named.identifiable),
            "seconds": {"diagnose": t_d1, "excite": t_des, "excite_cpu": c_des,
                        "diagnose_again": t_d2}}


def _ucos(row, pair):
    u = row["user_cos"]
    return u.get(tuple(pair), u.get(tuple(pair[::-1]), float("nan")))


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    fast = "--fast" in argv
    rows = []
    for case in CASES:
        out = run_case(case, duration=10.0 if fast else 20.0, harmonics=4 if fast else 5,
                       max_iter=60 if fast else 150)
        rows.append(out)
    print("| case | 1st diagnosis (? = not identifiable) | cos of the pair: user's motion, "
          "multi-sine -> designed | log det (corr.): multi-sine -> designed | 2nd diagnosis | "
          "estimate (true) | error | excite: wall / CPU [s], iterations | passed |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case, r in zip(CASES, rows):
        des = r["design"]
        cos = "; ".join(f"{_ucos(r, pc['effects']):.3f}, "
                        f"{pb['cosine']:.3f} -> {pc['cosine']:.3f}" for pb, pc in
                        zip(des.baseline_criterion["pairs"], des.criterion["pairs"])
                        if any(p == pc["effects"] or p[::-1] == pc["effects"]
                               for p in r["confounded"])) or "-"
        est = "not named" if r["estimate"] is None else f"{r['estimate']:.4g}"
        err = "-" if r["error"] is None else f"{100 * r['error']:.2g} %"
        ld = (f"{des.baseline_criterion['log_det_correlation']:.2f} -> "
              f"{des.criterion['log_det_correlation']:.2f}")
        sec = r["seconds"]
        print(f"| {r['case']} | {', '.join(r['first']) or 'none'} | {cos} | {ld} | "
              f"{', '.join(r['second']) or 'none'} | {case.parameter} {est} ({case.value:g}) | "
              f"{err} | {sec['excite']:.1f} / {sec['excite_cpu']:.1f}, "
              f"{des.solver['iterations']} | {'yes' if r['passed'] else 'NO'} |")
    for r in rows:
        for note in r["design"].notes:
            print(f"{r['case']}: note: {note}")
    return rows


if __name__ == "__main__":
    main()
