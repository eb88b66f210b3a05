"""The ``fditk`` command line (thin layer over the Python API)."""
from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

EPILOG = """examples:
  fditk robots
  fditk residual log.csv --robot panda --gain 50 --out r.csv --json summary.json
  fditk residual log.csv --robot my_arm.urdf --out r.csv --report report/
  fditk diagnose log.csv --robot panda --report report/ --json diagnosis.json
  fditk diagnose log.csv --model report/model.toml
  fditk codegen --robot ur5 --out ur5_residual/
"""


class UserError(Exception):
    """An error in what the user asked for; printed without a traceback, exit code 2."""


def _write_json(path, obj):
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(json.dumps(obj, indent=2) + "\n")
    tmp.replace(path)


def _robot_for_log(spec, log_path):
    from .io import log_joints
    from .robots import load_robot, lock_missing

    robot = load_robot(spec)
    present = log_joints(log_path)
    unknown = [j for j in present if j not in robot.joint_names and j not in robot.locked]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = lock_missing(robot, present, where=f"log {log_path}")
    for w in caught:
        print(f"note: {w.message}")
    if robot.locked:
        print(f"note: locked joints {sorted(robot.locked)} (not in the model's active set)")
    return robot, unknown


def cmd_robots(args):
    from .robots import ROBOTS, load_robot

    out = {}
    for name, entry in ROBOTS.items():
        r = load_robot(name)
        out[name] = {"joints": r.joint_names, "locked": sorted(r.locked),
                     "description": entry.description}
        print(f"{name:28s} {r.nv} joints  {entry.description}")
    _write_json(args.json, {"robots": out})


def cmd_residual(args):
    from .io import check_output_path, log_joints, read_robot_log, write_csv
    from .residuals import MomentumResidual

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
        from .report import Report
        import matplotlib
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


def _load_model_or_robot(args, log_path):
    """The robot of ``--robot`` or ``--model`` (plus ``--add``), locked to the log's joints."""
    from .io import log_joints
    from .modelfile import load_model, parse_effect_spec
    from .robots import lock_missing

    if bool(args.robot) == bool(getattr(args, "model", None)):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.robot:
        robot, _ = _robot_for_log(args.robot, log_path)
        source = args.robot
    else:
        robot = load_model(args.model)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            robot = lock_missing(robot, log_joints(log_path), where=f"log {log_path}")
        for w in caught:
            print(f"note: {w.message}")
        source = robot.source
    added = [parse_effect_spec(spec, robot) for spec in (getattr(args, "add", None) or [])]
    if added:
        robot = robot.with_effects(*added)
    return robot, source


