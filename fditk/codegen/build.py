"""Code generation: CasADi functions -> C -> shared library, cached on disk.

The C sources are generated from the SX graphs, hashed together with the
compiler and its flags, and compiled once into the user cache folder
(``$FDITK_CACHE_DIR``, else ``$XDG_CACHE_HOME/fditk``, else ``~/.cache/fditk``);
a changed model gives a different source and hence a rebuild.  Each library has a
sidecar ``<name>.so.sha256`` (its sha256 and size); a cached library that does not
match it (truncated, overwritten, or without a sidecar) is rebuilt with a warning-level
log note instead of being loaded, which would crash the process.  Without a
working compiler everything falls back to the CasADi virtual machine with one
warning and the same numbers.
"""
from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import casadi as ca

from fditk.errors import CodegenError
from fditk.io.files import atomic_write, write_text

__all__ = ["CodegenError", "cache_dir", "compiler", "generate_sources", "build_library",
           "compiled", "build_driver"]

#: Compiler flags for the shared libraries.
CFLAGS = ("-O3", "-shared", "-fPIC")

log = logging.getLogger("fditk")

def cache_dir() -> Path:
    """The folder holding compiled generators (created on demand, never in the source tree)."""
    env = os.environ.get("FDITK_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fditk"


def compiler() -> str | None:
    """The C compiler: ``$FDITK_CC``, else ``$CC``, else ``gcc``/``cc`` on PATH (None if none)."""
    cc = os.environ.get("FDITK_CC") or os.environ.get("CC")
    if cc:
        return shutil.which(cc) or (cc if os.path.isfile(cc) else None)
    return shutil.which("gcc") or shutil.which("cc")


def _driver_source(name: str) -> str:
    return resources.files("fditk.codegen").joinpath("csrc", name).read_text()


def _require_compiler() -> str:
    cc = compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set FDITK_CC or CC, or install gcc)")
    return cc


def _write_generated(functions, filename, outdir, options=None) -> Path:
    """CasADi C code of ``functions`` into ``outdir/filename`` (and its header if asked)."""
    cg = ca.CodeGenerator(filename, options or {})
    for f in functions:
        cg.add(f)
    try:
        # the prefix is a folder (ending in a separator): no change of working directory
        return Path(cg.generate(os.path.join(str(outdir), "")))
    except RuntimeError as exc:
        raise CodegenError(f"CasADi could not write {filename} into {outdir}: {exc}") from exc


def _sidecar(target: Path) -> Path:
    """The checksum file next to a cached library: ``<name>.so.sha256``."""
    return target.with_name(target.name + ".sha256")


def _digest(data: bytes) -> str:
    return f"{hashlib.sha256(data).hexdigest()} {len(data)}\n"


def _intact(target: Path) -> bool:
    """True when ``target`` matches its sidecar (size and sha256); False if either is off.

    A library truncated or overwritten in the cache would crash the process that loads
    it (SIGBUS) instead of raising, so nothing is loaded without this check.
    """
    try:
        expected = _sidecar(target).read_text().split()
        if len(expected) != 2 or int(expected[1]) != target.stat().st_size:
            return False
        return hashlib.sha256(target.read_bytes()).hexdigest() == expected[0]
    except (OSError, ValueError):
        return False


def _cached_build(cc, stem, sources, *, hashed=None, include=None, what="the generated C",
                  timeout=900, verbose=False) -> Path:
    """Compile ``sources`` into ``cache_dir()/<stem><hash>.so`` unless it is there intact.

    The hash covers the files in ``hashed`` (default ``sources``) and the compiler with
    its flags; the library is published atomically, so concurrent builders never see a
    half-written one, and its size and sha256 go into a sidecar ``<name>.so.sha256``
    (written atomically after it).  A cached library is used only when it matches its
    sidecar; a damaged one (or one without a sidecar) is rebuilt with a warning-level
    log note, so a truncated cache file never crashes the process.
    """
    h = hashlib.sha256()
    for p in hashed or sources:
        h.update(Path(p).read_bytes())
    h.update(" ".join((cc,) + CFLAGS).encode())
    target = cache_dir() / f"{stem}{h.hexdigest()[:20]}.so"
    if target.is_file():
        if _intact(target):
            return target
        log.warning("cached library %s was damaged; rebuilt", target)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fditk-cc-") as tmp:
        tmp_so = Path(tmp) / "lib.so"
        cmd = [cc, *CFLAGS, "-o", str(tmp_so), *map(str, sources)]
        if include:
            cmd += ["-I", str(include)]
        cmd.append("-lm")
        log.log(logging.INFO if verbose else logging.DEBUG, "compiling: %s", " ".join(cmd))
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CodegenError(f"compiler {cc} could not run: {exc}") from exc
        if proc.returncode != 0:
            raise CodegenError(f"compiling {what} failed ({cc}):\n{proc.stderr[-2000:]}")
        data = tmp_so.read_bytes()
        atomic_write(target, data)
        atomic_write(_sidecar(target), _digest(data).encode())
    return target


