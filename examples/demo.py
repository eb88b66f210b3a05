"""The main job on bundled data (``make demo``): residuals of a faulty robot log, with a report.

Runs ``fditk residual`` on ``examples/data/planar_2r_faults.csv`` (the lecture's
planar 2R robot with total actuator faults) and writes ``OUT/report.html``,
``OUT/residuals.png``, ``OUT/residuals.csv`` and ``OUT/summary.json``; then the
lecture example's plots into ``OUT/lecture_2r/``.

``python examples/demo.py [OUT] [--fast]``
"""
import json
import sys
from pathlib import Path

import numpy as np

from fditk.cli import main as fditk_main

HERE = Path(__file__).resolve().parent


def main(out="out/demo", fast=False):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log = HERE / "data" / "planar_2r_faults.csv"
    print(f"$ fditk residual {log.relative_to(HERE.parent)} --robot planar_2r --gain 50 "
          f"--out {out}/residuals.csv --report {out} --json {out}/summary.json --force")
    code = fditk_main(["residual", str(log), "--robot", "planar_2r", "--gain", "50",
                       "--out", str(out / "residuals.csv"), "--report", str(out),
                       "--json", str(out / "summary.json"), "--force"])
    if code:
        raise SystemExit(code)
    summary = json.loads((out / "summary.json").read_text())
    # compare with the answer key stored in the log
    data = np.genfromtxt(log, delimiter=",", names=True)
    r = np.genfromtxt(out / "residuals.csv", delimiter=",", names=True)
    print("\nresidual vs the torque the actuators failed to deliver (answer key in the log):")
    for j in summary["joints"]:
        truth = data[f"tau_fault_{j}"]
        err = r[f"r_{j}"] - truth
        print(f"  {j}: fault peak {np.abs(truth).max():6.2f} N m, residual peak "
              f"{summary['residual_peak'][j]:6.2f} N m, RMS tracking error {np.sqrt(np.mean(err**2)):.3f} N m")
    sys.path.insert(0, str(HERE))
    import lecture_2r_faults

    print()
    lecture_2r_faults.main(out / "lecture_2r", fast=fast)
    print(f"\nopen {out}/report.html")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
