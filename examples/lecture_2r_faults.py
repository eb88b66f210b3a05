"""The lecture's worked example: planar 2R robot, faults on both actuators, K = diag(50, 50).

Writes into OUT (default ``examples/out/lecture_2r``):

* ``torques.png``: commanded and actual torques (joint 1 faulted in [15, 20] s,
  joint 2 in [12, 18] s; total faults), commanded in open loop as in the lecture: the
  feed-forward of a motion about the hanging arm, with no feedback, so the faults change
  the motion and never the command (``planar_2r.lecture_fault_scenario``);
* ``residuals.png``: the residuals r1, r2 next to the actual missing torque;
* ``decoupling.png``: second simulation, total fault on joint 2 only plus noise on
  the first channel: r1 sees its noise only, r2 the fault only;
* ``planar_2r_faults.csv``: the first simulation as a standard log;
* ``detection.png``: ``fditk.detect_log`` on it, thresholds from its fault-free first
  10 s: exactly the two actuator faults, joint 2 at 12 s and joint 1 at 15 s (noise-free
  data: the thresholds' floor, the actuators' torque resolution, covers the residual's
  own discretisation error once a fault changes the motion).

Run ``python examples/lecture_2r_faults.py [OUT] [--fast]``; ``--fast`` simulates
a shorter horizon (used by the test suite).
"""
import sys
from pathlib import Path

import numpy as np

import fditk
from fditk.report import new_figure, save_figure
from fditk_models import planar_2r


def _two_panels(path, t, series, title):
    """One panel per joint; ``series`` = [(array (n, 2), style, colour, label), ...]."""
    fig = new_figure(figsize=(9, 5.5))          # no pyplot: no backend, no window
    axes = fig.subplots(2, 1, sharex=True)
    for i, ax in enumerate(axes):
        for arr, style, color, label in series:
            ax.plot(t, arr[:, i], style, color=color, lw=2 if color else 1.2,
                    label=f"{label} (joint {i + 1})")
        ax.set_ylabel("[N m]")
        ax.legend(loc="upper left", fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    save_figure(fig, path)


def main(out="examples/out/lecture_2r", fast=False):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    duration = 21.0 if fast else 25.0
    dt = 2e-3 if fast else 1e-3
    robot = fditk.load_robot("planar_2r")
    gen = fditk.MomentumResidual(robot, gain=50.0)

    sim = planar_2r.lecture_fault_scenario("total", duration=duration, dt=dt)
    sim.save(out / "planar_2r_faults.csv")
    r = gen.run(sim.t, sim.q, sim.dq, sim.tau)

    _two_panels(out / "torques.png", sim.t,
                [(sim.tau, "-", None, "commanded tau"), (sim.tau_applied, "--", None, "actual tau")],
                "Faults on both actuators (total): joint 1 in [15, 20] s, joint 2 in [12, 18] s")
    _two_panels(out / "residuals.png", sim.t,
                [(sim.tau_fault, "-", "0.6", "actual - commanded torque"), (r, "-", None, "r")],
                "Residuals, K = diag(50, 50): they reconstruct the missing torques")
    sim2 = planar_2r.lecture_fault_scenario("total", duration=duration, dt=dt, faulty=(1,),
                                            torque_noise=[0.5, 0.0])
    r2 = gen.run(sim2.t, sim2.q, sim2.dq, sim2.tau)
    _two_panels(out / "decoupling.png", sim2.t, [(r2, "-", None, "r")],
                "Total fault on joint 2 in [12, 18] s, noise on channel 1: decoupling")

    det = fditk.detect_log(robot, out / "planar_2r_faults.csv", nominal_until=10.0)
    fig = new_figure(figsize=(9, 4.5))
    det.plot(list(fig.subplots(2, 1, sharex=True)))
    save_figure(fig, out / "detection.png")
    print(det.summary())

    on1 = (sim.t >= 15) & (sim.t < 20)
    print(f"wrote {out}/torques.png, residuals.png, decoupling.png, detection.png, "
          "planar_2r_faults.csv")
    print(f"joint 1 fault window: max |r1 - missing torque| after 0.1 s settling = "
          f"{np.abs(r[on1 & (sim.t > 15.1), 0] - sim.tau_fault[on1 & (sim.t > 15.1), 0]).max():.3f}"
          f" N m of {np.abs(sim.tau_fault[on1, 0]).max():.2f} N m")
    return {"t": sim.t, "r": r, "tau_fault": sim.tau_fault, "r_decoupling": r2,
            "detection": det}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(*args[:1], fast="--fast" in sys.argv)
