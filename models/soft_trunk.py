"""A reduced-order pneumatic soft trunk with the four faults of the soft-trunk paper.

The trunk bends in a plane.  Three parallel air chambers (left ``1``, middle ``2``,
right ``3``) run along it; each is filled through its own tube from one pump via a
valve whose opening ``u_i`` (0..1) is the command.  Pressurising the left chamber
lengthens the left side and bends the tip to the right (+x); all three extend it (+z).

States and equations (SI units, pressures in kPa)::

    dp_i/dt = (1 - b_i) (s k_p u_i(t - d) - p_i) / tau_p  -  b_i p_i / tau_leak
    m x''   = -k_x (1 + (x / l_x)^2) x - c_x x' + G_b (1 + z / l_z) (p_1 - p_3)
    m z''   = -k_z (z + kappa x^2) - c_z z' + G_z (p_1 + p_2 + p_3)

with ``b_i`` = 1 when tube ``i`` is blocked (the chamber no longer fills and bleeds
down through the valve's exhaust), ``s`` the pump's pressure gain (1 healthy), ``d``
a transport dead time (0 here; the lagged variant of :func:`lagged_params` has one).
The stiffness stiffens with bending, bending shortens the trunk (``kappa``) and the
lever of the chambers grows with extension, so ``f(y)`` and ``g(y)`` are nonlinear.

Outputs (the motion-capture tip marker, 100 Hz): ``y_x, y_z`` [m] tip displacement and
``y_vx, y_vz`` [m/s] its velocity, with white measurement noise; a displaced marker
(fault 4) adds a constant offset to the displacement.  Inputs: ``u_1, u_2, u_3``.

Faults (the paper's four modes)::

    tube1_blocked     fault 1: the left chamber's tube is blocked
    tube2_blocked     fault 2: the middle chamber's tube is blocked
    pump_voltage      fault 3: pump voltage up, actuator pressure gain x 1.5
    sensor_displaced  fault 4: the tip marker sits 4 mm off in x and -3 mm in z

The right-hand side is one CasADi function (:func:`trunk_rhs`); the direct
simulation (:func:`simulate_trunk`, RK4 at 1 kHz, zero-order-hold inputs) and the FMU
(:func:`trunk_plant_dae`) both use it.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from fditk.model.plant import rk4

__all__ = ["TrunkParams", "MODES", "FAULT_NUMBER", "trunk_rhs", "simulate_trunk",
           "excitation", "trunk_log", "write_training_set", "fault_case", "lagged_params",
           "trunk_plant_dae", "OUTPUTS", "INPUTS"]

OUTPUTS = ("x", "z", "vx", "vz")
INPUTS = ("1", "2", "3")

#: Mode name -> fault settings (``block`` per tube, pump ``gain``, sensor ``offset``).
MODES = {
    "nominal": {},
    "tube1_blocked": {"block": (1.0, 0.0, 0.0)},
    "tube2_blocked": {"block": (0.0, 1.0, 0.0)},
    "pump_voltage": {"gain": 1.5},
    "sensor_displaced": {"offset": (0.004, -0.003)},
}
#: The paper's fault numbers.
FAULT_NUMBER = {"tube1_blocked": 1, "tube2_blocked": 2, "pump_voltage": 3, "sensor_displaced": 4}


@dataclass(frozen=True)
class TrunkParams:
    """Physical parameters of the trunk (SI units, pressure in kPa)."""

    m: float = 0.1            # effective tip mass [kg]
    k_x: float = 20.0         # bending stiffness [N/m]
    l_x: float = 0.05         # bending stiffening length [m]
    c_x: float = 0.8          # bending damping [N s/m]
    k_z: float = 20.0         # axial stiffness [N/m]
    c_z: float = 0.8          # axial damping [N s/m]
    kappa: float = 5.0        # shortening by bending [1/m]
    l_z: float = 0.05         # lever growth with extension [m]
    G_b: float = 0.02         # bending force per kPa of differential pressure [N/kPa]
    G_z: float = 0.01         # axial force per kPa [N/kPa]
    k_p: float = 30.0         # chamber pressure per unit valve opening [kPa]
    tau_p: float = 0.01       # chamber fill time constant [s]
    tau_leak: float = 0.25    # bleed-down time constant of a blocked chamber [s]
    dead_time: float = 0.0    # transport delay of the commands [s]
    noise_pos: float = 5e-5   # marker position noise SD [m]
    noise_vel: float = 1e-3   # marker velocity noise SD [m/s]


def lagged_params(**over) -> TrunkParams:
    """The realistic pneumatic variant: 0.5 s transport dead time and 0.4 s chamber lags."""
    return replace(TrunkParams(dead_time=0.5, tau_p=0.4), **over)


#: Units of the parameters that enter the dynamics (the FMU's tunable parameters).
DYNAMIC_UNITS = {"m": "kg", "k_x": "N/m", "l_x": "m", "c_x": "N.s/m", "k_z": "N/m",
                 "c_z": "N.s/m", "kappa": "1/m", "l_z": "m", "G_b": "N/kPa", "G_z": "N/kPa",
                 "k_p": "kPa", "tau_p": "s", "tau_leak": "s"}


def trunk_dx(par, x, u, b, s):
    """The right-hand side as an expression: ``par`` holds floats or CasADi symbols (the
    FMU's tunable parameters), ``x`` (7), ``u`` (3), ``b`` (3), ``s`` as in :func:`trunk_rhs`."""
    px, pz, vx, vz = x[0], x[1], x[2], x[3]
    p = x[4:7]
    dp = (1 - b) * (s * par.k_p * u - p) / par.tau_p - b * p / par.tau_leak
    Fx = par.G_b * (1 + pz / par.l_z) * (p[0] - p[2])
    Fz = par.G_z * (p[0] + p[1] + p[2])
    ax = (-par.k_x * (1 + (px / par.l_x) ** 2) * px - par.c_x * vx + Fx) / par.m
    az = (-par.k_z * (pz + par.kappa * px ** 2) - par.c_z * vz + Fz) / par.m
    return ca.vertcat(vx, vz, ax, az, dp)


def trunk_rhs(par: TrunkParams = TrunkParams()) -> ca.Function:
    """``rhs(x[7], u[3], block[3], gain) -> dx[7]``, x = (x, z, vx, vz, p1, p2, p3)."""
    x = ca.SX.sym("x", 7)
    u = ca.SX.sym("u", 3)
    b = ca.SX.sym("block", 3)
    s = ca.SX.sym("gain")
    return ca.Function("trunk_rhs", [x, u, b, s], [trunk_dx(par, x, u, b, s)],
                       ["x", "u", "block", "gain"], ["dx"])


def _rk4_log(par, dt, substeps):
    """The sample step ``step(x, u, b, s) -> x_next``: :func:`fditk.model.plant.rk4` over
    ``dt`` with the inputs held (the FMU is stepped with the same integrator)."""
    f = trunk_rhs(par)
    x = ca.SX.sym("x", 7)
    u, b, s = ca.SX.sym("u", 3), ca.SX.sym("b", 3), ca.SX.sym("s")
    xk = rk4(lambda _t, xx: f(xx, u, b, s), x, dt, substeps)
    return ca.Function("step", [x, u, b, s], [xk], ["x", "u", "block", "gain"], ["x_next"])


@lru_cache(maxsize=32)
def _log_function(par, dt, substeps, n, kind):
    """The RK4 step over ``n`` samples: ``"mapaccum"`` (every state) or ``"fold"`` (last)."""
    step = _step_function(par, dt, substeps)
    return step.mapaccum(n) if kind == "mapaccum" else step.fold(n)


@lru_cache(maxsize=8)
def _step_function(par, dt, substeps):
    return _rk4_log(par, dt, substeps)


def fault_inputs(spec, t, u, fault_time, n_offset, dead_time, dt):
    """A mode's fault schedule on the grid ``t`` and the commands as the plant gets them.

    ``spec`` (a :data:`MODES` entry: ``block``, ``gain``, ``offset``) acts from
    ``fault_time`` on (from the start when None).  Returns ``active`` (n,), ``block``
    (n, 3), ``gain`` (n,), ``offset`` (n, ``n_offset``) and ``u`` delayed by ``dead_time``
    (held at its first value before).
    """
    n = len(t)
    active = np.ones(n, bool) if fault_time is None else t >= fault_time
    block = np.zeros((n, 3))
    gain = np.ones(n)
    off = np.zeros((n, n_offset))
    if "block" in spec:
        block[active] = spec["block"]
    if "gain" in spec:
        gain[active] = spec["gain"]
    if "offset" in spec:
        off[active] = spec["offset"]
    k = int(round(dead_time / dt))
    ud = np.vstack([np.repeat(u[:1], k, axis=0), u[:n - k]]) if k else u
    return active, block, gain, off, ud


def simulate_trunk(t, u, *, mode="nominal", fault_time=None, params: TrunkParams = None,
                   rng=None, noise=True, substeps=10):
    """Simulate the trunk on the sample grid ``t`` (uniform) with commands ``u``.

    Parameters
    ----------
    t : (n,) array, s
        Uniform sample times.
    u : (n, 3) array
        Valve commands, held over each sample interval.
    mode : str
        One of :data:`MODES`.
    fault_time : float, optional
        The fault starts at this time [s] (default: present from the start).
    params : TrunkParams, optional
    rng : int or numpy Generator, optional
        Seed of the measurement noise.
    noise : bool

    Returns
    -------
    dict
        ``t``, ``y_x``, ``y_z``, ``y_vx``, ``y_vz``, ``u_1..3`` columns, plus the true
        states under ``state`` ((n, 7) array) and ``fault_active`` ((n,) bool).
    """
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose from {list(MODES)}")
    par = params or TrunkParams()
    t = np.asarray(t, float)
    u = np.asarray(u, float)
    n = len(t)
    dt = float(t[1] - t[0])
    if np.max(np.abs(np.diff(t) - dt)) > 1e-9 * max(1.0, dt):
        raise ValueError("simulate_trunk needs a uniform time grid")
    dt_key = round(dt, 12)
    F = _log_function(par, dt_key, substeps, n, "mapaccum")
    active, block, gain, off, ud = fault_inputs(MODES[mode], t, u, fault_time, 2,
                                                par.dead_time, dt)
    # start at rest under the first command (no start-up transient): 3 s pre-roll
    x0 = np.zeros(7)
    x0[4:7] = (1 - block[0]) * gain[0] * par.k_p * ud[0]
    npre = int(np.ceil(3.0 / dt))
    Fpre = _log_function(par, dt_key, substeps, npre, "fold")
    x0 = np.asarray(Fpre(x0, np.tile(ud[:1].T, (1, npre)), np.tile(block[:1].T, (1, npre)),
                         np.full((1, npre), gain[0]))).ravel()
    X = np.asarray(F(x0, ud.T, block.T, gain[None, :])).T
    X = np.vstack([x0, X[:-1]])
    gen = np.random.default_rng(rng)
    npos, nvel = (par.noise_pos, par.noise_vel) if noise else (0.0, 0.0)
    out = {"t": t,
           "y_x": X[:, 0] + off[:, 0] + npos * gen.standard_normal(n),
           "y_z": X[:, 1] + off[:, 1] + npos * gen.standard_normal(n),
           "y_vx": X[:, 2] + nvel * gen.standard_normal(n),
           "y_vz": X[:, 3] + nvel * gen.standard_normal(n)}
    for i in range(3):
        out[f"u_{i + 1}"] = u[:, i]
    out["state"] = X
    out["fault_active"] = active
    return out


#: Commands for the lagged plant: eight sines per chamber up to 1.5 Hz.
RICH_EXCITATION = {"n_sines": 8, "f_lo": 0.05, "f_hi": 1.5}


def excitation(duration=30.0, rate=100.0, rng=None, n_sines=3, f_lo=0.1, f_hi=0.8):
    """Valve commands for one run: per chamber 0.5 plus a random multisine in [0.1, 0.9].

    Returns ``(t, u)`` with ``u`` of shape ``(n, 3)``.
    """
    gen = np.random.default_rng(rng)
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    u = np.empty((n, 3))
    for i in range(3):
        f = gen.uniform(f_lo, f_hi, n_sines)
        a = gen.dirichlet(np.ones(n_sines)) * 0.4
        ph = gen.uniform(0, 2 * np.pi, n_sines)
        u[:, i] = 0.5 + (a[None, :] * np.sin(2 * np.pi * f[None, :] * t[:, None] + ph)).sum(1)
    return t, u


def trunk_log(mode="nominal", *, duration=30.0, rate=100.0, seed=0, fault_time=None,
              params=None, excitation_kw=None):
    """One simulated run: excitation + simulation; columns as :func:`simulate_trunk`.

    ``excitation_kw`` goes to :func:`excitation` (default: :data:`RICH_EXCITATION` for a
    plant with a dead time, whose identification needs more than three slow sines).
    """
    gen = np.random.default_rng(seed)
    if excitation_kw is None:
        excitation_kw = RICH_EXCITATION if params is not None and params.dead_time > 0 else {}
    t, u = excitation(duration, rate, gen, **excitation_kw)
    return simulate_trunk(t, u, mode=mode, fault_time=fault_time, params=params, rng=gen)


def fault_case(mode, seed, *, duration=40.0, t_fault=(10.0, 25.0), params=None):
    """A test case: nominal, then ``mode`` from a random ``t_c`` in ``t_fault``.

    Returns ``(columns, t_c)``.
    """
    gen = np.random.default_rng([seed, 7919])
    tc = float(np.round(gen.uniform(*t_fault), 2))
    return trunk_log(mode, duration=duration, seed=seed, fault_time=tc, params=params), tc


def _csv_columns(log):
    return {k: v for k, v in log.items() if k == "t" or k.startswith(("y_", "u_"))}


def write_training_set(root, n_per_mode=20, *, duration=30.0, seed=0, params=None,
                       modes=None):
    """Write ``root/<mode>/run_XX.csv`` training logs (the ``fditk bank learn`` layout)."""
    from fditk.io import write_csv

    root = Path(root)
    for k, mode in enumerate(modes or MODES):
        for j in range(n_per_mode):
            log = trunk_log(mode, duration=duration, seed=[seed, k, j], params=params)
            write_csv(root / mode / f"run_{j:02d}.csv", _csv_columns(log), digits=10)
    return root


def trunk_plant_dae(params: TrunkParams = None, name="soft_trunk") -> ca.DaeBuilder:
    """The trunk as a CasADi ``DaeBuilder`` for FMU export.

    Inputs ``u_1..u_3`` (valve commands) and the fault inputs ``block_1..block_3``
    (1 = tube blocked), ``pump_gain`` (start 1), ``offset_x``, ``offset_z`` (marker
    displacement [m]); states (also outputs) ``x, z, vx, vz`` and the chamber pressures
    ``p_1..p_3`` [kPa]; outputs ``y_x, y_z, y_vx, y_vz`` (the marker, noise-free); the
    physical parameters of :data:`DYNAMIC_UNITS` as tunable parameters with units, their
    start values ``params``'.  A dead time is not part of the FMU (delay the commands in
    the master).
    """
    from types import SimpleNamespace

    par = params or TrunkParams()
    dae = ca.DaeBuilder(name)
    sym = SimpleNamespace(**{k: dae.add(k, "parameter", "tunable",
                                        {"start": float(getattr(par, k)), "unit": unit})
                             for k, unit in DYNAMIC_UNITS.items()})
    names = ["x", "z", "vx", "vz", "p_1", "p_2", "p_3"]
    xs = [dae.add(nm, "output", {}) for nm in names]
    us = [dae.add(f"u_{i}", "input", {"start": 0.0}) for i in INPUTS]
    bs = [dae.add(f"block_{i}", "input", {"start": 0.0}) for i in INPUTS]
    s = dae.add("pump_gain", "input", {"start": 1.0})
    ox = dae.add("offset_x", "input", {"start": 0.0})
    oz = dae.add("offset_z", "input", {"start": 0.0})
    dx = trunk_dx(sym, ca.vertcat(*xs), ca.vertcat(*us), ca.vertcat(*bs), s)
    for i, xv in enumerate(xs):
        dae.eq(dae.der(xv), dx[i])
    for nm, ex in (("y_x", xs[0] + ox), ("y_z", xs[1] + oz), ("y_vx", xs[2]),
                   ("y_vz", xs[3])):
        v = dae.add(nm, "output", {})
        dae.eq(v, ex)
    return dae


def export_fmu(path, params: TrunkParams = None, *, force: bool = False) -> Path:
    """The soft trunk plant (:func:`trunk_plant_dae`) as an FMI 3.0 model-exchange FMU.

    The parameters travel inside as ``extra/org.fditk/soft_trunk.toml``; an existing
    ``path`` raises :class:`fditk.errors.OutputExistsError` unless ``force``.
    """
    from dataclasses import asdict

    from fditk.fmu.export import _ident, export_dae_fmu

    par = params or TrunkParams()
    path = Path(path).resolve()
    text = "# fditk soft trunk parameters\n" + "".join(
        f"{k} = {v!r}\n" for k, v in asdict(par).items())
    return export_dae_fmu(trunk_plant_dae, path, args=(par, _ident(path.stem)),
                          extra={"soft_trunk.toml": text}, force=force)


class _FMUPlant:
    """Entry of the ``fditk.fmu_plants`` registry (see :mod:`fditk.registry`)."""

    def __init__(self, description, params):
        self.description = description
        self._params = params

    @property
    def notes(self):
        par = self._params()
        if par.dead_time:
            return [f"the plant's {par.dead_time} s dead time is not in the FMU; delay the "
                    "commands u_1..u_3 in the master"]
        return []

    def export(self, path, *, force=False):
        return export_fmu(path, self._params(), force=force)


FMU_PLANT = _FMUPlant("planar pneumatic soft trunk (three chambers, marker)", TrunkParams)
FMU_PLANT_LAGGED = _FMUPlant("soft trunk with a 0.5 s input dead time and lagged chambers",
                             lagged_params)
