"""Run a motion on the demo's simulated UR5 and record its log: the "run the motion on the
robot" step of the loop diagnose -> excite -> run -> diagnose again.

The plant is the UR5 of ``examples/data/ur5_hidden_effects.csv`` (its hidden viscous
friction, Coulomb friction and payload, see ``make_demo_data.py``), tracking the motion
with the nominal model's inverse dynamics as feed-forward and a PD correction, 1 kHz,
with noise on q and dq.

* ``python examples/run_excitation.py user.csv --one-way shoulder_lift_joint`` records a
  user's motion in which that joint never reverses (its Coulomb friction cannot be told
  from a torque bias in it);
* ``python examples/run_excitation.py run.csv --trajectory traj.csv`` runs a designed
  motion (``fditk excite --out traj.csv``: columns ``t, q_*, dq_*, ddq_*``).

``--fast`` records 4 s (what the tests use).
"""
import argparse
import sys
from pathlib import Path

import numpy as np

import fditk
from fditk.io import read_table
from fditk.model.trajectory import effective_inertia, inverse_dynamics

sys.path.insert(0, str(Path(__file__).resolve().parent))
from make_demo_data import HIDDEN  # noqa: E402


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("out", help="log CSV to write (t, q_*, dq_*, tau_*)")
    p.add_argument("--trajectory", help="a designed motion (fditk excite --out)")
    p.add_argument("--one-way", metavar="JOINT", help="a user's motion in which JOINT never "
                   "reverses")
    p.add_argument("--duration", type=float, default=20.0, help="for --one-way [s]")
    p.add_argument("--fast", action="store_true", help="4 s only")
    args = p.parse_args(argv)
    robot = fditk.load_robot("ur5")
    if args.trajectory:
        header, data = read_table(args.trajectory)
        cols = {h: data[:, i] for i, h in enumerate(header)}
        t = cols["t"]
        q, dq, ddq = (np.column_stack([cols[f"{k}_{j}"] for j in robot.joint_names])
                      for k in ("q", "dq", "ddq"))
        if args.fast:
            keep = t <= 4.0
            t, q, dq, ddq = t[keep], q[keep], dq[keep], ddq[keep]
        rate = 1000.0
        tt = np.arange(int(round(t[-1] * rate)) + 1) / rate
        q, dq, ddq = (np.column_stack([np.interp(tt, t, a[:, i]) for i in range(robot.nv)])
                      for a in (q, dq, ddq))
        ff = inverse_dynamics(robot, q, dq, ddq)
        mii = effective_inertia(robot, q)
        sim = fditk.simulate(robot.with_effects(*HIDDEN), tt, q0=q[0], dq0=dq[0], q_ref=q,
                             dq_ref=dq, tau_ff=ff, kp=900.0 * mii, kd=60.0 * mii,
                             noise_q=2e-5, noise_dq=1e-3, rng=3)
    else:
        from fditk_models.excitation import hidden_effect_log

        monotonic = [args.one_way] if args.one_way else []
        sim = hidden_effect_log(robot, HIDDEN, duration=4.0 if args.fast else args.duration,
                                monotonic=monotonic, rng=11)
    sim.save(args.out, extra=False, digits=9)
    print(f"wrote {args.out} ({len(sim.t)} samples, {sim.t[-1]:.1f} s)")


if __name__ == "__main__":
    main()
