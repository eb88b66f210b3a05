"""Diagnosis: effects found against the truth, RMS before/after, and time per case.

Simulated cases are independent plants (``tests/plants/computed_torque.py``: Pinocchio
``aba`` + RK4 under computed-torque tracking, noisy q/dq) of the UR5 with one failure
class each; real cases are the shared Panda (Gaz et al. 2019) and DFKI pendubot logs when
``../shared`` is present.  "RSS" is the root of the summed squares of the per-joint
residual RMS; for the pendubot it is on the held-out run 05.  "above bandwidth": the
share of the residual's RMS above the observer's bandwidth when the diagnosis notes it
(noise or vibration no effect explains; a lower gain shows the model error more clearly).

Then the targets (issue 29), each case in its own process pinned to one core (BLAS and
the residual's threads at 1), on inverse-dynamics logs of the UR5 at 1 kHz (Pinocchio's
``rnea`` of the nominal model plus Coulomb and viscous friction on the elbow, noisy q/dq;
no integration, so a 1 M-sample log is made in seconds): a 20 s log with the defaults
without and with link inertias, and logs of 20k, 200k and 1 M samples (time per sample,
peak RSS).  "cold": the first diagnosis in the process (imports, C libraries built into a
fresh cache); "warm": the same log again.  Below it, the profile: wall and CPU seconds of
each phase of the warm run (:mod:`fditk.diagnosis.timing`).

``python benchmarks/bench_diagnosis.py``  (``--quick``: the simulated cases and the 20 s
targets only; ``--targets``: the targets only)
"""
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import fditk  # noqa: E402
from fditk.diagnosis import diagnose_logs, save_model_of  # noqa: E402
from fditk.io import read_robot_log  # noqa: E402
from fditk.model.modelfile import load_model  # noqa: E402
from plants.computed_torque import ct_log  # noqa: E402

SHARED = ROOT.parent / "shared" / "data"
if not SHARED.is_dir():
    SHARED = Path("/work/shared/data")


def _cyl(m, r, h):
    ixx = m * (3 * r**2 + h**2) / 12
    return np.diag([ixx, ixx, m * r**2 / 2])


def _fmt(res):
    out = []
    for f in res.effects:
        pars = ", ".join(
            f"{k}=[{', '.join(f'{x:.3g}' for x in v)}]" if isinstance(v, list) else f"{k}={v:.3g}"
            for k, v in f.effect.reported_parameters().items()
            if not (f.effect.name == "link_inertia" and k != "mass"))
        out.append(f"{f.effect.label}({pars})")
    return "; ".join(out) or "-"


def _rss(rms):
    return float(np.linalg.norm(list(rms.values()) if isinstance(rms, dict) else rms))


def run(name, truth, fn):
    t0 = time.perf_counter()
    res, before, after = fn()
    dt = time.perf_counter() - t0
    bw = [n for n in res.notes if "above its bandwidth" in n]
    share = bw[0].split("joints, ")[1].split(" %")[0] + " %" if bw else "-"
    return (name, truth, _fmt(res), before, after, dt, len(res.outside_domain), share,
            res.timings)


def id_log(robot, n, rate=1000.0, seed=0, fc=1.5, fv=2.0, v_transition=0.01):
    """A log of ``n`` samples of ``robot`` on a multi-sine, its torque Pinocchio's ``rnea``
    of the nominal model plus ``fc tanh(dq / v_transition) + fv dq`` on the elbow (the
    third joint), noisy q and dq."""
    import pinocchio as pin

    from fditk.io import RobotLog

    m = robot.model
    d = m.createData()
    rng = np.random.default_rng(seed)
    nv = robot.nv
    lo = np.maximum(m.lowerPositionLimit, -3.0)
    hi = np.minimum(m.upperPositionLimit, 3.0)
    q0, amp = 0.5 * (lo + hi), 0.7 * np.minimum(0.5 * (hi - lo), 1.2) / 3.0
    w = 2 * np.pi * rng.uniform(0.15, 0.5, (3, nv))
    ph = rng.uniform(0, 2 * np.pi, (3, nv))
    t = np.arange(n) / rate
    tau = np.empty((n, nv))
    Q, DQ = np.empty((n, nv)), np.empty((n, nv))
    for a in range(0, n, 65536):
        tt = t[a:a + 65536, None, None]
        s, c = np.sin(w * tt + ph), np.cos(w * tt + ph)
        Q[a:a + 65536] = q0 + amp * s.sum(1)
        DQ[a:a + 65536] = amp * (w * c).sum(1)
        ddq = -amp * (w**2 * s).sum(1)
        for k in range(len(tt)):
            tau[a + k] = pin.rnea(m, d, Q[a + k], DQ[a + k], ddq[k])
    tau[:, 2] += fc * np.tanh(DQ[:, 2] / v_transition) + fv * DQ[:, 2]
    Q += 2e-5 * rng.standard_normal(Q.shape)
    DQ += 2e-3 * rng.standard_normal(DQ.shape)
    return RobotLog(t, Q, DQ, tau, robot.joint_names)


