"""``fditk fmu export`` and ``fditk cosim``."""
from __future__ import annotations

import argparse

import numpy as np

from fditk.cli.common import (
    UserError,
    _write_json,
)


def cmd_fmu_export(args):
    from fditk.fmu.export import export_robot_fmu
    from fditk.model.modelfile import load_model
    from fditk.model.robots import load_robot
    from fditk.plants import fmu_plant

    spec = args.model
    plant = fmu_plant(spec)
    if plant is not None:
        if args.fmi != 3:
            raise UserError(f"the {spec} plant is exported as FMI 3.0 model exchange only; "
                            "drop --fmi 2")
        path = plant.export(args.out, force=args.force)
        from fmpy.validation import validate_fmu
        problems = validate_fmu(str(path))
        print(f"FMU (FMI 3.0 model exchange) of the {spec} plant written to {path}")
        for note in plant.notes:
            print(f"note: {note}")
        _write_json(args.json, {"fmu": str(path), "plant": spec, "fmi_version": "3.0",
                                "kind": "model exchange", "validation": problems})
        return
    robot = load_model(spec) if str(spec).endswith(".toml") else load_robot(spec)
    if args.fmi == 2:
        from fditk.fmu.fmi2 import export_robot_fmu2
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
    from fditk.fmu.cosim import cosimulate
    from fditk.io import check_output_path, write_csv

    robot = None
    if args.robot or args.model:
        if args.model:
            from fditk.model.modelfile import load_model
            robot = load_model(args.model)
        else:
            from fditk.model.robots import load_robot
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


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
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
