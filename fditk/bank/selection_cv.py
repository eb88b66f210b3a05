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

__all__ = ["ORDER", "nothing_to_gain", "choose_class"]

#: The order the classes are learned in (the cheap one first).
ORDER = ("oe", "rbf")


def _fmt(m):
    return "-" if m is None else f"{m:.3g}x"


def _score(sep):
    return (round(sep["correct"], 2), sep["min_margin"] or 0.0)


def nothing_to_gain(cls, separability, tuning, T) -> bool:
    """Whether the class ``cls`` just learned leaves nothing for the next to gain: the
    output-error class with no separability warning whose leave-logs-out isolation runs
    at the window ``T`` [s] (``tuning``'s ``T`` table; none with a fixed window) are all
    correct, none early."""
    runs = (tuning or {}).get("T", {}).get("grid", [])
    run_ok = all(r["correct"] == r["runs"] and not r["early"] for r in runs if r["T"] == T)
    return cls == "oe" and not separability["warnings"] and run_ok


def choose_class(separabilities) -> tuple:
    """The class the training logs favour among ``separabilities`` ``{class:
    separability estimate}`` (:func:`fditk.bank.separability.separability` of each class
    learned, in :data:`ORDER`).

    Returns
    -------
    best : {"rbf", "oe"}
    model_selection : dict
        ``{"chosen", "why", "candidates": {class: {"correct", "min_margin"}}}``.
    """
    best = max(separabilities, key=lambda c: (_score(separabilities[c]), c == "rbf"))
    other = "oe" if best == "rbf" else "rbf"
    sb = separabilities[best]
    if other in separabilities:
        so = separabilities[other]
        why = (f"held-out training logs isolated as their own mode: worst mode "
               f"{100 * sb['correct']:.0f} % of the samples vs {100 * so['correct']:.0f} % "
               f"with {other}; smallest margin {_fmt(sb['min_margin'])} vs "
               f"{_fmt(so['min_margin'])}")
    else:
        why = (f"it separates every pair of modes on the held-out training logs (worst "
               f"mode {100 * sb['correct']:.0f} % of its samples, smallest margin "
               f"{_fmt(sb['min_margin'])}) and isolates every leave-logs-out run: the RBF "
               "form was not tried")
    return best, {"chosen": best, "why": why,
                  "candidates": {c: {"correct": sp["correct"], "min_margin": sp["min_margin"]}
                                 for c, sp in separabilities.items()}}
