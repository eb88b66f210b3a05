"""Export the lecture's planar 2R robot as an FMU, co-simulate a fault scenario in closed loop
with fmpy, and plot the online residuals.

Writes into OUT (default ``examples/out/fmu_2r``): ``planar_2r.fmu`` (FMI 3.0 model
exchange in C, validated with fmpy; its variables summarised in one line), ``cosim.csv`` (the standard log plus the online
residuals), ``residuals.png``.

Scenario: a PD controller tracks an exciting trajectory; joint 2's actuator loses 50 %
of its torque in [1.5, 2.0] s and a 25 N contact pushes link 2 in [3.0, 3.3] s.  The
online residual is the trapezoid generator (``method="trapezoid"``, the default).

``python examples/fmu_cosim_2r.py [OUT] [--fast]``
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import fditk  # noqa: E402
from fditk.fmu.cosim import cosimulate  # noqa: E402
from fditk.fdi.detector import FaultDetector, calibrate_thresholds  # noqa: E402
from fditk.fmu.export import export_robot_fmu  # noqa: E402


def main(out="examples/out/fmu_2r", fast=False):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    robot = fditk.load_robot("planar_2r")
    fmu = export_robot_fmu(robot, out / "planar_2r.fmu", contact_link="link2", force=True)
    problems = validate_fmu(str(fmu))
    print("fmpy validation:", "no problems" if not problems else problems)
    md = read_model_description(str(fmu))
    kinds = {}
    for v in md.modelVariables:
        kinds.setdefault(v.causality, []).append(v.name)
    print(f"FMU {fmu.name}: FMI {md.fmiVersion} model exchange, "
          f"{md.numberOfContinuousStates} states, "
          + ", ".join(f"{len(kinds[c])} {c}s" for c in ("input", "output", "parameter")
                      if c in kinds))
    res = cosimulate(fmu, duration=3.6 if fast else 4.0, noise_dq=2e-4, method="trapezoid",
                     faults=["actuator_loss@joint2:1.5-2.0:0.5",
                             "collision@link2:3.0-3.3:20,0,-15"])
    print(res.summary())
    fditk.write_csv(out / "cosim.csv", res.columns())
    nominal = res.t < 1.4
    thr = calibrate_thresholds(res.t[nominal], res.r[nominal], robot.joint_names)
    events = FaultDetector(robot, thr).detect(res.t, res.r, res.q)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for i, (ax, j) in enumerate(zip(axes, robot.joint_names)):
        ax.plot(res.t, res.tau_applied[:, i] - res.tau[:, i], color="0.6", lw=2,
                label="applied - commanded torque")
        ax.plot(res.t, res.r[:, i], label=f"online residual r{i + 1}")
        for s in (1, -1):
            ax.axhline(s * thr.values[j], color="k", ls="--", lw=0.6)
        for e in events:
            if j in e.joints:
                ax.axvspan(e.start, e.end, alpha=0.2,
                           color="tab:red" if e.kind == "actuator" else "tab:purple")
        ax.set_ylabel("[N m]")
        ax.legend(loc="upper left", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("FMU co-simulation: actuator loss on joint 2 (red), contact on link 2 "
                      "(purple)")
    axes[-1].set_xlabel("t [s]")
    fig.savefig(out / "residuals.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    for e in events:
        extra = f" on {e.link}, force {np.round(e.force, 1)} N" if e.kind == "collision" else ""
        print(f"  {e.start:6.3f}-{e.end:6.3f} s  {e.kind:9s} {', '.join(e.joints)}{extra}")
    print(f"wrote {fmu}, {out / 'cosim.csv'}, {out / 'residuals.png'}")
    return events


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
