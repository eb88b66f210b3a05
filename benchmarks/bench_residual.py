"""Speed of the momentum residual on the 7-joint Panda, all paths in one run (prints a table).

Rows, on the same random samples: ``MomentumResidual.run`` on one thread and on all
cores; the same generated batch ``fditk_residual_run`` called from C
(``bench_residual_c.c``: the Python API's overhead is the ratio); the per-sample C step
loop (``fditk_residual_batch``, the batch path before the block code); the online step
from Python (C step through the extension, and the CasADi buffer path it replaced);
Pinocchio's Python API per sample; and, where g++ and the Pinocchio and Eigen headers
are found, Pinocchio in C++ per sample (``bench_residual_pinocchio.cpp``, -O3
-march=native): a fused O(n) loop (kinematics, joint axes, one backward pass for p and
beta) and the API loop (crba + computeCoriolisMatrix + computeGeneralizedGravity).

Rates are best of ``--repeat`` wall-clock runs; the single-thread rows also give the
process CPU time, which a loaded machine does not inflate.  Ratios are of rates measured
in this one run.

``python benchmarks/bench_residual.py [--samples N] [--repeat R]``
"""
import argparse
import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path
from unittest import mock

import numpy as np

import fditk
from fditk.codegen.build import cache_dir

HERE = Path(__file__).resolve().parent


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
    """(best wall time, CPU time of that run, result)."""
    best = (np.inf, np.inf, None)
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if wall < best[0]:
            best = (wall, cpu, out)
    return best


def _compile(cmd_of, source: Path, suffix: str):
    """Build a benchmark program once into the cache; None (with the reason) if it fails."""
    key = hashlib.sha256(source.read_bytes() + " ".join(cmd_of("X", )).encode()).hexdigest()
    exe = cache_dir() / "bench" / f"{source.stem}-{key[:16]}{suffix}"
    if exe.is_file():
        return exe, ""
    exe.parent.mkdir(parents=True, exist_ok=True)
    tmp = exe.with_name(exe.name + ".tmp")
    proc = subprocess.run(cmd_of(str(tmp)), capture_output=True, text=True)
    if proc.returncode != 0:
        return None, proc.stderr.strip().splitlines()[-1:] or ["compile failed"]
    os.replace(tmp, exe)
    return exe, ""


def pinocchio_cpp():
    """The C++ Pinocchio loop executable, or (None, why)."""
    gxx = shutil.which("g++")
    import pinocchio

    prefix = Path(pinocchio.__file__).resolve()
    inc = next((p / "include" for p in prefix.parents
                if (p / "include" / "pinocchio" / "multibody.hpp").is_file()), None)
    eigen = next((Path(p) for p in ("/usr/include/eigen3", "/usr/local/include/eigen3")
                  if Path(p, "Eigen").is_dir()), None)
    if eigen is None and inc is not None and (inc / "eigen3" / "Eigen").is_dir():
        eigen = inc / "eigen3"
    if not gxx or inc is None or eigen is None:
        return None, ("needs g++, the Pinocchio headers and Eigen's (e.g. apt-get install "
                      "libeigen3-dev)")
    lib = inc.parent / "lib"
    src = HERE / "bench_residual_pinocchio.cpp"

    def cmd(out):
        return [gxx, "-O3", "-march=native", "-DNDEBUG", "-std=c++17",
                "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
                "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
                f"-I{inc}", f"-I{eigen}", "-o", out, str(src), f"-L{lib}",
                "-lboost_serialization", f"-Wl,-rpath,{lib}"]
    exe, why = _compile(cmd, src, "")
    return exe, why


def c_caller():
    cc = shutil.which("gcc") or shutil.which("cc")
    src = HERE / "bench_residual_c.c"
    if not cc:
        return None, "needs gcc"
    return _compile(lambda out: [cc, "-O2", "-o", out, str(src), "-ldl"], src, "")


def write_data(path, t, q, dq, tau):
    n, nv = q.shape
    with open(path, "wb") as fh:
        fh.write(np.array([n, nv], dtype=np.int64).tobytes())
        for a in (t, q, dq, tau):
            fh.write(np.ascontiguousarray(a, dtype=float).tobytes())


