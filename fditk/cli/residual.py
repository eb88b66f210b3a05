"""``fditk robots`` and ``fditk residual``."""
from __future__ import annotations

import argparse
from pathlib import Path

from fditk.cli.common import _load_model_or_robot, read_log
from fditk.io.files import write_json


def cmd_robots(args):
    from fditk.model.robots import ROBOTS, load_robot
    from fditk.registry import registered_robots, robot_plugin

    out = {}
    descriptions = {name: entry.description for name, entry in ROBOTS.items()}
    descriptions.update({name: robot_plugin(name).description for name in registered_robots()})
    for name, description in descriptions.items():
        r = load_robot(name)
        out[name] = {"joints": r.joint_names, "locked": sorted(r.locked),
                     "description": description}
        print(f"{name:28s} {r.nv} joints  {description}")
    if args.json:
        write_json(args.json, {"robots": out})


def cmd_residual(args):
    from fditk.io import log_joints, write_csv
    from fditk.model.log_checks import check_positions
    from fditk.residuals import MomentumResidual, residual_report

    robot, _ = _load_model_or_robot(args, args.log)
    unknown = [j for j in log_joints(args.log, columns=args.columns)
               if j not in robot.joint_names and j not in robot.locked]
    log = read_log(args, args.log, robot.joint_names, extra=False)   # names only
    check_positions(robot, log)
    if unknown:
        print(f"note: log joints {unknown} are not in robot {robot.name!r}; ignored")
    ignored = [c for c in log.other_columns if not any(c == f"{k}_{j}" for k in ("q", "dq", "tau")
                                               for j in unknown)]
    if ignored:
        print(f"note: columns {ignored} were ignored")
    gen = MomentumResidual(robot, args.gain, method=args.method)
    res = gen.residual(log.t, log.q, log.dq, log.tau)
    if args.out:
        write_csv(args.out, res.columns())
    print(res.summary())
    if args.out:
        print(f"residuals written to {args.out}")
    summary = res.to_dict()
    summary.update({"locked_joints": sorted(robot.locked), "ignored_columns": ignored,
                    "out": args.out})
    if args.report:
        title = f"Momentum residual: {Path(args.log).name} on {robot.name}"
        summary["report"] = str(residual_report(res, args.report, title))
        print(f"report written to {summary['report']}")
    if args.json:
        write_json(args.json, summary)


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "robots", help="list the robots known by short name",
        description="The robots fditk knows by short name (built in, and registered by "
                    "plugins): one line each with its number of joints and a description; "
                    "--json adds the joint names and the locked joints.",
        epilog="examples:\n  fditk robots\n  fditk robots --json - | jq '.robots | keys'",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    common(sp)
    sp.set_defaults(func=cmd_robots)

    sp = sub.add_parser(
        "residual", help="generalized-momentum residual of a log",
        description="Run the generalized-momentum residual generator on a robot log "
                    "(CSV, Parquet, Feather or ROS bag: t, q_<joint>, dq_<joint>, "
                    "tau_<joint>; other names through --columns). The residual estimates the "
                    "joint torque the model lacks (N m).",
        epilog="examples:\n  fditk residual log.csv --robot panda --out r.csv --json s.json\n"
               "  fditk residual log.csv --robot panda --out - | head\n"
               "  fditk residual my.csv --robot ur5 --columns time=t,position_*=q_*,"
               "velocity_*=dq_*,effort_*=tau_*\n"
               "  fditk residual no_dq.csv --robot ur5 --velocity-from-position --json -",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp)
    sp.add_argument("--method", choices=["trapezoid", "euler"], default="trapezoid",
                    help="discretization of the residual recursion (default trapezoid)")
    sp.add_argument("--out", metavar="CSV", help="write t, r_<joint> columns here (- : "
                    "standard output)")
    sp.add_argument("--report", metavar="DIR", help="write PNG plots and report.html here")
    common(sp)
    sp.set_defaults(func=cmd_residual)
