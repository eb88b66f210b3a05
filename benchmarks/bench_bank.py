"""Table I of the soft-trunk paper on the simulated trunk, and the bank's speed.

Trains on 20 logs per mode (30 s, 100 Hz), tests 40 cases per fault mode, for:

* ``fditk default``: learning="auto" (adaptive, batch least squares where the
  weights do not settle) + eq. (11) merging;
* ``paper (adaptive, eq. 6-7)``: the adaptive identifier's time averages only;
* ``no merging``: one local model per mode (the authors' earlier observer);

and times learning 100 logs of 30 s and isolating one 40 s log.

``python benchmarks/bench_bank.py [--cases 40] [--train 20] [--out DIR]``
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from fditk.bank import ObserverBank
from fditk.table_one import fault_cases, format_table, run_table, training_logs


def main(cases=40, train=20, out=None):
    t0 = time.perf_counter()
    logs = training_logs(train)
    tests = fault_cases(cases)
    print(f"simulated {5 * train} training logs and {4 * cases} test cases in "
          f"{time.perf_counter() - t0:.1f} s")
    variants = {"fditk default": {},
                "paper (adaptive, eq. 6-7)": {"learning": "adaptive"},
                "no merging (one local model per mode)": {"merge_rule": "first"}}
    results = {}
    bank0 = None
    for name, kw in variants.items():
        t1 = time.perf_counter()
        bank = ObserverBank(**kw).fit(logs)
        tl = time.perf_counter() - t1
        t2 = time.perf_counter()
        table = run_table(bank, tests)
        ti = (time.perf_counter() - t2) / (4 * cases)
        print()
        print(format_table(table, f"== {name}: learned in {tl:.1f} s, "
                                  f"{1e3 * ti:.0f} ms per 40 s log =="))
        if bank.notes_:
            print(f"   ({len(bank.notes_)} modes fell back to batch weights; adaptive drift "
                  + ", ".join(f"{m} {d:.2f}" for m, d in bank.adaptive_drift_.items()) + ")")
        results[name] = {"table": table, "learn_s": tl, "isolate_s": ti,
                         "learning": bank.learning_}
        if bank0 is None:
            bank0 = bank
    # speed: 100 logs of 30 s at 100 Hz (batch and adaptive), one 40 s log
    big = {m: v * (100 // (5 * train) or 1) for m, v in logs.items()}
    n = sum(len(v) for v in big.values())
    print()
    print(f"{'speed':<44} {'time [s]':>9}")
    for how in ("batch", "adaptive", "auto"):
        t1 = time.perf_counter()
        ObserverBank(learning=how).fit(big)
        print(f"learn {n} logs of 30 s at 100 Hz ({how:8s})".ljust(44)
              + f" {time.perf_counter() - t1:9.2f}")
    lg = tests["tube2_blocked"][0][0]
    t1 = time.perf_counter()
    for _ in range(5):
        bank0.isolate(lg)
    print(f"{'isolate one 40 s log (5 modes)':<44} {(time.perf_counter() - t1) / 5:9.3f}")
    online = bank0.online()
    t1 = time.perf_counter()
    for k in range(len(lg.t)):
        online.step(lg.t[k], lg.y[k], lg.u[k])
    print(f"{'online step (generated C), per sample':<44} "
          f"{(time.perf_counter() - t1) / len(lg.t):9.6f}")
    if out:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "table_one.json").write_text(json.dumps(results, indent=2))
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        lg, tc = tests["tube2_blocked"][0]
        res = bank0.isolate(lg)
        fig, axes = plt.subplots(len(res.modes), 1, figsize=(8, 8), sharex=True)
        res.plot(axes, t_fault=tc, true_mode="tube2_blocked")
        fig.savefig(out / "fig5_fi_signals.png", dpi=110, bbox_inches="tight")
        print(f"written {out / 'table_one.json'} and {out / 'fig5_fi_signals.png'}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=40)
    ap.add_argument("--train", type=int, default=20)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    np.set_printoptions(precision=3)
    main(a.cases, a.train, a.out)
