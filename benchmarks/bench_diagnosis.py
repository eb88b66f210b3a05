"""Speed of the diagnosis: a 20 s, 1 kHz, 7-joint (Panda) log with hidden effects.

Goal (issue: model vs measurement): diagnosed in a few seconds.  Prints a table:
default candidates, with link inertial corrections, and the real Panda log when
``../shared`` is present.

``python benchmarks/bench_diagnosis.py``
"""
import time
from pathlib import Path

from fditk_models.excitation import hidden_effect_log

import fditk
from fditk.diagnosis import DEFAULT_CANDIDATES, Diagnosis
from fditk.io import RobotLog, read_robot_log


def timed(robot, log, cands):
    Diagnosis(robot, candidates=cands).fit(log)          # warm-up (imports, caches)
    t0 = time.perf_counter()
    d = Diagnosis(robot, candidates=cands).fit(log)
    return time.perf_counter() - t0, d


def main():
    robot = fditk.load_robot("panda")
    j = robot.joint_names
    hidden = [fditk.ViscousFriction(j[1], fv=2.0), fditk.CoulombFriction(j[3], fc=1.0),
              fditk.Payload(mass=1.0, com=[0, 0, 0.05])]
    t0 = time.perf_counter()
    sim = hidden_effect_log(robot, hidden, duration=20.0, rate=1000.0, rng=0)
    t_sim = time.perf_counter() - t0
    log = RobotLog(sim.t, sim.q, sim.dq, sim.tau, j)
    rows = []
    for name, cands in (("default candidates", DEFAULT_CANDIDATES),
                        ("+ link inertias (--links)", DEFAULT_CANDIDATES + ("link_inertia",))):
        dt, d = timed(robot, log, cands)
        rows.append((f"simulated Panda, {name}", log.n_samples, dt,
                     ", ".join(f.effect.label for f in d.fitted_)))
    real = Path(__file__).resolve().parents[2] / "shared/data/panda_gaz2019/panda_exciting_traj1.csv"
    if real.is_file():
        rl = read_robot_log(real, j)
        dt, d = timed(robot, rl, DEFAULT_CANDIDATES + ("link_inertia",))
        rows.append(("real Panda log, --links", rl.n_samples, dt, f"{len(d.fitted_)} effects"))
    print(f"simulating the 20 s log took {t_sim:.1f} s (not part of the diagnosis)")
    print(f"{'case':45s} {'samples':>8s} {'time [s]':>9s}  found")
    for name, n, dt, found in rows:
        print(f"{name:45s} {n:8d} {dt:9.2f}  {found}")


if __name__ == "__main__":
    main()
