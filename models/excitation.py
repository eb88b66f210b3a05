"""The hidden-effect simulator: an exciting trajectory tracked by a robot whose plant has
effects that the user's model lacks.

The reference is a finite Fourier series per joint (the usual excitation for
identification), kept inside the joint limits; the controller is the nominal
model's inverse dynamics of the reference (feed-forward) plus a PD correction
with gains scaled by the joint inertia; the plant is the same robot *with* the
hidden effects.  Measurement noise is added to q and dq; time stamps may be
made non-uniform.
"""
from __future__ import annotations

import numpy as np

from fditk.model.trajectory import (
    effective_inertia,
    fourier_trajectory,
    inverse_dynamics,
)

__all__ = ["fourier_trajectory", "inverse_dynamics", "effective_inertia", "hidden_effect_log"]


def hidden_effect_log(robot, effects=(), *, duration=10.0, rate=1000.0, rng=0,
                      noise_q=2e-5, noise_dq=1e-3, nonuniform=False, monotonic=(),
                      amplitude=0.6, bandwidth=30.0, substeps=1, tau_ext=None):
    """Simulate a log of ``robot`` whose plant has ``effects`` that the model lacks.

    Parameters
    ----------
    robot : fditk.Robot or str
        The user's (nominal) model; also the controller's model.
    effects : sequence of fditk.effects.Effect
        The hidden physics of the plant.
    duration : float, s
    rate : float, Hz
    rng : int
    noise_q, noise_dq : float
        Measurement noise standard deviations [rad, rad/s].
    nonuniform : bool
        Jitter the sampling steps by ±30 %.
    monotonic : sequence of str
        Joints that never reverse (see :func:`fourier_trajectory`).
    amplitude : float, rad
    bandwidth : float, rad/s
        PD bandwidth: ``kp = bandwidth² m_i``, ``kd = 2 bandwidth m_i`` with ``m_i`` the
        smallest effective inertia ``1 / (M^-1)_ii`` of the joint along the reference.
    tau_ext : (n, nv) array, optional
        External joint torque (faults, collisions).

    Returns
    -------
    fditk.simulate.SimulationResult
    """
    import fditk

    if isinstance(robot, str):
        robot = fditk.load_robot(robot)
    gen = np.random.default_rng(rng)
    n = int(round(duration * rate)) + 1
    if nonuniform:
        steps = (1.0 + 0.3 * gen.uniform(-1, 1, n - 1)) / rate
        t = np.concatenate([[0.0], np.cumsum(steps)])
    else:
        t = np.arange(n) / rate
    q, dq, ddq = fourier_trajectory(robot, t, rng=gen, amplitude=amplitude, monotonic=monotonic)
    ff = inverse_dynamics(robot, q, dq, ddq)
    mii = effective_inertia(robot, q)
    plant = robot.with_effects(*effects)
    return fditk.simulate(plant, t, q0=q[0], dq0=dq[0], q_ref=q, dq_ref=dq, tau_ff=ff,
                          kp=bandwidth**2 * mii, kd=2 * bandwidth * mii, tau_ext=tau_ext,
                          noise_q=noise_q, noise_dq=noise_dq, rng=gen, substeps=substeps)