def main(n=1_000_000, repeat=5):
    robot = fditk.load_robot("panda")
    nv = robot.nv
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, n))
    q, dq = robot.random_state(rng, n)
    tau = rng.normal(size=(n, nv))
    K = 50.0
    t0 = time.perf_counter()
    one = fditk.MomentumResidual(robot, K, backend="c", threads=1)    # trapezoid (default)
    t_build = time.perf_counter() - t0
    allc = fditk.MomentumResidual(robot, K, backend="c")
    threads = allc._lib.fditk_residual_threads()
    rows, notes = [], []

    def row(name, m, wall, cpu=None):
        rows.append((name, m, wall, cpu))
        return m / wall

    w1, c1, r1 = best_of(lambda: one.run(t, q, dq, tau), repeat)
    rate_1 = row("fditk run, 1 thread", n, w1, c1)
    wa, _, ra = best_of(lambda: allc.run(t, q, dq, tau), repeat)
    rate_all = row(f"fditk run, all cores ({threads} threads)", n, wa)
    dp = ctypes.POINTER(ctypes.c_double)
    r_loop = np.empty((n, nv))

    def step_loop():
        ptr = (lambda a: a.ctypes.data_as(dp))
        return one._lib.fditk_residual_batch(ptr(t), ptr(q), ptr(dq), ptr(tau), n, ptr(one.K),
                                             1, None, ptr(r_loop))
    wl, cl, _ = best_of(step_loop, repeat)
    rate_loop = row("C step loop (per sample, former batch)", n, wl, cl)

    with tempfile.TemporaryDirectory(prefix="fditk-bench-") as tmp:
        data = Path(tmp) / "data.bin"
        write_data(data, t, q, dq, tau)
        exe, why = c_caller()
        rate_c = cpu_c = rate_api = cpu_api = None
        if exe:
            out = subprocess.run([str(exe), str(one.library), str(data), str(K), "1",
                                  str(repeat)], capture_output=True, text=True)
            if out.returncode == 0:
                wall, cpu = map(float, out.stdout.split())
                rate_c = row("generated batch called from C, 1 thread", n, wall, cpu)
                cpu_c = n / cpu
            else:
                notes.append(f"C caller failed: {out.stderr.strip()}")
        else:
            notes.append(f"C caller not built: {why}")
        n_cpp = min(n, 200_000)
        exe, why = pinocchio_cpp()
        rate_cpp = cpu_cpp = err_cpp = None
        if exe:
            mbin = Path(tmp) / "model.bin"
            robot.model.saveToBinary(str(mbin))
            data2 = Path(tmp) / "data2.bin"
            write_data(data2, t[:n_cpp], q[:n_cpp], dq[:n_cpp], tau[:n_cpp])
            rbin = Path(tmp) / "r.bin"
            for mode, label in (("fused", "Pinocchio C++ fused O(n) loop, 1 thread"),
                                ("api", "Pinocchio C++ API loop (crba+Coriolis), 1 thread")):
                out = subprocess.run([str(exe), str(mbin), str(data2), str(rbin), str(K),
                                      str(repeat), mode], capture_output=True, text=True)
                if out.returncode != 0:
                    notes.append(f"Pinocchio C++ {mode} loop failed (code {out.returncode}): "
                                 f"{out.stderr.strip()[-300:]}")
                    continue
                wall, cpu = map(float, out.stdout.split())
                rate = row(label, n_cpp, wall, cpu)
                r_cpp = np.fromfile(rbin).reshape(n_cpp, nv)
                err = float(np.abs(r_cpp - r1[:n_cpp]).max())
                err_cpp = err if err_cpp is None else max(err_cpp, err)
                if mode == "fused":
                    rate_cpp, cpu_cpp = rate, n_cpp / cpu
                else:
                    rate_api, cpu_api = rate, n_cpp / cpu
        else:
            notes.append(f"Pinocchio C++ loops not built: {why}")

    n_pin = min(n, 20_000)
    sl = slice(0, n_pin)
    wp, cp, r_pin = best_of(lambda: pinocchio_loop(robot, t[sl], q[sl], dq[sl], tau[sl], K), 1)
    rate_pin = row("Pinocchio Python API loop", n_pin, wp, cp)

    n_on = min(n, 200_000)
    qs, dqs, taus, ts = list(q[:n_on]), list(dq[:n_on]), list(tau[:n_on]), t[:n_on].tolist()

    def online_loop(online):
        def go():
            online.reset()
            step = online.step
            for k in range(n_on):
                step(ts[k], qs[k], dqs[k], taus[k])
        return go
    fast = one.online()
    wo, co, _ = best_of(online_loop(fast), repeat)
    row("online step from Python (C, extension)", n_on, wo, co)
    with mock.patch.object(type(fast), "_init_c", side_effect=OSError("benchmark")):
        buffered = one.online()
    wb, cb, _ = best_of(online_loop(buffered), 1)
    row("online step from Python (CasADi buffer, former)", n_on, wb, cb)

    err = max(float(np.abs(r1[:n_pin] - r_pin).max()), float(np.abs(ra - r1).max()),
              float(np.abs(r_loop - r1).max()))
    so = one.library.read_bytes()
    build = ", ".join(x for x, y in (("threads", b"pthread_create"), ("libmvec", b"_ZGV"))
                      if y in so) or "portable"
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"momentum residual, robot panda ({nv} joints), K = {K} 1/s, trapezoid, "
          f"{n:,} random samples")
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.1f} / {load[1]:.1f} / "
          f"{load[2]:.1f} (1/5/15 min) at the end; python {sys.version.split()[0]} "
          f"({sysconfig.get_platform()})")
    print(f"library {one.library.name} (build or cache hit {t_build:.2f} s); "
          f"built with: {build}")
    print(f"{'path':50s} {'samples':>9s} {'wall [s]':>9s} {'samples/s':>12s} "
          f"{'CPU-time /s':>12s}")
    for name, m, wall, cpu in rows:
        cpu_rate = f"{m / cpu:12,.0f}" if cpu else f"{'':12s}"
        print(f"{name:50s} {m:9d} {wall:9.3f} {m / wall:12,.0f} {cpu_rate}")
    cpu_1, cpu_loop, cpu_pin = n / c1, n / cl, n_pin / cp
    print("ratios of this run (wall clock; CPU time, which other processes on the machine "
          "inflate less):")
    print(f"{'':44s} {'wall':>7s} {'CPU':>7s}")

    def ratio(name, wall, cpu=None, note=""):
        cpu = f"{cpu:7.2f}" if cpu is not None else f"{'':7s}"
        print(f"  {name:42s} {wall:7.2f} {cpu}  {note}")
    if rate_c:
        ratio("C batch / Python run, 1 thread", rate_c / rate_1, cpu_c / cpu_1,
              "(goal <= 1.2: the Python API's overhead)")
    ratio("fditk run 1 thread / C step loop", rate_1 / rate_loop, cpu_1 / cpu_loop,
          "(blocks of samples vs one at a time)")
    ratio("fditk all cores / 1 thread", rate_all / rate_1)
    if rate_cpp:
        ratio("fditk 1 thread / Pinocchio C++ fused loop", rate_1 / rate_cpp, cpu_1 / cpu_cpp,
              "(goal >= 6)")
        ratio("fditk all cores / Pinocchio C++ fused loop", rate_all / rate_cpp, None,
              "(goal >= 10)")
    if rate_api:
        ratio("fditk 1 thread / Pinocchio C++ API loop", rate_1 / rate_api, cpu_1 / cpu_api)
    ratio("fditk 1 thread / Pinocchio Python loop", rate_1 / rate_pin, cpu_1 / cpu_pin)
    print(f"online step: {wo / n_on * 1e6:.2f} us per call wall, {co / n_on * 1e6:.2f} us CPU "
          f"(goal <= 1 us; the CasADi buffer path: {wb / n_on * 1e6:.2f} us wall, "
          f"{cb / n_on * 1e6:.2f} us CPU)")
    print(f"max |r - r_reference| = {err:.2e} N m (Pinocchio Python loop, all cores, C step "
          f"loop; max |r| = {float(np.abs(r1).max()):.0f} N m)"
          + (f"; vs Pinocchio C++ loops {err_cpp:.2e}" if err_cpp is not None else ""))
    for note in notes:
        print("note:", note)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    main(args.samples, args.repeat)
