"""``fditk detect`` and ``fditk isolability``."""
from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from fditk.cli.common import (
    UserError,
    _load_model_or_robot,
    _write_json,
)


def cmd_detect(args):
    from fditk.fdi.detector import (
        FaultDetector,
        NominalDataWarning,
        calibrate_thresholds,
    )
    from fditk.io import read_robot_log
    from fditk.residuals.momentum import MomentumResidual

    if (args.nominal_until is None) == (args.nominal is None):
        raise UserError("give exactly one of --nominal-until SECONDS (a fault-free start of "
                        "the log) and --nominal FILE (a fault-free log) for the thresholds")
    robot, _ = _load_model_or_robot(args, args.log)
    log = read_robot_log(args.log, robot.joint_names)
    gen = MomentumResidual(robot, args.gain, method=args.method)
    r = gen.run(log.t, log.q, log.dq, log.tau)
    if args.nominal_until is not None:
        m = log.t <= args.nominal_until
        if m.sum() < 10:
            raise UserError(f"--nominal-until {args.nominal_until}: only {int(m.sum())} samples of "
                            f"{args.log} lie before it (the log starts at t={log.t[0]:.3f} s)")
        t_nom, r_nom = log.t[m], r[m]
        where = f"{args.log} up to t = {args.nominal_until} s"
    else:
        nlog = read_robot_log(args.nominal, robot.joint_names)
        t_nom, r_nom = nlog.t, gen.run(nlog.t, nlog.q, nlog.dq, nlog.tau)
        where = str(args.nominal)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", NominalDataWarning)
        thr = calibrate_thresholds(t_nom, r_nom, robot.joint_names, rule=args.rule,
                                   margin=args.margin, collision_factor=args.collision_factor)
    for w in caught:
        print(f"WARNING: {w.message}")
    thr_nominal = None
    if robot.effects:
        # what the model's effects bought: thresholds of the bare URDF model on the same data
        bare = robot.without_effects()
        gen0 = MomentumResidual(bare, args.gain, method=args.method)
        if args.nominal_until is not None:
            r0 = gen0.run(log.t, log.q, log.dq, log.tau)[log.t <= args.nominal_until]
        else:
            r0 = gen0.run(nlog.t, nlog.q, nlog.dq, nlog.tau)
        thr_nominal = calibrate_thresholds(t_nom, r0, robot.joint_names, rule=args.rule,
                                           margin=args.margin, warn=False)
    det = FaultDetector(robot, thr, t_set=args.t_set, t_reset=args.t_reset)
    events = det.detect(log.t, r, log.q)
    if args.nominal_until is not None:
        events = [e for e in events if e.start > args.nominal_until]
    print(f"robot {robot.name}: {log.n_samples} samples, {log.duration:.3f} s; thresholds from "
          f"{where} ({thr.rule}); T_set {args.t_set} s, T_reset {args.t_reset} s")
    if thr_nominal is None:
        print(f"{'joint':28s} {'threshold [N m]':>16s}")
        for j in robot.joint_names:
            print(f"{j:28s} {thr.values[j]:16.4g}")
    else:
        print(f"{'joint':28s} {'threshold [N m]':>16s} {'nominal model':>14s} {'lowered by':>11s}")
        for j in robot.joint_names:
            a, b = thr.values[j], thr_nominal.values[j]
            print(f"{j:28s} {a:16.4g} {b:14.4g} {100 * (1 - a / b):10.1f}%")
    if not events:
        print("no fault or collision detected")
    for e in events:
        extra = f" on {e.link}, force ~ [{', '.join(f'{x:.3g}' for x in e.force)}] N" \
            if e.kind == "collision" else ""
        print(f"{e.start:9.3f}-{e.end:9.3f} s  {e.kind:9s} joints {', '.join(e.joints)}{extra}")
    out = {"thresholds": thr.values,
           "events": [e.to_dict() for e in events],
           "threshold_rule": thr.rule, "thresholds_from": where,
           "collision_thresholds": thr.collision,
           "suspicious_nominal": thr.suspicious,
           "thresholds_nominal_model": thr_nominal.values if thr_nominal else None,
           "t_set": args.t_set, "t_reset": args.t_reset, "gain": args.gain,
           "method": args.method, "joints": robot.joint_names}
    if args.report:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from fditk.report import Report

        rep = Report(args.report, f"Fault detection: {Path(args.log).name} on {robot.name}")
        rep.text(f"Thresholds from {where} ({thr.rule}); T_set = {args.t_set} s, "
                 f"T_reset = {args.t_reset} s; K = {args.gain:g} 1/s.")
        if thr.suspicious:
            rep.text("WARNING: the fault-free data does not look fault-free: " +
                     "; ".join(f"{s['joint']} in [{s['start']:.2f}, {s['end']:.2f}] s"
                               for s in thr.suspicious[:5]))
        if thr_nominal is not None:
            rep.table(["joint", "threshold, this model [N m]", "threshold, nominal model [N m]",
                       "lowered by"],
                      [[j, thr.values[j], thr_nominal.values[j],
                        f"{100 * (1 - thr.values[j] / thr_nominal.values[j]):.1f} %"]
                       for j in robot.joint_names],
                      "what the model's effects bought: thresholds on the same fault-free data")
        rep.table(["start [s]", "end [s]", "kind", "joints", "link", "force [N]"],
                  [[e.start, e.end, e.kind, ", ".join(e.joints), e.link or "",
                    "" if e.force is None else "[" + ", ".join(f"{x:.3g}" for x in e.force) + "]"]
                   for e in events], "events")
        nv = robot.nv
        fig, axes = plt.subplots(nv, 1, figsize=(10, 1.7 * nv + 1), sharex=True, squeeze=False)
        colors = {"actuator": "tab:red", "collision": "tab:purple", "sensor": "tab:green",
                  "unknown": "0.5"}
        for i, j in enumerate(robot.joint_names):
            ax = axes[i, 0]
            ax.plot(log.t, r[:, i], lw=0.7)
            for sgn in (1, -1):
                ax.axhline(sgn * thr.values[j], color="k", ls="--", lw=0.7)
            for e in events:
                if j in e.joints:
                    ax.axvspan(e.start, e.end, color=colors[e.kind], alpha=0.25)
            ax.set_ylabel(f"{j}\n[N m]", fontsize="small")
            ax.grid(True, alpha=0.3)
        axes[0, 0].set_title("residuals, thresholds (dashed) and events (red: actuator, "
                             "purple: collision)")
        axes[-1, 0].set_xlabel("t [s]")
        rep.figure(fig, "detection", "residuals with thresholds and events")
        out["report"] = str(rep.write())
        print(f"report written to {out['report']}")
    _write_json(args.json, out)