def _peak_rss_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2


def case(n, links, repeat):
    """Child process: diagnose an ``n``-sample log ``repeat`` times on one core; print JSON."""
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    warnings.simplefilter("ignore")
    ur5 = fditk.load_robot("ur5")
    lg = id_log(ur5, n)
    base_rss = _peak_rss_gb()
    runs = []
    for _ in range(repeat):
        w0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_SELF)
        res = diagnose_logs(ur5, lg, links=links)
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        runs.append({"wall": time.perf_counter() - w0, "user": r1.ru_utime - r0.ru_utime,
                     "sys": r1.ru_stime - r0.ru_stime, "timings": res.timings})
    print(json.dumps({"n": n, "links": links, "runs": runs, "effects": _fmt(res),
                      "log_rss_gb": base_rss, "peak_rss_gb": _peak_rss_gb()}))


def targets(sizes):
    """Run each target case in a fresh process with a fresh library cache."""
    rows = []
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", PYTHONPATH=str(ROOT) + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    for n, links, repeat in sizes:
        with tempfile.TemporaryDirectory() as cache:
            env["FDITK_CACHE_DIR"] = cache
            out = subprocess.run([sys.executable, __file__, "--case", str(n), str(int(links)),
                                  str(repeat)], env=env, capture_output=True, text=True)
        if out.returncode:
            print(f"case n={n} links={links} failed:\n{out.stderr[-2000:]}")
            continue
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"\n{'target case (UR5, 1 kHz, one core)':40s} | {'cold wall':>9s} | "
          f"{'warm wall':>9s} | {'warm CPU':>8s} | {'us/sample':>9s} | {'peak RSS':>8s} | "
          "target | effects found")
    goals = {(20000, False): "wall <= 1 s", (20000, True): "wall <= 5 s",
             (1000000, False): "<= 60 s, <= 3 GB"}
    for r in rows:
        cold, warm = r["runs"][0], r["runs"][-1]
        cpu = warm["user"] + warm["sys"]
        name = f"{r['n'] / 1000:g} s log{', --links' if r['links'] else ''}"
        print(f"{name:40s} | {cold['wall']:9.2f} | {warm['wall']:9.2f} | {cpu:8.2f} | "
              f"{1e6 * warm['wall'] / r['n']:9.1f} | {r['peak_rss_gb']:6.2f} GB | "
              f"{goals.get((r['n'], r['links']), '-'):>6s} | {r['effects']}")
    small = [r for r in rows if r["n"] == 20000 and not r["links"]]
    big = [r for r in rows if r["n"] == 1000000]
    if small and big:
        ratio = (big[0]["runs"][-1]["wall"] / 1e6) / (small[0]["runs"][-1]["wall"] / 2e4)
        print(f"time per sample at 1 M / at 20k: {ratio:.2f} (target <= 1.5)")
    print("\nprofile of the warm runs, wall / CPU seconds per phase:")
    phases = list(dict.fromkeys(p for r in rows for p in r["runs"][-1]["timings"]))
    print(f"{'phase':16s} | " + " | ".join(
        f"{r['n'] / 1000:g}k{'+links' if r['links'] else ''}".rjust(13) for r in rows))
    for p in phases:
        cells = []
        for r in rows:
            t = r["runs"][-1]["timings"].get(p, {"wall_s": 0.0, "cpu_s": 0.0})
            cells.append(f"{t['wall_s']:6.2f}/{t['cpu_s']:6.2f}")
        print(f"{p:16s} | " + " | ".join(cells))


