"""Which outputs feed the RBF lattice (greedy forward selection by held-out fit), and the
held-out least-squares misfit shared with the input-dynamics estimate."""
from __future__ import annotations

import numpy as np

from fditk.bank.rbf import RBFLattice, features_u

__all__ = ["select_inputs", "heldout_misfit"]


def select_inputs(logs, z_of, v_of, *, max_dims, n_centers=3, min_gain=0.05, bandwidth=2.0):
    """Choose which outputs feed the RBF lattice: greedy forward selection.

    Starting from none (a model affine in the inputs), the output whose coarse lattice
    (``n_centers`` per selected output) lowers the held-out misfit most is added, while
    the misfit falls by more than ``min_gain`` and at most ``max_dims`` are chosen.
    Misfit: the model ``dz/dt = W' ([1; v] kron S(z_sel))`` fitted on every other log
    and scored on the rest, both sides low-passed at ``bandwidth`` Hz.

    Parameters
    ----------
    logs : list of IOLog (at least 2)
    z_of, v_of : callables (the bank's normalisation)
    max_dims : int

    Returns
    -------
    (list of int, list of float)
        The chosen output indices in the order chosen, and the misfit after each step
        (the first entry: no output).
    """
    from scipy.signal import butter, filtfilt

    p = logs[0].y.shape[1]
    dt0 = float(np.median(np.diff(logs[0].t)))
    bb, aa = butter(2, min(0.9, 2 * bandwidth * dt0))
    pad = int(round(1.0 / dt0))
    dec = max(1, int(0.1 / (bandwidth * dt0)))
    data = []
    for lg in logs:
        Z = z_of(lg.y)
        V = v_of(lg.u)
        Y = filtfilt(bb, aa, (Z[1:] - Z[:-1]) / np.diff(lg.t)[:, None], axis=0)[pad:-pad:dec]
        data.append((Z[:-1], V[:-1], Y))

    def misfit(sel):
        if sel:
            lat = RBFLattice(-1.2 * np.ones(len(sel)), 1.2 * np.ones(len(sel)), n_centers,
                             inputs=sel)

        def block(Z, V):
            S = lat.features(Z) if sel else np.ones((len(Z), 1))
            return filtfilt(bb, aa, features_u(S, V), axis=0)[pad:-pad:dec]
        return heldout_misfit([(block(Z, V), Y) for Z, V, Y in data])

    chosen, history = [], [misfit([])]
    while len(chosen) < min(max_dims, p):
        best = min((misfit(chosen + [i]), i) for i in range(p) if i not in chosen)
        if not best[0] < (1 - min_gain) * history[-1]:
            break
        chosen.append(best[1])
        history.append(best[0])
    return chosen, history


def heldout_misfit(blocks, ridge=1e-3) -> float:
    """Least squares fitted on every other ``(X, Y)`` block, squared misfit on the rest."""
    G, r, test = 0.0, 0.0, []
    for i, (X, Y) in enumerate(blocks):
        if i % 2 == 0:
            G = G + X.T @ X
            r = r + X.T @ Y
        else:
            test.append((X, Y))
    G = G + ridge * np.trace(G) / G.shape[0] * np.eye(G.shape[0])
    W = np.linalg.solve(G, r)
    return float(sum(np.sum((Y - X @ W) ** 2) for X, Y in test))