def cmd_diagnose(args):
    from tqdm import tqdm

    from .diagnosis import DEFAULT_CANDIDATES, Diagnosis
    from .io import check_output_path, read_robot_log
    from .modelfile import model_toml, save_model
    from .residuals import MomentumResidual

    logs_in = list(args.logs)
    robot, source = _load_model_or_robot(args, logs_in[0])
    if args.save_model:
        check_output_path(args.save_model, logs_in + [getattr(args, "model", None)], args.force)
    logs = [read_robot_log(p, robot.joint_names) for p in logs_in]
    cands = list(DEFAULT_CANDIDATES)
    if args.effects:
        cands = [c.strip() for c in args.effects.split(",") if c.strip()]
    if args.links and "link_inertia" not in cands:
        cands.append("link_inertia")
    diag = Diagnosis(robot, gain=args.gain, candidates=cands)
    with tqdm(total=4, desc="diagnose", disable=None, leave=False) as bar:
        def progress(k, tot, text):
            bar.set_postfix_str(text)
            bar.update(1)
        diag.fit(logs, progress=progress)
    bare = robot.without_effects()
    nominal = None
    if robot.effects:
        gen0 = MomentumResidual(bare, args.gain, method=diag.method)
        nominal = np.concatenate([gen0.run(lg.t, lg.q, lg.dq, lg.tau) for lg in logs])
    print(diag.summary())
    out = diag.to_dict()
    if len(logs) > 1:
        out["logs"] = logs_in
    if nominal is not None:
        out["residual_rms_nominal"] = {j: float(v) for j, v in zip(
            robot.joint_names, np.sqrt(np.mean(nominal**2, axis=0)))}
    improved = diag.improved_robot()
    if args.validate:
        vlog = read_robot_log(args.validate, robot.joint_names)
        rv = {}
        for key, model in (("nominal", bare), ("model", robot), ("improved", improved)):
            res = MomentumResidual(model, args.gain, method=diag.method).run(
                vlog.t, vlog.q, vlog.dq, vlog.tau)
            rv[key] = {j: float(v) for j, v in zip(robot.joint_names,
                                                   np.sqrt(np.mean(res**2, axis=0)))}
        out["validation"] = {"log": str(args.validate), "residual_rms_nominal": rv["nominal"],
                             "residual_rms_model": rv["model"],
                             "residual_rms_after": rv["improved"]}
        print(f"validation on {args.validate} (not used for fitting), residual RMS [N m]:")
        print(f"{'joint':28s} {'nominal':>9s} {'with effects found':>19s}")
        for j in robot.joint_names:
            print(f"{j:28s} {rv['nominal'][j]:9.4f} {rv['improved'][j]:19.4f}")
    names = ", ".join(Path(p).name for p in logs_in)
    header = (f"written by: fditk diagnose {names}; residual RMS after [N m]: "
              + ", ".join(f"{j}={v:.4g}" for j, v in out["residual_rms_after"].items()))
    text = model_toml(improved, source, header)
    if args.save_model:
        save_model(improved, args.save_model, source, header, force=True)
        out["model_file"] = str(args.save_model)
        print(f"model with the effects found written to {args.save_model}")
    if args.report:
        from .diagnosis_report import write_report

        rep_dir = Path(args.report)
        rep_dir.mkdir(parents=True, exist_ok=True)
        model_path = rep_dir / "model.toml"
        model_path.write_text(text)
        rerun = f"fditk diagnose {' '.join(logs_in)} --model {model_path}"
        cmd = "fditk diagnose " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["diagnose"] \
            else None
        path, extra = write_report(diag, rep_dir, nominal_residual=nominal, command=cmd,
                                   model_text=text, rerun_command=rerun)
        out["report"] = str(path)
        out["suggested_model"] = str(model_path)
        out["large_residual"] = extra["large_residual"]
        print(f"report written to {path}; suggested model {model_path}")
        print(f"re-run with it:  {rerun}")
    _write_json(args.json, out)


def cmd_detect(args):
    from .fdi import FaultDetector, NominalDataWarning, calibrate_thresholds
    from .io import read_robot_log
    from .residuals import MomentumResidual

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

        from .report import Report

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
    from .isolation import isolation_matrix, robot_signatures, structural_analysis
    from .robots import load_robot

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


def cmd_fmu_export(args):
    from .fmu import export_robot_fmu
    from .modelfile import load_model
    from .robots import load_robot

    spec = args.model
    if spec in ("soft_trunk", "soft_trunk_lagged"):
        from .fmu import export_trunk_fmu
        from .models.soft_trunk import TrunkParams, lagged_params
        if args.fmi != 3:
            raise UserError("the soft trunk plant is exported as FMI 3.0 model exchange only; "
                            "drop --fmi 2")
        par = lagged_params() if spec.endswith("lagged") else TrunkParams()
        path = export_trunk_fmu(args.out, par, force=args.force)
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(path))
        print(f"FMU (FMI 3.0 model exchange) of the {spec} plant written to {path}")
        if par.dead_time:
            print(f"note: the plant's {par.dead_time} s dead time is not in the FMU; delay "
                  "the commands u_1..u_3 in the master")
        print("fmpy validation: " + ("no problems" if not problems else "; ".join(problems)))
        _write_json(args.json, {"fmu": str(path), "plant": spec, "fmi_version": "3.0",
                                "kind": "model exchange", "validation": problems})
        return
    robot = load_model(spec) if str(spec).endswith(".toml") else load_robot(spec)
    if args.fmi == 2:
        from .fmu2 import export_robot_fmu2
        path = export_robot_fmu2(robot, args.out, contact_link=args.contact_link,
                                 force=args.force)
        kind, version = "co-simulation", "2.0"
    else:
        path = export_robot_fmu(robot, args.out, contact_link=args.contact_link,
                                force=args.force)
        kind, version = "model exchange", "3.0"
    from fmpy.validation import validate_fmu

    problems = validate_fmu(str(path))
    print(f"FMU (FMI {version} {kind}) of {robot.name} written to {path}")
    print("fmpy validation: " + ("no problems" if not problems else "; ".join(problems)))
    _write_json(args.json, {"fmu": str(path), "robot": robot.name, "joints": robot.joint_names,
                            "fmi_version": version, "kind": kind,
                            "contact_link": args.contact_link, "validation": problems})


