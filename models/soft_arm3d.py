"""A three-segment pneumatic soft arm in 3D with the four faults of the soft-trunk paper.

The second plant of the observer bank, built to differ in structure from the planar
trunk (:mod:`fditk_models.soft_trunk`): three constant-curvature segments in series,
each bent by its own chamber in its own bending plane (azimuth ``phi_i`` = 0, 120,
240 deg), so the tip moves in 3D through the product of three rotations.

States and equations (SI units, pressures in kPa, bend angles ``theta_i`` in rad)::

    dp_i/dt  = (1 - b_i) (s k_p u_i(t - d) - p_i) / tau_i  -  b_i p_i / tau_vent
               tau_i = tau_fill while filling (target above p_i), tau_vent while venting
    J theta_i'' = -k (1 + (theta_i / theta_0)^2) theta_i - c theta_i' - h_i
                  + G p_i + G_c (p_{i-1} + p_{i+1}) - k_c (2 theta_i - theta_{i-1} - theta_{i+1})
    dh_i/dt  = sigma_h (theta_i' - |theta_i'| h_i / h_max)        (Dahl hysteresis)

``b_i`` = 1 when the supply of segment ``i`` is blocked (its chamber vents slowly
through the valve's exhaust), ``s`` the pump's pressure gain (1 healthy), ``d`` the
transport dead time.  Chambers couple through the shared wall (``G_c``) and the
segments through their joints (``k_c``); the Dahl friction state ``h_i`` is the
unmodelled hysteresis.  Tip position: the product of the segments' transforms, a
segment of length ``L`` bent by ``theta`` in plane ``phi`` moving its end by
``L [cos phi (1 - cos theta) / theta, sin phi (1 - cos theta) / theta, sin theta / theta]``
and rotating the frame by ``theta`` about ``(-sin phi, cos phi, 0)``.

Outputs (tip marker, 100 Hz): ``y_x, y_y, y_z`` [m] and ``y_vx, y_vy, y_vz`` [m/s] with
white noise; a displaced marker (fault 4) adds a constant offset to the position.
Inputs: ``u_1, u_2, u_3`` (valve commands 0..1).

Faults::

    seg2_blocked      fault 1: the supply of segment 2 is blocked
    seg3_blocked      fault 2: the supply of segment 3 is blocked
    pump_gain         fault 3: pump pressure +50 %
    marker_displaced  fault 4: the marker sits (6, -5, 4) mm off

The right-hand side and the output map are CasADi functions (:func:`arm_rhs`,
:func:`arm_outputs`); the simulation (:func:`simulate_arm`, RK4 at 1 kHz, inputs held)
and the FMU (:func:`arm_plant_dae`) use them.  None of it is the bank's model class.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from fditk.model.plant import rk4

from .soft_trunk import excitation as trunk_excitation
from .soft_trunk import fault_inputs

__all__ = ["ArmParams", "MODES", "FAULT_NUMBER", "OUTPUTS", "INPUTS", "arm_rhs",
           "arm_outputs", "simulate_arm", "excitation", "arm_log", "fault_case",
           "write_training_set", "arm_plant_dae", "export_fmu", "FMU_PLANT"]

OUTPUTS = ("x", "y", "z", "vx", "vy", "vz")
INPUTS = ("1", "2", "3")
NX = 12  # theta (3), theta' (3), p (3), h (3)

MODES = {
    "nominal": {},
    "seg2_blocked": {"block": (0.0, 1.0, 0.0)},
    "seg3_blocked": {"block": (0.0, 0.0, 1.0)},
    "pump_gain": {"gain": 1.5},
    "marker_displaced": {"offset": (0.006, -0.005, 0.004)},
}
FAULT_NUMBER = {"seg2_blocked": 1, "seg3_blocked": 2, "pump_gain": 3, "marker_displaced": 4}


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the arm (SI units, pressure in kPa)."""

    L: float = 0.1             # segment length [m]
    J: float = 2e-4            # segment inertia about its bending axis [kg m^2]
    k: float = 0.03            # bending stiffness [N m/rad]
    theta_0: float = 1.0       # stiffening angle [rad]
    c: float = 0.008           # bending damping [N m s/rad]
    k_c: float = 0.006         # joint coupling between neighbouring segments [N m/rad]
    G: float = 1.2e-3           # bending moment per kPa [N m/kPa]
    G_c: float = 1e-4          # moment per kPa of a neighbour's chamber [N m/kPa]
    k_p: float = 40.0          # chamber pressure per unit valve opening [kPa]
    tau_fill: float = 0.3      # fill time constant [s]
    tau_vent: float = 0.5      # vent time constant [s]
    dead_time: float = 0.2     # transport delay of the commands [s]
    sigma_h: float = 0.2       # Dahl stiffness [N m/rad]
    h_max: float = 6e-4        # Dahl friction moment [N m]
    noise_pos: float = 5e-4    # marker position noise SD [m]
    noise_vel: float = 5e-3    # marker velocity noise SD [m/s]


