"""Checks of a co-simulation's parameters before it runs: the time grid and the gains
(:func:`check_run`), the sampled controller's loop (:func:`check_loop_step`), the
plant's RK4 step (:func:`check_plant_step`), the model against the FMU
(:func:`check_robot_matches`) and a given reference (:func:`check_reference`).  Each
raises a fditk error that names the parameter, its value, the valid range and the fix.
"""
from __future__ import annotations

import numpy as np

from fditk._validation import in_range, is_real
from fditk.errors import RobotModelError, SimulationError
from fditk.fmu.export import _ident

__all__ = ["MAX_SAMPLES", "check_run", "check_loop_step", "largest_loop_step", "rk4_stable",
           "check_plant_step", "check_robot_matches", "check_reference"]

#: Largest number of samples a co-simulation records (duration / dt + 1).
MAX_SAMPLES = 10_000_000


def _number(name, value, err=SimulationError):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise err(f"{name}={value!r} is not a number", parameter=name) from None


def check_run(duration, dt, gain, *, bandwidth=20.0, noise_dq=0.0, substeps=2,
              controller="pd", method="trapezoid") -> None:
    """Refuse co-simulation parameters that cannot give a meaningful run.

    ``duration`` and ``dt`` [s] finite and positive with ``dt <= duration`` and at most
    :data:`MAX_SAMPLES` samples; ``gain`` [1/s] finite, positive and with
    ``gain * dt < 2`` (beyond it the residual's discrete recursion diverges or
    oscillates, :func:`fditk.residuals._inputs.check_gain_step`); ``bandwidth`` [rad/s]
    finite and positive; ``noise_dq`` [rad/s] finite and >= 0; ``substeps`` an integer
    >= 1; ``controller`` and ``method`` among theirs.  The sampled loop and the plant's
    integrator are checked by :func:`cosimulate` once the model is known.

    Raises
    ------
    SimulationError
        Naming the parameter, its value, the valid range and what to change.
    """
    from fditk.residuals._inputs import KDT_LIMIT, largest_gain

    if controller not in ("pd", "computed_torque"):
        raise SimulationError(f"controller={controller!r}; choose 'pd' or "
                                 "'computed_torque'", parameter="controller")
    if method not in ("trapezoid", "euler"):
        raise SimulationError(f"method={method!r}; choose 'trapezoid' or 'euler'",
                              parameter="method")
    duration, dt = _number("duration", duration), _number("dt", dt)
    if not in_range(duration, 0, low_open=True):
        raise SimulationError(f"duration={duration:g} s: the co-simulation needs a finite, "
                                 "positive duration, e.g. duration=10", parameter="duration")
    if not in_range(dt, 0, low_open=True):
        raise SimulationError(f"dt={dt:g} s: the sample step must be finite and positive "
                                 "(e.g. dt=0.001)", parameter="dt")
    if dt > duration:
        raise SimulationError(f"dt={dt:g} s is longer than duration={duration:g} s: the "
                                 "run would hold one sample; give dt <= duration (typically "
                                 "dt=0.001)", parameter=("dt", "duration"))
    n = int(np.floor(duration / dt + 0.5)) + 1
    if n > MAX_SAMPLES:
        raise SimulationError(f"duration={duration:g} s at dt={dt:g} s makes {n} samples, "
                                 f"more than {MAX_SAMPLES}; shorten the duration or raise dt",
                                 parameter=("duration", "dt"))
    bandwidth = _number("bandwidth", bandwidth)
    if not in_range(bandwidth, 0, low_open=True):
        raise SimulationError(f"bandwidth={bandwidth:g} rad/s must be finite and positive",
                              parameter="bandwidth")
    if controller == "pd" and bandwidth * dt >= 1.0:
        # the PD loop over the smallest effective inertia is q'' = -w² q - 2 w dq, held over
        # a sample: stable exactly while w dt < 1 (check_loop_step)
        raise SimulationError(
            f"dt={dt:g} s is too long for the sampled pd controller (bandwidth={bandwidth:g} "
            f"rad/s): with its command held over a sample the closed loop is unstable for "
            f"bandwidth x dt >= 1 and the plant diverges; give dt < {1.0 / bandwidth:.3g} s "
            "(typically dt=0.001)", parameter="dt")
    gain = _number("gain", gain)
    if not in_range(gain, 0, low_open=True):
        raise SimulationError(f"gain={gain:g} 1/s: the residual gain must be finite and "
                                 "positive (default 50)", parameter="gain")
    if gain * dt >= KDT_LIMIT:
        raise SimulationError(
            f"gain={gain:g} 1/s with dt={dt:g} s: K dt = {gain * dt:.3g} >= 2, where the "
            "residual's discrete recursion diverges (euler) or oscillates (trapezoid); lower "
            f"dt below {KDT_LIMIT / gain:.3g} s, or lower the gain to at most "
            f"{largest_gain(dt):g} 1/s (a residual filters well below 2 / dt)",
            parameter=("gain", "dt"))
    noise_dq = _number("noise_dq", noise_dq)
    if not in_range(noise_dq, 0):
        raise SimulationError(f"noise_dq={noise_dq:g} rad/s: the velocity noise's standard "
                                 "deviation must be finite and >= 0", parameter="noise_dq")
    if not (is_real(substeps) and isinstance(substeps, (int, np.integer))) or substeps < 1:
        raise SimulationError(f"substeps={substeps!r}: give an integer >= 1 (RK4 steps "
                                 "per sample)", parameter="substeps")


