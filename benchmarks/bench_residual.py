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


def pinocchio_loop(robot, t, q, dq, tau, K):
    import pinocchio as pin

    m = robot.model
    d = m.createData()
    n = len(t)
    r = np.zeros((n, robot.nv))
    s = None
    a_prev = None
    for k in range(n):
        M = pin.crba(m, d, q[k])
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(m, d, q[k], dq[k])
        g = pin.computeGeneralizedGravity(m, d, q[k])
        p = M @ dq[k]
        if s is None:
            s = p.copy()
        else:
            s = s + (t[k] - t[k - 1]) * (a_prev + r[k - 1])
        r[k] = K * (p - s)
        a_prev = tau[k] - g + C.T @ dq[k]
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
    gen = fditk.MomentumResidual(robot, K, backend="c")
    t_build = time.perf_counter() - t0
    vm = fditk.MomentumResidual(robot, K, backend="casadi")
    t_c, r_c = best_of(lambda: gen.run(t, q, dq, tau))
    n_vm = min(n, 50_000)
    t_vm, r_vm = best_of(lambda: vm.run(t[:n_vm], q[:n_vm], dq[:n_vm], tau[:n_vm]), 1)
    n_pin = min(n, 20_000)
    t_pin, r_pin = best_of(lambda: pinocchio_loop(robot, t[:n_pin], q[:n_pin], dq[:n_pin],
                                                   tau[:n_pin], K), 1)
    online = gen.online()
    n_on = min(n, 100_000)

    def loop():
        online.reset()
        for k in range(n_on):
            online.step(t[k], q[k], dq[k], tau[k])
    t_on, _ = best_of(loop, 1)
    err = max(np.abs(r_c[:n_pin] - r_pin).max(), np.abs(r_c[:n_vm] - r_vm).max())

    rows = [
        ("generated C, whole log (1 core)", n, t_c, n / t_c),
        ("CasADi VM, whole log", n_vm, t_vm, n_vm / t_vm),
        ("Pinocchio per-sample loop", n_pin, t_pin, n_pin / t_pin),
        ("online step (C via Function.buffer)", n_on, t_on, n_on / t_on),
    ]
    print(f"momentum residual, robot panda (7 joints), K = {K} 1/s; cpu count {os.cpu_count()}")
    print(f"first build incl. code generation + gcc (or cache hit): {t_build:.2f} s")
    print(f"{'path':40s} {'samples':>9s} {'time [s]':>9s} {'samples/s':>12s}")
    for name, m, tt, rate in rows:
        print(f"{name:40s} {m:9d} {tt:9.3f} {rate:12,.0f}")
    ratio = (n / t_c) / (n_pin / t_pin)
    print(f"speed-up generated C / Pinocchio loop: {ratio:.1f}x   (goal >= 15x)")
    print(f"online step: {t_on / n_on * 1e6:.2f} us per sample")
    print(f"max |r_C - r_reference| = {err:.2e} N m")
    print(f"goal >= 1,000,000 samples/s: {'met' if n / t_c >= 1e6 else 'NOT met'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--samples", type=int, default=1_000_000)
    main(ap.parse_args().samples)
