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
        "model_class": getattr(bank, "model_class_", "rbf"),
        "lattice": None if bank.lattice_ is None else {
            "inputs": [f"y_{yn[i]}" for i in bank.lattice_.inputs],
            "centers_per_output": [int(k) for k in bank.lattice_.n],
            "neurons": bank.lattice_.n_neurons, "width": bank.lattice_.width},
        "output_error": None if getattr(bank, "oe_spec_", None) is None else {
            "features": bank.oe_spec_.to_dict(),
            "cross_validation": [{"features": d, "heldout_rms": r}
                                 for d, r in getattr(bank, "oe_scores_", [])],
            "error_scale": {f"y_{n}": float(v) for n, v in zip(yn, bank.error_scale_)}},
        "model_selection": getattr(bank, "model_selection_", None),
        "separability": getattr(bank, "separability_", None),
        "tuning": getattr(bank, "tuning_", None),
        "fi_window": bank.T_,
        "observer_gain": bank.gain_,
        "threshold_rule": getattr(bank, "threshold_rule_", bank.threshold_rule),
        "threshold_margin": getattr(bank, "threshold_margin_", bank.threshold_margin),
        "settle": bank.settle_,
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


def learning_line(used, drift, learning, drift_tol) -> str:
    """One phrase: which learning was used for which modes (``used`` ``{mode: "adaptive"
    or "batch"}``), and why (``drift`` ``{mode: median adaptive weight drift}``, the
    parameters ``learning`` and ``drift_tol``)."""
    used = dict(used)
    kinds = sorted(set(used.values()))
    drift = drift or {}
    if len(kinds) == 1:
        head = f"{kinds[0]} for all {len(used)} modes"
    else:
        head = "; ".join(f"{k} for " + ", ".join(m for m, h in used.items() if h == k)
                         for k in kinds)
    if learning == "auto" and "batch" in kinds and drift:
        d = [drift[m] for m, h in used.items() if h == "batch" and m in drift]
        head += (f" (the adaptive identifier's weights did not settle: median drift "
                 f"{min(d):.2f}-{max(d):.2f} over the averaging window > drift_tol "
                 f"{drift_tol})")
    elif learning == "auto" and kinds == ["adaptive"]:
        head += f" (its weights settled within drift_tol {drift_tol})"
    elif learning != "auto":
        head += f" (learning={learning!r})"
    return head


def bank_summary(bank) -> str:
    """Notes, lattice, learning used, input dynamics and the mode/threshold table."""
    lines = [f"note: {note}" for note in bank.notes_]
    lat = bank.lattice_
    sel = getattr(bank, "model_selection_", None)
    if sel:
        lines.append(f"model class: {sel['chosen']} ({sel['why']})")
    if lat is not None:
        lines.append(f"lattice: {[int(k) for k in lat.n]} centres per output "
                     f"({lat.n_neurons} neurons); learning: " +
                     ", ".join(f"{m}={h}" for m, h in bank.learning_.items()))
    else:
        sp = bank.oe_spec_
        lines.append(f"output-error predictor: input filter {sp.tau:g} s, delays 0..{sp.max_delay:g} s "
                     f"every {sp.step:g} s, degree {sp.degree} (chosen by leave-one-log-out "
                     "prediction error); ridge least squares per mode")
    tun = getattr(bank, "tuning_", None)
    lines.append(f"FI window T = {bank.T_:g} s" + (f" (chosen: {tun['T']['why']})" if tun else "")
                 + f"; decisions from {bank.settle_:.2f} s into a log")
    rule = getattr(bank, "threshold_rule_", bank.threshold_rule)
    margin = getattr(bank, "threshold_margin_", bank.threshold_margin)
    gain = (f"; observer gain a = {bank.gain_:g} 1/s" if getattr(bank, "model_class_", "rbf")
            == "rbf" else "")
    lines.append(f"thresholds: rule {rule}, margin {margin:g}{gain}")
    if tun and "candidates" in tun:
        lines += tuning_table(tun)
    return _thresholds_table(bank, lines)


def tuning_table(tun) -> list:
    """The self-tuning's candidates as text lines (every candidate's leave-logs-out
    score), the choice, the defaults kept and the time taken."""
    lines = [f"self-tuning ({tun['search']}; {tun['seconds']:.1f} s): {tun['why']}",
             f"  {'T [s]':>6} {'rule':>7} {'margin':>6} {'gain':>6} {'correct':>8} "
             f"{'early':>5} {'mean FI [s]':>11}"]
    ch = tun["chosen"]
    for r in tun["candidates"]:
        mark = " <" if all(r[k] == ch[k] for k in ch) else ""
        g = "-" if r["observer_gain"] is None else f"{r['observer_gain']:g}"
        mt = "-" if r["mean_fi_time"] is None else f"{r['mean_fi_time']:.2f}"
        lines.append(f"  {r['T']:>6g} {r['threshold_rule']:>7} {r['threshold_margin']:>6g} "
                     f"{g:>6} {r['correct']:>4}/{r['runs']:<3} {r['early']:>5} {mt:>11}{mark}")
    for d in tun.get("defaults_kept", []):
        lines.append(f"  {d['parameter']} = {d['value']}: {d['why']}")
    return lines


def _thresholds_table(bank, lines):
    sep = getattr(bank, "separability_", None)
    if sep:
        lines.append(f"separability on held-out training logs: worst mode isolated in "
                     f"{100 * sep['correct']:.0f} % of its samples, smallest margin "
                     f"{sep['min_margin']:.3g}x" if sep["min_margin"] is not None else
                     "separability: one mode, nothing to separate")
    dyn = bank.input_dynamics_
    lines.append("input dynamics: " + ("none" if dyn.is_identity else ", ".join(
        f"u_{n} delay {d:.3g} s lag {g:.3g} s" for n, d, g in
        zip(bank.u_names_, dyn.delay, dyn.lag))))
    lines.append(f"{'mode':<22} {'logs':>5} {'threshold':>10}")
    for m, r in zip(bank.modes_ + bank.hypothesis_names_, bank.thresholds_):
        n = len(bank.local_models_[m]) if m in bank.local_models_ else "-"
        lines.append(f"{m:<22} {n:>5} {r:>10.4g}")
    return "\n".join(lines)
