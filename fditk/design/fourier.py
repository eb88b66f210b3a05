"""Periodic Fourier-series joint trajectories (Swevers et al. 1997; Gaz et al. 2019).

Each joint follows a finite Fourier series of the fundamental ``w_f = 2 pi f0``::

    q_i(t)   = q0_i + sum_l  a_il / (l w_f) sin(l w_f t) - b_il / (l w_f) cos(l w_f t)
    dq_i(t)  =        sum_l  a_il cos(l w_f t) + b_il sin(l w_f t)
    ddq_i(t) =        sum_l  l w_f (-a_il sin(l w_f t) + b_il cos(l w_f t))

with ``l = 1..H``.  The trajectory is linear in its coefficients ``x = (q0, a, b)``:
``q(t) = q0 + B_q(t) c``, so limits on positions and velocities are linear constraints
and the regressors sampled along it are CasADi expressions of ``x``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FourierTrajectory", "fourier_basis"]


def fourier_basis(t, base_frequency: float, harmonics: int):
    """Basis rows of position, velocity and acceleration at times ``t``.

    Parameters
    ----------
    t : (n,) array, s
    base_frequency : float, Hz
    harmonics : int

    Returns
    -------
    Bq, Bd, Ba : (n, 2 H) arrays
        ``q_i(t) = q0_i + Bq @ c_i``, ``dq_i = Bd @ c_i``, ``ddq_i = Ba @ c_i`` with
        ``c_i = (a_1i .. a_Hi, b_1i .. b_Hi)`` [rad/s].
    """
    t = np.asarray(t, float).reshape(-1, 1)
    w = 2 * np.pi * base_frequency * np.arange(1, harmonics + 1)[None, :]
    s, c = np.sin(w * t), np.cos(w * t)
    Bq = np.hstack([s / w, -c / w])
    Bd = np.hstack([c, s])
    Ba = np.hstack([-w * s, w * c])
    return Bq, Bd, Ba


@dataclass
class FourierTrajectory:
    """A Fourier-series trajectory of every joint.

    Attributes
    ----------
    joints : list of str
    base_frequency : float, Hz
        Fundamental ``f0``; the period is ``1 / f0``.
    duration : float, s
    q0 : (nv,) array, rad
        Offset (centre) of each joint.
    a, b : (H, nv) arrays, rad/s
        Sine and cosine coefficients of the velocity.
    """

    joints: list
    base_frequency: float
    duration: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[0])

    @property
    def nv(self) -> int:
        return len(self.joints)

    @classmethod
    def from_vector(cls, x, joints, base_frequency, duration, harmonics):
        """From the decision vector ``x = (q0, c_1, .., c_nv)``, ``c_i = (a_:i, b_:i)``."""
        x = np.asarray(x, float).ravel()
        nv = len(joints)
        q0 = x[:nv]
        C = x[nv:].reshape(nv, 2 * harmonics)
        return cls(list(joints), float(base_frequency), float(duration), q0.copy(),
                   C[:, :harmonics].T.copy(), C[:, harmonics:].T.copy())

    def to_vector(self) -> np.ndarray:
        """The decision vector ``x = (q0, c_1, .., c_nv)`` (see :meth:`from_vector`)."""
        C = np.hstack([self.a.T, self.b.T])
        return np.concatenate([self.q0, C.ravel()])

    def evaluate(self, t):
        """``q, dq, ddq`` at times ``t``, each ``(n, nv)`` [rad, rad/s, rad/s²]."""
        Bq, Bd, Ba = fourier_basis(t, self.base_frequency, self.harmonics)
        C = np.vstack([self.a, self.b])              # (2H, nv)
        return self.q0[None, :] + Bq @ C, Bd @ C, Ba @ C

    def times(self, rate: float) -> np.ndarray:
        """Sample times ``0, 1/rate, ..`` up to ``duration`` (both ends included)."""
        n = int(round(self.duration * rate)) + 1
        return np.linspace(0.0, self.duration, n)

    def to_dict(self) -> dict:
        return {"base_frequency_hz": float(self.base_frequency),
                "harmonics": self.harmonics, "duration_s": float(self.duration),
                "joints": list(self.joints),
                "q0": {j: float(v) for j, v in zip(self.joints, self.q0)},
                "a": {j: [float(v) for v in self.a[:, i]] for i, j in enumerate(self.joints)},
                "b": {j: [float(v) for v in self.b[:, i]] for i, j in enumerate(self.joints)}}
