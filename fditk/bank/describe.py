"""What a fitted bank learned: the JSON of ``fditk bank learn`` and the text it prints."""
from __future__ import annotations

from fditk.bank.persistence import jsonable, strict

__all__ = ["bank_to_dict", "bank_summary"]


def bank_to_dict(bank) -> dict:
    """Modes and thresholds, sensor hypotheses, columns, lattice, learned region, weight
    drift, learning used, input dynamics [s], notes and parameters (strict JSON: NaN as
    None; ``parameters`` also under the deprecated name ``a`` of ``observer_gain``)."""
    names = bank.modes_ + bank.hypothesis_names_
    yn = bank.y_names_
    params = jsonable(bank.params())
    params["a"] = params["observer_gain"]
    return strict({
        "modes": names,
        "thresholds": {m: float(r) for m, r in zip(names, bank.thresholds_)},
        "sensor_hypotheses": [dict(h, channels=[f"y_{yn[i]}" for i in h["channels"]],
                                   correction_threshold=float(c))
                              for h, c in zip(bank.hypotheses_, bank.correction_thresholds_)],
        "outputs": [f"y_{n}" for n in yn],
        "inputs": [f"u_{n}" for n in bank.u_names_],
        "n_logs": {m: len(v) for m, v in bank.local_models_.items()},
        "lattice": {"inputs": [f"y_{yn[i]}" for i in bank.lattice_.inputs],
                    "centers_per_output": [int(k) for k in bank.lattice_.n],
                    "neurons": bank.lattice_.n_neurons,
                    "width": bank.lattice_.width},
        "region": {f"y_{n}": [float(bank.y_center_[i] - bank.y_scale_[i]),
                              float(bank.y_center_[i] + bank.y_scale_[i])]
                   for i, n in enumerate(yn)},
        "weight_drift": {m: [float(d) for d in v] for m, v in bank.drift_.items()},
        "learning": dict(bank.learning_),
        "input_delays": {f"u_{n}": float(d) for n, d in
                         zip(bank.u_names_, bank.input_dynamics_.delay)},
        "input_lags": {f"u_{n}": float(g) for n, g in
                       zip(bank.u_names_, bank.input_dynamics_.lag)},
        "adaptive_drift": {m: float(d) for m, d in bank.adaptive_drift_.items()},
        "notes": list(bank.notes_),
        "parameters": params,
    })


def bank_summary(bank) -> str:
    """Notes, lattice, learning used, input dynamics and the mode/threshold table."""
    lines = [f"note: {note}" for note in bank.notes_]
    lat = bank.lattice_
    lines.append(f"lattice: {[int(k) for k in lat.n]} centres per output "
                 f"({lat.n_neurons} neurons); learning: " +
                 ", ".join(f"{m}={h}" for m, h in bank.learning_.items()))
    dyn = bank.input_dynamics_
    lines.append("input dynamics: " + ("none" if dyn.is_identity else ", ".join(
        f"u_{n} delay {d:.3g} s lag {g:.3g} s" for n, d, g in
        zip(bank.u_names_, dyn.delay, dyn.lag))))
    lines.append(f"{'mode':<22} {'logs':>5} {'threshold':>10}")
    for m, r in zip(bank.modes_ + bank.hypothesis_names_, bank.thresholds_):
        n = len(bank.local_models_[m]) if m in bank.local_models_ else "-"
        lines.append(f"{m:<22} {n:>5} {r:>10.4g}")
    return "\n".join(lines)