def _loop_matrix(h, kp, kd):
    """One sample of ``q'' = -kp q - kd dq`` with the command held over ``h`` (ZOH)."""
    return np.array([[1 - 0.5 * h * h * kp, h - 0.5 * h * h * kd], [-h * kp, 1 - h * kd]])


def _loop_stable(h, kp, kd) -> bool:
    return all(max(abs(np.linalg.eigvals(_loop_matrix(h, a, b)))) < 1.0
               for a, b in zip(np.atleast_1d(kp), np.atleast_1d(kd)))


def largest_loop_step(kp, kd, h_hi) -> float:
    """The largest sample step [s] (3 significant digits, rounded down) below ``h_hi`` at
    which the sampled loop ``q'' = -kp q - kd dq`` (per joint, acceleration gains
    ``kp`` [1/s²], ``kd`` [1/s], command held over the step) is stable."""
    lo, hi = 0.0, float(h_hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _loop_stable(mid, kp, kd) else (lo, mid)
    return float(f"{lo * (1 - 1e-3):.3g}")


def check_loop_step(dt, kp, kd, controller, bandwidth) -> None:
    """Refuse a sample step at which the sampled controller cannot hold the plant.

    Per joint the loop is ``q'' = -kp q - kd dq`` (acceleration gains: the PD gains over
    the joint's smallest effective inertia, or the computed-torque gains), the command
    held over ``dt`` (zero-order hold).  Its one-step matrix
    ``[[1 - kp dt²/2, dt - kd dt²/2], [-kp dt, 1 - kd dt]]`` must have its eigenvalues
    inside the unit circle; for the critically damped PD (``kp = w²``, ``kd = 2 w``) the
    limit is exactly ``w dt = 1``.

    Raises
    ------
    SimulationError
        Naming ``dt``, the controller, ``bandwidth`` and the largest usable ``dt``.
    """
    if _loop_stable(dt, kp, kd):
        return
    hmax = largest_loop_step(kp, kd, dt)
    raise SimulationError(
        f"dt={dt:g} s is too long for the sampled {controller} controller "
        f"(bandwidth={bandwidth:g} rad/s): its command, held over a sample, makes the closed "
        f"loop unstable and the plant diverges; give dt < {hmax:g} s (for the default PD "
        "loop the limit is bandwidth x dt = 1)", parameter="dt")


def rk4_stable(z) -> np.ndarray:
    """Whether ``z = lambda h`` lies in classic RK4's stability region
    ``|1 + z + z²/2 + z³/6 + z⁴/24| <= 1``."""
    z = np.asarray(z, complex)
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) <= 1.0 + 1e-12


