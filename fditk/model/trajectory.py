"""Reference trajectories and what a controller needs of them.

The reference is a finite Fourier series per joint (the usual excitation for
identification), kept inside the joint limits; :func:`inverse_dynamics` gives the
feed-forward torque of the model and :func:`effective_inertia` the per-joint inertia
that scales PD gains.
"""
from __future__ import annotations

import numpy as np

from fditk.model.dynamics import SymbolicDynamics
from fditk.model.robots import Robot

__all__ = ["fourier_trajectory", "inverse_dynamics", "effective_inertia"]


def fourier_trajectory(robot: Robot, t, *, rng=0, amplitude: float = 0.6,
                       base_hz: float = 0.12, harmonics: int = 4, monotonic=(),
                       speed: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth exciting reference ``q, dq, ddq`` (each ``(n, nv)``) inside the joint limits.

    Parameters
    ----------
    robot : fditk.Robot
    t : (n,) array, s
    rng : int or Generator
    amplitude : float, rad
        Peak excursion of each joint about its centre.
    base_hz : float, Hz
        Fundamental frequency; harmonics ``1..harmonics`` of it are used.
    harmonics : int
    monotonic : sequence of str
        Joints that move one way only (``dq >= speed * 0.2 > 0``): a joint that never
        reverses, to test what such a log can and cannot tell.
    speed : float, rad/s
        Mean velocity of the monotonic joints.

    Returns
    -------
    q, dq, ddq : (n, nv) arrays, rad, rad/s, rad/s²
    """
    rng = np.random.default_rng(rng)
    t = np.asarray(t, float)[:, None]
    nv = robot.nv
    w = 2 * np.pi * base_hz * np.arange(1, harmonics + 1)
    a = rng.normal(size=(harmonics, nv)) / np.arange(1, harmonics + 1)[:, None]
    b = rng.normal(size=(harmonics, nv)) / np.arange(1, harmonics + 1)[:, None]
    q = np.zeros((t.shape[0], nv))
    dq = np.zeros_like(q)
    ddq = np.zeros_like(q)
    for l in range(harmonics):
        s, c = np.sin(w[l] * t), np.cos(w[l] * t)
        q += (a[l] * s - b[l] * c) / w[l]
        dq += a[l] * c + b[l] * s
        ddq += w[l] * (-a[l] * s + b[l] * c)
    span = np.ptp(q, axis=0)
    span[span == 0] = 1.0
    k = 2 * amplitude / span
    q = (q - q.mean(axis=0)) * k
    dq *= k
    ddq *= k
    lims = robot.limits
    for i, j in enumerate(robot.joint_names):
        lo, hi = lims[j]["lower"], lims[j]["upper"]
        lo, hi = max(lo, -np.pi), min(hi, np.pi)
        centre = 0.5 * (lo + hi)
        half = 0.5 * (hi - lo)
        if half < amplitude * 1.1:            # narrow joint: shrink the motion
            scale = 0.8 * half / amplitude
            q[:, i] *= scale
            dq[:, i] *= scale
            ddq[:, i] *= scale
        q[:, i] += centre
        if j in monotonic:
            T = t[-1, 0] - t[0, 0]
            v = min(speed, 0.6 * (hi - lo) / T) if np.isfinite(hi - lo) and T > 0 else speed
            vmin = 0.2 * v
            # a monotonic ramp with a velocity ripple that never changes sign
            ripple = 0.7 * v * np.sin(w[0] * t[:, 0] * 2)
            dq[:, i] = v + ripple
            dq[:, i] = np.maximum(dq[:, i], vmin)
            q[:, i] = lo + 0.1 * (hi - lo) + np.concatenate(
                [[0.0], np.cumsum(0.5 * (dq[1:, i] + dq[:-1, i]) * np.diff(t[:, 0]))])
            q[:, i] = np.minimum(q[:, i], hi - 1e-3) if np.isfinite(hi) else q[:, i]
            ddq[:, i] = np.gradient(dq[:, i], t[:, 0])
    return q, dq, ddq


def inverse_dynamics(robot: Robot, q, dq, ddq) -> np.ndarray:
    """Joint torques ``(n, nv)`` [N m] that the robot (with its effects) needs for
    ``q, dq, ddq`` (each ``(n, nv)``).

    From ``dp/dt = tau + f(q, dq) - beta``:  ``tau = M_tot ddq + (dp/dq) dq - h(q, dq)``.
    """
    f = SymbolicDynamics(robot).inverse_dynamics().map(len(q))
    return np.array(f(np.asarray(q).T, np.asarray(dq).T, np.asarray(ddq).T)).T


def effective_inertia(robot: Robot, q, samples: int = 50) -> np.ndarray:
    """Smallest effective inertia ``1 / (M^-1)_ii`` [kg m²] of each joint along ``q``
    (n, nv); returns an ``(nv,)`` array.

    PD gains scaled by it keep a sampled loop well inside its stability limit on every
    joint; ``samples`` configurations of ``q`` are checked.
    """
    fM = SymbolicDynamics(robot).function("M")
    minv = np.max([np.diag(np.linalg.inv(np.array(fM(qk))))
                   for qk in q[::max(1, len(q) // samples)]], axis=0)
    return 1.0 / minv
