"""How well the learned modes separate, measured on the training logs before any test.

For every mode ``i`` and each of its training logs, the bank's observers run on the log
with mode ``i``'s model learned *without* that log (the others as learned: they never
saw it) and the decision rule is applied after the start-up.  The estimate:

* ``confusion[i][k]``: the share of those samples isolated as ``k`` (``"none"``: no
  unique mode), the pairwise mode confusion on unseen data of known mode;
* ``ambiguous[i][k]``: the share of them where the FI signals of both ``i`` and ``k``
  are below their thresholds (neither can be isolated);
* ``margin[i][k]``: the median over the logs of ``i`` of the median FI signal of mode
  ``k`` over that of mode ``i``, each over its own threshold (how many times worse the
  wrong model explains the data; ``>= 2`` separates comfortably).

A pair whose smaller margin is below :data:`MIN_MARGIN`, or one mode of which more than
5 % of the samples are isolated as the other or ambiguous between the two, gets a
warning: the outputs the bank reads
do not tell the two apart on these data, so another output that the two faults move
differently, or training runs that excite the inputs the faults act on more, would
help.
"""
from __future__ import annotations

import numpy as np

__all__ = ["MIN_MARGIN", "separability"]

MIN_MARGIN = 2.0


def separability(bank, logs_by_mode, max_logs=8) -> dict:
    """The separability estimate of a fitted ``bank`` on its training logs.

    Returns
    -------
    dict with ``modes``, ``confusion`` ``{mode: {mode or "none": share}}``,
    ``margin`` ``{mode: {mode: ratio}}``, ``min_margin``, ``correct`` (smallest share of
    samples isolated as their own mode), ``warnings`` (list of str).
    """
    from fditk.bank.decision import decide

    modes = list(bank.modes_)
    K = len(modes)
    thr = np.asarray(bank.thresholds_[:K], float)
    conf = np.zeros((K, K + 1))
    both = np.zeros((K, K))
    marg = np.ones((K, K))
    for i, mode in enumerate(modes):
        ratios = []
        for j, lg in enumerate(logs_by_mode[mode][:max_logs]):
            W = [bank.held_out_weights(mode, j) if k == i else bank.weights_[m]
                 for k, m in enumerate(modes)]
            sig, valid, _ = bank.observer_signals(lg.t, lg.y, bank.effective_inputs(lg), W)
            ok = valid & ((lg.t - lg.t[0]) >= bank.settle_)
            r = sig[ok] / thr
            iso = decide(r <= 1.0, modes)
            both[i] += np.sum((r[:, [i]] <= 1.0) & (r <= 1.0), axis=0)
            conf[i] += np.bincount(np.where(iso < 0, K, iso), minlength=K + 1)
            ratios.append(np.median(r, axis=0))
        both[i] /= max(conf[i].sum(), 1)
        conf[i] /= max(conf[i].sum(), 1)
        med = np.median(np.array(ratios), axis=0)
        marg[i] = med / max(med[i], 1e-12)
    warnings = []
    for i in range(K):
        for k in range(i + 1, K):
            m_ik = min(marg[i, k], marg[k, i])
            mix = max(conf[i, k], conf[k, i], both[i, k], both[k, i])
            if m_ik < MIN_MARGIN or mix > 0.05:
                warnings.append(
                    f"modes {modes[i]!r} and {modes[k]!r} are hard to separate on the "
                    f"training logs (the wrong model explains them only {m_ik:.2g}x worse; "
                    f"{100 * mix:.0f} % of the held-out samples isolated as the other or "
                    "below both thresholds): the "
                    "outputs read do not tell them apart here; an output that the two move "
                    "differently, or training runs that excite the inputs these faults act "
                    "on more, would help")
    names = modes + ["none"]
    return {"modes": modes,
            "confusion": {m: {n: float(c) for n, c in zip(names, conf[i])}
                          for i, m in enumerate(modes)},
            "ambiguous": {m: {n: float(both[i, k]) for k, n in enumerate(modes) if k != i}
                          for i, m in enumerate(modes)},
            "margin": {m: {n: float(marg[i, k]) for k, n in enumerate(modes)}
                       for i, m in enumerate(modes)},
            "min_margin": float(np.min(np.where(np.eye(K, dtype=bool), np.inf, marg))) if K > 1 else None,
            "correct": float(np.min(np.diag(conf[:, :K]))),
            "warnings": warnings}
