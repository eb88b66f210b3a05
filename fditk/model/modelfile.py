"""Model files: a robot source plus the physical effects added to it, in TOML.

Example (what ``fditk diagnose --save-model`` writes)::

    # fditk model file
    [robot]
    source = "panda"            # example-robot-data name or URDF path
    lock = []                   # joints locked in addition to the defaults

    [[effects]]
    effect = "viscous_friction"
    joint = "panda_joint1"
    fv = 0.31                   # N m s/rad

    [[effects]]
    effect = "payload"
    mass = 1.2                  # kg
    com = [0.0, 0.0, 0.08]      # m, last link's frame

A relative URDF path is relative to the model file's folder.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fditk._validation import in_range, is_real
from fditk.errors import ModelFileError
from fditk.io.files import check_output_path, write_text
from fditk.model.effects import EFFECTS, EffectError, make_effect
from fditk.model.robots import ROBOTS, Robot, RobotModelError, load_robot

__all__ = ["ModelFileError", "load_model", "save_model", "model_toml", "parse_effect_spec"]



def model_toml(robot: Robot, source=None, header=None, gain=None) -> str:
    """TOML text of a robot's source, locked joints and effects.

    Raises
    ------
    EffectError
        An effect with a value outside its parameter's domain (a model file never holds
        one: loading it would refuse it).
    """
    for e in robot.effects:
        bad = e.problems()
        if bad:
            raise EffectError(f"cannot write a model file with {e.label}: " + "; ".join(bad))
    src = source or robot.source
    lines = ["# fditk model file"]
    if header:
        lines += [f"# {h}" for h in header.splitlines()]
    default_lock = set(ROBOTS[src].lock) if src in ROBOTS else set()
    extra_lock = sorted(j for j in robot.locked if j not in default_lock)
    lines += ["", "[robot]", f"source = {_toml_str(str(src))}",
              f"lock = [{', '.join(_toml_str(j) for j in extra_lock)}]"]
    gain = getattr(robot, "diagnosis_gain", None) if gain is None else gain
    if gain is not None:
        lines += ["", "[diagnosis]", "# the residual gain the diagnosis that wrote this file "
                  "used (a re-run uses it too, unless --gain is given)",
                  f"gain = {float(gain)!r}  # 1/s"]
    for e in robot.effects:
        lines += ["", "[[effects]]", f"effect = {_toml_str(e.name)}"]
        if e.per_joint:
            lines.append(f"joint = {_toml_str(e.joint)}")
        for k, v in e.public_parameters().items():
            unit = e.units.get(k, "")
            com = f"  # {unit}" if unit else ""
            lines.append(f"{k} = {_toml_val(v)}{com}")
    return "\n".join(lines) + "\n"


def save_model(robot: Robot, path, source=None, header=None, force=False) -> Path:
    """Write ``robot`` (source + effects) as a model file.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is False.
    EffectError
        An effect with a value outside its domain (nothing is written).
    """
    text = model_toml(robot, source, header)
    check_output_path(path, (), force)
    return write_text(path, text)


def load_model(path) -> Robot:
    """Load a model file: the robot with its effects.

    Raises
    ------
    ModelFileError
        Bad TOML, unknown robot, effect, joint or parameter, or a non-numeric value.
    """
    import tomllib

    data = read_model_data(path)
    path = Path(path)
    rob = data["robot"]
    src = rob["source"]
    if src not in ROBOTS and not os.path.isabs(src):
        cand = path.parent / src
        if cand.is_file():
            src = str(cand)
    try:
        robot = load_robot(src, lock=list(rob.get("lock", [])))
    except RobotModelError as exc:
        raise ModelFileError(f"{path}: [robot] {exc}", parameter=exc.parameters) from None
    diag = data.get("diagnosis", {})
    gain = diag.get("gain") if isinstance(diag, dict) else None
    if diag and (not isinstance(diag, dict) or set(diag) - {"gain"}
                 or not (is_real(gain) and in_range(gain, 0, low_open=True))):
        raise ModelFileError(f"{path}: [diagnosis] may hold only gain = <a positive number, "
                             f"1/s> (the residual gain of the diagnosis that wrote it); got "
                             f"{diag!r}")
    effects = []
    for n, entry in enumerate(data.get("effects", []), start=1):
        where = f"{path}: [[effects]] entry {n}"
        entry = dict(entry)
        name = entry.pop("effect")
        if name not in EFFECTS:
            raise ModelFileError(f"{where}: unknown effect {name!r}; known effects are "
                                 f"{sorted(EFFECTS)}")
        cls = EFFECTS[name]
        joint = entry.pop("joint", None)
        if cls.per_joint and joint is None:
            raise ModelFileError(f"{where} ({name}): needs joint = \"<joint name>\"")
        if cls.per_joint and joint not in robot.joint_names:
            raise ModelFileError(f"{where} ({name}): robot {robot.name!r} has no active joint "
                                 f"{joint!r}; its joints are {robot.joint_names}")
        for k, v in entry.items():
            ok = (is_real(v) and in_range(v)) or \
                (isinstance(v, list) and all(is_real(x) for x in v))
            if not ok:
                raise ModelFileError(f"{where} ({name}): parameter {k} = {v!r} must be a "
                                     "finite number (or a list of numbers)")
        label = f"{name}@{joint}" if cls.per_joint else name
        try:
            effect = make_effect(name, joint, **entry)
        except (EffectError, TypeError) as exc:
            msg = str(exc)          # a value outside its domain: "<label>: <problem>"
            if msg.startswith(f"{label}: "):
                raise ModelFileError(f"{where} ({label}): {msg[len(label) + 2:]}") from None
            raise ModelFileError(f"{where}: {msg}") from None
        effects.append(effect)
    robot = robot.with_effects(*effects) if effects else robot
    if gain is not None:
        robot.diagnosis_gain = float(gain)
    return robot


#: The largest model file read (bytes): a model file is a few lines of text.
MAX_MODEL_BYTES = 1 << 20


def read_model_data(path) -> dict:
    """The TOML of a model file, its layout checked at the door: UTF-8 text of at most
    :data:`MAX_MODEL_BYTES`, a ``[robot]`` table with a string ``source`` and a list of
    strings ``lock``, ``[[effects]]`` tables each with a string ``effect`` (and ``joint``),
    an optional ``[diagnosis]`` table (checked by :func:`load_model`).

    Raises
    ------
    ModelFileError
        Naming the file and the entry that is wrong.
    """
    import tomllib

    path = Path(path)
    if path.is_dir():
        raise ModelFileError(f"{path}: is a folder, not a model file; name the .toml file")
    if not path.is_file():
        raise ModelFileError(f"{path}: no such model file")
    size = path.stat().st_size
    if size > MAX_MODEL_BYTES:
        raise ModelFileError(f"{path}: {size} bytes, too large for a model file (at most "
                             f"{MAX_MODEL_BYTES}); is this the right file?")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ModelFileError(f"{path}: not UTF-8 text (byte {exc.start}); save the model "
                             "file as UTF-8") from None
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(f"{path}: not valid TOML ({exc})") from None
    rob = data.get("robot")
    if not isinstance(rob, dict) or "source" not in rob:
        raise ModelFileError(f"{path}: needs a [robot] table with source = \"<name or URDF>\"")
    unknown = set(rob) - {"source", "lock"}
    if unknown:
        raise ModelFileError(f"{path}: [robot] has unknown key(s) {sorted(unknown)}; "
                             "allowed: source, lock")
    if not isinstance(rob["source"], str) or not rob["source"].strip():
        raise ModelFileError(f"{path}: [robot] source = {rob['source']!r} must be a string: "
                             "a robot name or a URDF path, e.g. source = \"panda\"")
    lock = rob.get("lock", [])
    if not isinstance(lock, list) or not all(isinstance(j, str) for j in lock):
        raise ModelFileError(f"{path}: [robot] lock = {lock!r} must be a list of joint names, "
                             "e.g. lock = [\"joint7\"]")
    unknown = set(data) - {"robot", "effects", "diagnosis"}
    if unknown:
        raise ModelFileError(f"{path}: unknown table(s) or key(s) {sorted(unknown)}; a model "
                             "file has [robot], [[effects]] and [diagnosis]")
    if "diagnosis" in data and not isinstance(data["diagnosis"], dict):
        raise ModelFileError(f"{path}: diagnosis must be a table ([diagnosis] with gain = "
                             "<a positive number, 1/s>)")
    effects = data.get("effects", [])
    if not isinstance(effects, list):
        raise ModelFileError(f"{path}: effects must be an array of tables ([[effects]], one "
                             f"per effect), not {type(effects).__name__}")
    for n, entry in enumerate(effects, start=1):
        where = f"{path}: [[effects]] entry {n}"
        if not isinstance(entry, dict) or "effect" not in entry:
            raise ModelFileError(f"{where}: needs effect = \"<name>\"")
        for key in ("effect", "joint"):
            if key in entry and not isinstance(entry[key], str):
                raise ModelFileError(f"{where}: {key} = {entry[key]!r} must be a string, e.g. "
                                     + ('effect = "viscous_friction"' if key == "effect"
                                        else 'joint = "joint1"'))
    return data


def parse_effect_spec(spec: str, robot: Robot):
    """An effect from a CLI spec ``EFFECT@JOINT[=VALUE][,PARAM=V[:V...]]...`` or
    ``payload[=MASS][,com=X:Y:Z]``.

    The value sets the effect's declared ``main_parameter`` (``fv``, ``fc``,
    ``inertia``, ``bias``, ``gain``, ``mass``, ...); further ``PARAM=V`` items set other
    parameters (vectors as ``x:y:z``); the rest take their declared defaults or null
    values (without a value, the main one too).  The values are checked
    against the parameters' domains.

    Raises
    ------
    EffectError
        Unknown effect or joint, a value that is not a number or outside its domain.
    """
    body, _, value = spec.partition("=")
    name, _, joint = body.partition("@")
    name, joint = name.strip(), joint.strip() or None
    if name not in EFFECTS:
        raise EffectError(f"effect spec {spec!r}: unknown effect {name!r}; known effects are "
                          f"{sorted(EFFECTS)}")
    cls = EFFECTS[name]
    if cls.per_joint and joint is None:
        raise EffectError(f"effect spec {spec!r}: {name} needs a joint, e.g. {name}@"
                          f"{robot.joint_names[0]}=0.5")
    if cls.per_joint and joint not in robot.joint_names:
        raise EffectError(f"effect spec {spec!r}: robot {robot.name!r} has no joint {joint!r}; its "
                          f"joints are {robot.joint_names}")
    number = None
    first, *rest = value.split(",") if value else [""]
    if first.strip():
        try:
            number = float(first)
        except ValueError:
            raise EffectError(f"effect spec {spec!r}: {first!r} is not a number") from None
    extra = {}
    for item in rest:
        k, eq, v = item.partition("=")
        k = k.strip()
        if not eq or k not in cls.parameters:
            raise EffectError(f"effect spec {spec!r}: {item!r} must be PARAMETER=VALUE with a "
                              f"parameter of {name} ({', '.join(cls.param_names)}); vectors "
                              "as x:y:z, e.g. payload=1.2,com=0:0:0.06")
        par = cls.parameters[k]
        try:
            nums = [float(x) for x in v.split(":")]
        except ValueError:
            raise EffectError(f"effect spec {spec!r}: {k}={v!r} is not a number (vectors as "
                              "x:y:z)") from None
        if len(nums) != par.size:
            raise EffectError(f"effect spec {spec!r}: {k} needs {par.size} value(s) separated "
                              f"by ':' [{par.unit}], got {len(nums)}")
        extra[k] = nums if par.size > 1 else nums[0]
    try:
        effect = cls.from_main(joint, number)
        if extra:
            vals = dict(effect.values)
            vals.update(extra)
            effect = cls(joint, **vals) if cls.per_joint else cls(**vals)
    except (EffectError, TypeError) as exc:
        raise EffectError(f"effect spec {spec!r}: {exc}",
                          parameter=getattr(exc, "parameters", ())) from None
    bad = effect.problems()
    if bad:
        raise EffectError(f"effect spec {spec!r}: " + "; ".join(bad))
    return effect


def _toml_str(s):
    return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_val(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_val(x) for x in v) + "]"
    return repr(float(v))