def main():
    if "--case" in sys.argv:
        i = sys.argv.index("--case")
        return case(int(sys.argv[i + 1]), bool(int(sys.argv[i + 2])), int(sys.argv[i + 3]))
    quick = "--quick" in sys.argv
    sizes = [(20000, False, 2), (20000, True, 2)]
    if not quick:
        sizes += [(200000, False, 1), (1000000, False, 1)]
    if "--targets" in sys.argv:
        return targets(sizes)
    warnings.simplefilter("ignore")
    ur5 = fditk.load_robot("ur5")
    j = ur5.joint_names
    rows = []

    def sim(**kw):
        def fn():
            res = diagnose_logs(ur5, ct_log(ur5, **kw))
            return res, _rss(res.rms_before), _rss(res.rms_after)
        return fn

    rows.append(run("UR5 Coulomb + viscous on elbow", f"fc@{j[2]}=1.5, fv=2",
                    sim(friction={j[2]: (1.5, 2.0)}, seed=1)))
    rows.append(run("UR5 payload 3 kg, com 6 cm on flange axis", "mass=3, com=[0, 0, 0.06]",
                    sim(payload=(3.0, [0, 0, 0.06], _cyl(3.0, 0.05, 0.12)), seed=2)))
    rows.append(run("UR5 actuator gain fault", f"gain@{j[1]}=0.8",
                    sim(gains={j[1]: 0.8}, seed=3)))
    rows.append(run("UR5 broken actuator (2 %)", f"gain@{j[4]}=0.02 -> a finding",
                    sim(gains={j[4]: 0.02}, seed=4, duration=6.0)))

    def story():
        fr = {j[1]: (0.0, 3.0), j[3]: (0.0, 1.0)}
        base = diagnose_logs(ur5, ct_log(ur5, friction=fr, seed=5))
        tmp = Path(__file__).resolve().parent / "_bench_base.toml"
        try:
            robot = load_model(save_model_of(base, tmp, force=True))
        finally:
            tmp.unlink(missing_ok=True)
        res = diagnose_logs(robot, ct_log(ur5, friction=fr, seed=5,
                                          payload=(2.0, [0, 0.02, 0.08], _cyl(2.0, .04, .1))))
        return res, _rss(res.rms_before), _rss(res.rms_after)

    rows.append(run("UR5 base model, then payload (--model)",
                    f"fv@{j[1]}=3, fv@{j[3]}=1; then mass=2, com=[0, 0.02, 0.08]", story))
    panda_log = SHARED / "panda_gaz2019" / "panda_exciting_traj1.csv"
    if not quick and panda_log.is_file():
        panda = fditk.load_robot("panda")
        lg = read_robot_log(panda_log, panda.joint_names)
        for gain in (10.0, 50.0):
            def fn(gain=gain):
                res = diagnose_logs(panda, lg, gain=gain, links=True)
                return res, _rss(res.rms_before), _rss(res.rms_after)
            rows.append(run(f"real Panda, --links, gain {gain:g}", "Gaz: fc ~ phi1/2", fn))
    pb = SHARED / "dfki_pendubot"
    if not quick and pb.is_dir():
        robot = fditk.load_robot(str(pb / "pendubot.urdf"))
        logs = [read_robot_log(pb / f"pendubot_perturbed_0{i}.csv", robot.joint_names)
                for i in range(1, 5)]
        v = read_robot_log(pb / "pendubot_perturbed_05.csv", robot.joint_names)
        for gain in (5.0, 50.0):
            def fn(gain=gain):
                res = diagnose_logs(robot, logs, gain=gain, validate=v, links=True)
                return res, _rss(res.validation["nominal"]), _rss(res.validation["improved"])
            rows.append(run(f"pendubot 01-04 -> 05, --links, gain {gain:g}", "-", fn))
    print(f"{'case':46s} | {'RSS before':>10s} | {'RSS after':>9s} | {'time [s]':>8s} | "
          "findings | above bandwidth | truth | effects found")
    for name, truth, found, b, a, dt, nf, bw, _ in rows:
        print(f"{name:46s} | {b:10.4f} | {a:9.4f} | {dt:8.1f} | {nf:8d} | {bw:>15s} | "
              f"{truth} | {found}")
    print("\nprofile, wall / CPU seconds per phase (the last diagnosis of each case):")
    for name, *_, tim in rows:
        print(f"{name:46s} | " + ", ".join(f"{p} {v['wall_s']:.2f}/{v['cpu_s']:.2f}"
                                           for p, v in tim.items()))
    targets(sizes)


if __name__ == "__main__":
    main()
