"""``fditk codegen``: C sources of a residual generator."""
from __future__ import annotations

import argparse

from fditk.cli.common import UserError
from fditk.errors import OutputExistsError
from fditk.io.files import write_json


def cmd_codegen(args):
    from fditk.model.robots import load_robot
    from fditk.residuals.csources import write_residual_sources

    if bool(args.robot) == bool(args.model):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.model:
        from fditk.model.modelfile import load_model
        robot = load_model(args.model)
    else:
        robot = load_robot(args.robot)
    try:
        res = write_residual_sources(robot, args.out, args.gain, args.method, force=args.force)
    except OutputExistsError:
        raise UserError(f"{args.out} exists and is not empty; pass --force to write into it or "
                        "choose another folder") from None
    print(res.summary())
    if args.json:
        write_json(args.json, res.to_dict())


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
    sp = sub.add_parser(
        "codegen", help="write C sources of a robot's residual generator",
        description="Write the CasADi-generated C code of the momentum residual, a driver "
                    "with an online and a batch API (fditk_residual.h) and a tiny example.",
        epilog="examples:\n  fditk codegen --robot ur5 --out ur5_residual/\n"
               "  fditk codegen --model rep/model.toml --out arm_residual/ --method euler "
               "--force",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("--robot", metavar="NAME|URDF", help="robot short name (fditk robots) "
                    "or URDF path")
    sp.add_argument("--model", metavar="TOML", help="model file (robot + effects)")
    sp.add_argument("--out", required=True, metavar="DIR", help="folder to write the C "
                    "sources into")
    sp.add_argument("--gain", type=float, default=50.0, metavar="K",
                    help="residual gain K in 1/s that example.c uses (default 50)")
    sp.add_argument("--method", choices=["trapezoid", "euler"], default="trapezoid",
                    help="residual discretization example.c runs (default trapezoid)")
    common(sp)
    sp.set_defaults(func=cmd_codegen)
