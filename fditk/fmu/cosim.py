"""Closed-loop co-simulation: an FMU plant stepped with fmpy, a Python controller, and the
momentum residual running online at every step, on a fault schedule.

Fault specs (CLI ``--fault``): ``KIND@TARGET:T0-T1[:VALUE]`` with

* ``actuator_loss@JOINT:8.0-9.0:0.5``: the actuator loses that fraction (1 = total);
* ``bias@JOINT:2-3:1.5``: adds 1.5 N m;
* ``collision@LINK:5-5.3:10,0,-5``: a force [N] on the FMU's contact link;
* ``sensor_bias@x:4-6:0.5``: the force sensor reads 0.5 N too much on x (y, z).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fditk.errors import EffectError, FMUError, ResidualInputError, RobotModelError
from fditk.fmu.export import _ident
from fditk.fmu.stepping import open_plant

__all__ = ["parse_fault", "check_fault", "check_faults", "check_run", "cosimulate",
           "CosimResult"]


_KINDS = ("actuator_loss", "bias", "collision", "sensor_bias")
_EXAMPLE = "actuator_loss@joint2:8.0-9.0:0.5"


def parse_fault(spec: str) -> dict:
    """A fault dict from ``KIND@TARGET:T0-T1[:VALUE]`` (see the module docstring).

    The syntax and the value are checked here: a finite window ``0 <= T0 < T1`` [s]; an
    ``actuator_loss`` fraction in ``(0, 1]`` (default 1, total loss); a ``bias`` [N m]
    and a ``sensor_bias`` [N] need their value; a ``collision`` three force components
    [N]; every value finite.  Targets and the window against the run are checked by
    :func:`check_faults`.

    Raises
    ------
    EffectError
        Naming the spec, what is wrong and the valid form.
    """
    if not isinstance(spec, str):
        raise EffectError(f"fault {spec!r}: give a string KIND@TARGET:T0-T1[:VALUE] or a "
                          "dict with kind, target, start, end, value")
    try:
        head, window, *rest = spec.split(":")
        kind, target = head.split("@")
        t0, t1 = (float(x) for x in window.split("-"))
    except ValueError:
        raise EffectError(f"fault {spec!r}: expected KIND@TARGET:T0-T1[:VALUE], e.g. "
                          f"{_EXAMPLE}") from None
    if len(rest) > 1:
        raise EffectError(f"fault {spec!r}: expected KIND@TARGET:T0-T1[:VALUE], e.g. "
                          f"{_EXAMPLE} (one ':' before the value)")
    try:
        vals = [float(x) for x in rest[0].split(",")] if rest else None
    except ValueError:
        raise EffectError(f"fault {spec!r}: {rest[0]!r} is not a number") from None
    if kind == "collision":
        value = vals
    elif vals is not None and len(vals) != 1:
        raise EffectError(f"fault {spec!r}: a {kind} takes one value, got {rest[0]!r}")
    else:
        value = None if vals is None else vals[0]
    return check_fault({"kind": kind, "target": target, "start": t0, "end": t1,
                        "value": value}, spec)


def check_fault(f: dict, spec=None) -> dict:
    """The fault dict ``f`` checked and completed (default ``actuator_loss`` value 1);
    ``spec`` names it in errors.  See :func:`parse_fault` for the rules."""
    spec = f"fault {spec!r}" if spec is not None else f"fault {f!r}"
    missing = {"kind", "target", "start", "end"} - set(f)
    if missing:
        raise EffectError(f"{spec}: missing {sorted(missing)}; a fault has kind, target, "
                          "start, end [s] and value")
    kind, target = f["kind"], str(f["target"])
    if kind not in _KINDS:
        raise EffectError(f"{spec}: unknown kind {kind!r}; use actuator_loss, bias, "
                          "collision or sensor_bias")
    if kind == "sensor_bias" and target not in ("x", "y", "z"):
        raise EffectError(f"{spec}: a sensor_bias targets a force axis x, y or z, not "
                          f"{target!r}")
    try:
        t0, t1 = float(f["start"]), float(f["end"])
    except (TypeError, ValueError):
        raise EffectError(f"{spec}: the window {f['start']!r}-{f['end']!r} is not two "
                          "numbers [s]") from None
    if not (np.isfinite(t0) and np.isfinite(t1)):
        raise EffectError(f"{spec}: the window {t0}-{t1} is not finite; give start and "
                          "end times in s, e.g. 8.0-9.0")
    if t0 < 0:
        raise EffectError(f"{spec}: the window starts at {t0} s, before the co-simulation "
                          "(t = 0); give 0 <= T0 < T1")
    if t1 <= t0:
        raise EffectError(f"{spec}: the window {t0}-{t1} is empty; give T0 < T1 [s]")
    value = f.get("value")
    if kind == "actuator_loss":
        value = 1.0 if value is None else value
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise EffectError(f"{spec}: the lost fraction {value!r} is not a number") from None
        if not 0 < value <= 1:
            raise EffectError(f"{spec}: the lost fraction {value:g} is outside (0, 1]; 1 is "
                              "a total loss, 0.5 half the torque (a torque added to the "
                              "command is a bias)")
    elif kind in ("bias", "sensor_bias"):
        unit = "N m" if kind == "bias" else "N"
        if value is None:
            raise EffectError(f"{spec}: a {kind} needs its value [{unit}], e.g. "
                              f"{kind}@{target}:{t0:g}-{t1:g}:1.5")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise EffectError(f"{spec}: the value {value!r} is not a number [{unit}]") from None
        if not np.isfinite(value):
            raise EffectError(f"{spec}: the value {value} is not finite [{unit}]")
    else:
        try:
            value = [float(v) for v in (value if value is not None else [])]
        except (TypeError, ValueError):
            value = []
        if len(value) != 3:
            raise EffectError(f"{spec}: a collision needs a force Fx,Fy,Fz [N], e.g. "
                              f"collision@{target}:{t0:g}-{t1:g}:10,0,-5")
        if not np.all(np.isfinite(value)):
            raise EffectError(f"{spec}: the force {value} is not finite [N]")
    return {"kind": kind, "target": target, "start": t0, "end": t1, "value": value}


#: Largest number of samples a co-simulation records (duration / dt + 1).
MAX_SAMPLES = 10_000_000


def _number(name, value, err=ResidualInputError):
    try:
        return float(value)
    except (TypeError, ValueError):
        raise err(f"{name}={value!r} is not a number") from None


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
    ResidualInputError
        Naming the parameter, its value, the valid range and what to change.
    """
    from fditk.residuals._inputs import KDT_LIMIT, largest_gain

    if controller not in ("pd", "computed_torque"):
        raise ResidualInputError(f"controller={controller!r}; choose 'pd' or "
                                 "'computed_torque'")
    if method not in ("trapezoid", "euler"):
        raise ResidualInputError(f"method={method!r}; choose 'trapezoid' or 'euler'")
    duration, dt = _number("duration", duration), _number("dt", dt)
    if not (np.isfinite(duration) and duration > 0):
        raise ResidualInputError(f"duration={duration:g} s: the co-simulation needs a finite, "
                                 "positive duration, e.g. duration=10")
    if not (np.isfinite(dt) and dt > 0):
        raise ResidualInputError(f"dt={dt:g} s: the sample step must be finite and positive "
                                 "(e.g. dt=0.001)")
    if dt > duration:
        raise ResidualInputError(f"dt={dt:g} s is longer than duration={duration:g} s: the "
                                 "run would hold one sample; give dt <= duration (typically "
                                 "dt=0.001)")
    n = int(np.floor(duration / dt + 0.5)) + 1
    if n > MAX_SAMPLES:
        raise ResidualInputError(f"duration={duration:g} s at dt={dt:g} s makes {n} samples, "
                                 f"more than {MAX_SAMPLES}; shorten the duration or raise dt")
    bandwidth = _number("bandwidth", bandwidth)
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise ResidualInputError(f"bandwidth={bandwidth:g} rad/s must be finite and positive")
    if controller == "pd" and bandwidth * dt >= 1.0:
        # the PD loop over the smallest effective inertia is q'' = -w² q - 2 w dq, held over
        # a sample: stable exactly while w dt < 1 (check_loop_step)
        raise ResidualInputError(
            f"dt={dt:g} s is too long for the sampled pd controller (bandwidth={bandwidth:g} "
            f"rad/s): with its command held over a sample the closed loop is unstable for "
            f"bandwidth x dt >= 1 and the plant diverges; give dt < {1.0 / bandwidth:.3g} s "
            "(typically dt=0.001)")
    gain = _number("gain", gain)
    if not (np.isfinite(gain) and gain > 0):
        raise ResidualInputError(f"gain={gain:g} 1/s: the residual gain must be finite and "
                                 "positive (default 50)")
    if gain * dt >= KDT_LIMIT:
        raise ResidualInputError(
            f"gain={gain:g} 1/s with dt={dt:g} s: K dt = {gain * dt:.3g} >= 2, where the "
            "residual's discrete recursion diverges (euler) or oscillates (trapezoid); lower "
            f"dt below {KDT_LIMIT / gain:.3g} s, or lower the gain to at most "
            f"{largest_gain(dt):g} 1/s (a residual filters well below 2 / dt)")
    noise_dq = _number("noise_dq", noise_dq)
    if not (np.isfinite(noise_dq) and noise_dq >= 0):
        raise ResidualInputError(f"noise_dq={noise_dq:g} rad/s: the velocity noise's standard "
                                 "deviation must be finite and >= 0")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or \
            substeps < 1:
        raise ResidualInputError(f"substeps={substeps!r}: give an integer >= 1 (RK4 steps "
                                 "per sample)")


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
    ResidualInputError
        Naming ``dt``, the controller, ``bandwidth`` and the largest usable ``dt``.
    """
    if _loop_stable(dt, kp, kd):
        return
    hmax = largest_loop_step(kp, kd, dt)
    raise ResidualInputError(
        f"dt={dt:g} s is too long for the sampled {controller} controller "
        f"(bandwidth={bandwidth:g} rad/s): its command, held over a sample, makes the closed "
        f"loop unstable and the plant diverges; give dt < {hmax:g} s (for the default PD "
        "loop the limit is bandwidth x dt = 1)")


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
    ResidualInputError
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
    raise ResidualInputError(
        f"dt={dt:g} s with substeps={substeps}: an RK4 step of {h:g} s is outside the "
        f"stability region for the plant's fastest damped mode (|lambda| = {fast:.4g} 1/s; "
        f"RK4 needs |lambda| h <= 2.78 on the real axis); lower dt below "
        f"{2.78 * substeps / fast:.3g} s or raise substeps to at least "
        f"{int(np.ceil(dt * fast / 2.78))}")


def check_faults(faults, duration, joints, *, has_force_input, contact_link, links,
                 fmu="the FMU") -> list:
    """The schedule ``faults`` (specs or dicts) checked against the run.

    Actuator faults name one of ``joints``; a ``collision`` names the FMU's contact link
    (``contact_link``, when the FMU records it; else one of ``links``) and needs the
    FMU's force inputs, as does a ``sensor_bias``; every window lies within
    ``[0, duration]`` s.

    Raises
    ------
    EffectError
        Naming the fault, the target or window, and the valid choices.
    FMUError
        The FMU has no contact force inputs.
    """
    out = []
    for f in faults:
        spec = f if isinstance(f, str) else None
        f = parse_fault(f) if isinstance(f, str) else check_fault(dict(f))
        name = f"fault {spec!r}" if spec else f"fault {f['kind']}@{f['target']}"
        if f["kind"] in ("actuator_loss", "bias") and f["target"] not in joints:
            hint = " (a link takes a collision)" if f["target"] in links else ""
            raise EffectError(f"{name}: unknown joint {f['target']!r}{hint}; an actuator "
                              f"fault targets one of the joints {list(joints)}")
        if f["kind"] in ("collision", "sensor_bias") and not has_force_input:
            raise FMUError(f"{fmu}: has no contact force inputs F_x..F_z for {name}; export "
                           "it with a contact link (contact_link=...)")
        if f["kind"] == "collision":
            if contact_link is not None and f["target"] != contact_link:
                other = f" (or export the FMU with contact_link={f['target']})" \
                    if f["target"] in links else \
                    " ('{}' is a joint; a collision acts on a link)".format(f["target"]) \
                    if f["target"] in joints else ""
                raise EffectError(f"{name}: the FMU takes contact forces on {contact_link!r} "
                                  f"only, not on {f['target']!r}; write "
                                  f"collision@{contact_link}:...{other}")
            if contact_link is None and f["target"] not in links:
                raise EffectError(f"{name}: unknown link {f['target']!r}; a collision targets "
                                  f"the FMU's contact link, one of the links {list(links)}")
        if f["start"] >= duration:
            raise EffectError(f"{name}: the window {f['start']:g}-{f['end']:g} s starts at or "
                              f"after the end of the run (duration={duration:g} s): the "
                              "fault would never act; move it inside the run or lengthen "
                              "the duration")
        if f["end"] > duration:
            raise EffectError(f"{name}: the window {f['start']:g}-{f['end']:g} s ends after "
                              f"the run (duration={duration:g} s); end it at or before "
                              f"{duration:g} s or lengthen the duration")
        out.append(f)
    return out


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


def fault_inputs(faults, t: float, joints: list) -> tuple:
    """The plant's fault inputs at time ``t`` [s] under the schedule ``faults``.

    Returns
    -------
    scale, bias : (nv,) arrays
        Actuator effectiveness and added torque [N m].
    F, Fbias : (3,) arrays, N
        Contact force (world axes) and force-sensor bias.
    """
    nv = len(joints)
    scale, bias, F, Fb = np.ones(nv), np.zeros(nv), np.zeros(3), np.zeros(3)
    for f in faults:
        if f["start"] <= t < f["end"]:
            if f["kind"] == "actuator_loss":
                scale[joints.index(f["target"])] = 1.0 - f["value"]
            elif f["kind"] == "bias":
                bias[joints.index(f["target"])] += f["value"]
            elif f["kind"] == "sensor_bias":
                Fb["xyz".index(f["target"])] += f["value"]
            else:
                F = np.asarray(f["value"], float)
    return scale, bias, F, Fb


def _check_reference(reference, n, nv):
    """``(q, dq, ddq)`` as ``(n, nv)`` finite arrays, else a ResidualInputError."""
    try:
        q, dq, ddq = (np.asarray(a, float) for a in reference)
    except (TypeError, ValueError):
        raise ResidualInputError("reference must be three arrays (q, dq, ddq) of shape "
                                 f"(n_samples, n_joints) = ({n}, {nv})") from None
    for name, a in (("q", q), ("dq", dq), ("ddq", ddq)):
        if a.shape != (n, nv):
            raise ResidualInputError(f"reference {name} has shape {a.shape}; the time grid "
                                     f"(duration / dt + 1 samples) needs ({n}, {nv})")
        if not np.all(np.isfinite(a)):
            row = int(np.argwhere(~np.isfinite(a))[0][0])
            raise ResidualInputError(f"reference {name} has a NaN or infinite value at row "
                                     f"{row}")
    return q, dq, ddq


def _diverged(tk, joints, q, dq, dt, substeps, faults, cause=None):
    """The error of a run whose plant state or online residual left the finite numbers."""
    bad = [f"{k}_{j}" for k, arr in (("q", q), ("dq", dq)) for j, v in zip(joints, arr)
           if not np.isfinite(v) or abs(v) > 1e150]
    what = f"the plant state {bad} is not finite" if bad else \
        f"the online residual refused the sample ({cause})"
    active = [f"{f['kind']}@{f['target']}" for f in faults if f["start"] <= tk < f["end"]]
    return ResidualInputError(
        f"the co-simulation diverged at t = {tk:.6g} s: {what}; lower the sample step "
        f"(now dt={dt:g} s) or raise the RK4 steps per sample (now substeps={substeps}), "
        "and check the model and the size of the faults"
        + (f" (active then: {active})" if active else ""))


@dataclass
class CosimResult:
    """What a co-simulation recorded: the standard log plus the online residual.

    Attributes
    ----------
    t : (n,) array, s
    q, dq : (n, nv) arrays, rad, rad/s
        Measured joint positions and velocities (``dq`` with the measurement noise).
    tau : (n, nv) array, N m
        Commanded torques.
    tau_applied : (n, nv) array, N m
        Torques the faulty actuators applied.
    r : (n, nv) array, N m
        The online momentum residual.
    joints : list of str
    faults : list of dict
        The fault schedule (:func:`parse_fault` dicts).
    F_meas : (n, 3) array, N, optional
        The FMU's force sensor, if it has one.
    fmu : str
        The FMU co-simulated.
    controller : str
    method : str
        The residual's discretization (``"euler"`` or ``"trapezoid"``).
    gain : float, 1/s
        The residual gain ``K``.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tau_applied: np.ndarray
    r: np.ndarray
    joints: list
    faults: list = field(default_factory=list)
    F_meas: np.ndarray | None = None
    fmu: str = ""
    controller: str = "pd"
    method: str = "trapezoid"
    gain: float = 50.0

    def columns(self) -> dict:
        """Columns of the standard log (``t, q_*, dq_*, tau_*``) plus ``tau_applied_*``,
        ``r_*`` and ``F_meas_*``."""
        cols = {"t": self.t}
        for kind, arr in (("q", self.q), ("dq", self.dq), ("tau", self.tau),
                          ("tau_applied", self.tau_applied), ("r", self.r)):
            for i, j in enumerate(self.joints):
                cols[f"{kind}_{j}"] = arr[:, i]
        if self.F_meas is not None:
            for i, a in enumerate("xyz"):
                cols[f"F_meas_{a}"] = self.F_meas[:, i]
        return cols

    def residual_rms(self) -> dict:
        """RMS of the online residual per joint [N m]."""
        return {j: float(np.sqrt(np.mean(self.r[:, i] ** 2)))
                for i, j in enumerate(self.joints)}

    def summary(self) -> str:
        """The text ``fditk cosim`` prints."""
        duration = float(self.t[-1] - self.t[0])
        lines = [f"co-simulated {self.fmu} for {duration:g} s ({self.t.size} steps), "
                 f"controller {self.controller}, residual {self.method}, faults: "
                 f"{[f['kind'] + '@' + f['target'] for f in self.faults]}"]
        for j, v in self.residual_rms().items():
            lines.append(f"  online residual RMS {j:24s} {v:.4f} N m")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The JSON of ``fditk cosim`` (strict: finite numbers only)."""
        return {"fmu": str(self.fmu), "joints": list(self.joints), "samples": int(self.t.size),
                "duration_s": float(self.t[-1]), "faults": self.faults,
                "residual_rms": self.residual_rms(), "method": self.method,
                "gain": np.asarray(self.gain, float).tolist(), "controller": self.controller}

    def plot(self, ax=None):
        """The online residual and ``tau_applied - tau`` per joint; returns the lines."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(len(self.joints), 1, sharex=True, squeeze=False)
            ax = ax[:, 0]
        axes = np.atleast_1d(ax)
        if axes.size == 1 and len(self.joints) > 1:
            axes = np.repeat(axes, len(self.joints))
        lines = []
        for i, (a, j) in enumerate(zip(axes, self.joints)):
            lines += a.plot(self.t, self.tau_applied[:, i] - self.tau[:, i], color="0.6", lw=2,
                            label=f"applied - commanded {j}")
            lines += a.plot(self.t, self.r[:, i], label=f"online residual {j}")
            a.set_ylabel("[N m]")
        axes[-1].set_xlabel("t [s]")
        return lines