def check_plant_step(plant, dt, substeps) -> None:
    """Refuse an RK4 step ``dt / substeps`` the model-exchange plant cannot take.

    The plant's continuous states are linearised at the start (finite-difference
    Jacobian of the FMU's derivatives, inputs held); every eigenvalue ``lambda`` with
    ``Re lambda < 0`` (the plant's own damping, e.g. friction over a light inertia) must
    give ``lambda dt / substeps`` inside RK4's stability region.  FMUs that step
    themselves (co-simulation) are not checked.

    Raises
    ------
    SimulationError
        Naming ``dt``, ``substeps`` and the largest usable step.
    """
    if not hasattr(plant, "_f") or plant.nx == 0:
        return
    x0 = plant.x.copy()
    try:
        f0 = plant._f(plant.t, x0)
        J = np.empty((plant.nx, plant.nx))
        for i in range(plant.nx):
            e = 1e-6 * max(1.0, abs(x0[i]))
            xp = x0.copy()
            xp[i] += e
            J[:, i] = (plant._f(plant.t, xp) - f0) / e
    finally:
        plant._put(x0)
    if not np.all(np.isfinite(J)):
        return
    lam = np.linalg.eigvals(J)
    lam = lam[lam.real < 0]
    h = dt / substeps
    if lam.size == 0 or np.all(rk4_stable(lam * h)):
        return
    fast = float(np.max(np.abs(lam)))
    raise SimulationError(
        f"dt={dt:g} s with substeps={substeps}: an RK4 step of {h:g} s is outside the "
        f"stability region for the plant's fastest damped mode (|lambda| = {fast:.4g} 1/s; "
        f"RK4 needs |lambda| h <= 2.78 on the real axis); lower dt below "
        f"{2.78 * substeps / fast:.3g} s or raise substeps to at least "
        f"{int(np.ceil(dt * fast / 2.78))}", parameter=("dt", "substeps"))


def check_robot_matches(plant, robot, joints, fmu) -> None:
    """Refuse a controller model whose joints the FMU does not have (inputs ``tau_<j>``,
    states or outputs ``q_<j>``, ``dq_<j>``)."""
    J = [_ident(j) for j in joints]
    need = [f"{k}_{j}" for j in J for k in ("tau", "q", "dq")]
    missing = [n for n in need if n not in plant.vr]
    have = sorted(v[4:] for v in plant.vr if v.startswith("tau_") and not
                  v.startswith("tau_applied_"))
    if missing:
        raise RobotModelError(
            f"{fmu}: the model {getattr(robot, 'name', '')!r} has joints {list(joints)}, but "
            f"the FMU has no {missing[:3]}{'...' if len(missing) > 3 else ''} (its torque "
            f"inputs are for joints {have}); pass the robot the FMU was exported from, or "
            "none for an fditk FMU (its stored model)")
    if have and len(have) != len(J):
        raise RobotModelError(f"{fmu}: the FMU has {len(have)} joints {have} but the model "
                              f"{len(J)} {list(joints)}; pass the robot the FMU was "
                              "exported from")


def check_reference(reference, n, nv):
    """``(q, dq, ddq)`` as ``(n, nv)`` finite arrays, else a SimulationError."""
    try:
        q, dq, ddq = (np.asarray(a, float) for a in reference)
    except (TypeError, ValueError):
        raise SimulationError("reference must be three arrays (q, dq, ddq) of shape "
                                 f"(n_samples, n_joints) = ({n}, {nv})") from None
    for name, a in (("q", q), ("dq", dq), ("ddq", ddq)):
        if a.shape != (n, nv):
            raise SimulationError(f"reference {name} has shape {a.shape}; the time grid "
                                     f"(duration / dt + 1 samples) needs ({n}, {nv})")
        if not np.all(np.isfinite(a)):
            row = int(np.argwhere(~np.isfinite(a))[0][0])
            raise SimulationError(f"reference {name} has a NaN or infinite value at row "
                                     f"{row}")
    return q, dq, ddq
