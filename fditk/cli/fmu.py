"""``fditk fmu export`` and ``fditk cosim``: parse, call one library function, print, write."""
from __future__ import annotations

import argparse

from fditk.cli.common import UserError, deprecate, write_result_json

#: the kinds ``fditk fmu export --kind`` makes, and their FMI version
KIND_FMI = {"me3": 3, "cs3": 3, "cs2": 2}
KIND_HELP = ("me3: FMI 3.0 model exchange (default; the importer integrates); cs3: FMI 3.0 "
             "co-simulation; cs2: FMI 2.0 co-simulation (both with RK4 inside, step the "
             "FMU parameter rk4_step); all three are C linked with libm only, no Python at "
             "run time")


def cmd_fmu_export(args):
    from fditk.fmu.catalog import export_plant
    from fditk.registry import fmu_plant

    kind = args.kind
    if args.fmi is not None:
        implied = "cs2" if args.fmi == 2 else ("me3" if kind is None else kind)
        if kind is not None and KIND_FMI[kind] != args.fmi:
            raise UserError(f"--kind {kind} is FMI {KIND_FMI[kind]}.0, not --fmi {args.fmi}; "
                            "give one of them")
        kind = implied
    kind = kind or "me3"
    from fditk.io.files import is_stdout

    if is_stdout(args.out):
        raise UserError(f"--out {args.out}: an FMU's file name is its model identifier, so it "
                        "cannot go to standard output; name a .fmu file")
    if fmu_plant(args.model) is not None and args.contact_link:
        raise UserError(f"the {args.model} plant takes no --contact-link")
    res = export_plant(args.model, args.out, kind=kind, contact_link=args.contact_link,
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

    if robot is None:
        from fditk.fmu.iocosim import cosimulate_io, is_io_plant
        if is_io_plant(args.fmu):
            if args.fault:
                raise UserError("--fault acts on robot plants; a soft-trunk FMU takes its "
                                "faults as inputs (block_*, pump_gain, offset_*)")
            res = cosimulate_io(args.fmu, duration=args.duration, dt=max(args.dt, 1e-2))
            if args.out:
                write_csv(args.out, res.columns(), force=args.force)
            print(res.summary())
            if args.out:
                print(f"I/O log written to {args.out}")
            write_result_json(args.json, {**res.to_dict(), "out": args.out})
            return
    try:
        res = cosimulate(args.fmu, robot, duration=args.duration, dt=args.dt,
                         controller=args.controller, faults=args.fault or [], gain=args.gain,
                         noise_dq=args.noise_dq, method=args.method,
                         substeps=args.substeps)
    except EffectError as exc:
        raise EffectError(f"--fault: {exc}", parameter=exc.parameters) from None
    if args.out:
        write_csv(args.out, res.columns(), force=args.force)
    print(res.summary())
    if args.out:
        print(f"log with online residuals written to {args.out}")
    write_result_json(args.json, {**res.to_dict(), "out": args.out})


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "fmu", help="export plants as FMUs: FMI 3.0 model exchange, FMI 3.0 co-simulation, "
                    "FMI 2.0 co-simulation",
        description="Export a robot plant (or a registered plant such as soft_trunk) as an\n"
                    "FMU of one of three kinds, each generated in C from the same CasADi\n"
                    "functions and linked with libm only (no Python at run time, sources\n"
                    "inside):\n"
                    "  me3  FMI 3.0 model exchange (the importer integrates)\n"
                    "  cs3  FMI 3.0 co-simulation (RK4 inside, step: parameter rk4_step)\n"
                    "  cs2  FMI 2.0 co-simulation (the same, for FMI 2.0 importers)",
        epilog="examples:\n  fditk fmu export planar_2r --out planar_2r.fmu\n"
               "  fditk fmu export ur5 --kind cs3 --out ur5_cs3.fmu",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    fsub = sp.add_subparsers(dest="fmu_command", metavar="SUBCOMMAND")
    ep = fsub.add_parser(
        "export", help="build an FMU of a plant: FMI 3.0 model exchange (default), FMI 3.0 "
                       "or FMI 2.0 co-simulation",
        description="The plant: the robot's dynamics with its effects, inputs tau_<joint>,\n"
                    "fault inputs scale_<joint> and bias_<joint>, and (with --contact-link)\n"
                    "a contact force F_x..F_z at that link's centre of mass; tunable\n"
                    "parameters for every effect parameter and a payload (payload_mass,\n"
                    "payload_com_x..z); settable start values q_<joint>, dq_<joint>.  The FMU\n"
                    "is checked with fmpy's validation.",
        epilog="examples:\n  fditk fmu export planar_2r --out planar_2r.fmu\n"
               "  fditk fmu export planar_2r --kind cs2 --contact-link link2 --out cs2.fmu\n"
               "  fditk fmu export soft_trunk --kind cs3 --out soft_trunk_cs3.fmu",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ep.add_argument("model", metavar="MODEL", help="robot name, URDF path or model.toml; or "
                    "a registered FMU plant such as soft_trunk / soft_trunk_lagged (the "
                    "observer-bank plant)")
    ep.add_argument("--out", required=True, metavar="FMU", help="the .fmu file to write "
                    "(its name is the model identifier)")
    ep.add_argument("--kind", choices=sorted(KIND_FMI), default=None, help=KIND_HELP)
    ep.add_argument("--fmi-version", dest="fmi", type=int, choices=[2, 3], default=None,
                    help=argparse.SUPPRESS)     # the old --fmi, through its alias below
    ep.add_argument("--contact-link", metavar="LINK", help="robots: link that takes a "
                    "contact force F_x..F_z at its centre of mass, with a force sensor there "
                    "(F_meas_*)")
    common(ep)
    deprecate(ep, "--fmi", "--fmi-version", hint="use --kind: --fmi 3 is --kind me3 (or cs3), "
              "--fmi 2 is --kind cs2")
    ep._remove_action(ep._option_string_actions.pop("--fmi-version"))
    ep.set_defaults(fmi=None)
    ep.set_defaults(func=cmd_fmu_export)

    sp = sub.add_parser(
        "cosim", help="closed-loop co-simulation of an FMU plant with the online residual",
        description="Steps the FMU (FMI 3.0 model exchange with RK4, or FMI 2.0 / 3.0\n"
                    "co-simulation) under a controller tracking an exciting trajectory, runs\n"
                    "the momentum residual online at every step and applies the faults on\n"
                    "their schedule.  A soft-trunk FMU that fditk exported runs open loop\n"
                    "under exciting valve commands (its I/O log: t, u_*, y_*).",
        epilog='examples:\n  fditk cosim plant.fmu --controller pd --duration 20 '
               '--fault "actuator_loss@joint2:8.0-9.0:0.5" --out log.csv\n'
               '  fditk cosim soft_trunk.fmu --duration 5 --out trunk.csv',
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("fmu", metavar="FMU", help="FMI 3.0 model-exchange, or FMI 2.0 / 3.0 "
                    "co-simulation FMU file")
    sp.add_argument("--robot", metavar="NAME|URDF", help="controller/residual model (default: "
                    "the one stored in an fditk FMU)")
    sp.add_argument("--model", metavar="TOML", help="controller/residual model file (robot + "
                    "effects), instead of --robot")
    sp.add_argument("--controller", choices=["pd", "computed_torque"], default="pd",
                    help="pd: PD with inverse-dynamics feed-forward of the reference "
                    "(default); computed_torque: inverse dynamics of the PD-corrected "
                    "acceleration")
    sp.add_argument("--duration", type=float, default=10.0, metavar="S",
                    help="seconds, > 0 (default 10)")
    sp.add_argument("--dt", type=float, default=1e-3, metavar="S",
                    help="sample step in s (default 0.001): at most --duration, below "
                    "2 / --gain (the residual's recursion) and below 0.05 s (the sampled "
                    "PD loop, bandwidth 20 rad/s)")
    sp.add_argument("--gain", type=float, default=50.0, metavar="K",
                    help="residual gain K in 1/s, > 0 (default 50)")
    sp.add_argument("--substeps", type=int, default=2, metavar="N",
                    help="RK4 steps per sample of a model-exchange FMU, >= 1 (default 2; "
                    "co-simulation FMUs use their own rk4_step)")
    sp.add_argument("--method", choices=["trapezoid", "euler"], default="trapezoid",
                    help="residual discretization (default trapezoid)")
    sp.add_argument("--fault", action="append", metavar="SPEC",
                    help="KIND@TARGET:T0-T1[:VALUE] with KIND actuator_loss (fraction lost), "
                    "bias (N m), collision (Fx,Fy,Fz in N on the contact link) or "
                    "sensor_bias (N on axis x, y or z); the window within 0..--duration; "
                    "repeatable")
    sp.add_argument("--noise-dq", type=float, default=0.0, metavar="SD",
                    help="white noise on the measured velocities [rad/s], >= 0 (default 0)")
    sp.add_argument("--out", metavar="CSV", help="write the log with the online residuals "
                    "(- : standard output)")
    common(sp)
    sp.set_defaults(func=cmd_cosim)
