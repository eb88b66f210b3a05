"""What changed at the event: a UR5 picks up a 2.5 kg payload mid-run; detection says when,
identification says what, and how much.

The plant is Pinocchio's ``aba`` (RK4, 1 kHz) under computed-torque tracking with the nominal
model, the payload added to the last body at ``T_ON``; the log is written as CSV and
``fditk detect LOG --robot ur5 --nominal-until 8 --identify`` run on it.

``python examples/fault_identification.py [OUT] [--fast]`` (``--fast``: a 12 s log).
"""
import subprocess
import sys
from pathlib import Path

import numpy as np

import fditk

T_ON = 10.4                       # s: the payload is picked up
MASS, COM = 2.5, [0.0, 0.0, 0.06]  # kg, m in the last link's frame


def simulate(robot, duration, rate=1000.0, seed=1):
    """``(t, q, dq, tau)``: the UR5 tracking a multi-sine, the payload on from ``T_ON``."""
    import pinocchio as pin

    nom = robot.model
    plant = pin.Model(nom)
    j = plant.njoints - 1
    plant.inertias[j] = plant.inertias[j] + pin.Inertia(MASS, np.array(COM), 1e-3 * np.eye(3))
    dn, dp = nom.createData(), plant.createData()
    rng = np.random.default_rng(seed)
    nv, dt, n = robot.nv, 1.0 / rate, int(duration * rate)
    lo, hi = np.maximum(nom.lowerPositionLimit, -3), np.minimum(nom.upperPositionLimit, 3)
    q0, amp = 0.5 * (lo + hi), 0.23 * np.minimum(0.5 * (hi - lo), 1.2)
    w, ph = 2 * np.pi * rng.uniform(0.15, 0.5, (3, nv)), rng.uniform(0, 6.3, (3, nv))
    q, dq = q0 + amp * np.sin(ph).sum(0), amp * (w * np.cos(ph)).sum(0)
    out = np.empty((n, 1 + 3 * nv))
    for k in range(n):
        t = k * dt
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        qr, dqr, ddqr = q0 + amp * s.sum(0), amp * (w * c).sum(0), -amp * (w**2 * s).sum(0)
        tau = pin.rnea(nom, dn, q, dq, ddqr + 400 * (qr - q) + 40 * (dqr - dq))
        out[k] = np.r_[t, q, dq, tau]
        md = (plant, dp) if t >= T_ON else (nom, dn)

        def f(x, v, md=md, tau=tau):
            return v, pin.aba(*md, x, v, tau)

        for _ in range(2):                                     # RK4, two sub-steps
            h = dt / 2
            k1 = f(q, dq)
            k2 = f(q + h / 2 * k1[0], dq + h / 2 * k1[1])
            k3 = f(q + h / 2 * k2[0], dq + h / 2 * k2[1])
            k4 = f(q + h * k3[0], dq + h * k3[1])
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            dq = dq + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    out[:, 1:1 + nv] += 2e-5 * rng.standard_normal((n, nv))           # encoder noise
    out[:, 1 + nv:1 + 2 * nv] += 2e-3 * rng.standard_normal((n, nv))  # velocity noise
    return out


def main(argv):
    fast = "--fast" in argv
    args = [a for a in argv if a != "--fast"]
    out = Path(args[0] if args else "out/fault_identification")
    out.mkdir(parents=True, exist_ok=True)
    robot = fditk.load_robot("ur5")
    data = simulate(robot, 12.0 if fast else 20.0)
    names = ["t"] + [f"{p}_{j}" for p in ("q", "dq", "tau") for j in robot.joint_names]
    log = fditk.write_csv(out / "ur5_pick.csv", dict(zip(names, data.T)))
    print(f"simulated: {MASS} kg picked up at {T_ON} s, com {COM} m")
    cmd = [sys.executable, "-m", "fditk.cli", "detect", str(log), "--robot", "ur5",
           "--nominal-until", "8", "--identify", "--json", str(out / "events.json"),
           "--force"]
    return subprocess.run(cmd).returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
