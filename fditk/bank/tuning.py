"""Self-tuning on the training logs (``T="auto"``): the FI window ``T``, the threshold
rule and margin and (RBF form) the observer gain, chosen by leave-logs-out isolation
runs.

An isolation run is built from two training logs of different modes played one after
the other (a log of the fault-free mode, then a log of a fault mode; without a nominal
mode, a log of one fault mode then one of the next), like a fault that starts at the
join.  Both modes' models are the ones learned *without* those logs (the others never
saw them), so the runs are unseen data.  A run is **correct** when no wrong mode is
isolated before the join (a fault other than the first mode, or the second mode while
the first is ``nominal``) and the second mode is isolated at the end, its final stretch
starting after the join.

Candidates: ``T`` in :data:`T_GRID`, the threshold rule in :data:`RULE_GRID` and the
margin in :data:`MARGIN_GRID` (each with the bank's own parameter added), jointly; then,
for the RBF form, the observer gain ``x`` :data:`GAIN_FACTORS` of ``observer_gain`` at
the chosen ``T``, with the rule and margin chosen again (greedy).  No model is learned
again: a margin scales the thresholds (every threshold is linear in it), a rule needs
the same leave-one-out signals, a window or gain re-runs the observers only.

Criterion: the most correct runs; then the fewest runs with a wrong early decision;
then the shortest mean FI time after the join (times within one sample interval tie);
then the candidate with the most parameters at their defaults (the bank's
``threshold_rule``, ``threshold_margin``, ``observer_gain``); then the shortest window.
The FI times after the join measure the recovery from the jump between two unrelated
logs (the input history of one, the outputs of the other), not the onset of a fault,
so they only break ties.
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["T_GRID", "RULE_GRID", "MARGIN_GRID", "GAIN_FACTORS", "isolation_runs",
           "run_signals", "score_runs", "choose", "tuned", "tune"]

#: Candidate FI windows [s].
T_GRID = (0.25, 0.5, 1.0)
#: Candidate threshold rules (:mod:`fditk.bank.thresholds`).
RULE_GRID = ("peak", "robust")
#: Candidate threshold margins.
MARGIN_GRID = (1.1, 1.2, 1.5)
#: Candidate observer gains as multiples of ``observer_gain`` (RBF form).
GAIN_FACTORS = (0.5, 1.0, 2.0)


def _pairs(modes, n_logs, per_mode):
    if "nominal" in modes:
        first = ["nominal"] * (len(modes) - 1)
        second = [m for m in modes if m != "nominal"]
    else:
        first = list(modes)
        second = list(modes[1:]) + list(modes[:1])
    return [(a, b, j) for a, b in zip(first, second)
            for j in range(min(per_mode, n_logs[a], n_logs[b]))]


def run_signals(bank, logs_by_mode, per_mode=4, *, T=None, gain=None,
                component_thresholds=None) -> list:
    """The spliced runs through the bank's observers at window ``T`` [s] and gain ``gain``
    [1/s] (default as fitted; see :meth:`ObserverBank.observer_signals`):
    ``[{"t", "sig" (n, K), "valid", "join" [s], "first", "second"}, ...]``."""
    modes = list(bank.modes_)
    n_logs = {m: len(v) for m, v in logs_by_mode.items()}
    settle = bank.settle_time(T, gain)
    out = []
    for a, b, j in _pairs(modes, n_logs, per_mode):
        la, lb = logs_by_mode[a][j], logs_by_mode[b][j]
        dt = float(np.median(np.diff(la.t)))
        t = np.concatenate([la.t - la.t[0], lb.t - lb.t[0] + (la.t[-1] - la.t[0]) + dt])
        tj = la.t[-1] - la.t[0] + dt
        y = np.vstack([la.y, lb.y])
        u = np.vstack([bank.effective_inputs(la), bank.effective_inputs(lb)])
        W = [bank.held_out_weights(m, j) if m in (a, b) else bank.weights_[m]
             for m in modes]
        sig, valid, _ = bank.observer_signals(t, y, u, W, T=T, gain=gain,
                                              component_thresholds=component_thresholds)
        valid = valid & (t >= settle)
        out.append({"t": t, "sig": sig, "valid": valid, "join": tj, "first": a,
                    "second": b})
    return out


def score_runs(runs, thresholds, modes) -> dict:
    """Isolate the runs of :func:`run_signals` with ``thresholds`` (K,):
    ``{"runs", "correct", "early", "times"}`` (FI times [s] after the join of the
    correctly isolated runs)."""
    from fditk.bank.decision import decide, final_stretch_start

    modes = list(modes)
    K = len(modes)
    thr = np.asarray(thresholds, float)[:K]
    ok, early, times = 0, 0, []
    for r in runs:
        t, a, b, tj = r["t"], r["first"], r["second"], r["join"]
        below = (r["sig"] <= thr[None, :]) & r["valid"][:, None]
        iso = decide(below, modes)
        iso[~r["valid"]] = -1
        kb = modes.index(b)
        wrong = [k for k in range(K) if k not in (kb, modes.index(a)) and modes[k] != "nominal"]
        if np.isin(iso[t < tj], wrong + ([kb] if a == "nominal" else [])).any():
            early += 1
            continue
        if iso[-1] == kb:
            t0 = t[final_stretch_start(iso == kb)]
            if t0 >= tj:
                ok += 1
                times.append(float(t0 - tj))
    return {"runs": len(runs), "correct": ok, "early": early, "times": times}


def isolation_runs(bank, logs_by_mode, per_mode=4) -> dict:
    """Isolate the spliced runs with the bank as fitted (its thresholds):
    ``{"runs", "correct", "early", "times"}``."""
    return score_runs(run_signals(bank, logs_by_mode, per_mode), bank.thresholds_,
                      bank.modes_)


def _row(T, rule, margin, gain, r):
    return {"T": float(T), "threshold_rule": rule, "threshold_margin": float(margin),
            "observer_gain": None if gain is None else float(gain), "runs": r["runs"],
            "correct": r["correct"], "early": r["early"],
            "mean_fi_time": float(np.mean(r["times"])) if r["times"] else None}


def choose(rows, defaults, tol) -> int:
    """Index of the winning row by the criterion of the module; ``defaults`` maps a
    row key (``threshold_rule``, ...) to its default value, ``tol`` [s] is the FI time
    difference that counts as a tie."""
    top = max((r["correct"], -r["early"]) for r in rows)
    cand = [i for i, r in enumerate(rows) if (r["correct"], -r["early"]) == top]
    mean = {i: np.inf if rows[i]["mean_fi_time"] is None else rows[i]["mean_fi_time"]
            for i in cand}
    tmin = min(mean.values())
    tied = [i for i in cand if mean[i] <= tmin + tol or mean[i] == tmin]

    def n_default(i):
        return sum(rows[i].get(k) == v for k, v in defaults.items())

    return max(tied, key=lambda i: (n_default(i), -rows[i]["T"], -i))


def _grid(T, gain, bank, logs_by_mode, rules, margins, per_mode):
    """Rows, and the fitted values each stands for, of every rule x margin at window
    ``T`` and observer gain ``gain`` (None: the output-error class)."""
    from fditk.bank.thresholds import leave_one_out_thresholds

    K = len(bank.modes_)
    g = bank.observer_gain if gain is None else gain
    rows, states = [], []
    if bank.fi_signal == "component":
        per_rule = {}
        for rule in rules:
            thr = leave_one_out_thresholds(bank, logs_by_mode, rule, 1.0, T=T, gain=g)
            per_rule[rule] = (thr, run_signals(bank, logs_by_mode, per_mode, T=T, gain=g,
                                               component_thresholds=thr.component_thresholds))
    else:
        base = leave_one_out_thresholds(bank, logs_by_mode, tuple(rules), 1.0, T=T, gain=g)
        runs = run_signals(bank, logs_by_mode, per_mode, T=T, gain=g)
        per_rule = {rule: (base[rule], runs) for rule in rules}
    for rule in rules:
        thr1, runs = per_rule[rule]
        for m in margins:
            r = score_runs(runs, m * np.asarray(thr1.thresholds[:K]), bank.modes_)
            rows.append(_row(T, rule, m, gain, r))
            states.append(_state(float(T), rule, float(m), float(g), thr1))
    return rows, states


def _state(T, rule, m, gain, thr1):
    """The fitted attributes of a candidate from its margin-1 thresholds ``thr1``."""
    out = {"T_": T, "threshold_rule_": rule, "threshold_margin_": m, "observer_gain_": gain,
           "thresholds_": m * np.asarray(thr1.thresholds, float),
           "correction_thresholds_": m * np.asarray(thr1.correction_thresholds, float),
           "loo_peaks_": thr1.loo_peaks, "component_thresholds_": None}
    if thr1.component_thresholds is not None:
        out["component_thresholds_"] = m * thr1.component_thresholds
        out["thresholds_"] = np.asarray(thr1.thresholds, float).copy()     # all 1
        out["loo_peaks_"] = {k: [p / m for p in v] for k, v in thr1.loo_peaks.items()}
    return out


def _fmt(r):
    s = (f"T={r['T']:g} s {r['threshold_rule']} x{r['threshold_margin']:g}"
         + (f" a={r['observer_gain']:g}" if r["observer_gain"] is not None else "")
         + f": {r['correct']}/{r['runs']}")
    if r["early"]:
        s += f" ({r['early']} early)"
    if r["mean_fi_time"] is not None:
        s += f", {r['mean_fi_time']:.2f} s"
    return s


def tuned(bank, logs_by_mode, grid=T_GRID, per_mode=4, rules=RULE_GRID,
          margins=MARGIN_GRID, gain_factors=GAIN_FACTORS) -> dict:
    """Choose the window, threshold rule and margin and (RBF form) observer gain of a
    bank whose models are learned, by the criterion of the module (nothing on the bank
    is set).

    Returns
    -------
    dict
        The fitted attributes the choice stands for, for :meth:`ObserverBank.fit` to
        assign: ``T_``, ``threshold_rule_``, ``threshold_margin_``, ``observer_gain_``,
        ``thresholds_``, ``correction_thresholds_``, ``loo_peaks_``,
        ``component_thresholds_`` and ``tuning_``, the report of the search: ``{"T":
        {"grid", "chosen", "why"}, "candidates": [every row], "chosen": {...},
        "criterion": str, "defaults_kept": [...], "seconds": float}``; a row is ``{"T",
        "threshold_rule", "threshold_margin", "observer_gain", "runs", "correct",
        "early", "mean_fi_time"}`` (``observer_gain`` None for the output-error class,
        which has none).
    """
    t_start = time.perf_counter()
    dt = max(float(np.median(np.diff(lg.t))) for v in logs_by_mode.values() for lg in v)
    grid = [T for T in grid if T >= 2 * dt] or [max(grid)]   # a window spans >= 2 samples
    rules = list(dict.fromkeys(list(rules) + [bank.threshold_rule]))
    margins = sorted(set(float(m) for m in margins) | {float(bank.threshold_margin)})
    rbf = bank.model_class_ == "rbf"
    g0 = float(bank.observer_gain)
    gain = g0 if rbf else None
    defaults = {"threshold_rule": bank.threshold_rule,
                "threshold_margin": float(bank.threshold_margin), "observer_gain": gain}
    rows, states = [], []
    for T in grid:
        r_, s_ = _grid(T, gain, bank, logs_by_mode, rules, margins, per_mode)
        rows += r_
        states += s_
    best = choose(rows, defaults, dt)
    stage1 = len(rows)
    if rbf and gain_factors:
        T = rows[best]["T"]
        for f in gain_factors:
            g = float(f) * g0
            if g == g0:
                continue
            r_, s_ = _grid(T, g, bank, logs_by_mode, rules, margins, per_mode)
            rows += r_
            states += s_
        best = choose(rows, defaults, dt)
    state = states[best]
    win = rows[best]
    # the window table: each T at the chosen rule, margin and gain
    t_rows = [r for r in rows[:stage1] if r["threshold_rule"] == win["threshold_rule"]
              and r["threshold_margin"] == win["threshold_margin"]]
    if win["observer_gain"] != gain:
        t_rows = [win if r["T"] == win["T"] else r for r in t_rows]
    kept = _defaults_kept(rows, best, defaults, dt)
    why_T = ("the window of the best leave-logs-out isolation runs: "
             + ", ".join(_fmt(r) for r in t_rows))
    why = (f"{_fmt(win)} (most runs correct, then fewest early decisions, then the "
           f"shortest mean FI time to {dt:g} s, then the defaults)")
    state["tuning_"] = {
        "T": {"grid": [{k: r[k] for k in ("T", "runs", "correct", "early", "mean_fi_time")}
                       for r in t_rows], "chosen": state["T_"], "why": why_T},
        "candidates": rows,
        "chosen": {"T": state["T_"], "threshold_rule": state["threshold_rule_"],
                   "threshold_margin": state["threshold_margin_"],
                   "observer_gain": win["observer_gain"]},
        "why": why,
        "criterion": "most leave-logs-out isolation runs correct; then fewest wrong early "
                     "decisions; then shortest mean FI time after the join (within one "
                     "sample interval is a tie); then most parameters at their defaults; "
                     "then the shortest window",
        "search": ("T x threshold rule x margin jointly" +
                   (", then the observer gain at the chosen T (rule and margin chosen "
                    "again)" if rbf and gain_factors else "; no observer gain (output-"
                    "error class)")),
        "defaults_kept": kept,
        "seconds": time.perf_counter() - t_start}
    return state


def tune(bank, logs_by_mode, grid=T_GRID, per_mode=4, rules=RULE_GRID, margins=MARGIN_GRID,
         gain_factors=GAIN_FACTORS) -> dict:
    """The report of :func:`tuned` (its ``tuning_``): every candidate, the choice, the
    criterion, the defaults kept and the seconds taken."""
    return tuned(bank, logs_by_mode, grid, per_mode, rules, margins, gain_factors)["tuning_"]


def _defaults_kept(rows, best, defaults, tol):
    """For each tuned parameter at its default in the winner: whether an alternative (the
    other parameters as chosen) scores the same (a tie: the data do not decide) or
    worse."""
    win = rows[best]

    def score(r):
        return (r["correct"], -r["early"],
                np.inf if r["mean_fi_time"] is None else r["mean_fi_time"])

    sw = score(win)
    kept = []
    for k, v in defaults.items():
        if v is None or win[k] != v:
            continue
        alts = [r for r in rows if r[k] != v and r["T"] == win["T"] and
                all(r[o] == win[o] for o in defaults if o != k)]
        tie = [r[k] for r in alts if score(r)[:2] == sw[:2] and
               (score(r)[2] == sw[2] or abs(score(r)[2] - sw[2]) <= tol)]
        kept.append({"parameter": k, "value": v, "tied_with": tie,
                     "why": (f"tie with {', '.join(map(str, tie))}: the data do not decide, "
                             "the default kept") if tie else
                     "chosen: every alternative scores worse"})
    return kept
