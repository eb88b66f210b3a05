"""The ``fditk`` command line: parses, calls the library, prints and writes the result."""
from __future__ import annotations

import argparse
import sys

from fditk.cli import bank, codegen, detect, diagnose, fmu, residual
from fditk.cli.common import UserError

EPILOG = """examples:
  fditk robots
  fditk residual log.csv --robot panda --gain 50 --out r.csv --json summary.json
  fditk residual log.csv --robot my_arm.urdf --out r.csv --report report/
  fditk diagnose log.csv --robot panda --report report/ --json diagnosis.json
  fditk diagnose log.csv --model report/model.toml
  fditk codegen --robot ur5 --out ur5_residual/
"""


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


    for module in (residual, diagnose, detect, fmu, bank, codegen):
        module.register(sub, common, model_args)
    return p


def main(argv=None):
    from fditk.bank.core import BankError
    from fditk.fmu.export import FMUError
    from fditk.io import LogFormatError
    from fditk.model.effects import EffectError
    from fditk.model.modelfile import ModelFileError
    from fditk.model.robots import RobotModelError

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

