"""Gaussian RBF networks for dynamics learning: lattice, local models, merging.

The learned model class is the soft-trunk paper's (Zhang et al., eqs. 5-7)::

    dy/dt = f(y) + g(y) u,     f(y) ~ W1^T S(y),   g(y) u ~ sum_j (W2_j^T S(y)) u_j

with ``S(y)`` a Gaussian lattice ``S_i(y) = exp(-sum_d ((y_d - c_id) / eta_d)^2)``.
Everything runs in normalised coordinates ``z = (y - y_center) / y_scale`` (each
output to about [-1, 1]) and ``v = u / u_scale``; the weights are stacked as one
matrix ``W`` of shape ``(N (1 + m), p)`` acting on ``Phi = [1; v] kron S(z)``.

* :class:`RBFLattice` - centres, widths, features (NumPy and CasADi, separable).
* :class:`LocalModel` - the constant weights learned from one log
  (:mod:`fditk.bank.identifier`: the adaptive identifier, eq. 6-7, or batch least
  squares).
* :func:`merge` - the maximum-excitation weighting (11) of local models.
* :mod:`fditk.bank.selection` - which outputs the lattice reads.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from fditk.errors import BankError

__all__ = ["RBFLattice", "LocalModel", "features_u", "excitation_levels", "merge"]


class RBFLattice:
    """A Gaussian RBF lattice on a box in normalised coordinates.

    Parameters
    ----------
    lo, hi : (d,) arrays
        Box corners (normalised units).
    n : int or (d,) ints
        Centres per dimension (at least 2).
    width : float
        Width ``eta_d`` as a multiple of the centre spacing (default 1).
    inputs : sequence of int, optional
        Which components of the (normalised) output vector the lattice reads, one per
        lattice dimension (default the first ``len(lo)``, i.e. all of them).
    """

    def __init__(self, lo, hi, n, width=1.0, inputs=None):
        lo = np.atleast_1d(np.asarray(lo, float))
        hi = np.atleast_1d(np.asarray(hi, float))
        n = np.broadcast_to(np.asarray(n, int), lo.shape).copy()
        if np.any(n < 2):
            raise BankError(f"RBF lattice: need at least 2 centres per dimension, got {n}")
        if np.any(hi <= lo):
            raise BankError("RBF lattice: every hi must exceed lo")
        self.lo, self.hi, self.n = lo, hi, n
        self.width = float(width)
        self.centers = [np.linspace(a, b, k) for a, b, k in zip(lo, hi, n)]
        self.eta = np.array([self.width * (c[1] - c[0]) for c in self.centers])
        self.inputs = np.arange(len(lo)) if inputs is None else np.asarray(inputs, int)
        if self.inputs.shape != lo.shape:
            raise BankError("RBF lattice: one input index per dimension")

    @property
    def dim(self) -> int:
        return len(self.n)

    @property
    def n_neurons(self) -> int:
        return int(np.prod(self.n))

    def center_grid(self) -> np.ndarray:
        """All centres, ``(N, d)``, first dimension slowest (the feature order)."""
        mesh = np.meshgrid(*self.centers, indexing="ij")
        return np.column_stack([m.ravel() for m in mesh])

    def features(self, Z) -> np.ndarray:
        """``S(z)`` for samples ``Z`` of shape ``(n, d)``: ``(n, N)``."""
        Z = np.atleast_2d(np.asarray(Z, float))
        out = np.ones((Z.shape[0], 1))
        for d in range(self.dim):
            i = self.inputs[d]
            s = np.exp(-((Z[:, i:i + 1] - self.centers[d][None, :]) / self.eta[d]) ** 2)
            out = (out[:, :, None] * s[:, None, :]).reshape(Z.shape[0], -1)
        return out

    def casadi(self, z):
        """``S(z)`` as a CasADi column (``z`` an SX/MX column of length d)."""
        out = None
        for d in range(self.dim):
            c = ca.DM(self.centers[d])
            s = ca.exp(-((z[int(self.inputs[d])] - c) / self.eta[d]) ** 2)
            out = s if out is None else ca.kron(out, s)
        return out

    def to_dict(self) -> dict:
        return {"lo": self.lo, "hi": self.hi, "n": self.n, "width": self.width,
                "inputs": self.inputs}

    @classmethod
    def from_dict(cls, d) -> "RBFLattice":
        return cls(d["lo"], d["hi"], d["n"], float(d["width"]), d.get("inputs"))


def features_u(S, V) -> np.ndarray:
    """``Phi = [1; v] kron S`` per sample: ``(n, N (1 + m))`` from S ``(n, N)``, V ``(n, m)``."""
    ones = np.ones((S.shape[0], 1))
    uu = np.hstack([ones, V])
    return (uu[:, :, None] * S[:, None, :]).reshape(S.shape[0], -1)


def excitation_levels(lattice: RBFLattice, Z) -> np.ndarray:
    """Maximum excitation of each neuron over a log: ``max_t S_i(z(t))``, ``(N,)``."""
    rho = np.zeros(lattice.n_neurons)
    for k in range(0, len(Z), 4096):
        rho = np.maximum(rho, lattice.features(Z[k:k + 4096]).max(axis=0))
    return rho


class LocalModel:
    """The constant weights learned from one log (eq. 7) and what went into them.

    Attributes
    ----------
    W : (N (1 + m), p) array
        Time-averaged weights (normalised units).
    rho : (N,) array
        Maximum excitation of each neuron on the log (for eq. 11).
    drift : float
        Relative change between the averages of the first and second half of the
        averaging window (``|W_a - W_b| / |W|``); large values mean the weights
        had not settled.
    source : str
    """

    def __init__(self, W, rho, drift, source=""):
        self.W, self.rho, self.drift, self.source = W, rho, float(drift), source



def merge(models, *, rule="excitation", m=None):
    """Merge local models into one global model (eq. 11).

    ``W_i = sum_j rho_i^j W_i^j / sum_j rho_i^j`` per neuron ``i`` (its rows for ``f`` and
    for every input of ``g``), 0 where no log excited the neuron.  ``rule="mean"`` is the
    plain average (for comparison), ``rule="first"`` the first log's model alone (the
    observer without merging, as in the authors' earlier work).

    Returns
    -------
    W : (N (1 + m), p) array
    rho : (N,) array
        Summed excitation ``rho_i = sum_j rho_i^j``.
    """
    models = list(models)
    if not models:
        raise BankError("merge: no local models")
    N = models[0].rho.shape[0]
    nq = models[0].W.shape[0]
    reps = nq // N
    rho = np.sum([lm.rho for lm in models], axis=0)
    if rule == "first":
        return models[0].W.copy(), models[0].rho.copy()
    if rule == "mean":
        return np.mean([lm.W for lm in models], axis=0), rho
    if rule != "excitation":
        raise BankError(f"merge rule {rule!r}: choose 'excitation', 'mean' or 'first'")
    num = np.zeros_like(models[0].W)
    for lm in models:
        num += np.tile(lm.rho, reps)[:, None] * lm.W
    den = np.tile(rho, reps)[:, None]
    W = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    return W, rho
