"""``fditk diagnose``: which physical effect the model lacks."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fditk.cli.common import (
    _load_model_or_robot,
    _write_json,
)


def cmd_diagnose(args):
    from tqdm import tqdm

    from fditk.diagnosis.core import DEFAULT_CANDIDATES, Diagnosis
    from fditk.io import check_output_path, read_robot_log
    from fditk.model.modelfile import model_toml, save_model
    from fditk.residuals.momentum import MomentumResidual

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
        from fditk.diagnosis.report import write_report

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


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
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
