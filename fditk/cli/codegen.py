"""``fditk codegen``: C sources of a residual generator."""
from __future__ import annotations

from pathlib import Path

from fditk.cli.common import (
    UserError,
    _write_json,
)


def cmd_codegen(args):
    from fditk.codegen.build import generate_sources
    from fditk.model.robots import load_robot
    from fditk.residuals.momentum import MomentumResidual

    if bool(args.robot) == bool(args.model):
        raise UserError("give exactly one of --robot NAME|URDF and --model model.toml")
    if args.model:
        from fditk.model.modelfile import load_model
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


def register(sub, common, model_args):
    """Add this module's commands to the ``fditk`` parser."""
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
