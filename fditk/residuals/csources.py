"""C sources of a momentum residual generator for use outside Python (``fditk codegen``)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fditk.errors import OutputExistsError
from fditk.io.files import write_text

__all__ = ["ResidualSources", "write_residual_sources"]


@dataclass
class ResidualSources:
    """What :func:`write_residual_sources` wrote.

    Attributes
    ----------
    robot : str
    joints : list of str
    nv : int
    prefix : str
        C prefix of the generated functions (``<prefix>ingredients``, ``<prefix>step``).
    method : str
        Method ``example.c`` runs (the C API takes it at ``fditk_residual_init``).
    gain : float, 1/s
        Gain ``example.c`` uses.
    files : dict
        Role -> path (``functions, header, driver, driver_header, config, block,
        example``).
    """

    robot: str
    joints: list
    nv: int
    prefix: str
    method: str
    gain: float
    files: dict = field(default_factory=dict)

    @property
    def folder(self) -> Path:
        return Path(self.files["example"]).parent

    def build_command(self, fast: bool = False) -> str:
        """A gcc command line that builds ``example.c`` (portable, or ``fast``: vectorised
        batch with native instructions, glibc's vector math and POSIX threads)."""
        from fditk.codegen.build import FAST_FLAGS, FAST_LIBS

        out = self.folder
        flags = " ".join(("-O3",) + FAST_FLAGS) if fast else "-O2"
        libs = " ".join(FAST_LIBS + ("-lm",)) if fast else "-lm"
        return (f"gcc {flags} -o example {out}/example.c {out}/fditk_residual.c "
                f"{self.files['functions']} -I {out} {libs}")

    def summary(self) -> str:
        """The text the command line prints: the files and how to build the example."""
        lines = [f"C sources for robot {self.robot} ({self.nv} joints) written to "
                 f"{self.folder}/:"]
        lines += [f"  {Path(v).name:28s} {k}" for k, v in self.files.items()]
        lines.append(f"build the example:  {self.build_command()}")
        lines.append(f"  (vectorised batch, threads: {self.build_command(fast=True)})")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready description (``robot, joints, nv, files, prefix, method, gain``)."""
        return {"robot": self.robot, "joints": list(self.joints), "nv": self.nv,
                "files": {k: str(v) for k, v in self.files.items()}, "prefix": self.prefix,
                "method": self.method, "gain": float(self.gain)}


def write_residual_sources(robot, folder, gain: float = 50.0, method: str = "trapezoid", *,
                           force: bool = False) -> ResidualSources:
    """Write the C sources of ``robot``'s momentum residual and a small example into ``folder``.

    The sources hold the CasADi-generated ingredients and recursion step and the driver
    ``fditk_residual.c`` with its online (``fditk_residual_init/step``) and batch API
    (``fditk_residual_run``, blocks of samples vectorised and in threads; see
    ``fditk_residual.h``, which documents every function and return code) and the block
    code ``fditk_block.h``.  ``example.c`` reads lines ``t q dq tau`` from stdin, prints
    ``t r`` per sample (a refused sample, e.g. one with a NaN, is reported on stderr and
    skipped) and, at the end, the mean and largest step time on stderr.

    Parameters
    ----------
    robot : Robot
    folder : path
        Created if needed; must be empty unless ``force``.
    gain : float, 1/s
        Gain ``example.c`` uses.
    method : {"trapezoid", "euler"}
        Method ``example.c`` passes to ``fditk_residual_init``.
    force : bool
        Write into a non-empty folder.

    Returns
    -------
    ResidualSources

    Raises
    ------
    OutputExistsError
        When ``folder`` is not empty and ``force`` is False.
    """
    from fditk.codegen.build import generate_sources
    from fditk.residuals._inputs import as_gain
    from fditk.residuals.momentum import MomentumResidual
    from fditk.residuals.recursion import theta_of, update_function

    theta_of(method)
    as_gain(gain, 1)
    out = Path(folder)
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not force:
        raise OutputExistsError(f"{out} exists and is not empty; pass force=True to write "
                                "into it or choose another folder", parameter="force")
    gen = MomentumResidual(robot, gain, method=method, backend="casadi")
    srcs = generate_sources([gen.ingredients, gen.step_function], gen.prefix, robot.nv, out,
                            update=update_function(1))
    example = write_text(out / "example.c", _EXAMPLE_C.format(
        nv=robot.nv, gain=float(gain), robot=robot.name, method=method,
        code="FDITK_TRAPEZOID" if method == "trapezoid" else "FDITK_EULER"))
    files = dict(srcs)
    files["example"] = example
    return ResidualSources(robot.name, list(robot.joint_names), robot.nv, gen.prefix, method,
                           float(gain), files)


_EXAMPLE_C = """/* fditk example: online momentum residual for robot {robot} ({method}).
 * Reads lines "t q[{nv}] dq[{nv}] tau[{nv}]" from stdin, prints "t r[{nv}]"; at the end
 * prints the step time (mean and max of fditk_residual_step, ns) on stderr. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "fditk_residual.h"

static double now_ns(void) {{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}}

int main(void) {{
  double K[FDITK_NV], q[FDITK_NV], dq[FDITK_NV], tau[FDITK_NV], r[FDITK_NV], t;
  double t0, dt_ns, total_ns = 0.0, max_ns = 0.0;
  long steps = 0;
  fditk_residual_state st;
  int i, ok, code;
  for (i = 0; i < FDITK_NV; ++i) K[i] = {gain!r};
  /* the method: FDITK_TRAPEZOID (default of fditk) or FDITK_EULER */
  if (fditk_residual_init(&st, K, {code})) return 1;
  for (;;) {{
    ok = scanf("%lf", &t) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &q[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &dq[i]) == 1;
    for (i = 0; ok && i < FDITK_NV; ++i) ok = scanf("%lf", &tau[i]) == 1;
    if (!ok) break;
    t0 = now_ns();
    code = fditk_residual_step(&st, t, q, dq, tau, r);   /* the 1 kHz loop's call */
    dt_ns = now_ns() - t0;
    if (code) {{          /* refused (fditk_residual.h): the state is unchanged, go on */
      fprintf(stderr, "t=%g: sample refused (code %d)\\n", t, code);
      continue;
    }}
    total_ns += dt_ns;
    if (dt_ns > max_ns) max_ns = dt_ns;
    ++steps;
    printf("%.17g", t);
    for (i = 0; i < FDITK_NV; ++i) printf(" %.17g", r[i]);
    printf("\\n");
  }}
  if (steps)
    fprintf(stderr, "step time: %.0f ns mean, %.0f ns max over %ld steps\\n",
            total_ns / steps, max_ns, steps);
  fditk_residual_free(&st);
  return 0;
}}
"""
