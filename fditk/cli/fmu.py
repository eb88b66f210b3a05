"""``fditk fmu export`` and ``fditk cosim``: parse, call one library function, print, write."""
from __future__ import annotations

import argparse

from fditk.cli.common import UserError, write_result_json


def cmd_fmu_export(args):
    from fditk.fmu.catalog import export_plant
    from fditk.plants import fmu_plant

    if fmu_plant(args.model) is not None:
        if args.fmi != 3:
            raise UserError(f"the {args.model} plant is exported as FMI 3.0 model exchange "
                            "only; drop --fmi 2")
        if args.contact_link:
            raise UserError(f"the {args.model} plant takes no --contact-link")
    res = export_plant(args.model, args.out, fmi=args.fmi, contact_link=args.contact_link,
                       force=args.force)
    print(res.summary())
    write_result_json(args.json, res.to_dict())


def cmd_cosim(args):
    from fditk.fmu.cosim import cosimulate
    from fditk.io import write_csv

    robot = None
    if args.model and args.robot:
        raise UserError("give at most one of --robot NAME|URDF and --model model.toml (the "
                        "controller's model; neither: the model stored in an fditk FMU)")
    if args.model:
        from fditk.model.modelfile import load_model
        robot = load_model(args.model)
    elif args.robot:
        from fditk.model.robots import load_robot
        robot = load_robot(args.robot)
    from fditk.errors import EffectError

    try:
        res = cosimulate(args.fmu, robot, duration=args.duration, dt=args.dt,
                         controller=args.controller, faults=args.fault or [], gain=args.gain,
                         noise_dq=args.noise_dq, method=args.method,
                         substeps=args.substeps)
    except EffectError as exc:
        raise EffectError(f"--fault: {exc}") from None
    if args.out:
        write_csv(args.out, res.columns(), force=args.force)
    print(res.summary())
    if args.out:
        print(f"log with online residuals written to {args.out}")
    write_result_json(args.json, {**res.to_dict(), "out": args.out})


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser("fmu", help="export robot plants as FMUs")
    fsub = sp.add_subparsers(dest="fmu_command", metavar="SUBCOMMAND")
    ep = fsub.add_parser(
        "export", help="build an FMU of a robot plant (FMI 3.0 model exchange by default)",
        description="The plant: the robot's dynamics with its effects, inputs tau_<joint>,\n"
                    "fault inputs scale_<joint> and bias_<joint>, and (with --contact-link)\n"
                    "a contact force F_x..F_z at that link's centre of mass.  The FMU is\n"
                    "checked with fmpy's validation.",
        epilog="examples:\n  fditk fmu export planar_2r --out planar_2r.fmu\n"
               "  fditk fmu export planar_2r --contact-link link2 --fmi 2 --out cs.fmu\n"
               "  fditk fmu export soft_trunk --out soft_trunk.fmu",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ep.add_argument("model", metavar="MODEL", help="robot name, URDF path or model.toml; or "
                    "a registered FMU plant such as soft_trunk / soft_trunk_lagged (the "
                    "observer-bank plant)")
    ep.add_argument("--out", required=True, metavar="FMU", help="the .fmu file to write")
    ep.add_argument("--fmi", type=int, choices=[2, 3], default=3,
                    help="3: FMI 3.0 model exchange, self-contained C (default); 2: FMI 2.0 "
                    "co-simulation through pythonfmu (needs `pip install fditk[fmi2]` "
                    "where it is built and where it runs)")
    ep.add_argument("--contact-link", metavar="LINK", help="link that takes a contact force "
                    "F_x..F_z at its centre of mass, with a force sensor there (F_meas_*)")
    ep.add_argument("--force", action="store_true", help="replace an existing file")
    common(ep)
    ep.set_defaults(func=cmd_fmu_export)

    sp = sub.add_parser(
        "cosim", help="closed-loop co-simulation of an FMU plant with the online residual",
        description="Steps the FMU (FMI 3.0 model exchange with RK4, or FMI 2.0\n"
                    "co-simulation) under a controller tracking an exciting trajectory, runs\n"
                    "the momentum residual online at every step and applies the faults on\n"
                    "their schedule.",
        epilog='example:\n  fditk cosim plant.fmu --controller pd --duration 20 '
               '--fault "actuator_loss@joint2:8.0-9.0:0.5" --out log.csv',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("fmu", help="FMI 3.0 model-exchange or FMI 2.0 co-simulation FMU")
    sp.add_argument("--robot", metavar="NAME|URDF", help="controller/residual model (default: "
                    "the one stored in an fditk FMU)")
    sp.add_argument("--model", metavar="TOML", help="controller/residual model file (robot + "
                    "effects), instead of --robot")
    sp.add_argument("--controller", choices=["pd", "computed_torque"], default="pd",
                    help="PD with inverse-dynamics feed-forward of the reference (default), "
                    "or computed torque")
    sp.add_argument("--duration", type=float, default=10.0, help="seconds, > 0 (default 10)")
    sp.add_argument("--dt", type=float, default=1e-3,
                    help="sample step in s (default 0.001): at most --duration, below "
                    "2 / --gain (the residual's recursion) and below 0.05 s (the sampled "
                    "PD loop, bandwidth 20 rad/s)")
    sp.add_argument("--gain", type=float, default=50.0, help="residual gain K in 1/s "
                    "(default 50)")
    sp.add_argument("--substeps", type=int, default=2, metavar="N",
                    help="RK4 steps per sample of a model-exchange FMU (default 2)")
    sp.add_argument("--method", choices=["trapezoid", "euler"], default="trapezoid",
                    help="residual discretization (default trapezoid)")
    sp.add_argument("--fault", action="append", metavar="SPEC",
                    help="KIND@TARGET:T0-T1[:VALUE] with KIND actuator_loss (fraction lost), "
                    "bias (N m), collision (Fx,Fy,Fz in N on the contact link) or "
                    "sensor_bias (N on axis x, y or z); the window within 0..--duration; "
                    "repeatable")
    sp.add_argument("--noise-dq", type=float, default=0.0, metavar="SD",
                    help="white noise on the measured velocities [rad/s]")
    sp.add_argument("--out", metavar="CSV", help="write the log with the online residuals")
    sp.add_argument("--force", action="store_true", help="replace an existing --out file")
    common(sp)
    sp.set_defaults(func=cmd_cosim)