def cmd_cosim(args):
    from .cosim import cosimulate
    from .io import check_output_path, write_csv

    robot = None
    if args.robot or args.model:
        if args.model:
            from .modelfile import load_model
            robot = load_model(args.model)
        else:
            from .robots import load_robot
            robot = load_robot(args.robot)
    if args.out:
        check_output_path(args.out, [args.fmu], args.force)
    res = cosimulate(args.fmu, robot, duration=args.duration, dt=args.dt,
                     controller=args.controller, faults=args.fault or [], gain=args.gain,
                     noise_dq=args.noise_dq)
    if args.out:
        write_csv(args.out, res.columns())
    rms = {j: float(np.sqrt(np.mean(res.r[:, i] ** 2))) for i, j in enumerate(res.joints)}
    print(f"co-simulated {args.fmu} for {args.duration} s ({res.t.size} steps), controller "
          f"{args.controller}, faults: {[f['kind'] + '@' + f['target'] for f in res.faults]}")
    for j in res.joints:
        print(f"  online residual RMS {j:24s} {rms[j]:.4f} N m")
    if args.out:
        print(f"log with online residuals written to {args.out}")
    _write_json(args.json, {"fmu": str(args.fmu), "joints": res.joints, "samples": res.t.size,
                            "duration_s": float(res.t[-1]), "faults": res.faults,
                            "residual_rms": rms, "out": args.out})


def cmd_codegen(args):
    from .codegen import generate_sources
    from .residuals import MomentumResidual

    from .robots import load_robot

    if bool(args.robot) == bool(args.model):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.model:
        from .modelfile import load_model
        robot = load_model(args.model)
    else:
        robot = load_robot(args.robot)
    out = Path(args.out)
    if out.exists() and any(out.iterdir()) and not args.force:
        raise UserError(f"{out} exists and is not empty; pass --force to write into it or "
                        "choose another folder")
    gen = MomentumResidual(robot, args.gain, backend="casadi")
    srcs = generate_sources([gen.ingredients, gen.step_function], gen.prefix, robot.nv, out)
    example = out / "example.c"
    example.write_text(_EXAMPLE_C.format(nv=robot.nv, gain=args.gain, robot=robot.name))
    files = {k: str(v) for k, v in srcs.items()}
    files["example"] = str(example)
    print(f"C sources for robot {robot.name} ({robot.nv} joints) written to {out}/:")
    for k, v in files.items():
        print(f"  {Path(v).name:28s} {k}")
    print(f"build the example:  gcc -O2 -o example {out}/example.c {out}/fditk_residual.c "
          f"{srcs['functions']} -I {out} -lm")
    _write_json(args.json, {"robot": robot.name, "joints": robot.joint_names, "nv": robot.nv,
                            "files": files, "prefix": gen.prefix})


