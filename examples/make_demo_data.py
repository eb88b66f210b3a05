"""Regenerate the bundled demo logs in ``examples/data/`` (deterministic).

* ``planar_2r_faults.csv``: the lecture's planar 2R robot, total faults on joint 1
  in [15, 20] s and joint 2 in [12, 18] s, 500 Hz, 25 s; extra columns
  ``tau_applied_*`` (what the actuators delivered) and ``tau_fault_*`` (applied minus
  commanded: the answer a residual should reconstruct).

* ``ur5_hidden_effects.csv``: a UR5 tracking an exciting trajectory for 10 s at
  1 kHz (non-uniform time stamps, noise on q and dq) whose plant has effects the
  URDF lacks; the answer key is in ``ur5_hidden_effects.json`` (read it only after
  running the diagnosis).

``python examples/make_demo_data.py [OUTDIR]``
"""
import json
import sys
from pathlib import Path

import fditk
from fditk_models import planar_2r
from fditk_models.excitation import hidden_effect_log

#: What the demo's UR5 plant has and its URDF lacks.
HIDDEN = [fditk.ViscousFriction("elbow_joint", fv=1.5),
          fditk.CoulombFriction("shoulder_lift_joint", fc=2.0),
          fditk.Payload(mass=1.2, com=[0.0, 0.02, 0.06])]

HERE = Path(__file__).resolve().parent


def make(outdir=HERE / "data"):
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sim = planar_2r.lecture_fault_scenario("total", duration=25.0, dt=2e-3, loop="pd")
    path = sim.save(outdir / "planar_2r_faults.csv", digits=10)
    ur5 = fditk.load_robot("ur5")
    sim2 = hidden_effect_log(ur5, HIDDEN, duration=10.0, rate=1000.0, nonuniform=True,
                             noise_q=2e-5, noise_dq=1e-3, rng=7)
    path2 = sim2.save(outdir / "ur5_hidden_effects.csv", extra=False, digits=9)
    key = outdir / "ur5_hidden_effects.json"
    key.write_text(json.dumps({"robot": "ur5", "hidden_effects": [
        {"effect": e.name, "joints": e.joints, "parameters": e.public_parameters()}
        for e in HIDDEN], "noise": {"q_rad": 2e-5, "dq_rad_s": 1e-3}}, indent=2) + "\n")
    return [path, path2]


if __name__ == "__main__":
    for p in make(*sys.argv[1:2]):
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")
