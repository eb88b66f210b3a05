"""Fault identification (issue 32): accuracy and delay against the window's length.

Plants from ``tests/plants/switched.py`` (Pinocchio ``aba``, computed-torque tracking,
noisy q/dq, 0.05 N m s/rad of viscous friction on every joint the model lacks), 1 kHz,
fault-free for 8 s (the thresholds' data), the change switched on at ``T_ON``.  The change's
first event is detected on the whole log; for each window length ``W`` the log is cut ``W``
after that event's start and ``detect_log(identify=True)`` run on it: the detection delay
(from ``T_ON``; it depends on how the motion loads the change at ``T_ON``: a viscous rise
on a joint that is nearly at rest shows late), whether the best effect is the plant's (effect and
joint), its parameter's error, whether it is declared identifiable (else why), and the
identification's wall time.

``python benchmarks/bench_identify.py [--fast]`` (``--fast``: two cases, three windows).
"""
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fditk  # noqa: E402
from fditk.fdi import detect_log  # noqa: E402
from plants.switched import switched_log  # noqa: E402

T_ON = 12.0
CASES = {
    "payload 3 kg (UR5)": ("ur5", dict(payload=(3.0, [0, 0, 0.05], 1e-3 * np.eye(3))),
                           "payload", None, "mass", 3.0),
    "viscous +2 (Panda j4)": ("panda", dict(friction={"panda_joint4": (0.0, 2.0)}),
                              "viscous_friction", "panda_joint4", "fv", 2.0),
    "gain 0.7 (xArm7 j2)": ("xarm7", dict(gains={"joint2": 0.7}), "actuator_gain", "joint2",
                            "gain", 0.7),
    "Coulomb +5 (UR10 elbow)": ("ur10", dict(friction={"elbow_joint": (5.0, 0.0)}),
                                "coulomb_friction", "elbow_joint", "fc", 5.0),
    "bias +1 (UR5 wrist 1)": ("ur5", dict(bias={"wrist_1_joint": 1.0}), "torque_bias",
                              "wrist_1_joint", "bias", 1.0),
}


def main(argv):
    fast = "--fast" in argv
    windows = (0.25, 1.0, 4.0) if fast else (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
    cases = list(CASES)[:2] if fast else list(CASES)
    print(f"{'case':26s} {'W [s]':>6s} {'delay [ms]':>10s} {'effect ok':>9s} "
          f"{'value':>9s} {'error':>8s} {'sd':>9s} {'ident.':>6s} {'time [s]':>8s}  why not")
    for name in cases:
        rb, change, effect, joint, par, true = CASES[name]
        robot = fditk.load_robot(rb)
        full = switched_log(robot, t_on=T_ON, duration=T_ON + 1.5 + max(windows), seed=5,
                            base_fv=0.05, **change)
        first = next((e for e in detect_log(robot, full, nominal_until=8.0).events
                      if e.start >= T_ON - 0.05), None)
        if first is None:
            print(f"{name:26s} missed")
            continue
        for W in windows:
            m = full.t <= first.start + W
            log = fditk.io.RobotLog(full.t[m], full.q[m], full.dq[m], full.tau[m],
                                    robot.joint_names)
            t0 = time.perf_counter()
            res = detect_log(robot, log, nominal_until=8.0, identify=True)
            dt = time.perf_counter() - t0
            ev = next((e for e in res.events if e.start >= T_ON - 0.05), None)
            if ev is None:
                print(f"{name:26s} {W:6.2f} {'missed':>10s}")
                continue
            top = (ev.identified or [None])[0]
            ok = bool(top and top["effect"] == effect and top["joints"] == (
                [joint] if joint else []))
            v = top["parameters"].get(par) if ok else None
            sd = top["sd"].get(par) if ok else None
            err = f"{100 * (v - true) / abs(true if par != 'gain' else 1 - true):+.1f}%" \
                if v is not None else "-"
            why = "" if ev.identifiable else (ev.identifiable_reason or "")[:70]
            print(f"{name:26s} {W:6.2f} {1000 * (ev.detected - T_ON):10.0f} {str(ok):>9s} "
                  f"{'-' if v is None else f'{v:.4g}':>9s} {err:>8s} "
                  f"{'-' if sd is None else f'{sd:.2g}':>9s} {str(ev.identifiable):>6s} "
                  f"{dt:8.2f}  {why}")
    print("error: of the parameter (a gain's relative to the change 1 - gain); time: the whole "
          "detect_log, identification included")


if __name__ == "__main__":
    main(sys.argv[1:])
