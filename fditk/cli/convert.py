"""``fditk convert IN OUT``: a log from one format to another (CSV, gzip CSV, Parquet,
Feather; ROS bags are read)."""
from __future__ import annotations

import argparse


def cmd_convert(args):
    from fditk.cli.common import UserError
    from fditk.io import read_robot_log
    from fditk.io.arrow import write_robot_log
    from fditk.io.logs import log_format

    if log_format(args.out) == "bag":
        raise UserError(f"{args.out}: fditk reads ROS bags but does not write them; write "
                        ".csv, .csv.gz, .parquet or .feather")
    from fditk.cli.common import log_options

    log = read_robot_log(args.log, topic=args.topic, **log_options(args))
    write_robot_log(args.out, log)
    start = "" if log.start_time is None else f", recorded from Unix time {log.start_time:.3f}"
    print(f"{args.log} -> {args.out}: {log.n_samples} samples of joints {log.joints}"
          f" ({log.duration:.3f} s{start})")
    if args.json:
        from fditk.cli.common import write_result_json

        write_result_json(args.json, {"input": str(args.log), "output": str(args.out),
                                      "samples": log.n_samples, "joints": list(log.joints),
                                      "duration": log.duration, "start_time": log.start_time,
                                      "extra_columns": list(log.extra)})


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "convert", help="convert a log between CSV, gzip CSV, Parquet and Feather (or from a "
                        "ROS bag)",
        description="Read a log in any format fditk reads (by its suffix: .csv, .csv.gz, "
                    ".parquet, .feather, a ROS 1 .bag, a ROS 2 .db3/.mcap file or bag folder) "
                    "with every check a command makes, and write it as .csv, .csv.gz, "
                    ".parquet or .feather (by OUT's suffix). Columns t, q_<joint>, dq_<joint>, "
                    "tau_<joint> and the log's others; a bag's JointState topic becomes those "
                    "columns, t counted from its first header stamp (kept as the Parquet or "
                    "Feather file's start time).",
        epilog="examples:\n  fditk convert run.bag run.parquet --topic /joint_states\n"
               "  fditk convert log.csv log.feather\n"
               "  fditk convert my.csv log.csv --columns time=t,position_*=q_*,"
               "velocity_*=dq_*,effort_*=tau_*   (a log fditk reads without --columns)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("log", metavar="IN", help="the log file to read (CSV, Parquet, Feather or "
                    "ROS bag)")
    sp.add_argument("out", metavar="OUT", help="the file to write (.csv, .csv.gz, .parquet, "
                    ".feather)")
    sp.add_argument("--topic", help="JointState topic of a ROS bag (default: its only one)")
    common.log_args(sp)
    common(sp)
    sp.set_defaults(func=cmd_convert)
