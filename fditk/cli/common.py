"""What every command shares: the user-error class, JSON output, model loading."""
from __future__ import annotations

import warnings

from fditk.errors import FditkError


class UserError(FditkError, ValueError):
    """An error in what the user asked for on the command line (speaks of flags).

    Like every :class:`~fditk.errors.FditkError`, ``fditk`` prints it without a
    traceback and exits with code 2.
    """


def positive_float(text):
    """argparse type of a gain: a positive, finite number."""
    import argparse

    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"gain must be positive and finite (1/s), got {text}")
    return x


def write_result_json(path, obj):
    """Write a command's ``to_dict()`` as strict JSON (nothing when ``path`` is None)."""
    if path is None:
        return
    from fditk.io.files import write_json

    write_json(path, obj)


#: Arguments that name outputs, as ``dest: flag``.
OUTPUTS = {"json": "--json", "out": "--out", "report": "--report", "save_model": "--save-model"}
#: Arguments that may name input files or folders.
INPUTS = ("log", "logs", "model", "nominal", "validate", "bank", "fmu", "train_dir", "robot",
          "diagnosis", "plugin", "columns")
#: Per command: the outputs that are folders (a report folder everywhere).
FOLDERS = {"codegen": ("out",)}


def _folder_inputs(p, modes=False):
    """The files fditk reads from an input folder, without walking the tree: a ROS 2 bag
    folder's files; with ``modes``, a training folder's ``<mode>/*.csv``."""
    try:
        top = [f for f in p.iterdir()]
    except OSError:
        return []                                    # the reader names the problem
    files = [f for f in top if f.is_file()]
    for d in top if modes else []:
        if d.is_dir() and not d.is_symlink():
            try:
                files += [f for f in d.iterdir() if f.suffix.lower() == ".csv" and f.is_file()]
            except OSError:
                pass
    return files


def _model_file_inputs(path):
    """The files a model file names: its URDF and the meshes that URDF names."""
    import tomllib
    from pathlib import Path

    from fditk.model.modelfile import MAX_MODEL_BYTES

    try:
        if Path(path).stat().st_size > MAX_MODEL_BYTES:
            return []                                # the loader refuses it
        src = tomllib.loads(Path(path).read_text("utf-8")).get("robot", {}).get("source")
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return []                                    # the loader names the problem
    if not isinstance(src, str):
        return []
    urdf = Path(src) if Path(src).is_absolute() else Path(path).parent / src
    return [urdf, *_urdf_meshes(urdf)] if urdf.is_file() else []


def _urdf_meshes(urdf):
    """The mesh files a URDF names by a plain or ``file://`` path (others: a package)."""
    import re
    from pathlib import Path

    try:
        if Path(urdf).stat().st_size > 256 << 20:
            return []
        text = Path(urdf).read_text("utf-8", errors="replace")
    except OSError:
        return []
    out = []
    for name in re.findall(r"<mesh[^>]*\bfilename\s*=\s*[\"']([^\"']+)", text):
        if name.startswith("file://"):
            name = name[len("file://"):]
        elif "://" in name:
            continue
        m = Path(name) if Path(name).is_absolute() else Path(urdf).parent / name
        if m.is_file():
            out.append(m)
    return out


def _plugin_file(spec):
    """The file of a ``--plugin`` (a .py path, or the source of an imported module)."""
    import sys
    from pathlib import Path

    if str(spec).endswith(".py") or Path(str(spec)).is_file():
        return Path(str(spec))
    origin = getattr(sys.modules.get(str(spec)), "__file__", None)
    return Path(origin) if origin else None


def _input_files(args):
    """Every file the command reads: logs, model files with their URDFs and meshes, URDFs,
    bank files, nominal logs, ``--from`` JSON, FMUs, plugins (folders: one level)."""
    from pathlib import Path

    files = []
    for dest in INPUTS:
        value = getattr(args, dest, None)
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if v is None:
                continue
            if dest == "plugin":
                v = _plugin_file(v)
                if v is None:
                    continue
            p = Path(str(v))
            if p.is_dir():
                files += _folder_inputs(p, modes=dest == "train_dir")
            elif p.is_file():
                files.append(p)
                if p.suffix.lower() == ".toml" or dest == "model":
                    files += _model_file_inputs(p)
                elif p.suffix.lower() == ".urdf":
                    files += _urdf_meshes(p)
    return files


def plan_command_outputs(args) -> dict:
    """Apply the output rule (:func:`fditk.io.files.plan_outputs`) to a parsed command line,
    before the command computes anything: no output is an input, no two outputs share a
    path, nothing is replaced without ``--force``, nothing but a regular file is replaced,
    and every output folder is writable."""
    from fditk.io.files import plan_outputs

    folders = set(FOLDERS.get(args.command, ())) | {"report"}
    outputs = {OUTPUTS[d]: getattr(args, d) for d in OUTPUTS if getattr(args, d, None)}
    return plan_outputs(outputs, _input_files(args), force=bool(getattr(args, "force", False)),
                        folders=[OUTPUTS[d] for d in folders], force_hint="--force")


