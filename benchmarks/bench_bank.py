"""Table I of the soft-trunk paper on the simulated soft plants, and the bank's speed.

Trains on 20 logs per mode (30 s, 100 Hz), tests 40 cases per fault mode (40 s, fault
from a random t_c in [10, 25] s), on two plants:

* ``plain``: the trunk with fast chamber filling (10 ms);
* ``lagged``: 0.5 s transport dead time and 0.4 s chamber lags (realistic pneumatics);
* ``arm3d``: the three-segment arm in 3D (:mod:`fditk_models.soft_arm3d`; segment 2 /
  segment 3 supply blocked, pump +50 %, marker displaced as the paper's faults 1-4).

Variants: ``fditk default`` (model class and FI window chosen on the training logs);
the paper's four-mode setup (no nominal folder) with the defaults; ``paper (eq. 6-7)``
(adaptive weights only, commands as they are); ``no merging`` (one local model per
mode); on the lagged plant also ``sensor hypotheses`` (no marker-fault training logs:
the marker fault must be isolated as ``offset(y_x,y_z)``).  Then the speed: learning
100 logs of 30 s, isolating a 40 s log, one online step.

``--no-search`` adds each model class at one fixed window (``T = 0.5`` s), with and
without the nominal folder: the measurements behind the defaults' searches (the Notes of
:class:`~fditk.bank.ObserverBank`).

``python benchmarks/bench_bank.py [--plant plain|lagged|arm3d|all] [--cases 40] [--train 20]
[--out DIR] [--quick] [--no-speed] [--no-search]``
"""
import argparse
import time
from pathlib import Path

import numpy as np

from fditk.bank import ObserverBank
from fditk.io import write_json
from fditk_models import soft_trunk as st
from fditk_models.table_one import fault_cases, format_table, run_table, training_logs


def run_plant(name, cases, train, out, quick=False, no_search=False):
    par = st.lagged_params() if name == "lagged" else None
    plant = "arm3d" if name == "arm3d" else "trunk"
    t0 = time.perf_counter()
    logs = training_logs(train, params=par, plant=plant)
    tests = fault_cases(cases, params=par, plant=plant)
    print(f"\n##### {name} plant: simulated {5 * train} training logs and {4 * cases} test "
          f"cases in {time.perf_counter() - t0:.1f} s")
    four = {m: v for m, v in logs.items() if m != "nominal"}
    variants = {"fditk default": ({}, logs, None),
                "paper's setup (four fault modes, no nominal folder), defaults":
                    ({}, four, None)}
    if not quick:
        variants.update({
            "paper (adaptive eq. 6-7, commands as they are, RBF)":
                ({"learning": "adaptive", "input_dynamics": "none", "model_class": "rbf",
                  "T": 0.5}, logs, None),
            "RBF form, other defaults": ({"model_class": "rbf"}, logs, None),
            "no merging (one local model per mode, RBF)":
                ({"merge_rule": "first", "model_class": "rbf"}, logs, None),
            "per-component FI signals and thresholds (the paper's)":
                ({"fi_signal": "component"}, logs, None)})
    if no_search:
        for cls in ("oe", "rbf"):
            for setup, lg_set in (("", logs), (", four fault modes", four)):
                variants[f"no search ({cls}, T = 0.5 s{setup})"] = (
                    {"model_class": cls, "T": 0.5}, lg_set, None)
    if name == "lagged" and not quick:
        no4 = {m: v for m, v in logs.items() if m != "sensor_displaced"}
        variants["sensor hypotheses (no marker-fault training logs, RBF)"] = (
            {"sensor_faults": "offset", "sensor_groups": [["x", "z"], ["x"], ["z"]],
             "model_class": "rbf"}, no4, {"sensor_displaced": "offset(y_x,y_z)"})
    results = {}
    bank0 = None
    for vname, (kw, lg_set, accept) in variants.items():
        t1 = time.perf_counter()
        bank = ObserverBank(**kw).fit(lg_set)
        tl = time.perf_counter() - t1
        t2 = time.perf_counter()
        table = run_table(bank, tests, accept)
        ti = (time.perf_counter() - t2) / (4 * cases)
        print()
        print(format_table(table, f"== {name}: {vname}: learned in {tl:.1f} s, "
                                  f"{1e3 * ti:.0f} ms per 40 s log =="))
        dyn = bank.input_dynamics_
        print(f"   model class {bank.model_class_}, FI window T = {bank.T_:g} s; input delays "
              f"{np.round(dyn.delay, 3)} s, lags {np.round(dyn.lag, 3)} s; "
              f"learning {sorted(set(bank.learning_.values()))}"
              + ("; adaptive drift " + ", ".join(f"{m} {d:.2f}" for m, d in
                                                  bank.adaptive_drift_.items())
                 if bank.adaptive_drift_ else ""))
        tun = bank.tuning_ or {}
        if "chosen" in tun:
            print(f"   self-tuning ({tun['seconds']:.1f} s, {len(tun['candidates'])} candidates): "
                  f"threshold rule {bank.threshold_rule_}, margin {bank.threshold_margin_:g}"
                  + (f", observer gain {bank.gain_:g} 1/s" if bank.model_class_ == "rbf"
                     else "") + "; defaults kept on ties: "
                  + (", ".join(d["parameter"] for d in tun["defaults_kept"]
                               if d["tied_with"]) or "none"))
        sep = bank.separability_
        print(f"   separability on held-out training logs: worst mode {100 * sep['correct']:.0f} %"
              f" of its samples, smallest margin {sep['min_margin']:.3g}x; "
              f"{len(sep['warnings'])} warning(s)")
        results[vname] = {"table": table, "learn_s": tl, "isolate_s": ti,
                          "learning": bank.learning_, "input_delay": dyn.delay.tolist(),
                          "input_lag": dyn.lag.tolist()}
        if bank0 is None:
            bank0 = bank
    if out:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / f"table_one_{name}.json", results)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        second = list(tests)[1]
        lg, tc = tests[second][0]
        res = bank0.isolate(lg)
        fig, axes = plt.subplots(len(res.modes), 1, figsize=(8, 8), sharex=True)
        res.plot(axes, t_fault=tc, true_mode=second)
        fig.savefig(out / f"fig5_{name}.png", dpi=110, bbox_inches="tight")
        print(f"written {out / f'table_one_{name}.json'} and {out / f'fig5_{name}.png'}")
    return logs, tests, bank0


