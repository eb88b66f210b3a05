"""Code generation: disk cache, rebuild on model change, fallback, user-facing C sources."""
import os
import re
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pytest

import fditk
import fditk.residuals.momentum as residuals
from fditk.codegen.build import cache_dir

from conftest import pin_reference_residual, random_log


def test_cache_reused_and_rebuilt_on_change(tmp_path, monkeypatch):
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "c"))
    robot = fditk.load_robot("planar_2r")
    g1 = fditk.MomentumResidual(robot, 10.0, backend="c")
    assert g1.library.parent == tmp_path / "c"
    stamp = g1.library.stat().st_mtime_ns
    g2 = fditk.MomentumResidual(robot, 77.0, backend="c")       # gain is a runtime input
    assert g2.library == g1.library and g2.library.stat().st_mtime_ns == stamp
    robot.set_armature("joint1", 0.2)
    g3 = fditk.MomentumResidual(robot, 10.0, backend="c")
    assert g3.library != g1.library
    assert len(list((tmp_path / "c").glob("*.so"))) == 2
    # the rebuilt library has the new model
    t, q, dq, tau = random_log(robot, 100)
    np.testing.assert_allclose(g3.run(t, q, dq, tau),
                               pin_reference_residual(robot, t, q, dq, tau, 10.0), atol=1e-9)
    assert not any(p.suffix == ".so" for p in
                   __import__("pathlib").Path(fditk.__file__).parent.rglob("*"))
    assert cache_dir() == tmp_path / "c"


def test_no_compiler_falls_back_with_one_warning(monkeypatch, tmp_path):
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("FDITK_CC", "/nonexistent/cc")
    monkeypatch.setattr(residuals, "_warned_fallback", False)
    robot = fditk.load_robot("ur5")
    with pytest.warns(RuntimeWarning, match="CasADi virtual machine"):
        g = fditk.MomentumResidual(robot)
    assert g.backend == "casadi"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g2 = fditk.MomentumResidual(robot)     # only one warning per session
    with pytest.raises(fditk.CodegenError, match="no C compiler"):
        fditk.MomentumResidual(robot, backend="c")
    t, q, dq, tau = random_log(robot, 100)
    np.testing.assert_allclose(g2.run(t, q, dq, tau),
                               pin_reference_residual(robot, t, q, dq, tau, 50.0), atol=1e-9)


