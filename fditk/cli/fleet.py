"""``fditk fleet diagnose|detect``: many logs as Dask tasks, one table, the parameters' drift."""
from __future__ import annotations

import argparse
import os

from fditk.cli.common import (
    LOG_FORMATS,
    UserError,
    log_options,
    positive_float,
    write_result_json,
)
from fditk.cli.detect import T_RESET_HELP, T_SET_HELP


def _workers(text):
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"give at least 1 worker, got {n}")
    return n


def cmd_fleet(args):
    from tqdm import tqdm

    from fditk.fleet import check_fleet_out, run_fleet

    if bool(args.robot) == bool(args.model):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.scheduler and args.workers:
        raise UserError("give --scheduler ADDRESS (an existing cluster) or --workers N (a "
                        "cluster on this machine), not both")
    check_fleet_out(args.out)
    options = {"topic": args.topic}
    opts = log_options(args)
    options.update({k: v for k, v in opts.items() if v})
    if args.fleet_kind == "detect":
        if (args.nominal_until is None) == (args.nominal is None):
            raise UserError("give exactly one of --nominal-until SECONDS (each log is "
                            "fault-free up to then) and --nominal FILE [FILE ...] (fault-free "
                            "logs)")
        nominal = args.nominal[0] if args.nominal and len(args.nominal) == 1 else args.nominal
        options.update(nominal_until=args.nominal_until, nominal=nominal,
                       t_set=args.t_set, t_reset=args.t_reset, margin=args.margin)
    with tqdm(total=len(args.logs), desc=f"fleet {args.fleet_kind}", unit="log",
              disable=None) as bar:
        def progress(done, total, path):
            bar.set_postfix_str(os.path.basename(path))
            bar.update(1)
        res = run_fleet(args.fleet_kind, args.logs, robot=args.robot, model=args.model,
                        gain=args.gain, scheduler=args.scheduler, workers=args.workers,
                        progress=progress, **options)
    if len(res.failed) == len(res.rows):          # exit 2 writes nothing
        from fditk.fleet import FleetError

        print(res.summary())
        raise FleetError(f"every log of the fleet failed (first: {res.rows[0]['path']}: "
                         f"{res.rows[0]['error']}); nothing written")
    written = {}                                    # the files, added to the JSON
    if args.out:
        res.write_parquet(args.out)
        written["table"] = str(args.out)
    if args.report:
        os.environ.setdefault("MPLBACKEND", "Agg")     # files only: no window
        written["report"] = str(res.write_report(args.report))
    print(res.summary())
    for k, v in written.items():
        print(f"{k} written to {v}")
    write_result_json(args.json, {**res.to_dict(), **written})


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "fleet", help="diagnose or detect on many logs as Dask tasks; parameter drift",
        description="Each log is a task on a Dask cluster: a LocalCluster on this machine "
                    "(--workers N) or a running one (--scheduler tcp://host:8786). One row "
                    "per log (time from the log or the file, effects with parameters and "
                    "uncertainties, RMS before/after, events) in a Parquet table and the "
                    "JSON; a log that fails is reported with its error and the rest go on. "
                    "fleet diagnose trends every identified parameter over time and raises "
                    "a drift alarm when one moved beyond its identification uncertainty "
                    "(friction growing over weeks).",
        epilog="examples:\n  fditk fleet diagnose logs/*.parquet --robot ur5 --out "
               "fleet.parquet --report rep/\n"
               "  fditk fleet detect logs/*.csv --robot ur5 --nominal-until 5 --json -",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    kinds = sp.add_subparsers(dest="fleet_kind", metavar="KIND", required=True)
    examples = {
        "diagnose": "examples:\n  fditk fleet diagnose logs/*.parquet --robot ur5 --out "
                    "fleet.parquet --report rep/ --json fleet.json\n"
                    "  fditk fleet diagnose logs/*.csv --robot ur5 --columns time=t,"
                    "position_*=q_*,velocity_*=dq_*,effort_*=tau_* --workers 2",
        "detect": "examples:\n  fditk fleet detect logs/*.bag --model model.toml "
                  "--nominal-until 5 --scheduler tcp://10.0.0.5:8786\n"
                  "  fditk fleet detect logs/*.csv --robot ur5 --nominal ok1.csv ok2.csv "
                  "--out events.parquet --json -"}
    reports = {"diagnose": "write report.html (the table of logs) and a PNG per effect: its "
                           "parameters over time with their uncertainty, the drift alarms",
               "detect": "write report.html: the table of logs with their number of events "
                         "and errors"}
    for kind, text in (("diagnose", "diagnose each log; trends and drift alarms"),
                       ("detect", "detect faults and collisions in each log")):
        k = kinds.add_parser(kind, help=text, description=text, epilog=examples[kind],
                             formatter_class=argparse.RawDescriptionHelpFormatter)
        k.add_argument("logs", nargs="+", metavar="LOG", help=f"{LOG_FORMATS}, one task each")
        k.add_argument("--robot", metavar="NAME|URDF", help="robot short name (fditk robots) "
                       "or URDF path")
        k.add_argument("--model", metavar="TOML", help="model file (robot + effects)")
        k.add_argument("--gain", type=positive_float, default=None, metavar="K",
                       help="residual gain K "
                       "in 1/s (default: diagnose chooses it from each log, as fditk "
                       "diagnose; detect 50)")
        common.log_args(k)
        k.add_argument("--topic", help="JointState topic of ROS bags (default: the only one)")
        k.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, "
                       "e.g. tcp://10.0.0.5:8786 (default: a LocalCluster here)")
        k.add_argument("--workers", type=_workers, metavar="N", help="workers of the local "
                       "cluster (default min(4, CPUs))")
        k.add_argument("--out", metavar="PARQUET", help="the table, one row per log")
        k.add_argument("--report", metavar="DIR", help=reports[kind])
        if kind == "detect":
            k.add_argument("--nominal-until", type=float, metavar="S", help="each log is "
                           "fault-free up to this time [s]: thresholds from there")
            k.add_argument("--nominal", metavar="FILE", nargs="+",
                           help="fault-free log file(s) (CSV, Parquet, Feather or ROS bag) "
                           "for the thresholds of every log")
            k.add_argument("--t-set", type=float, default=0.02, metavar="S", help=T_SET_HELP)
            k.add_argument("--t-reset", type=float, default=0.03, metavar="S",
                           help=T_RESET_HELP)
            k.add_argument("--margin", type=float, default=1.5, metavar="M",
                           help="threshold = M x the fault-free level, M > 0 (default 1.5)")
        common(k, "fleet")
        k.set_defaults(func=cmd_fleet)