def speed(logs, tests, bank0):
    big = {m: v * max(1, 100 // sum(len(x) for x in logs.values())) for m, v in logs.items()}
    n = sum(len(v) for v in big.values())
    print()
    print(f"{'speed':<50} {'time [s]':>9}")
    for how in ("batch", "adaptive", "auto"):
        t1 = time.perf_counter()
        ObserverBank(learning=how, input_dynamics="none").fit(big)
        print(f"learn {n} logs of 30 s at 100 Hz ({how})".ljust(50)
              + f" {time.perf_counter() - t1:9.2f}")
    t1 = time.perf_counter()
    ObserverBank(learning="batch").fit(big)
    print(f"{'  the same, batch, with input dynamics estimated':<50} "
          f"{time.perf_counter() - t1:9.2f}")
    lg = tests["tube2_blocked"][0][0]
    t1 = time.perf_counter()
    for _ in range(5):
        bank0.isolate(lg)
    print(f"{'isolate one 40 s log (5 modes)':<50} {(time.perf_counter() - t1) / 5:9.3f}")
    online = bank0.online()
    t1 = time.perf_counter()
    for k in range(len(lg.t)):
        online.step(lg.t[k], lg.y[k], lg.u[k])
    print(f"{'online step (generated C), per sample':<50} "
          f"{(time.perf_counter() - t1) / len(lg.t):9.6f}")


def main(cases=40, train=20, out=None, plant="all", quick=False, no_speed=False,
         no_search=False):
    plants = ["plain", "lagged", "arm3d"] if plant == "all" else [plant]
    first = None
    for name in plants:
        r = run_plant(name, cases, train, out, quick, no_search)
        first = first or r
    if not no_speed:
        speed(*first)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--train", type=int, default=20)
    ap.add_argument("--plant", choices=["plain", "lagged", "arm3d", "all"], default="all")
    ap.add_argument("--out", default=None)
    ap.add_argument("--quick", action="store_true",
                    help="only the defaults and the paper's four-mode setup")
    ap.add_argument("--no-speed", action="store_true", help="skip the speed table")
    ap.add_argument("--no-search", action="store_true",
                    help="also each model class at one fixed window (T = 0.5 s), no search: "
                    "why the defaults search (ObserverBank Notes)")
    a = ap.parse_args()
    main(a.cases, a.train, a.out, a.plant, a.quick, a.no_speed, a.no_search)
