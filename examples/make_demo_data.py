"""Regenerate the bundled demo logs in ``examples/data/`` (deterministic).

* ``planar_2r_faults.csv``: the lecture's planar 2R robot, total faults on joint 1
  in [15, 20] s and joint 2 in [12, 18] s, 500 Hz, 25 s; extra columns
  ``tau_applied_*`` (what the actuators delivered) and ``tau_fault_*`` (applied minus
  commanded: the answer a residual should reconstruct).

``python examples/make_demo_data.py [OUTDIR]``
"""
import sys
from pathlib import Path

from fditk.models import planar_2r

HERE = Path(__file__).resolve().parent


def make(outdir=HERE / "data"):
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    sim = planar_2r.lecture_fault_scenario("total", duration=25.0, dt=2e-3)
    path = sim.save(outdir / "planar_2r_faults.csv", digits=10)
    return [path]


if __name__ == "__main__":
    for p in make(*sys.argv[1:2]):
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")