def log_options(args) -> dict:
    """The keywords of :func:`fditk.io.read_robot_log` the command line sets:
    ``columns`` (``--columns``) and ``velocity_from_position`` (``--velocity-from-position``,
    its cut-off ``--velocity-cutoff``)."""
    v = getattr(args, "velocity_from_position", False)
    return {"columns": getattr(args, "columns", None),
            "velocity_from_position": getattr(args, "velocity_cutoff", None) or True if v
            else False}


def read_log(args, path, joints=None, **kw):
    """A robot log as the command line reads it: :func:`fditk.io.read_robot_log` with
    ``--columns`` and ``--velocity-from-position`` applied."""
    from fditk.io import read_robot_log

    return read_robot_log(path, joints, **log_options(args), **kw)


def _log_joints(path, columns=None):
    from fditk.io import log_joints

    return log_joints(path, columns=columns)


def _robot_for_log(spec, log_path, columns=None):
    from fditk.model.robots import load_robot, lock_missing

    robot = load_robot(spec)
    present = _log_joints(log_path, columns)
    unknown = [j for j in present if j not in robot.joint_names and j not in robot.locked]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = lock_missing(robot, present, where=f"log {log_path}")
    for w in caught:
        print(f"note: {w.message}")
    if robot.locked:
        print(f"note: locked joints {sorted(robot.locked)} (not in the model's active set)")
    return robot, unknown


def _load_model_or_robot(args, log_path):
    """The robot of ``--robot`` or ``--model`` (plus ``--add``), locked to the log's joints."""
    from fditk.model.modelfile import load_model, parse_effect_spec
    from fditk.model.robots import lock_missing

    columns = getattr(args, "columns", None)
    if bool(args.robot) == bool(getattr(args, "model", None)):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.robot:
        robot, _ = _robot_for_log(args.robot, log_path, columns)
        source = args.robot
    else:
        robot = load_model(args.model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            robot = lock_missing(robot, _log_joints(log_path, columns),
                                 where=f"log {log_path}")
        for w in caught:
            print(f"note: {w.message}")
        source = robot.source
    from fditk.errors import EffectError

    added = []
    for spec in getattr(args, "add", None) or []:
        try:
            added.append(parse_effect_spec(spec, robot))
        except EffectError as exc:
            raise EffectError(f"--add: {exc}", parameter=exc.parameters) from None
    if added:
        robot = robot.with_effects(*added)
    return robot, source


#: The old spellings of options, kept one release as hidden aliases that warn:
#: ``{old: new}`` (what the argparse-walking test accepts besides ``--lower-case-words``).
DEPRECATED = {"--T": "--fi-window", "--a": "--observer-gain", "-o": "--out",
              "--q": "--quantile", "--fmi": "--kind"}

#: Log files every command reads robot logs from.
LOG_FORMATS = "log file (CSV, Parquet, Feather or ROS bag)"


def deprecate(parser, old, new, hint=None):
    """Keep ``old`` working as a hidden alias of the option ``new`` of ``parser`` (same
    destination, type and choices), printing a deprecation warning to standard error."""
    import argparse
    import sys

    target = parser._option_string_actions[new]
    note = hint or f"use {new}"

    class Alias(argparse.Action):
        def __call__(self, p, namespace, values, option_string=None):
            print(f"fditk: warning: {option_string} is deprecated and will be removed in the "
                  f"next release; {note}", file=sys.stderr)
            if isinstance(target, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
                setattr(namespace, target.dest, target.const)
            elif isinstance(target, argparse._AppendAction):
                items = list(getattr(namespace, target.dest, None) or [])
                setattr(namespace, target.dest, items + [values])
            else:
                setattr(namespace, target.dest, values)

    # argparse counts a required option as given only under its own action: the command
    # checks it instead (``required_option``)
    target.required = False
    zero = isinstance(target, (argparse._StoreTrueAction, argparse._StoreFalseAction))
    kw = {} if zero else {"type": target.type, "choices": target.choices,
                          "metavar": target.metavar}
    parser.add_argument(old, dest=target.dest, action=Alias, nargs=0 if zero else target.nargs,
                        default=argparse.SUPPRESS, help=argparse.SUPPRESS,
                        required=False, **kw)


def force_help(parser, command) -> str:
    """What ``--force`` of a command covers: every output it writes, by flag."""
    names = {"json": "the --json file", "out": "the --out file", "report": "the --report "
             "folder (written into when not empty)", "save_model": "the --save-model file"}
    folders = FOLDERS.get(command, ())
    have = []
    for a in parser._actions:
        if a.dest in names and a.option_strings and a.help != "==SUPPRESS==":
            text = names[a.dest]
            if a.dest in folders:
                text = f"the --{a.dest} folder (written into when not empty)"
            if text not in have:
                have.append(text)
    what = ", ".join(have) if have else "its outputs"
    return (f"replace every output of this command that exists: {what}; never an input, a "
            "folder where a file goes, or a special file")
