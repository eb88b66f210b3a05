"""Regenerate the bundled demo logs in ``examples/data/`` (deterministic).

* ``planar_2r_faults.csv``: the lecture's planar 2R robot, total faults on joint 1
  in [15, 20] s and joint 2 in [12, 18] s, 500 Hz, 25 s; extra columns
  ``tau_applied_*`` (what the actuators delivered) and ``tau_fault_*`` (applied minus
  commanded: the answer a residual should reconstruct).

* ``ur5_hidden_effects.csv``: a UR5 tracking an exciting trajectory for 10 s at
  1 kHz (non-uniform time stamps, noise on q and dq) whose plant has effects the
  URDF lacks; the answer key is in ``ur5_hidden_effects.json`` (read it only after
  running the diagnosis).

* with ``--more``: ``ur5_run1.csv``, ``ur5_run2.csv`` (the same UR5 plant on other
  trajectories: for multi-log fits, held-out validation and nominal data) and
  ``ur5_faults.csv`` (that plant with a +6 N m torque bias on ``elbow_joint`` in
  [4, 5] s and a collision with ``forearm_link`` in [7, 7.3] s; its schedule in
  ``ur5_faults.json``), which the README's commands use.

``python examples/make_demo_data.py [OUTDIR] [--more] [--force]`` (default OUTDIR: ``examples/data``;
existing files are replaced only with ``--force``).
"""
import argparse
import json
from pathlib import Path

import fditk
from fditk_models import planar_2r
from fditk_models.excitation import hidden_effect_log
from fditk_models.faults import fault_log

#: What the demo's UR5 plant has and its URDF lacks.
HIDDEN = [fditk.ViscousFriction("elbow_joint", fv=1.5),
          fditk.CoulombFriction("shoulder_lift_joint", fc=2.0),
          fditk.Payload(mass=1.2, com=[0.0, 0.02, 0.06])]

HERE = Path(__file__).resolve().parent


NAMES = ("planar_2r_faults.csv", "ur5_hidden_effects.csv", "ur5_hidden_effects.json")
MORE = ("ur5_run1.csv", "ur5_run2.csv", "ur5_faults.csv", "ur5_faults.json")
FAULTS = [{"type": "bias", "joint": "elbow_joint", "start": 4.0, "end": 5.0, "value": 6.0},
          {"type": "collision", "link": "forearm_link", "start": 7.0, "end": 7.3,
           "value": [0.0, 0.0, -40.0]}]


def make(outdir=HERE / "data", force=False, more=False):
    """Write the demo files into ``outdir``; refuses to replace any without ``force``."""
    from fditk.io.files import plan_outputs, write_text
    outdir = Path(outdir)
    names = NAMES + (MORE if more else ())
    plan_outputs({name: outdir / name for name in names}, force=force, force_hint="--force")
    outdir.mkdir(parents=True, exist_ok=True)
    sim = planar_2r.lecture_fault_scenario("total", duration=25.0, dt=2e-3, loop="pd")
    path = sim.save(outdir / "planar_2r_faults.csv", digits=10)
    ur5 = fditk.load_robot("ur5")
    sim2 = hidden_effect_log(ur5, HIDDEN, duration=10.0, rate=1000.0, nonuniform=True,
                             noise_q=2e-5, noise_dq=1e-3, rng=7)
    path2 = sim2.save(outdir / "ur5_hidden_effects.csv", extra=False, digits=9)
    key = outdir / "ur5_hidden_effects.json"
    write_text(key, json.dumps({"robot": "ur5", "hidden_effects": [
        {"effect": e.name, "joints": e.joints, "parameters": e.public_parameters()}
        for e in HIDDEN], "noise": {"q_rad": 2e-5, "dq_rad_s": 1e-3}}, indent=2) + "\n")
    paths = [path, path2, key]
    if more:
        for k in (1, 2):
            run = hidden_effect_log(ur5, HIDDEN, duration=10.0, rate=1000.0, nonuniform=True,
                                    noise_q=2e-5, noise_dq=1e-3, rng=7 + k)
            paths.append(run.save(outdir / f"ur5_run{k}.csv", extra=False, digits=9))
        plant = ur5.with_effects(*HIDDEN)
        sim3, schedule = fault_log(plant, FAULTS, duration=10.0, rate=1000.0, rng=11)
        paths.append(sim3.save(outdir / "ur5_faults.csv", extra=False, digits=9))
        paths.append(write_text(outdir / "ur5_faults.json",
                                json.dumps({"robot": "ur5", "faults": schedule}, indent=2)
                                + "\n"))
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description="Regenerate fditk's bundled demo logs "
                                 "(deterministic).")
    ap.add_argument("outdir", nargs="?", default=str(HERE / "data"),
                    help="folder for the logs (default: examples/data next to this script)")
    ap.add_argument("--more", action="store_true", help="also write two more runs of the "
                    "same UR5 plant and a log with a torque bias and a collision")
    ap.add_argument("--force", action="store_true", help="replace existing files")
    args = ap.parse_args(argv)
    from fditk.errors import FditkError
    try:
        paths = make(args.outdir, force=args.force, more=args.more)
    except FditkError as e:
        ap.exit(2, f"make_demo_data.py: error: {e}\n")
    for p in paths:
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