def cosimulate(fmu_path, robot=None, *, duration=10.0, dt=1e-3, controller="pd", faults=(),
               gain=50.0, reference=None, rng=0, bandwidth=20.0, noise_dq=0.0,
               method="trapezoid", substeps=2) -> CosimResult:
    """Run the FMU plant in closed loop with a controller and the online residual.

    Parameters
    ----------
    fmu_path : path
        An FMI 3.0 model-exchange FMU (fditk's) or an FMI 2.0 co-simulation FMU (another
        tool's, e.g. pythonfmu) with inputs ``tau_<joint>`` and outputs ``q_<joint>``,
        ``dq_<joint>``; ``scale_``/``bias_``/``F_x..z`` inputs enable the faults.
    robot : Robot, optional
        The controller's and residual's model (default: the model stored in the FMU).
    duration, dt : float, s
    controller : {"pd", "computed_torque"}
        PD with gravity and feed-forward of the reference, or computed torque.
    faults : sequence of dict or str
        Fault specs (:func:`parse_fault`).
    gain : float
        Residual gain K [1/s].
    reference : (q, dq, ddq) arrays, optional
        Each ``(n, nv)`` on the time grid [rad, rad/s, rad/s²].  Default: an exciting
        Fourier trajectory inside the joint limits.
    rng : int
        Seed of the default reference and of the measurement noise.
    bandwidth : float, rad/s
        Controller bandwidth: ``kp = bandwidth² m_i``, ``kd = 2 bandwidth m_i``.
    noise_dq : float, rad/s
        Standard deviation of white noise on the measured velocities.
    method : {"trapezoid", "euler"}
        Discretization of the residual generator
        (:class:`fditk.residuals.momentum.MomentumResidual`).
    substeps : int
        RK4 steps per sample of a model-exchange FMU (:meth:`FMUPlant.step`).

    Returns
    -------
    CosimResult

    Raises
    ------
    ResidualInputError
        A parameter out of range (:func:`check_run`), a ``dt`` the sampled controller
        or the plant's RK4 cannot take (:func:`check_loop_step`,
        :func:`check_plant_step`), or a run that diverges (the time and what to change).
    EffectError
        A fault that cannot act as given (:func:`parse_fault`, :func:`check_faults`).
    RobotModelError
        A model whose joints the FMU does not have.
    FMUError
        An FMU that cannot be read or run here.
    """
    from fditk.model.dynamics import SymbolicDynamics
    from fditk.model.trajectory import effective_inertia, fourier_trajectory
    from fditk.residuals.momentum import MomentumResidual

    check_run(duration, dt, gain, bandwidth=bandwidth, noise_dq=noise_dq, substeps=substeps,
              controller=controller, method=method)
    duration, dt = float(duration), float(dt)
    plant = open_plant(fmu_path)
    try:
        if robot is None:
            robot = plant.fditk_model()
            if robot is None:
                raise FMUError(f"{fmu_path}: not made by fditk; pass the robot model "
                               "(--robot or --model)")
        joints = robot.joint_names
        J = [_ident(j) for j in joints]
        nv = robot.nv
        check_robot_matches(plant, robot, joints, fmu_path)
        faults = check_faults(faults, duration, joints, has_force_input="F_x" in plant.vr,
                              contact_link=plant.contact_link(), links=robot.link_names(),
                              fmu=fmu_path)
        t = np.arange(0.0, duration + dt / 2, dt)
        n = t.size
        for f in faults:
            if not np.any((t >= f["start"]) & (t < f["end"])):
                raise EffectError(
                    f"fault {f['kind']}@{f['target']}: the window {f['start']:g}-{f['end']:g}"
                    f" s holds no sample time (dt={dt:g} s), so the fault would never act; "
                    "widen the window to at least one sample step, or lower dt")
        if reference is None:
            q_r, dq_r, ddq_r = fourier_trajectory(robot, t, rng=rng, amplitude=0.4)
        else:
            q_r, dq_r, ddq_r = _check_reference(reference, n, nv)
        idyn = SymbolicDynamics(robot).inverse_dynamics()
        m_eff = effective_inertia(robot, q_r, samples=20)
        kp, kd = bandwidth**2 * m_eff, 2 * bandwidth * m_eff
        # the loop per joint in accelerations: PD torques over the smallest effective
        # inertia, computed torque's gains as they are
        check_loop_step(dt, kp / m_eff if controller == "pd" else kp,
                        kd / m_eff if controller == "pd" else kd, controller, bandwidth)
        online = MomentumResidual(robot, gain, method=method).online()
        plant.set_initial(J, q_r[0], dq_r[0])        # model exchange: on the reference
        check_plant_step(plant, dt, substeps)
        Q, DQ, TAU, TAP, R = (np.zeros((n, nv)) for _ in range(5))
        has_ft = "F_meas_x" in plant.vr
        FM = np.zeros((n, 3)) if has_ft else None
        gen_noise = np.random.default_rng(rng)
        for k in range(n):
            qk, dqk = plant.read(J)
            if not (np.all(np.isfinite(qk)) and np.all(np.isfinite(dqk))):
                raise _diverged(t[k], joints, qk, dqk, dt, substeps, faults)
            dqm = dqk + (noise_dq * gen_noise.standard_normal(nv) if noise_dq else 0.0)
            if controller == "computed_torque":
                a = ddq_r[k] + kp * (q_r[k] - qk) + kd * (dq_r[k] - dqm)
                tau = np.array(idyn(qk, dqm, a)).ravel()
            else:
                tau = np.array(idyn(q_r[k], dq_r[k], ddq_r[k])).ravel() + kp * (q_r[k] - qk) \
                    + kd * (dq_r[k] - dqm)
            scale, bias, F, Fb = fault_inputs(faults, t[k], joints)
            plant.set([f"tau_{j}" for j in J], tau)
            if "scale_" + J[0] in plant.vr:
                plant.set([f"scale_{j}" for j in J], scale)
            elif np.any(scale != 1):
                # no effectiveness input: a loss is applied as the equivalent bias
                bias = bias + (scale - 1.0) * tau
            if "bias_" + J[0] in plant.vr:
                plant.set([f"bias_{j}" for j in J], bias)
            elif np.any(bias != 0):
                raise FMUError(f"{fmu_path}: has no bias_<joint> (or scale_<joint>) inputs "
                               "for actuator faults")
            if "F_x" in plant.vr:
                plant.set(["F_x", "F_y", "F_z"], F)
            if has_ft:
                plant.set(["Fbias_x", "Fbias_y", "Fbias_z"], Fb)
                FM[k] = plant.get(["F_meas_x", "F_meas_y", "F_meas_z"])
            try:
                R[k] = online.step(t[k], qk, dqm, tau)
            except ResidualInputError as exc:
                raise _diverged(t[k], joints, qk, dqk, dt, substeps, faults, exc) from None
            Q[k], DQ[k], TAU[k] = qk, dqm, tau
            TAP[k] = plant.get([f"tau_applied_{j}" for j in J]) if f"tau_applied_{J[0]}" in \
                plant.vr else scale * tau + bias
            if k + 1 < n:
                plant.step(t[k + 1] - t[k], substeps)
        return CosimResult(t, Q, DQ, TAU, TAP, R, joints, faults, FM, fmu=str(fmu_path),
                           controller=controller, method=method, gain=gain)
    finally:
        plant.close()
