"""``fditk diagnose``: which physical effect the model lacks."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from fditk.cli.common import UserError, _load_model_or_robot, read_log


def cmd_diagnose(args):
    from tqdm import tqdm

    from fditk.diagnosis import diagnose_logs, save_model_of, write_report
    from fditk.diagnosis.report import rerun_command
    from fditk.io import check_output_path
    from fditk.io.files import write_json

    logs_in = list(args.logs)
    cands = None
    if args.effects is not None:                    # options before any log is read
        cands = [c.strip() for c in args.effects.split(",") if c.strip()]
        if not cands:
            raise UserError(f"--effects {args.effects!r} names no effect: give a comma-separated "
                            "list such as viscous_friction,payload (or leave --effects out)")
    robot, source = _load_model_or_robot(args, logs_in[0])
    for spec in args.add or []:
        if spec.split("=")[0].strip() == "payload" and "com=" not in spec:
            print("note: --add payload: no com given, so the centre of mass is taken as "
                  "com = [0, 0, 0] m (the last link's frame origin); give it as "
                  "payload=MASS,com=X:Y:Z")
    if args.save_model:
        check_output_path(args.save_model, logs_in + [getattr(args, "model", None)], args.force)
    logs = [read_log(args, p, robot.joint_names, extra=False) for p in logs_in]
    vlog = read_log(args, args.validate, extra=False) if args.validate else None
    with tqdm(total=4, desc="diagnose", disable=None, leave=False) as bar:
        def progress(k, tot, text):
            bar.set_postfix_str(text)
            bar.update(1)
        # effects added by hand are parameters to check, not facts
        check = list(robot.effects[len(robot.effects) - len(args.add):]) if args.add else None
        result = diagnose_logs(robot, logs, gain=args.gain, candidates=cands, links=args.links,
                               validate=vlog, source=source, progress=progress, check=check)
    print(result.summary())
    written = {}                                    # the files, added to the JSON
    if args.save_model:
        save_model_of(result, args.save_model, force=True)
        written["model_file"] = str(args.save_model)
        print(f"model with the effects found written to {args.save_model}")
    if args.report:
        os.environ.setdefault("MPLBACKEND", "Agg")     # files only: no window
        cmd = "fditk diagnose " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["diagnose"] \
            else None
        path = write_report(result, args.report, command=cmd, read_options=_read_options(args))
        model = Path(args.report) / "model.toml"
        written.update(report=str(path), suggested_model=str(model))
        print(f"report written to {path}; suggested model {model}")
        print(f"re-run with it:  {rerun_command(result, model, _read_options(args))}")
    if args.json:
        write_json(args.json, {**result.to_dict(), **written})


def _read_options(args) -> str:
    """The --columns / --velocity-from-position options of this run, for its re-run."""
    import shlex

    out = []
    if args.columns:
        out += ["--columns", shlex.quote(args.columns.origin)]
    if args.velocity_from_position:
        out += ["--velocity-from-position"]
        from fditk.io.columns import DEFAULT_VELOCITY_CUTOFF

        if args.velocity_cutoff != DEFAULT_VELOCITY_CUTOFF:
            out += ["--velocity-cutoff", f"{args.velocity_cutoff:g}"]
    return " ".join(out)


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "diagnose", help="name the physical effects the model lacks, add them, show the error fall",
        description="Compare the model with a log: the momentum residual per joint, where it "
                    "is large, how it depends on velocity, position and torque; fit a library "
                    "of named physical effects to it (viscous/Coulomb/Stribeck friction, "
                    "armature, payload, torque bias, actuator gain; link inertias with "
                    "--links), keep the significant ones and report the error before and "
                    "after adding them. The report folder gets PNGs, report.html and a model "
                    "file to re-run with. Nothing is claimed from data that cannot show it: "
                    "effects the log does not excite (a joint at rest, a zero or steady "
                    "torque) are listed as 'unexcited' and fits that would need a value "
                    "outside an effect's domain (a negative friction, an actuator gain outside its "
                    "plausible band [0.5, 1.5]: a broken actuator or a wrong tau column; an "
                    "armature over ten times the joint's own inertia) as 'outside_domain'; "
                    "neither is reported as an effect or saved. All effects are estimated "
                    "jointly within their domains (payloads and link corrections stay "
                    "physically consistent bodies). When a quarter or more of the residual "
                    "lies above its bandwidth (--gain / 2 pi Hz: noise, vibration) a note "
                    "says so. A log in which no joint moves or every torque is zero is "
                    "refused (exit 2).",
        epilog="examples:\n  fditk diagnose log.csv --robot panda --report rep/ --json d.json\n"
               "  fditk diagnose log.csv --model rep/model.toml      # re-run with the effects\n"
               "  fditk diagnose log.csv --robot ur5 --add viscous_friction@elbow_joint=1.7\n"
               "  fditk diagnose my.csv --robot ur5 --columns time=t,position_*=q_*,"
               "velocity_*=dq_*,effort_*=tau_* --json -\n"
               "  fditk diagnose no_dq.csv --robot ur5 --velocity-from-position "
               "--report rep/ --force",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp, many=True)
    sp.add_argument("--validate", metavar="LOG", help="a held-out log file (CSV, Parquet, "
                    "Feather or ROS bag; --columns applies to it too): report the residual RMS "
                    "per joint on it with the nominal model and with the effects found")
    sp.add_argument("--add", action="append", metavar="EFFECT@JOINT[=VALUE]",
                    help="add an effect to the model before diagnosing (repeatable), e.g. "
                    "coulomb_friction@panda_joint1=0.5 or payload=1.2,com=0:0:0.06")
    sp.add_argument("--effects", metavar="LIST", help="comma-separated candidate effects "
                    "(default: all, link_inertia when the log moves two joints or more)")
    for a in sp._actions:
        if a.dest == "gain":
            a.default = None
            a.help = ("residual gain K in 1/s (default: chosen from the log, the gain whose "
                      "residual holds the least above its bandwidth; the output says which)")
    sp.add_argument("--links", action="store_true", default=None,
                    help="try corrections of the link inertial parameters (the default "
                    "whenever the log moves two joints or more and --effects is not given)")
    sp.add_argument("--no-links", dest="links", action="store_false",
                    help="never try link inertial corrections")
    sp.add_argument("--report", metavar="DIR", help="write PNGs, report.html and model.toml")
    sp.add_argument("--save-model", metavar="TOML", help="write the model with the effects "
                    "found here (- : standard output)")
    common(sp)
    sp.set_defaults(func=cmd_diagnose)
