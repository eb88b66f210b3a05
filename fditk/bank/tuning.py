"""Self-tuning on the training logs: the FI window ``T`` chosen by leave-logs-out
isolation runs.

An isolation run is built from two training logs of different modes played one after
the other (a log of the fault-free mode, then a log of a fault mode; without a nominal
mode, a log of one fault mode then one of the next), like a fault that starts at the
join.  Both modes' models are the ones learned *without* those logs (the others never
saw them), so the runs are unseen data.  For every candidate window the thresholds
are measured again (leave-one-out) and the runs isolated by the decision rule; the
window that isolates the most runs correctly (the second mode at the end, no wrong
fault before it) wins, ties broken by fewer early decisions, then by the shorter
window (it answers a fault sooner by about half its length).  The FI times after the
join are reported but not used: they measure the recovery from the jump between two
unrelated logs (the input history of one, the outputs of the other), not the onset of
a fault.
"""
from __future__ import annotations

import numpy as np

__all__ = ["T_GRID", "isolation_runs", "tune_window"]

#: Candidate FI windows [s].
T_GRID = (0.25, 0.5, 1.0)


def _pairs(modes, n_logs, per_mode):
    if "nominal" in modes:
        first = ["nominal"] * (len(modes) - 1)
        second = [m for m in modes if m != "nominal"]
    else:
        first = list(modes)
        second = list(modes[1:]) + list(modes[:1])
    return [(a, b, j) for a, b in zip(first, second)
            for j in range(min(per_mode, n_logs[a], n_logs[b]))]


def isolation_runs(bank, logs_by_mode, per_mode=4) -> dict:
    """Isolate the spliced runs with the bank as fitted: ``{"runs", "correct", "early",
    "times"}`` (FI times [s] after the join of the correctly isolated runs)."""
    from fditk.bank.decision import decide, final_stretch_start

    modes = list(bank.modes_)
    K = len(modes)
    thr = np.asarray(bank.thresholds_[:K], float)
    n_logs = {m: len(v) for m, v in logs_by_mode.items()}
    ok, early, times, runs = 0, 0, [], 0
    for a, b, j in _pairs(modes, n_logs, per_mode):
        la, lb = logs_by_mode[a][j], logs_by_mode[b][j]
        dt = float(np.median(np.diff(la.t)))
        t = np.concatenate([la.t - la.t[0], lb.t - lb.t[0] + (la.t[-1] - la.t[0]) + dt])
        tj = la.t[-1] - la.t[0] + dt
        y = np.vstack([la.y, lb.y])
        u = np.vstack([bank.effective_inputs(la), bank.effective_inputs(lb)])
        W = [bank.held_out_weights(m, j) if m in (a, b) else bank.weights_[m]
             for m in modes]
        sig, valid, _ = bank.observer_signals(t, y, u, W)
        valid &= t >= bank.settle_
        below = (sig <= thr) & valid[:, None]
        iso = decide(below, modes)
        iso[~valid] = -1
        runs += 1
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
    return {"runs": runs, "correct": ok, "early": early, "times": times}


def tune_window(bank, logs_by_mode, grid=T_GRID, per_mode=4) -> dict:
    """Choose ``bank.T_`` (and its thresholds) from ``grid`` by :func:`isolation_runs`;
    returns the table ``{"grid": [...], "chosen": T, "why": str}``."""
    from fditk.bank.thresholds import leave_one_out_thresholds

    dt = max(float(np.median(np.diff(lg.t))) for v in logs_by_mode.values() for lg in v)
    grid = [T for T in grid if T >= 2 * dt] or [max(grid)]   # a window spans >= 2 samples
    rows, best, state = [], None, None
    for T in grid:
        bank.fi_window_ = float(T)
        thr = leave_one_out_thresholds(bank, logs_by_mode)
        bank.thresholds_, bank.correction_thresholds_, bank.loo_peaks_ = thr
        comp = getattr(bank, "component_thresholds_", None)
        r = isolation_runs(bank, logs_by_mode, per_mode)
        mean = float(np.mean(r["times"])) if r["times"] else float("inf")
        rows.append({"T": float(T), "runs": r["runs"], "correct": r["correct"],
                     "early": r["early"], "mean_fi_time": mean if r["times"] else None})
        key = (r["correct"], -r["early"], -T)
        if best is None or key > best:
            best, state = key, (float(T), thr, comp)
    bank.fi_window_, thr, comp = state
    bank.thresholds_, bank.correction_thresholds_, bank.loo_peaks_ = thr
    if comp is not None:
        bank.component_thresholds_ = comp
    row = next(r for r in rows if r["T"] == bank.fi_window_)
    why = (f"the shortest window with the most leave-logs-out isolation runs correct: "
           + ", ".join(f"T={r['T']:g} s {r['correct']}/{r['runs']}" +
                       (f" ({r['early']} early)" if r["early"] else "") for r in rows))
    return {"grid": rows, "chosen": bank.fi_window_, "why": why}
