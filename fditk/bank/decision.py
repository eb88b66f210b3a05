"""The decision rule: which mode is isolated, per sample and for a whole log.

Per sample (the online view): with a ``nominal`` mode, nominal is isolated when it alone
of the learned modes is below its threshold; a fault needs nominal above its threshold,
and among the fault candidates below theirs the learned modes come first (fixed
signatures), then the sensor hypotheses of the smallest channel sets; a unique
candidate is isolated.  Without a nominal mode, the one mode below its threshold.

For a whole log (the paper's rule): the mode isolated at the end, from the time ``t0``
after which its FI signal stays below its threshold.
"""
from __future__ import annotations

import numpy as np

from fditk.bank.result import IsolationResult, final_stretch_start

__all__ = ["decide", "decision_changes", "final_stretch_start", "isolate_log"]


def decide(below, modes, hypotheses=(), ratio=None) -> np.ndarray:
    """Isolated index per row of ``below``.

    Parameters
    ----------
    below : (n, K + H) bool array
        FI signal at or below its threshold, learned modes first, then hypotheses (for
        hypotheses: and the correction larger than fault-free data needs).
    modes : list of str
        The ``K`` learned modes.
    hypotheses : list of dict
        The ``H`` sensor hypotheses (``"channels"`` used).
    ratio : (n, K + H) array, optional
        Signal over threshold; breaks ties between hypotheses on the same channels
        (offset vs scale): the lower ratio wins.

    Returns
    -------
    (n,) int array
        Index into ``modes + hypothesis names``, -1 when no candidate is unique.
    """
    K = len(modes)
    below = np.atleast_2d(below)
    n = below.shape[0]
    iso = np.full(n, -1)
    learned = below[:, :K]
    hyp = below[:, K:]
    if "nominal" not in modes:
        cnt = below.sum(axis=1)
        return np.where(cnt == 1, np.argmax(below, axis=1), -1)
    k0 = modes.index("nominal")
    faults = [k for k in range(K) if k != k0]
    nom = learned[:, k0]
    nf = learned[:, faults].sum(axis=1) if faults else np.zeros(n, int)
    iso[nom & (nf == 0)] = k0
    one = ~nom & (nf == 1)
    if faults:
        iso[one] = np.array(faults)[np.argmax(learned[one][:, faults], axis=1)]
    rest = ~nom & (nf == 0) & hyp.any(axis=1) if hyp.shape[1] else np.zeros(n, bool)
    if rest.any():
        sets = [set(h["channels"]) for h in hypotheses]
        for k in np.flatnonzero(rest):
            cand = list(np.flatnonzero(hyp[k]))
            minimal = [c for c in cand if not any(sets[o] < sets[c] for o in cand if o != c)]
            if len(minimal) > 1 and ratio is not None and \
                    all(sets[c] == sets[minimal[0]] for c in minimal):
                minimal = [min(minimal, key=lambda c: ratio[k, K + c])]
            if len(minimal) == 1:
                iso[k] = K + minimal[0]
    return iso


def decision_changes(t, isolated, valid, names) -> list:
    """``[{"time": t [s], "mode": name or None}, ...]`` each time the isolated mode
    changes, over the ``valid`` samples (the first valid sample opens the list)."""
    decisions = []
    prev = object()
    for k in np.flatnonzero(valid):
        cur = int(isolated[k])
        if cur != prev:
            decisions.append({"time": float(t[k]), "mode": names[cur] if cur >= 0 else None})
            prev = cur
    return decisions


def isolate_log(bank, log):
    """:meth:`ObserverBank.isolate`: the FI signals of ``bank`` on ``log`` (learned modes,
    then sensor hypotheses) and the decisions, as an
    :class:`~fditk.bank.result.IsolationResult`."""
    from fditk.bank.learning import check_in_region, check_sampling
    from fditk.errors import BankError
    from fditk.io.iolog import check_io_log

    from fditk.bank.params import check_extrapolation

    check_extrapolation(bank.extrapolation)
    check_io_log(log, "the log")
    if (list(log.y_names), list(log.u_names)) != (bank.y_names_, bank.u_names_):
        raise BankError(f"{log.path or 'the log'}: columns y={log.y_names} u={log.u_names}"
                        f" but the bank was learned on y={bank.y_names_} u={bank.u_names_}")
    check_sampling(log, bank.T_)
    check_in_region(bank, log)
    ue = bank.effective_inputs(log)
    sig, valid, _ = bank.observer_signals(log.t, log.y, ue,
                                          [bank.weights_[m] for m in bank.modes_])
    bsize = None
    if bank.hypotheses_:
        hs, bsize = bank.hypothesis_signals(log.t, log.y, ue, bank.weights_["nominal"])
        sig = np.hstack([sig, hs])
        valid = valid & np.all(np.isfinite(sig), axis=1)
    # the thresholds hold after the observers' start-up (``settle``), so do decisions
    valid = valid & ((log.t - log.t[0]) >= bank.settle_ - 1e-9)
    names = bank.modes_ + bank.hypothesis_names_
    below = (sig <= bank.thresholds_[None, :]) & valid[:, None]
    if bsize is not None:
        below[:, len(bank.modes_):] &= bsize > bank.correction_thresholds_[None, :]
    with np.errstate(invalid="ignore"):
        ratio = sig / bank.thresholds_[None, :]
    iso = bank.decide(below, ratio)
    iso[~valid] = -1
    return IsolationResult(np.asarray(log.t, float), names, sig, bank.thresholds_.copy(),
                           below, iso, decision_changes(log.t, iso, valid, names), log.path,
                           rule=lambda rows: bank.decide(rows, ratio[-1:] if len(rows) == 1
                                                         else None))