def test_broken_compiler_falls_back(monkeypatch, tmp_path):
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\necho 'fake compiler failure' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "empty"))
    monkeypatch.setenv("FDITK_CC", str(fake))
    with pytest.raises(fditk.CodegenError, match="fake compiler failure"):
        fditk.MomentumResidual(fditk.load_robot("planar_2r"), backend="c")


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("method", ["trapezoid", "euler"])
def test_codegen_cli_sources_build_and_match(tmp_path, method):
    """The generated C online API (example.c) equals the Pinocchio reference for its method."""
    out = tmp_path / "src"
    js = tmp_path / "cg.json"
    cmd = [sys.executable, "-m", "fditk.cli", "codegen", "--robot", "ur5", "--out", str(out),
           "--gain", "40", "--json", str(js)]
    if method == "euler":
        cmd += ["--method", "euler"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    import json
    info = json.loads(js.read_text())
    assert info["nv"] == 6 and os.path.isfile(info["files"]["example"])
    assert info["method"] == method and info["gain"] == 40.0
    code = {"trapezoid": "FDITK_TRAPEZOID", "euler": "FDITK_EULER"}[method]
    assert f"fditk_residual_init(&st, K, {code})" in (out / "example.c").read_text()
    exe = tmp_path / "example"
    build = subprocess.run(["gcc", "-O2", "-o", str(exe), str(out / "example.c"),
                            str(out / "fditk_residual.c"), info["files"]["functions"],
                            "-I", str(out), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    robot = fditk.load_robot("ur5")
    t, q, dq, tau = random_log(robot, 120, seed=4)
    lines = "\n".join(" ".join(f"{v:.17g}" for v in np.concatenate([[t[k]], q[k], dq[k], tau[k]]))
                      for k in range(len(t)))
    # a sample with a NaN between samples 60 and 61: refused, reported, skipped
    bad = " ".join(["%.17g" % (0.5 * (t[60] + t[61]))] + ["nan"] * (3 * robot.nv))
    rows = lines.split("\n")
    lines = "\n".join(rows[:61] + [bad] + rows[61:])
    run = subprocess.run([str(exe)], input=lines, capture_output=True, text=True)
    assert run.returncode == 0
    assert "sample refused (code -3)" in run.stderr
    assert re.search(r"step time: \d+ ns mean, \d+ ns max over 120 steps", run.stderr)
    r_c = np.loadtxt(run.stdout.splitlines())[:, 1:]
    np.testing.assert_allclose(r_c, pin_reference_residual(robot, t, q, dq, tau, 40.0, method),
                               atol=1e-9)
    # refuses to write into a non-empty folder without --force
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 2 and "--force" in proc.stderr
    proc = subprocess.run(cmd + ["--force"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_library_writes_sources_without_chdir_or_print(tmp_path, monkeypatch, capsys, caplog):
    """Code generation never changes the working directory and never prints; it logs."""
    import logging

    from fditk.errors import OutputExistsError
    from fditk.residuals import write_residual_sources

    def no_chdir(*a):
        raise AssertionError("os.chdir called")

    monkeypatch.setattr(os, "chdir", no_chdir)
    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "cache"))
    robot = fditk.load_robot("planar_2r")
    res = write_residual_sources(robot, tmp_path / "src", 25.0, "euler")
    assert {"functions", "header", "driver", "driver_header", "config", "example"} <= set(res.files)
    assert all(os.path.isfile(p) for p in res.files.values())
    assert "FDITK_STEP fditk_planar_2r_step" in (tmp_path / "src" / "fditk_config.h").read_text()
    assert "example.c" in res.summary() and res.to_dict()["method"] == "euler"
    with pytest.raises(OutputExistsError, match="force=True"):
        write_residual_sources(robot, tmp_path / "src")
    with caplog.at_level(logging.DEBUG, logger="fditk"):
        g = fditk.MomentumResidual(robot, backend="c")
    assert g.backend == "c" and any("compiling" in r.getMessage() for r in caplog.records)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


_RUN_FROM_CACHE = """
import logging, sys
import numpy as np
import fditk
logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format="%(levelname)s %(message)s")
d = np.load(sys.argv[1])
gen = fditk.MomentumResidual(fditk.load_robot("planar_2r"), 20.0, backend="c")
np.save(sys.argv[2], gen.run(d["t"], d["q"], d["dq"], d["tau"]))
print(gen.library)
"""


def test_truncated_cached_library_is_rebuilt_not_a_crash(tmp_path):
    """A .so cut to a third in the cache: the next run (a subprocess, so that a crash
    cannot take pytest down) rebuilds it with a warning and gives the same numbers."""
    env = dict(os.environ, FDITK_CACHE_DIR=str(tmp_path / "cache"))
    robot = fditk.load_robot("planar_2r")
    t, q, dq, tau = random_log(robot, 200, seed=3)
    np.savez(tmp_path / "log.npz", t=t, q=q, dq=dq, tau=tau)
    script = tmp_path / "run.py"
    script.write_text(_RUN_FROM_CACHE)

    def run(name):
        proc = subprocess.run([sys.executable, str(script), str(tmp_path / "log.npz"),
                               str(tmp_path / name)], capture_output=True, text=True, env=env)
        assert proc.returncode == 0, (proc.returncode, proc.stderr)
        return proc, np.load(tmp_path / name)

    first, r1 = run("r1.npy")
    assert "damaged" not in first.stderr
    np.testing.assert_allclose(r1, pin_reference_residual(robot, t, q, dq, tau, 20.0), atol=1e-9)
    so = __import__("pathlib").Path(first.stdout.strip())
    assert so.parent == tmp_path / "cache" and so.with_name(so.name + ".sha256").is_file()
    data = so.read_bytes()
    so.write_bytes(data[:len(data) // 3])          # in place: same inode, a third of it
    second, r2 = run("r2.npy")
    assert f"WARNING cached library {so} was damaged; rebuilt" in second.stderr
    np.testing.assert_array_equal(r2, r1)
    assert so.stat().st_size == len(data)
    third, r3 = run("r3.npy")                       # repaired: no note any more
    assert "damaged" not in third.stderr
    np.testing.assert_array_equal(r3, r1)


def test_cached_library_checked_against_its_sidecar(tmp_path, monkeypatch, caplog):
    """Same size but other bytes, or no sidecar: rebuilt (and noted); intact: reused."""
    import logging

    from fditk.codegen.build import build_library
    from fditk.residuals.recursion import update_function

    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "c"))
    gen = fditk.MomentumResidual(fditk.load_robot("planar_2r"), backend="casadi")
    fns = [gen.ingredients, gen.step_function]
    so = build_library(fns, gen.prefix, 2, update=update_function(1))
    side = so.with_name(so.name + ".sha256")
    good = so.read_bytes()
    digest, size = side.read_text().split()
    assert int(size) == len(good) and len(digest) == 64
    stamp = so.stat().st_mtime_ns
    with caplog.at_level(logging.WARNING, logger="fditk"):
        assert build_library(fns, gen.prefix, 2, update=update_function(1)) == so
    assert so.stat().st_mtime_ns == stamp and not caplog.records
    for damage in ("flip", "no sidecar", "bad sidecar"):
        if damage == "flip":
            so.write_bytes(good[:-1] + bytes([good[-1] ^ 0xFF]))
        elif damage == "no sidecar":
            side.unlink()
        else:
            side.write_text("not a checksum")
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="fditk"):
            assert build_library(fns, gen.prefix, 2, update=update_function(1)) == so
        assert [r.levelname for r in caplog.records] == ["WARNING"], damage
        assert "was damaged; rebuilt" in caplog.records[0].getMessage()
        assert side.read_text().split()[1] == str(so.stat().st_size)
    # and the rebuilt library runs
    g = fditk.MomentumResidual(fditk.load_robot("planar_2r"), backend="c")
    assert g.library == so


_RUN_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include "fditk_residual.h"
/* reads n, then n rows "t q dq tau"; prints the batch (2 threads) and the step loop */
int main(void) {
  long n, k, where = -1;
  int i, code;
  double K[FDITK_NV], *t, *q, *dq, *tau, *r1, *r2;
  if (scanf("%ld", &n) != 1) return 1;
  t = malloc(8 * n); q = malloc(8 * n * FDITK_NV); dq = malloc(8 * n * FDITK_NV);
  tau = malloc(8 * n * FDITK_NV); r1 = malloc(8 * n * FDITK_NV); r2 = malloc(8 * n * FDITK_NV);
  for (k = 0; k < n; ++k) {
    if (scanf("%lf", &t[k]) != 1) return 1;
    for (i = 0; i < FDITK_NV; ++i) if (scanf("%lf", &q[k * FDITK_NV + i]) != 1) return 1;
    for (i = 0; i < FDITK_NV; ++i) if (scanf("%lf", &dq[k * FDITK_NV + i]) != 1) return 1;
    for (i = 0; i < FDITK_NV; ++i) if (scanf("%lf", &tau[k * FDITK_NV + i]) != 1) return 1;
  }
  for (i = 0; i < FDITK_NV; ++i) K[i] = 40.0;
  code = fditk_residual_run(t, q, dq, tau, n, K, FDITK_TRAPEZOID, NULL, r1, 2, &where);
  if (code) return 10;
  code = fditk_residual_batch(t, q, dq, tau, n, K, FDITK_TRAPEZOID, NULL, r2);
  if (code) return 11;
  for (k = 0; k < n * FDITK_NV; ++k) printf("%.17g %.17g\n", r1[k], r2[k]);
  q[1500 * FDITK_NV + 2] = 0.0 / 0.0;
  code = fditk_residual_run(t, q, dq, tau, n, K, FDITK_TRAPEZOID, NULL, r1, 2, &where);
  fprintf(stderr, "refused: code %d at sample %ld\n", code, where);
  return 0;
}
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_codegen_sources_vectorised_threaded_batch_from_c(tmp_path):
    """The written sources built with the fast flags `fditk codegen` prints: the threaded
    block batch called from C equals the step loop and Pinocchio, and names a NaN."""
    from fditk.codegen.build import FAST_FLAGS, FAST_LIBS
    from fditk.residuals import write_residual_sources

    robot = fditk.load_robot("ur5")
    src = write_residual_sources(robot, tmp_path / "src", 40.0)
    assert "-march=native" in src.build_command(fast=True)
    (tmp_path / "run.c").write_text(_RUN_C)
    exe = tmp_path / "run"
    build = subprocess.run(["gcc", "-O3", *FAST_FLAGS, "-o", str(exe), str(tmp_path / "run.c"),
                            str(src.files["driver"]), str(src.files["functions"]),
                            "-I", str(src.folder), *FAST_LIBS, "-lm"],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    n = 2 * 16 * 64 + 9
    t, q, dq, tau = random_log(robot, n, seed=6)
    text = f"{n}\n" + "\n".join(" ".join(f"{v:.17g}" for v in np.concatenate(
        [[t[k]], q[k], dq[k], tau[k]])) for k in range(n))
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    out = np.loadtxt(run.stdout.splitlines()).reshape(n, robot.nv, 2)
    scale = np.abs(out[..., 1]).max()
    assert scale > 0.1 and np.abs(out[..., 0] - out[..., 1]).max() <= 1e-12 * scale
    np.testing.assert_allclose(out[:300, :, 0], pin_reference_residual(
        robot, t[:300], q[:300], dq[:300], tau[:300], 40.0), atol=1e-9)
    assert "refused: code -3 at sample 1500" in run.stderr


# ------------------------------------------------------------ who may put code in the cache
_PLANTED = r"""
#include <stdio.h>
__attribute__((constructor)) static void planted(void) {
    FILE *f = fopen("%s", "w"); if (f) { fputs("ran", f); fclose(f); }
}
double h30_f(double x) { return x; }
"""

_LOAD = """
import logging
import casadi as ca
logging.basicConfig(level=logging.WARNING)
from fditk.codegen.build import compiled
x = ca.SX.sym("x")
f, = compiled([ca.Function("h30_f", [x], [2 * x])], "fditk_trust_", strict=True)
print(float(f(3.0)))
"""


def _plant(tmp_path, where, mode=None, owner=None):
    """A library with a constructor writing a marker, with a matching sidecar, under the
    name fditk would load for ``_LOAD``; returns the marker's path."""
    import hashlib
    import shutil

    mine = tmp_path / "mine"
    env = dict(os.environ, FDITK_CACHE_DIR=str(mine))
    subprocess.run([sys.executable, "-c", _LOAD], env=env, check=True, capture_output=True)
    (name,) = [p.name for p in mine.glob("fditk_trust_*.so")]
    marker = tmp_path / "planted_code_ran"
    c = tmp_path / "planted.c"
    c.write_text(_PLANTED % marker)
    where.mkdir(exist_ok=True)
    so = where / name
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(so), str(c)], check=True)
    data = so.read_bytes()
    side = so.with_name(so.name + ".sha256")
    side.write_text(f"{hashlib.sha256(data).hexdigest()} {len(data)}\n")
    for f in (so, side):
        if mode is not None:
            os.chmod(f, mode)
        if owner is not None:
            shutil.chown(f, owner)
    return marker


def _load_from(cache):
    return subprocess.run([sys.executable, "-c", _LOAD], capture_output=True, text=True,
                          env=dict(os.environ, FDITK_CACHE_DIR=str(cache)))


def test_a_world_writable_cache_folder_is_not_trusted(tmp_path):
    """A library planted (with a matching sidecar) in a folder others can write is never
    loaded: fditk warns and builds in a private folder of its own (before: the planted
    constructor ran as the calling user)."""
    shared = tmp_path / "shared"
    shared.mkdir()
    marker = _plant(tmp_path, shared)
    os.chmod(shared, 0o777)
    p = _load_from(shared)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[-1] == "6.0"
    assert not marker.exists(), "the planted library was loaded"
    assert "writable by others (mode 0777)" in p.stderr and "private folder" in p.stderr


@pytest.mark.parametrize("mode, owner, why", [(0o666, None, "writable by others"),
                                              (0o644, "nobody", "owned by user")])
def test_a_cached_file_others_own_or_can_write_is_rebuilt(tmp_path, mode, owner, why):
    if owner is not None and os.getuid() != 0:
        pytest.skip("needs root to give a file to another user")   # pragma: no cover
    cache = tmp_path / "cache"
    marker = _plant(tmp_path, cache, mode=mode, owner=owner)
    os.chmod(cache, 0o700)
    p = _load_from(cache)
    assert p.returncode == 0 and p.stdout.split()[-1] == "6.0", p.stderr
    assert not marker.exists(), "the planted library was loaded"
    assert why in p.stderr and "rebuilt" in p.stderr
    so = next(cache.glob("fditk_trust_*.so"))
    assert so.stat().st_uid == os.getuid() and so.stat().st_mode & 0o077 == 0


def test_a_new_cache_folder_is_private(tmp_path, monkeypatch):
    from fditk.io.ccache import trusted_cache_dir

    monkeypatch.setenv("FDITK_CACHE_DIR", str(tmp_path / "new" / "cache"))
    assert trusted_cache_dir() == tmp_path / "new" / "cache"
    assert (tmp_path / "new" / "cache").stat().st_mode & 0o777 == 0o700