def generate_sources(functions, prefix: str, nv: int, outdir) -> dict:
    """Write the C sources of ``functions`` plus the residual driver into ``outdir``.

    Parameters
    ----------
    functions : sequence of casadi.Function
        Must contain ``<prefix>ingredients`` ``(q, dq, tau) -> (p, a, h)`` and the
        recursion step ``<prefix>step`` (:func:`fditk.residuals.recursion.step_function`).
    prefix : str
        C identifier prefix, e.g. ``"fditk_panda_"``.
    nv : int
        Number of joints.
    outdir : path

    Returns
    -------
    dict
        ``{"functions": path.c, "header": path.h, "driver": ..., "config": ...}``.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    base = prefix.rstrip("_")
    _write_generated(functions, f"{base}.c", outdir, {"with_header": True})
    config = (f"/* generated by fditk */\n#ifndef FDITK_CONFIG_H\n#define FDITK_CONFIG_H\n"
              f'#include "{base}.h"\n#define FDITK_NV {nv}\n'
              f"#define FDITK_INGREDIENTS {prefix}ingredients\n"
              f"#define FDITK_STEP {prefix}step\n#endif\n")
    write_text(outdir / "fditk_config.h", config)
    for name in ("fditk_residual.c", "fditk_residual.h"):
        write_text(outdir / name, _driver_source(name))
    return {"functions": outdir / f"{base}.c", "header": outdir / f"{base}.h",
            "driver": outdir / "fditk_residual.c", "driver_header": outdir / "fditk_residual.h",
            "config": outdir / "fditk_config.h"}


def build_library(functions, prefix: str, nv: int, *, verbose=False) -> Path:
    """Generate, compile and cache a shared library; return its path.

    Raises
    ------
    CodegenError
        When no compiler is found or the build fails (callers fall back to the
        CasADi virtual machine).
    """
    cc = _require_compiler()
    with tempfile.TemporaryDirectory(prefix="fditk-cg-") as tmp:
        srcs = generate_sources(functions, prefix, nv, tmp)
        return _cached_build(cc, prefix, [srcs["functions"], srcs["driver"]],
                             hashed=[srcs[k] for k in ("functions", "header", "config",
                                                       "driver", "driver_header")],
                             include=tmp, verbose=verbose)


_EXTERNAL_WARNED = set()


def compiled(functions, prefix: str, *, warn=True, strict=False):
    """``functions`` compiled to C and loaded with ``casadi.external`` (same names).

    Returns a list of Functions in the same order; without a working compiler the
    CasADi functions themselves (the virtual machine: same numbers, slower), with one
    warning per prefix; with ``strict=True`` the :class:`CodegenError` instead.
    """
    import warnings

    functions = list(functions)
    try:
        cc = _require_compiler()
        with tempfile.TemporaryDirectory(prefix="fditk-cg-") as tmp:
            base = prefix.rstrip("_") or "fditk_fn"
            _write_generated(functions, f"{base}.c", tmp)
            target = _cached_build(cc, prefix, [Path(tmp) / f"{base}.c"])
        return [ca.external(f.name(), str(target)) for f in functions]
    except CodegenError as exc:
        if strict:
            raise
        if warn and prefix not in _EXTERNAL_WARNED:
            _EXTERNAL_WARNED.add(prefix)
            warnings.warn(f"{exc}; using the CasADi virtual machine (same numbers, slower)",
                          RuntimeWarning, stacklevel=2)
        return functions


def build_driver(name: str) -> Path:
    """Compile a hand-written kernel shipped in ``fditk/csrc`` (e.g. ``"fditk_rbf.c"``).

    Cached like the generated code; raises :class:`CodegenError` without a compiler.
    """
    cc = _require_compiler()
    with tempfile.TemporaryDirectory(prefix="fditk-cg-") as tmp:
        c = Path(tmp) / name
        write_text(c, _driver_source(name))
        return _cached_build(cc, f"{Path(name).stem}_", [c], what=name, timeout=300)
