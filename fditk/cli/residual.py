"""``fditk robots`` and ``fditk residual``."""
from __future__ import annotations

import argparse
from pathlib import Path

from fditk.cli.common import (
    _load_model_or_robot,
    _write_json,
)


def cmd_robots(args):
    from fditk.model.robots import ROBOTS, load_robot
    from fditk.plants import registered_robots, robot_plugin

    out = {}
    descriptions = {name: entry.description for name, entry in ROBOTS.items()}
    descriptions.update({name: robot_plugin(name).description for name in registered_robots()})
    for name, description in descriptions.items():
        r = load_robot(name)
        out[name] = {"joints": r.joint_names, "locked": sorted(r.locked),
                     "description": description}
        print(f"{name:28s} {r.nv} joints  {description}")
    _write_json(args.json, {"robots": out})

def cmd_residual(args):
    from fditk.io import check_output_path, log_joints, read_robot_log, write_csv
    from fditk.residuals.momentum import MomentumResidual

    robot, _ = _load_model_or_robot(args, args.log)
    unknown = [j for j in log_joints(args.log) if j not in robot.joint_names
               and j not in robot.locked]
    log = read_robot_log(args.log, robot.joint_names)
    if unknown:
        print(f"note: log joints {unknown} are not in robot {robot.name!r}; ignored")
    ignored = [c for c in log.extra if not any(c == f"{k}_{j}" for k in ("q", "dq", "tau")
                                               for j in unknown)]
    if ignored:
        print(f"note: columns {ignored} were ignored")
    if args.out:
        check_output_path(args.out, [args.log], args.force)
    gen = MomentumResidual(robot, args.gain, method=args.method)
    res = gen.residual(log.t, log.q, log.dq, log.tau)
    if args.out:
        cols = {"t": log.t}
        for i, j in enumerate(robot.joint_names):
            cols[f"r_{j}"] = res.r[:, i]
        write_csv(args.out, cols)
    rms, peak = res.rms, res.peak
    print(f"robot {robot.name}: {log.n_samples} samples, {log.duration:.3f} s, gain "
          f"{args.gain:g} 1/s, backend {gen.backend}")
    print(f"{'joint':28s} {'RMS [N m]':>10s} {'peak [N m]':>11s}")
    for j in robot.joint_names:
        print(f"{j:28s} {rms[j]:10.4f} {peak[j]:11.4f}")
    if args.out:
        print(f"residuals written to {args.out}")
    summary = {"robot": robot.name, "joints": robot.joint_names, "samples": log.n_samples,
               "duration_s": log.duration, "gain": float(args.gain), "method": args.method,
               "backend": gen.backend, "residual_rms": rms, "residual_peak": peak,
               "locked_joints": sorted(robot.locked), "ignored_columns": ignored,
               "out": args.out}
    if args.report:
        import matplotlib

        from fditk.report import Report
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rep = Report(args.report, f"Momentum residual: {Path(args.log).name} on {robot.name}")
        rep.text(f"{log.n_samples} samples over {log.duration:.3f} s; K = {args.gain:g} 1/s "
                 f"({args.method}). The residual estimates the joint torque the model lacks.")
        rep.table(["joint", "RMS [N m]", "peak [N m]"],
                  [[j, rms[j], peak[j]] for j in robot.joint_names])
        fig, axes = plt.subplots(robot.nv, 1, figsize=(9, 1.6 * robot.nv + 1), sharex=True,
                                 squeeze=False)
        for i, j in enumerate(robot.joint_names):
            ax = axes[i, 0]
            ax.plot(log.t, res.r[:, i], lw=0.8)
            ax.set_ylabel(f"r {j}\n[N m]", fontsize="small")
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel("t [s]")
        rep.figure(fig, "residuals", "momentum residual per joint")
        summary["report"] = str(rep.write())
        print(f"report written to {summary['report']}")
    _write_json(args.json, summary)


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser("robots", help="list the robots known by short name")
    common(sp)
    sp.set_defaults(func=cmd_robots)

    sp = sub.add_parser(
        "residual", help="generalized-momentum residual of a log",
        description="Run the generalized-momentum residual generator on a robot log "
                    "(CSV: t, q_<joint>, dq_<joint>, tau_<joint>). The residual estimates the "
                    "joint torque the model lacks (N m).",
        epilog="example:\n  fditk residual log.csv --robot panda --out r.csv --json s.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp)
    sp.add_argument("--method", choices=["euler", "trapezoid"], default="euler",
                    help="discretization (default euler)")
    sp.add_argument("--out", metavar="CSV", help="write t, r_<joint> columns here")
    sp.add_argument("--report", metavar="DIR", help="write PNG plots and report.html here")
    sp.add_argument("--force", action="store_true", help="replace existing output files")
    common(sp)
    sp.set_defaults(func=cmd_residual)
