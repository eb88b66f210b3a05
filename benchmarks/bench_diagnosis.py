"""Diagnosis: effects found against the truth, RMS before/after, and time per case.

Simulated cases are independent plants (``tests/plants/computed_torque.py``: Pinocchio
``aba`` + RK4 under computed-torque tracking, noisy q/dq) of the UR5 with one failure
class each; real cases are the shared Panda (Gaz et al. 2019) and DFKI pendubot logs when
``../shared`` is present.  "RSS" is the root of the summed squares of the per-joint
residual RMS; for the pendubot it is on the held-out run 05.  "above bandwidth": the
share of the residual's RMS above the observer's bandwidth when the diagnosis notes it
(noise or vibration no effect explains; a lower gain shows the model error more clearly).

``python benchmarks/bench_diagnosis.py``  (``--quick``: the simulated cases only)
"""
import sys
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
    return (name, truth, _fmt(res), before, after, dt, len(res.outside_domain), share)


def main():
    quick = "--quick" in sys.argv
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
    for name, truth, found, b, a, dt, nf, bw in rows:
        print(f"{name:46s} | {b:10.4f} | {a:9.4f} | {dt:8.1f} | {nf:8d} | {bw:>15s} | "
              f"{truth} | {found}")


if __name__ == "__main__":
    main()
