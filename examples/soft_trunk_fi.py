"""Fault isolation on the pneumatic soft trunk with a learned RBF observer bank.

1. Simulate training logs for the five modes (nominal and the paper's four faults) and
   write them in the ``fditk bank learn`` layout (``OUT/train/<mode>/*.csv``).
2. Learn the bank (one merged RBF model per mode, thresholds from leave-one-out runs).
3. Isolate one test case per fault mode: a nominal stretch, then the fault from t_c;
   plot the FI signals like the paper's Fig. 5 (``fig5_<mode>.png``).
4. Export the trunk as an FMI 3.0 FMU and co-simulate it with fmpy: valve commands in,
   marker noise added by the master, the bank running online at every 10 ms step;
   tube 2 blocks at 12 s (``cosim.csv``, ``cosim_fi.png``).

``python examples/soft_trunk_fi.py [OUT] [--fast]``  (fast: 5 training logs per mode)
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fditk.bank import ObserverBank, read_io_log, read_training_dir  # noqa: E402
from fditk.io import write_csv, write_json  # noqa: E402
from fditk_models import soft_trunk as st  # noqa: E402


def main(out="examples/out/soft_trunk", fast=False):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_train = 5 if fast else 20
    train = st.write_training_set(out / "train", n_train, duration=30.0, seed=1)
    # the online bank (generated C) runs the paper's RBF form: ask for it
    bank = ObserverBank(model_class="rbf", progress=True).fit(read_training_dir(train))
    for note in bank.notes_:
        print("note:", note)
    bank.save(out / "bank.npz", force=True)
    print(f"{'mode':<18} {'threshold':>9}")
    for m, r in zip(bank.modes_, bank.thresholds_):
        print(f"{m:<18} {r:9.3f}")
    summary = {"thresholds": dict(zip(bank.modes_, map(float, bank.thresholds_))),
               "cases": {}}
    print(f"\n{'fault':<18} {'t_c [s]':>8} {'isolated':<18} {'at [s]':>7} {'FI time':>8}")
    for mode in st.FAULT_NUMBER:
        cols, tc = st.fault_case(mode, 2024 + st.FAULT_NUMBER[mode], duration=40.0)
        path = out / f"case_{mode}.csv"
        write_csv(path, {k: v for k, v in cols.items() if k == "t" or k[:2] in ("y_", "u_")},
                  digits=10)
        res = bank.isolate(read_io_log(path, bank.y_names_, bank.u_names_))
        iso, t0 = res.isolated_mode()
        print(f"{mode:<18} {tc:8.2f} {str(iso):<18} {t0 or float('nan'):7.2f} "
              f"{(t0 - tc) if t0 else float('nan'):8.2f}")
        fig, axes = plt.subplots(len(res.modes), 1, figsize=(8, 7), sharex=True)
        res.plot(axes, t_fault=tc, true_mode=mode)
        fig.savefig(out / f"fig5_{mode}.png", dpi=100, bbox_inches="tight")
        plt.close(fig)
        summary["cases"][mode] = {"t_c": tc, "isolated": iso, "t0": t0,
                                  "decisions": res.decisions}
    summary["cosim"] = cosim(bank, out, duration=20.0 if fast else 30.0)
    write_json(out / "summary.json", summary)
    print(f"\nwritten to {out}")
    return summary


def cosim(bank, out, duration=30.0, t_fault=12.0, dt=0.01):
    """The trunk FMU stepped by fmpy with the bank online; tube 2 blocks at ``t_fault``."""
    from fmpy.validation import validate_fmu

    from fditk.fmu.export import FMUPlant
    from fditk_models.soft_trunk import export_fmu as export_trunk_fmu

    fmu = export_trunk_fmu(out / "soft_trunk.fmu", force=True)
    problems = validate_fmu(str(fmu))
    print("\nFMU", fmu.name, "fmpy validation:", "no problems" if not problems else problems)
    t, u = st.excitation(duration, 1 / dt, rng=99)
    par = st.TrunkParams()
    x0 = st.simulate_trunk(t[:2], u[:2], noise=False)["state"][0]
    rng = np.random.default_rng(5)
    plant = FMUPlant(fmu)
    online = bank.online()
    rows, sig, modes = [], [], []
    try:
        plant.set_state(x0)
        for k in range(len(t)):
            plant.set([f"u_{i}" for i in st.INPUTS], u[k])
            plant.set(["block_2"], [1.0 if t[k] >= t_fault else 0.0])
            y = plant.get([f"y_{n}" for n in st.OUTPUTS])
            y = y + np.r_[par.noise_pos, par.noise_pos, par.noise_vel, par.noise_vel] * \
                rng.standard_normal(4)
            s, mode = online.step(t[k], y, u[k])
            rows.append(np.r_[t[k], y, u[k]])
            sig.append(s)
            modes.append(mode)
            if k + 1 < len(t):
                plant.step(t[k + 1] - t[k], substeps=10)
    finally:
        plant.close()
    rows = np.array(rows)
    cols = {"t": rows[:, 0]}
    cols.update({f"y_{n}": rows[:, 1 + i] for i, n in enumerate(st.OUTPUTS)})
    cols.update({f"u_{n}": rows[:, 5 + i] for i, n in enumerate(st.INPUTS)})
    sig = np.array(sig)
    cols.update({f"fi_{m}": sig[:, k] for k, m in enumerate(bank.modes_)})
    write_csv(out / "cosim.csv", cols, digits=10)
    changes = [(float(t[0]), modes[0])] + [(float(t[k]), modes[k]) for k in range(1, len(t))
                                           if modes[k] != modes[k - 1]]
    print("online decisions:", ", ".join(f"{tt:.2f} s {m}" for tt, m in changes))
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for k, m in enumerate(bank.modes_):
        ax.semilogy(t, sig[:, k] / bank.thresholds_[k], lw=1, label=m)
    ax.axhline(1.0, color="r", ls="--", lw=1, label="threshold")
    ax.axvline(t_fault, color="k", ls=":", label="tube 2 blocks")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("FI signal / threshold")
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("FMU co-simulation, observer bank online")
    fig.savefig(out / "cosim_fi.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    final = modes[-1]
    t_iso = next((tt for tt, m in reversed(changes) if m == final), None)
    return {"fmu": str(fmu), "validation": problems, "t_fault": t_fault,
            "final_mode": final, "isolated_at": t_iso}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else "examples/out/soft_trunk", fast="--fast" in sys.argv)