_EXAMPLE_C = """/* fditk example: online momentum residual for robot {robot}.
 * Reads lines "t q[{nv}] dq[{nv}] tau[{nv}]" from stdin, prints "t r[{nv}]". */
#include <stdio.h>
#include "fditk_residual.h"

int main(void) {{
  double K[FDITK_NV], q[FDITK_NV], dq[FDITK_NV], tau[FDITK_NV], r[FDITK_NV], t;
  fditk_residual_state st;
  int i, ok;
  for (i = 0; i < FDITK_NV; ++i) K[i] = {gain};
  if (fditk_residual_init(&st, K)) return 1;
  for (;;) {{
    ok = scanf("%lf", &t) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &q[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &dq[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &tau[i]) == 1;
    if (!ok) break;
    if (fditk_residual_step(&st, t, q, dq, tau, r)) return 2;
    printf("%.17g", t);
    for (i = 0; i < FDITK_NV; ++i) printf(" %.17g", r[i]);
    printf("\\n");
  }}
  fditk_residual_free(&st);
  return 0;
}}
"""


def cmd_bank_learn(args):
    from .bank import ObserverBank, read_training_dir
    from .io import check_output_path

    out = check_output_path(args.out, force=args.force)
    logs = read_training_dir(args.train_dir)
    n = sum(len(v) for v in logs.values())
    print(f"{n} training logs in {len(logs)} modes: " +
          ", ".join(f"{m} ({len(v)})" for m, v in logs.items()))
    if "nominal" not in logs:
        print("note: no 'nominal' folder: the bank has no fault-free mode, so a fault is "
              "isolated only by its own observer")
    kw = {}
    for name in ("a", "T", "gamma", "sigma", "threshold_margin", "max_neurons", "ridge"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.centers is not None:
        kw["n_centers"] = args.centers
    if args.input_dynamics not in ("auto", "none"):
        try:
            d, lag = (float(x) for x in args.input_dynamics.split(","))
        except ValueError:
            raise UserError(f"--input-dynamics {args.input_dynamics!r}: give auto, none or "
                            "DELAY,LAG in seconds (e.g. 0.5,0.4)") from None
        kw["input_dynamics"] = {"delay": d, "lag": lag}
    else:
        kw["input_dynamics"] = args.input_dynamics
    if args.sensor_faults:
        kw["sensor_faults"] = [x.strip() for x in args.sensor_faults.split(",") if x.strip()]
    if args.sensor_group:
        kw["sensor_groups"] = [[x.strip() for x in g.split(",") if x.strip()]
                               for g in args.sensor_group]
    bank = ObserverBank(learning=args.learning, merge_rule=args.merge, progress=True,
                        threshold_rule=args.threshold_rule, **kw).fit(logs)
    bank.save(out, force=args.force)
    summ = bank.summary()
    for note in bank.notes_:
        print(f"note: {note}")
    print(f"lattice: {summ['lattice']['centers_per_output']} centres per output "
          f"({summ['lattice']['neurons']} neurons); learning: " +
          ", ".join(f"{m}={h}" for m, h in bank.learning_.items()))
    dyn = bank.input_dynamics_
    print("input dynamics: " + ("none" if dyn.is_identity else ", ".join(
        f"u_{n} delay {d:.3g} s lag {g:.3g} s" for n, d, g in
        zip(bank.u_names_, dyn.delay, dyn.lag))))
    print(f"{'mode':<22} {'logs':>5} {'threshold':>10}")
    for m, r in zip(bank.modes_ + bank.hypothesis_names_, bank.thresholds_):
        n = len(logs[m]) if m in logs else "-"
        print(f"{m:<22} {n:>5} {r:>10.4g}")
    print(f"bank written to {out}")
    summ["bank"] = str(out)
    _write_json(args.json, summ)


def cmd_bank_isolate(args):
    from .bank import ObserverBank, read_io_log

    bank = ObserverBank.load(args.bank)
    if args.extrapolation is not None:
        bank.extrapolation = args.extrapolation
    log = read_io_log(args.log, bank.y_names_, bank.u_names_)
    if log.extra:
        print(f"note: columns {sorted(log.extra)} ignored")
    res = bank.isolate(log)
    print(f"{'time [s]':>10}  isolated mode")
    for d in res.decisions:
        print(f"{d['time']:>10.3f}  {d['mode'] if d['mode'] is not None else '(none unique)'}")
    mode, t0 = res.isolated_mode()
    if mode is None:
        print("at the end of the log no mode is isolated (none or several below threshold)")
    else:
        print(f"isolated: {mode} (from {t0:.3f} s to the end of the log)")
    out = res.to_json()
    if args.report:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from .report import Report

        rep = Report(args.report, f"Fault isolation: {Path(args.log).name}")
        rep.text(f"Observer bank {args.bank}; modes {', '.join(bank.modes_)}; FI window "
                 f"T = {bank.T} s; observer gain a = {bank.a} 1/s.")
        fig, axes = plt.subplots(len(res.modes), 1, figsize=(9, 1.5 * len(res.modes) + 1),
                                 sharex=True)
        res.plot(axes)
        rep.figure(fig, "fi_signals", "FI signals ||e^k||_1 with thresholds rho^k (red); a "
                   "mode is isolated while it alone is below its threshold.")
        rep.table(["time [s]", "isolated mode"],
                  [(d["time"], d["mode"] or "(none unique)") for d in res.decisions],
                  "Decisions (each change of the isolated mode)")
        rep.table(["mode", "threshold", "min FI signal", "share of time below"],
                  [(m, float(r), float(np.nanmin(res.signals[:, k])),
                    float(np.mean(res.below[:, k]))) for k, (m, r) in
                   enumerate(zip(res.modes, res.thresholds))], "Per mode")
        page = rep.write()
        print(f"report written to {page}")
        out["report"] = str(page)
    _write_json(args.json, out)


def build_parser():
    p = argparse.ArgumentParser(
        prog="fditk",
        description="Model-based fault detection, isolation and model-discrepancy diagnosis "
                    "of robots.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def common(sp):
        sp.add_argument("--json", metavar="PATH", help="write the machine-readable result here")

    def model_args(sp, many=False):
        if many:
            sp.add_argument("logs", nargs="+", metavar="LOG", help="log CSV file(s); several "
                            "logs of the same robot are fitted together")
        else:
            sp.add_argument("log", help="log CSV file")
        sp.add_argument("--robot", metavar="NAME|URDF", help="robot short name or URDF path")
        sp.add_argument("--model", metavar="TOML", help="model file (robot + effects), e.g. "
                        "the one a diagnosis wrote")
        sp.add_argument("--gain", type=float, default=50.0, help="residual gain K in 1/s "
                        "(default 50)")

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

    sp = sub.add_parser(
        "diagnose", help="name the physical effects the model lacks, add them, show the gain",
        description="Compare the model with a log: the momentum residual per joint, where it "
                    "is large, how it depends on velocity, position and torque; fit a library "
                    "of named physical effects to it (viscous/Coulomb/Stribeck friction, "
                    "armature, payload, torque bias, actuator gain; link inertias with "
                    "--links), keep the significant ones and report the error before and "
                    "after adding them. The report folder gets PNGs, report.html and a model "
                    "file to re-run with.",
        epilog="examples:\n  fditk diagnose log.csv --robot panda --report rep/ --json d.json\n"
               "  fditk diagnose log.csv --model rep/model.toml      # re-run with the effects\n"
               "  fditk diagnose log.csv --robot ur5 --add viscous_friction@elbow_joint=1.7",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    model_args(sp, many=True)
    sp.add_argument("--validate", metavar="LOG", help="a held-out log: report the residual RMS "
                    "per joint on it with the nominal model and with the effects found")
    sp.add_argument("--add", action="append", metavar="EFFECT@JOINT[=VALUE]",
                    help="add an effect to the model before diagnosing (repeatable), e.g. "
                    "coulomb_friction@panda_joint1=0.5 or payload=1.2")
    sp.add_argument("--effects", metavar="LIST", help="comma-separated candidate effects "
                    "(default: all but link_inertia)")
    sp.add_argument("--links", action="store_true", help="also try corrections of the link "
                    "inertial parameters (for URDFs whose inertias are CAD guesses)")
    sp.add_argument("--report", metavar="DIR", help="write PNGs, report.html and model.toml")
    sp.add_argument("--save-model", metavar="TOML", help="write the model with the effects "
                    "found here")
    sp.add_argument("--force", action="store_true", help="replace an existing --save-model file")
    common(sp)
    sp.set_defaults(func=cmd_diagnose)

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

    sp = sub.add_parser("fmu", help="export robot plants as FMUs")
    fsub = sp.add_subparsers(dest="fmu_command", metavar="SUBCOMMAND")
    ep = fsub.add_parser(
        "export", help="build an FMI 3.0 model-exchange FMU of a robot plant",
        description="The plant: the robot's dynamics with its effects, inputs tau_<joint>, "
                    "fault inputs scale_<joint> and bias_<joint>, and (with --contact-link) "
                    "a contact force F_x..F_z at that link's centre of mass.")
    ep.add_argument("model", metavar="MODEL", help="robot name, URDF path or model.toml; or "
                    "soft_trunk / soft_trunk_lagged (the observer-bank plant)")
    ep.add_argument("--out", required=True, metavar="FMU")
    ep.add_argument("--fmi", type=int, choices=[2, 3], default=3)
    ep.add_argument("--contact-link", metavar="LINK", help="link that takes a contact force")
    ep.add_argument("--force", action="store_true", help="replace an existing file")
    common(ep)
    ep.set_defaults(func=cmd_fmu_export)

    sp = sub.add_parser(
        "cosim", help="closed-loop co-simulation of an FMU plant with the online residual",
        epilog='example:\n  fditk cosim plant.fmu --controller pd --duration 20 '
               '--fault "actuator_loss@joint2:8.0-9.0:0.5" --out log.csv',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("fmu", help="FMI 3.0 model-exchange or FMI 2.0 co-simulation FMU")
    sp.add_argument("--robot", metavar="NAME|URDF", help="controller/residual model (default: "
                    "the one stored in an fditk FMU)")
    sp.add_argument("--model", metavar="TOML")
    sp.add_argument("--controller", choices=["pd", "computed_torque"], default="pd")
    sp.add_argument("--duration", type=float, default=10.0)
    sp.add_argument("--dt", type=float, default=1e-3)
    sp.add_argument("--gain", type=float, default=50.0)
    sp.add_argument("--fault", action="append", metavar="SPEC",
                    help="KIND@TARGET:T0-T1[:VALUE] (actuator_loss, bias, collision); repeatable")
    sp.add_argument("--noise-dq", type=float, default=0.0, metavar="SD",
                    help="white noise on the measured velocities [rad/s]")
    sp.add_argument("--out", metavar="CSV")
    sp.add_argument("--force", action="store_true")
    common(sp)
    sp.set_defaults(func=cmd_cosim)

    sp = sub.add_parser("bank", help="learned RBF observer bank for fault isolation")
    bsub = sp.add_subparsers(dest="bank_command", metavar="SUBCOMMAND")
    lp = bsub.add_parser(
        "learn", help="learn one RBF model per fault mode and the FI thresholds",
        description="TRAIN_DIR/<mode>/*.csv are logs (t, y_*, u_* columns) recorded in "
                    "that mode; a folder named 'nominal' is the fault-free mode.  Each log "
                    "gives a local RBF model of dy/dt = f(y) + g(y) u (adaptive identifier "
                    "and time-averaged weights, or batch least squares where the adaptive "
                    "weights do not settle); the local models of a mode are merged by "
                    "maximum neuron excitation; thresholds come from leave-one-out runs.",
        epilog="example:\n  fditk bank learn train/ -o bank.npz --json learn.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    lp.add_argument("train_dir", metavar="TRAIN_DIR")
    lp.add_argument("-o", "--out", required=True, metavar="BANK.npz")
    lp.add_argument("--learning", choices=["auto", "adaptive", "batch"], default="auto",
                    help="auto (default): the paper's adaptive identifier, batch least squares "
                    "where its weights do not settle")
    lp.add_argument("--merge", choices=["excitation", "mean", "first"], default="excitation",
                    help="merging of local models (default: maximum excitation, eq. 11)")
    lp.add_argument("--a", type=float, help="observer gain a [1/s] (default 5)")
    lp.add_argument("--T", type=float, help="FI signal window [s] (default 0.5)")
    lp.add_argument("--gamma", type=float, help="adaptive learning rate (default 10)")
    lp.add_argument("--sigma", type=float, help="sigma-modification (default 1e-3)")
    lp.add_argument("--centers", type=int, help="RBF centres per output (default: automatic)")
    lp.add_argument("--max-neurons", type=int, help="neuron budget of the automatic lattice")
    lp.add_argument("--ridge", type=float, help="ridge factor of the batch estimate")
    lp.add_argument("--threshold-margin", type=float, help="threshold = margin x largest "
                    "leave-one-out FI signal (default 1.2)")
    lp.add_argument("--threshold-rule", choices=["peak", "quantile", "robust"],
                    default="peak", help="peak (default), 99.9 %% quantile of the "
                    "leave-one-out FI signals, or robust (per-log peaks without outlier logs)")
    lp.add_argument("--input-dynamics", default="auto", metavar="auto|none|DELAY,LAG",
                    help="actuator dead time and lag: estimate (default), none, or given [s]")
    lp.add_argument("--sensor-faults", metavar="offset[,scale]",
                    help="add sensor-fault hypotheses (constant offset / scale per sensor)")
    lp.add_argument("--sensor-group", action="append", metavar="NAME,NAME",
                    help="outputs one sensor measures together (repeatable; default each "
                    "output alone), e.g. --sensor-group x,z")
    lp.add_argument("--force", action="store_true", help="replace an existing bank file")
    common(lp)
    lp.set_defaults(func=cmd_bank_learn)
    ip = bsub.add_parser(
        "isolate", help="run the observer bank on a log and isolate the fault",
        description="FI signals of every mode's observer, and the decision rule: a mode is "
                    "isolated while its FI signal alone is below its threshold.  The JSON "
                    "lists one decision each time the isolated mode changes (mode null while "
                    "none is unique).",
        epilog="example:\n  fditk bank isolate bank.npz run.csv --report rep/ --json fi.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ip.add_argument("bank", metavar="BANK.npz")
    ip.add_argument("log", metavar="LOG.csv")
    ip.add_argument("--report", metavar="DIR", help="write fi_signals.png and report.html")
    ip.add_argument("--extrapolation", type=float, metavar="FRACTION",
                    help="allowed share of samples outside the learned region (default 0.02)")
    common(ip)
    ip.set_defaults(func=cmd_bank_isolate)

    sp = sub.add_parser(
        "codegen", help="write C sources of a robot's residual generator",
        description="Write the CasADi-generated C code of the momentum residual, a driver "
                    "with an online and a batch API (fditk_residual.h) and a tiny example.")
    sp.add_argument("--robot", metavar="NAME|URDF")
    sp.add_argument("--model", metavar="TOML", help="model file (robot + effects)")
    sp.add_argument("--out", required=True, metavar="DIR")
    sp.add_argument("--gain", type=float, default=50.0, help="gain used in example.c")
    sp.add_argument("--force", action="store_true", help="write into a non-empty folder")
    common(sp)
    sp.set_defaults(func=cmd_codegen)
    return p


def main(argv=None):
    from .effects import EffectError
    from .bank import BankError
    from .fmu import FMUError
    from .io import LogFormatError
    from .modelfile import ModelFileError
    from .robots import RobotModelError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.parse_args([args.command, "--help"] if args.command else ["--help"])
        return 0
    try:
        args.func(args)
    except (UserError, LogFormatError, RobotModelError, ModelFileError, EffectError, FMUError,
            BankError, FileExistsError, ValueError) as exc:
        print(f"fditk {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