def cmd_isolability(args):
    from fditk.fdi.isolability import (
        isolation_matrix,
        robot_signatures,
        structural_analysis,
    )
    from fditk.model.robots import load_robot

    robot = load_robot(args.robot)
    axes = tuple("xyz".index(a) for a in args.ft_axes.split(",")) if args.ft_sensor else ()
    names, sig = robot_signatures(robot, args.ft_sensor, axes or (0, 2))
    sa = structural_analysis(sig)
    w = max(len(f) for f in sig)
    print(f"signature table (1: the residual responds), robot {robot.name}")
    print(" " * w + "  " + " ".join(names))
    for f, s in sig.items():
        print(f"{f:{w}s}  " + " ".join(f"{x:^{len(n)}d}" for x, n in zip(s, names)))
    print()
    for f in sig:
        same = [g for g in sig if g != f and not sa["isolability"][f][g]]
        status = ("not detectable" if not sa["detectable"][f] else
                  "isolable" if sa["isolable"][f] else "not isolable from " + ", ".join(same))
        print(f"{f:{w}s}  {status}")
    print(f"\nall faults isolable even when concurrent: {sa['concurrent_isolable']}")
    m = isolation_matrix(sig)
    out = {"residuals": names, "signatures": {f: list(s) for f, s in sig.items()},
           "detectable": sa["detectable"], "isolable": sa["isolable"],
           "concurrent_isolable": sa["concurrent_isolable"],
           "isolation_matrix": {"".join(map(str, k)): v for k, v in m.items()
                                if v not in ("NA",)}}
    _write_json(args.json, out)


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "detect", help="detect and isolate actuator faults and collisions in a log",
        description="Thresholds per joint from fault-free data, dynamic filtering (a residual "
                    "must stay above its threshold for T_set to declare a fault and below it "
                    "for T_reset to clear it), events, and isolation: a fault on one joint is "
                    "an actuator fault; simultaneous residuals on several joints that a "
                    "link's Jacobian explains are a collision on that link (with the force).",
        epilog="examples:\n  fditk detect log.csv --robot panda --nominal-until 5 --json ev.json\n"
               "  fditk detect log.csv --model model.toml --nominal ok.csv --report rep/",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp)
    sp.add_argument("--nominal-until", type=float, metavar="S",
                    help="the log is fault-free up to this time [s]: thresholds from there")
    sp.add_argument("--nominal", metavar="FILE", help="a fault-free log for the thresholds")
    sp.add_argument("--t-set", type=float, default=0.02, help="seconds above threshold before a "
                    "fault is declared (default 0.02)")
    sp.add_argument("--t-reset", type=float, default=0.03, help="seconds below threshold before "
                    "it is cleared (default 0.03)")
    sp.add_argument("--rule", choices=["peak", "quantile"], default="peak",
                    help="threshold rule: margin x peak (default) or margin x 99.9 %% quantile "
                    "of |r| on the fault-free data")
    sp.add_argument("--margin", type=float, default=1.5, help="threshold margin (default 1.5)")
    sp.add_argument("--collision-factor", type=float, metavar="F",
                    help="second level (collision) = F x the first (contact) level")
    sp.add_argument("--method", choices=["euler", "trapezoid"], default="trapezoid",
                    help="residual discretization (default trapezoid: its error does not "
                    "grow with fast motion)")
    sp.add_argument("--report", metavar="DIR", help="write PNG and report.html here")
    common(sp)
    sp.set_defaults(func=cmd_detect)

    sp = sub.add_parser(
        "isolability", help="which faults the residuals can detect and isolate",
        description="Structural analysis (after fditspec/fdisspec): the signature table of "
                    "actuator faults, collisions on each link and (with --ft-sensor) F/T sensor "
                    "faults on the momentum residual and the F/T adjoint residual, which faults "
                    "are detectable and isolable, and the isolation matrix for non-concurrent "
                    "faults.")
    sp.add_argument("--robot", required=True, metavar="NAME|URDF")
    sp.add_argument("--ft-sensor", metavar="FRAME", help="frame of a force sensor")
    sp.add_argument("--ft-axes", default="x,z", help="measured world force axes (default x,z)")
    common(sp)
    sp.set_defaults(func=cmd_isolability)
