"""The model class chosen by the training data (``model_class="auto"``).

Both classes are learned on the training logs, the paper's RBF form
``dy/dt = f(y) + g(y) u`` (:mod:`~fditk.bank.rbf`) and the output-error predictor from
the input history (:mod:`~fditk.bank.oe`, its filter, delays and degree chosen by
leave-one-log-out prediction error), each with its leave-one-out thresholds; then each
is scored by the separability estimate of :func:`fditk.bank.separability.separability`
(held-out training logs of known mode run through the bank and the decision rule).
The class whose worst mode is isolated on the largest share of its held-out samples
wins; on a tie (to 1 %), the larger smallest margin between a mode's model and the
others; on a tie of both, the paper's RBF form.  The output-error class is learned
first (it is cheap); when it separates every pair of modes (no separability warning)
and isolates every leave-logs-out run of :mod:`~fditk.bank.tuning`, the RBF form is not
learned (nothing is left to gain on these data, and it costs far more on many outputs).
"""
from __future__ import annotations

import copy

__all__ = ["choose_class"]


def _fmt(m):
    return "-" if m is None else f"{m:.3g}x"


def _score(sep):
    return (round(sep["correct"], 2), sep["min_margin"] or 0.0)


def choose_class(bank, logs_by_mode):
    """Fit ``bank`` (normalisation done) with the class its training logs favour; sets
    the fitted attributes of the winner plus ``model_selection_`` and ``separability_``."""
    from fditk.bank.separability import separability

    cands = {}
    for cls in ("oe", "rbf"):
        b = copy.copy(bank)
        b.notes_ = list(bank.notes_)
        getattr(b, f"_fit_{cls}")(logs_by_mode)
        b.separability_ = separability(b, logs_by_mode)
        cands[cls] = b
        runs = (b.tuning_ or {}).get("T", {}).get("grid", [])
        run_ok = all(r["correct"] == r["runs"] and not r["early"] for r in runs
                     if r["T"] == b.T_)
        if cls == "oe" and not b.separability_["warnings"] and run_ok:
            break           # nothing left to gain on the held-out logs: the RBF form not tried
    best = max(cands, key=lambda c: (_score(cands[c].separability_), c == "rbf"))
    other = "oe" if best == "rbf" else "rbf"
    sb = cands[best].separability_
    if other in cands:
        so = cands[other].separability_
        why = (f"held-out training logs isolated as their own mode: worst mode "
               f"{100 * sb['correct']:.0f} % of the samples vs {100 * so['correct']:.0f} % "
               f"with {other}; smallest margin {_fmt(sb['min_margin'])} vs "
               f"{_fmt(so['min_margin'])}")
    else:
        why = (f"it separates every pair of modes on the held-out training logs (worst "
               f"mode {100 * sb['correct']:.0f} % of its samples, smallest margin "
               f"{_fmt(sb['min_margin'])}) and isolates every leave-logs-out run: the RBF "
               "form was not tried")
    bank.__dict__.update({k: v for k, v in cands[best].__dict__.items() if k.endswith("_")})
    bank.model_selection_ = {
        "chosen": best, "why": why,
        "candidates": {c: {"correct": b.separability_["correct"],
                           "min_margin": b.separability_["min_margin"]}
                       for c, b in cands.items()}}
    return bank
