"""``fditk excite``: the motion that tells apart the effects a diagnosis could not."""
from __future__ import annotations

import argparse
import os
import sys

from fditk.cli.common import UserError, write_result_json


def cmd_excite(args):
    import json

    from tqdm import tqdm

    from fditk.design import design_excitation, effects_from_diagnosis
    from fditk.design.report import write_report
    from fditk.model.modelfile import load_model
    from fditk.model.robots import load_robot

    if bool(args.robot) == bool(args.model):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if (args.effects is None) == (args.diagnosis is None):
        raise UserError("give exactly one of --effects LIST (e.g. coulomb_friction@JOINT,"
                        "actuator_gain@JOINT,payload) and --from diagnosis.json (what "
                        "`fditk diagnose --json` wrote)")
    from fditk.design.excite import check_options

    check_options(args.duration, args.harmonics, args.base_frequency, args.margin,
                  args.samples, args.rate)               # before loading anything
    robot = load_robot(args.robot) if args.robot else load_model(args.model)
    confounded = []
    if args.diagnosis is not None:
        from fditk.design.excite import ExcitationError

        try:
            if os.path.getsize(args.diagnosis) > 64 << 20:
                raise UserError(f"--from {args.diagnosis}: larger than 64 MiB, not the JSON "
                                "of `fditk diagnose --json`")
            with open(args.diagnosis, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
            raise UserError(f"--from {args.diagnosis}: cannot read it as the JSON of "
                            f"`fditk diagnose --json` ({exc})") from None
        try:
            effects, confounded = effects_from_diagnosis(data, robot)
        except ExcitationError as exc:
            raise ExcitationError(f"--from {args.diagnosis}: {exc}",
                                  parameter=exc.parameters) from None
    else:
        effects = args.effects
    with tqdm(total=args.max_iter, desc="excite (ipopt)", disable=None, leave=False) as bar:
        def progress(k, total, text):
            bar.set_postfix_str(text)
            bar.update(1)
        result = design_excitation(robot, effects, duration=args.duration,
                                   harmonics=args.harmonics,
                                   base_frequency=args.base_frequency, margin=args.margin,
                                   confounded=confounded, samples=args.samples,
                                   rate=args.rate, max_iter=args.max_iter, progress=progress)
    print(result.summary())
    written = {}                                    # the files, added to the JSON
    if args.out:
        result.save(args.out)
        written["trajectory_csv"] = str(args.out)
        print(f"trajectory written to {args.out} (t, q_*, dq_*, ddq_*)")
    if args.report:
        os.environ.setdefault("MPLBACKEND", "Agg")
        cmd = "fditk excite " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["excite"] else None
        path = write_report(result, args.report, command=cmd)
        written["report"] = str(path)
        print(f"report written to {path}")
    write_result_json(args.json, {**result.to_dict(), **written})


def _harmonics(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"harmonics must be at least 1, got {v}")
    return v


def _positive(what):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (v > 0 and v < float("inf")):
            raise argparse.ArgumentTypeError(f"{what} must be positive and finite, got {text}")
        return v
    return parse


def register(sub, common, model_args):
    """Add ``excite`` to the ``fditk`` parser."""
    sp = sub.add_parser(
        "excite", help="design the motion that tells apart effects a diagnosis could not",
        description="Optimise a periodic Fourier-series trajectory of every joint (Swevers et "
                    "al. 1997; Gaz et al. 2019) with CasADi/Ipopt so that the momentum-residual "
                    "regressors of the given effects are as far from collinear as the URDF's "
                    "position, velocity and effort limits allow (log-determinant of their "
                    "information matrix; pairs a diagnosis could not tell apart weighted "
                    "most). The motion starts and ends at rest. Writes the trajectory (t, q_*, "
                    "dq_*, ddq_*), the criterion against a plain multi-sine of the same limits, "
                    "and plots. Run it on the robot, then diagnose the new log.",
        epilog="examples:\n"
               "  fditk excite --robot panda --effects coulomb_friction@panda_joint4,"
               "actuator_gain@panda_joint4 --duration 20 --out traj.csv\n"
               "  fditk excite --robot ur5 --from diagnosis.json --duration 20 --out traj.csv "
               "--report excite/ --json excite.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("--robot", metavar="NAME|URDF", help="robot short name or URDF path")
    sp.add_argument("--model", metavar="TOML", help="model file (robot + effects)")
    sp.add_argument("--effects", metavar="LIST", help="comma-separated effects in the "
                    "diagnosis's words: coulomb_friction@JOINT,actuator_gain@JOINT,payload")
    sp.add_argument("--from", dest="diagnosis", metavar="JSON", help="a diagnosis JSON "
                    "(fditk diagnose --json): its effects and the pairs it could not tell apart")
    sp.add_argument("--duration", type=_positive("duration"), required=True, metavar="S",
                    help="length of the motion [s]")
    sp.add_argument("--harmonics", type=_harmonics, default=5,
                    help="harmonics of each joint's Fourier series (default 5)")
    sp.add_argument("--base-frequency", type=_positive("base frequency"), default=0.1,
                    help="fundamental frequency [Hz] (default 0.1)")
    sp.add_argument("--margin", type=float, default=0.1, metavar="F",
                    help="share of every limit kept "
                    "free, in [0, 0.5) (default 0.1)")
    sp.add_argument("--rate", type=_positive("rate"), default=1000.0,
                    help="sampling of traj.csv [Hz] (default 1000)")
    sp.add_argument("--samples", type=int, default=None, help="collocation samples of the "
                    "optimisation (default 12 per period of the highest harmonic, 80..240)")
    sp.add_argument("--max-iter", type=_harmonics, default=150, metavar="N",
                    help="Ipopt iterations at most (default 150)")
    sp.add_argument("--out", metavar="CSV", help="write the trajectory here (- : standard "
                    "output)")
    sp.add_argument("--report", metavar="DIR", help="write PNGs and index.html here")
    common(sp)
    sp.set_defaults(func=cmd_excite)
