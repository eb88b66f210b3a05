"""Fault schedules of a co-simulation: ``KIND@TARGET:T0-T1[:VALUE]`` specs parsed and
checked (:func:`parse_fault`, :func:`check_fault`), checked against a run
(:func:`check_faults`), and turned into the plant's fault inputs (:func:`fault_inputs`).

* ``actuator_loss@JOINT:8.0-9.0:0.5``: the actuator loses that fraction (1 = total);
* ``bias@JOINT:2-3:1.5``: adds 1.5 N m;
* ``collision@LINK:5-5.3:10,0,-5``: a force [N] on the FMU's contact link;
* ``sensor_bias@x:4-6:0.5``: the force sensor reads 0.5 N too much on x (y, z).
"""
from __future__ import annotations

import numpy as np

from fditk.errors import EffectError, FMUError

__all__ = ["parse_fault", "check_fault", "check_faults", "fault_inputs"]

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
    if isinstance(faults, (str, dict)):
        faults = [faults]                   # one fault given alone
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
                           "it with a contact link (contact_link=...)", parameter="contact_link")
        if f["kind"] == "collision":
            if contact_link is not None and f["target"] != contact_link:
                other = f" (or export the FMU with contact_link={f['target']})" \
                    if f["target"] in links else \
                    " ('{}' is a joint; a collision acts on a link)".format(f["target"]) \
                    if f["target"] in joints else ""
                raise EffectError(f"{name}: the FMU takes contact forces on {contact_link!r} "
                                  f"only, not on {f['target']!r}; write "
                                  f"collision@{contact_link}:...{other}",
                                  parameter="contact_link")
            if contact_link is None and f["target"] not in links:
                raise EffectError(f"{name}: unknown link {f['target']!r}; a collision targets "
                                  f"the FMU's contact link, one of the links {list(links)}")
        if f["start"] >= duration:
            raise EffectError(f"{name}: the window {f['start']:g}-{f['end']:g} s starts at or "
                              f"after the end of the run (duration={duration:g} s): the "
                              "fault would never act; move it inside the run or lengthen "
                              "the duration", parameter="duration")
        if f["end"] > duration:
            raise EffectError(f"{name}: the window {f['start']:g}-{f['end']:g} s ends after "
                              f"the run (duration={duration:g} s); end it at or before "
                              f"{duration:g} s or lengthen the duration", parameter="duration")
        out.append(f)
    return out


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
