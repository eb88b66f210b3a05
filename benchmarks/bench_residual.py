"""Speed of the momentum residual on the 7-joint Panda (prints a table).

Goals (issue: foundation): whole-log generated C >= 1,000,000 samples/s on one
core and >= 15x a per-sample Pinocchio loop computing the same residual.

``python benchmarks/bench_residual.py [--samples N]``
"""
import argparse
import os
import time

import numpy as np

import fditk


def pinocchio_loop(robot, t, q, dq, tau, K, method="trapezoid"):
    """The same residual from Pinocchio's numeric algorithms, one sample at a time."""
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    n = len(t)
    r = np.zeros((n, robot.nv))
    s = beta_prev = None
    for k in range(n):
        M = pin.crba(m, d, q[k])
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, q[k], dq[k])
        g = pin.computeGeneralizedGravity(m, d, q[k])
        p = M @ dq[k]
        beta = g - C.T @ dq[k]
        if s is None:
            s = p.copy()
        else:
            dt = t[k] - t[k - 1]
            if method == "euler":
                s = s + dt * (tau[k - 1] - beta_prev + r[k - 1])
            else:
                s = (s + dt * (tau[k - 1] - 0.5 * (beta_prev + beta) + 0.5 * r[k - 1]
                               + 0.5 * K * p)) / (1 + 0.5 * dt * K)
        r[k] = K * (p - s)
        beta_prev = beta
    return r


def best_of(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(n=1_000_000):
    robot = fditk.load_robot("panda")
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, n))
    q, dq = robot.random_state(rng, n)
    tau = rng.normal(size=(n, robot.nv))
    K = 50.0
    t0 = time.perf_counter()
    gen = fditk.MomentumResidual(robot, K, backend="c")          # method="trapezoid" (default)
    t_build = time.perf_counter() - t0
    eul = fditk.MomentumResidual(robot, K, method="euler", backend="c")
    vm = fditk.MomentumResidual(robot, K, backend="casadi")
    t_c, r_c = best_of(lambda: gen.run(t, q, dq, tau))
    t_e, r_e = best_of(lambda: eul.run(t, q, dq, tau))
    n_vm = min(n, 50_000)
    t_vm, r_vm = best_of(lambda: vm.run(t[:n_vm], q[:n_vm], dq[:n_vm], tau[:n_vm]), 1)
    n_pin = min(n, 20_000)
    sl = slice(0, n_pin)
    t_pin, r_pin = best_of(lambda: pinocchio_loop(robot, t[sl], q[sl], dq[sl], tau[sl], K), 1)
    r_pin_e = pinocchio_loop(robot, t[sl], q[sl], dq[sl], tau[sl], K, "euler")
    n_on = min(n, 100_000)
    timings = {}
    for name, g in (("trapezoid", gen), ("euler", eul)):
        online = g.online()

        def loop():
            online.reset()
            for k in range(n_on):
                online.step(t[k], q[k], dq[k], tau[k])
        timings[name], _ = best_of(loop, 1)
    err = max(np.abs(r_c[:n_pin] - r_pin).max(), np.abs(r_c[:n_vm] - r_vm).max(),
              np.abs(r_e[:n_pin] - r_pin_e).max())

    rows = [
        ("generated C, whole log, trapezoid", n, t_c, n / t_c),
        ("generated C, whole log, euler", n, t_e, n / t_e),
        ("CasADi VM, whole log, trapezoid", n_vm, t_vm, n_vm / t_vm),
        ("Pinocchio per-sample loop, trapezoid", n_pin, t_pin, n_pin / t_pin),
        ("online step, trapezoid (C, buffer)", n_on, timings["trapezoid"],
         n_on / timings["trapezoid"]),
        ("online step, euler (C, buffer)", n_on, timings["euler"], n_on / timings["euler"]),
    ]
    print(f"momentum residual, robot panda (7 joints), K = {K} 1/s; cpu count {os.cpu_count()}")
    print(f"first build incl. code generation + gcc (or cache hit): {t_build:.2f} s")
    print(f"{'path':40s} {'samples':>9s} {'time [s]':>9s} {'samples/s':>12s}")
    for name, m, tt, rate in rows:
        print(f"{name:40s} {m:9d} {tt:9.3f} {rate:12,.0f}")
    ratio = (n / t_c) / (n_pin / t_pin)
    print(f"speed-up generated C / Pinocchio loop: {ratio:.1f}x   (goal >= 15x)")
    print(f"online step: {timings['trapezoid'] / n_on * 1e6:.2f} us per sample")
    print(f"max |r_C - r_reference| = {err:.2e} N m")
    print(f"goal >= 1,000,000 samples/s: {'met' if n / t_c >= 1e6 else 'NOT met'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=1_000_000)
    main(ap.parse_args().samples)