_PHI = (0.0, 2 * np.pi / 3, 4 * np.pi / 3)


def _sinc(x):
    """``sin(x) / x`` as its series to x^10 (|x| < 1.5: error < 2e-6; no 0/0)."""
    x2 = x * x
    return 1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42 * (1 - x2 / 72 * (1 - x2 / 110))))


def _segment(theta, phi, L):
    """``(d, R)``: the end of a segment bent by ``theta`` in plane ``phi`` (its frame)."""
    cp, sp = np.cos(phi), np.sin(phi)
    a = ca.sin(theta / 2) * _sinc(theta / 2)       # (1 - cos theta) / theta
    d = L * ca.vertcat(cp * a, sp * a, _sinc(theta))
    c, s = ca.cos(theta), ca.sin(theta)
    Rz = ca.DM([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    Ry = ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return d, ca.mtimes([Rz, Ry, Rz.T])


def tip_position(theta, par: ArmParams):
    """Tip position [m] of bend angles ``theta`` (3,) (CasADi expression)."""
    pos = ca.DM.zeros(3)
    R = ca.DM.eye(3)
    for i in range(3):
        d, Ri = _segment(theta[i], _PHI[i], par.L)
        pos = pos + ca.mtimes(R, d)
        R = ca.mtimes(R, Ri)
    return pos


def arm_rhs(par: ArmParams = ArmParams()) -> ca.Function:
    """``rhs(x[12], u[3], block[3], gain) -> dx[12]``, x = (theta, theta', p, h)."""
    x = ca.SX.sym("x", NX)
    u = ca.SX.sym("u", 3)
    b = ca.SX.sym("block", 3)
    s = ca.SX.sym("gain")
    th, om, p, h = x[0:3], x[3:6], x[6:9], x[9:12]
    target = s * par.k_p * u
    tau = ca.if_else(target > p, par.tau_fill, par.tau_vent)
    dp = (1 - b) * (target - p) / tau - b * p / par.tau_vent
    dom = []
    for i in range(3):
        nb = [j for j in (i - 1, i + 1) if 0 <= j < 3]
        coup = sum(th[i] - th[j] for j in nb)
        mom = (-par.k * (1 + (th[i] / par.theta_0) ** 2) * th[i] - par.c * om[i] - h[i]
               + par.G * p[i] + par.G_c * sum(p[j] for j in nb) - par.k_c * coup)
        dom.append(mom / par.J)
    dh = par.sigma_h * (om - ca.fabs(om) * h / par.h_max)
    return ca.Function("arm_rhs", [x, u, b, s], [ca.vertcat(om, *dom, dp, dh)],
                       ["x", "u", "block", "gain"], ["dx"])


def arm_outputs(par: ArmParams = ArmParams()) -> ca.Function:
    """``out(x[12], offset[3]) -> y[6]``: tip position (+ marker offset) and velocity."""
    x = ca.SX.sym("x", NX)
    off = ca.SX.sym("offset", 3)
    th, om = x[0:3], x[3:6]
    pos = tip_position(th, par)
    vel = ca.jtimes(pos, th, om)
    return ca.Function("arm_outputs", [x, off], [ca.vertcat(pos + off, vel)],
                       ["x", "offset"], ["y"])


@lru_cache(maxsize=8)
def _step(par, dt, substeps):
    f = arm_rhs(par)
    x = ca.SX.sym("x", NX)
    u, b, s = ca.SX.sym("u", 3), ca.SX.sym("b", 3), ca.SX.sym("s")
    xk = rk4(lambda _t, xx: f(xx, u, b, s), x, dt, substeps)
    return ca.Function("step", [x, u, b, s], [xk], ["x", "u", "block", "gain"], ["x_next"])


@lru_cache(maxsize=16)
def _accum(par, dt, substeps, n, kind):
    st = _step(par, dt, substeps)
    return st.mapaccum(n) if kind == "mapaccum" else st.fold(n)


def simulate_arm(t, u, *, mode="nominal", fault_time=None, params: ArmParams = None,
                 rng=None, noise=True, substeps=10):
    """Simulate the arm on the uniform grid ``t`` [s] with valve commands ``u`` (n, 3).

    Returns a dict of columns ``t``, ``y_x .. y_vz``, ``u_1 .. u_3`` plus ``state``
    ((n, 12), true) and ``fault_active`` ((n,) bool).  ``mode`` is one of :data:`MODES`,
    present from ``fault_time`` [s] (default: from the start).
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(MODES)}")
    par = params or ArmParams()
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    n = len(t)
    dt = round(float(t[1] - t[0]), 12)
    active, block, gain, off, ud = fault_inputs(MODES[mode], t, u, fault_time, 3,
                                                par.dead_time, dt)
    npre = int(np.ceil(5.0 / dt))          # start at rest under the first command
    x0 = np.zeros(NX)
    Fpre = _accum(par, dt, substeps, npre, "fold")
    x0 = np.asarray(Fpre(x0, np.tile(ud[:1].T, (1, npre)), np.tile(block[:1].T, (1, npre)),
                         np.full((1, npre), gain[0]))).ravel()
    X = np.asarray(_accum(par, dt, substeps, n, "mapaccum")(
        x0, ud.T, block.T, gain[None, :])).T
    X = np.vstack([x0, X[:-1]])
    Y = np.asarray(arm_outputs(par).map(n)(X.T, off.T)).T
    gen = np.random.default_rng(rng)
    sd = np.array([par.noise_pos] * 3 + [par.noise_vel] * 3) if noise else np.zeros(6)
    Y = Y + sd * gen.standard_normal(Y.shape)
    out = {"t": t}
    for i, nm in enumerate(OUTPUTS):
        out[f"y_{nm}"] = Y[:, i]
    for i in range(3):
        out[f"u_{i + 1}"] = u[:, i]
    out["state"] = X
    out["fault_active"] = active
    return out


def excitation(duration=30.0, rate=100.0, rng=None, n_sines=8, f_lo=0.05, f_hi=1.0):
    """Valve commands: per segment 0.5 plus a random multisine, within [0.1, 0.9]: the
    trunk's :func:`~fditk_models.soft_trunk.excitation` with more, slower and faster sines.

    Returns ``(t, u)``, ``u`` of shape ``(n, 3)``.
    """
    return trunk_excitation(duration, rate, rng, n_sines, f_lo, f_hi)


def arm_log(mode="nominal", *, duration=30.0, rate=100.0, seed=0, fault_time=None,
            params=None):
    """One simulated run (excitation + simulation); columns as :func:`simulate_arm`."""
    gen = np.random.default_rng(seed)
    t, u = excitation(duration, rate, gen)
    return simulate_arm(t, u, mode=mode, fault_time=fault_time, params=params, rng=gen)


def fault_case(mode, seed, *, duration=40.0, t_fault=(10.0, 25.0), params=None):
    """A test case: nominal, then ``mode`` from a random ``t_c`` in ``t_fault``;
    ``(columns, t_c)``."""
    gen = np.random.default_rng([seed, 7919])
    tc = float(np.round(gen.uniform(*t_fault), 2))
    return arm_log(mode, duration=duration, seed=[seed, 3], fault_time=tc,
                   params=params), tc


def write_training_set(root, n_per_mode=20, *, duration=30.0, seed=0, params=None,
                       modes=None):
    """Write ``root/<mode>/run_XX.csv`` (the ``fditk bank learn`` layout)."""
    from fditk.io import write_csv

    root = Path(root)
    for k, mode in enumerate(modes or MODES):
        for j in range(n_per_mode):
            log = arm_log(mode, duration=duration, seed=[seed, k, j], params=params)
            cols = {c: v for c, v in log.items() if c == "t" or c.startswith(("y_", "u_"))}
            write_csv(root / mode / f"run_{j:02d}.csv", cols, digits=10)
    return root


def arm_plant_dae(params: ArmParams = None, name="soft_arm3d") -> ca.DaeBuilder:
    """The arm as a CasADi ``DaeBuilder`` for FMU export.

    Inputs ``u_1..u_3`` and the fault inputs ``block_1..block_3``, ``pump_gain`` (start
    1), ``offset_x, offset_y, offset_z`` [m]; states ``theta_i, omega_i, p_i, h_i``;
    outputs ``y_x .. y_vz`` (the marker, noise-free).  The dead time is not in the FMU.
    """
    par = params or ArmParams()
    f = arm_rhs(par)
    g = arm_outputs(par)
    dae = ca.DaeBuilder(name)
    names = ([f"theta_{i}" for i in INPUTS] + [f"omega_{i}" for i in INPUTS]
             + [f"p_{i}" for i in INPUTS] + [f"h_{i}" for i in INPUTS])
    xs = [dae.add(nm, "output", {}) for nm in names]
    us = [dae.add(f"u_{i}", "input", {"start": 0.0}) for i in INPUTS]
    bs = [dae.add(f"block_{i}", "input", {"start": 0.0}) for i in INPUTS]
    s = dae.add("pump_gain", "input", {"start": 1.0})
    offs = [dae.add(f"offset_{c}", "input", {"start": 0.0}) for c in "xyz"]
    X = ca.vertcat(*xs)
    dx = f(X, ca.vertcat(*us), ca.vertcat(*bs), s)
    for i, xv in enumerate(xs):
        dae.eq(dae.der(xv), dx[i])
    Y = g(X, ca.vertcat(*offs))
    for i, nm in enumerate(OUTPUTS):
        v = dae.add(f"y_{nm}", "output", {})
        dae.eq(v, Y[i])
    return dae


def export_fmu(path, params: ArmParams = None, *, force: bool = False) -> Path:
    """The arm (:func:`arm_plant_dae`) as an FMI 3.0 model-exchange FMU (parameters in
    ``extra/org.fditk/soft_arm3d.toml``)."""
    from fditk.fmu.export import _ident, export_dae_fmu

    par = params or ArmParams()
    path = Path(path).resolve()
    text = "# fditk soft arm 3d parameters\n" + "".join(
        f"{k} = {v!r}\n" for k, v in asdict(par).items())
    return export_dae_fmu(arm_plant_dae, path, args=(par, _ident(path.stem)),
                          extra={"soft_arm3d.toml": text}, force=force)


class _FMUPlant:
    """Entry of the ``fditk.fmu_plants`` registry (see :mod:`fditk.registry`)."""

    description = "three-segment pneumatic soft arm in 3D (fill/vent, hysteresis, marker)"

    @property
    def notes(self):
        return [f"the arm's {ArmParams().dead_time} s dead time is not in the FMU; delay "
                "the commands u_1..u_3 in the master"]

    def export(self, path, *, force=False):
        return export_fmu(path, force=force)


FMU_PLANT = _FMUPlant()
