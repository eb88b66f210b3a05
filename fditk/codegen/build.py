"""Code generation: CasADi functions -> C -> shared library, cached on disk.

The C sources are generated from the SX graphs, hashed together with the
compiler and its flags, and compiled once into the user cache folder
(``$FDITK_CACHE_DIR``, else ``$XDG_CACHE_HOME/fditk``, else ``~/.cache/fditk``, made
with mode 0700); a changed model gives a different source and hence a rebuild.  Code is
loaded only from a cache folder, and only files, that belong to the current user and that
nobody else can write; else the build goes to a private folder of the process.  Each library has a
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
import stat
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import casadi as ca

from fditk.errors import CodegenError
from fditk.io.files import atomic_write, write_text

__all__ = ["CodegenError", "cache_dir", "compiler", "generate_sources", "build_library",
           "compiled", "build_driver", "python_step_module"]

#: Compiler flags for the shared libraries.
CFLAGS = ("-O3", "-shared", "-fPIC")
#: Extra flags of the residual library when the compiler takes them (checked at build
#: time, else the portable build): native vector instructions, OpenMP's ``simd`` pragmas
#: only (no OpenMP runtime), glibc's vector math (libmvec) and POSIX threads over segments
#: of a log (made and joined per call: safe across ``fork``).  ``FDITK_SIMD=0`` forbids
#: them.  (``-fno-builtin-sin/cos`` keeps gcc from fusing them into a scalar ``sincos``.)
FAST_FLAGS = ("-march=native", "-fopenmp-simd", "-fno-builtin-sin", "-fno-builtin-cos",
              "-DFDITK_SIMD_MATH", "-DFDITK_THREADS", "-pthread")
FAST_LIBS = ("-lmvec",)

log = logging.getLogger("fditk")

#: Samples per block of the batch residual (structure-of-arrays width).
BLOCK = 64

def cache_dir() -> Path:
    """The folder asked for the compiled generators: ``$FDITK_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/fditk``, else ``~/.cache/fditk`` (see :func:`trusted_cache_dir` for
    the one used)."""
    env = os.environ.get("FDITK_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "fditk"


def _untrusted(st) -> str | None:
    """Why a file or folder (its ``os.stat``) may not be trusted with code, or None: it
    must belong to the current user and be writable by nobody else (ccache's and pip's
    rule: a sha256 sidecar proves nothing when whoever wrote the library could write the
    sidecar too)."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    if uid is not None and st.st_uid != uid:
        return f"owned by user {st.st_uid}, not by you ({uid})"
    if stat.S_IMODE(st.st_mode) & 0o022:
        return f"writable by others (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


_PRIVATE = {}


def trusted_cache_dir() -> Path:
    """The cache folder code is loaded from: :func:`cache_dir`, created with mode 0700,
    when it belongs to the current user and nobody else can write it; otherwise (a
    world-writable ``FDITK_CACHE_DIR``, another user's folder) a private folder of this
    process, with a warning-level log note, so nothing another user planted is loaded."""
    asked = cache_dir()
    if asked in _PRIVATE:
        return _PRIVATE[asked]
    try:
        asked.mkdir(mode=0o700, parents=True, exist_ok=True)
        why = _untrusted(os.stat(asked)) if asked.is_dir() else "not a folder"
    except OSError as exc:
        why = f"cannot be created ({exc.strerror})"
    if why is None:
        return asked
    private = Path(tempfile.mkdtemp(prefix="fditk-cache-"))
    log.warning("the cache folder %s is %s: compiled code is not loaded from it; building "
                "in the private folder %s instead (make the folder yours with mode 0700, or "
                "set FDITK_CACHE_DIR)", asked, why, private)
    import atexit

    atexit.register(shutil.rmtree, private, True)
    _PRIVATE[asked] = private
    return private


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
    it (SIGBUS) instead of raising, so nothing is loaded without this check; nor a library
    or sidecar that is a link, or that another user owns or can write (:func:`_untrusted`).
    """
    try:
        for f in (target, _sidecar(target)):
            st = os.lstat(f)
            if not stat.S_ISREG(st.st_mode) or _untrusted(st):
                log.warning("cached file %s is not a regular file of yours that only you can "
                            "write (%s); rebuilt", f, _untrusted(st) or "a link")
                return False
        expected = _sidecar(target).read_text().split()
        if len(expected) != 2 or int(expected[1]) != target.stat().st_size:
            return False
        return hashlib.sha256(target.read_bytes()).hexdigest() == expected[0]
    except (OSError, ValueError):
        return False


def _cpu_identity() -> str:
    """What ``-march=native`` depends on: the machine and its CPU model and flags."""
    import platform

    ident = platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("model name", "flags", "Features", "CPU part")):
                    ident += line
                if line.strip() == "":
                    break
    except OSError:
        ident += platform.processor()
    return ident


def _cached_build(cc, stem, sources, *, hashed=None, include=None, what="the generated C",
                  timeout=900, verbose=False, flags=(), libs=()) -> Path:
    """Compile ``sources`` into ``trusted_cache_dir()/<stem><hash>.so`` unless it is there intact.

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
    h.update(" ".join((cc,) + CFLAGS + tuple(flags) + tuple(libs)).encode())
    if "-march=native" in flags:
        h.update(_cpu_identity().encode())
    target = trusted_cache_dir() / f"{stem}{h.hexdigest()[:20]}.so"
    if target.is_file() or target.is_symlink():
        if _intact(target):
            return target
        log.warning("cached library %s was damaged; rebuilt", target)
    with tempfile.TemporaryDirectory(prefix="fditk-cc-") as tmp:
        tmp_so = Path(tmp) / "lib.so"
        cmd = [cc, *CFLAGS, *flags, "-o", str(tmp_so), *map(str, sources)]
        if include:
            cmd += ["-I", str(include)]
        cmd += [*libs, "-lm"]
        log.log(logging.INFO if verbose else logging.DEBUG, "compiling: %s", " ".join(cmd))
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CodegenError(f"compiler {cc} could not run: {exc}") from exc
        if proc.returncode != 0:
            raise CodegenError(f"compiling {what} failed ({cc}):\n{proc.stderr[-2000:]}")
        data = tmp_so.read_bytes()
        atomic_write(target, data, mode=0o700, journal=False)     # the cache, not an output
        atomic_write(_sidecar(target), _digest(data).encode(), mode=0o600, journal=False)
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
    ingredients = next((f for f in functions if f.name() == prefix + "ingredients"), None)
    if ingredients is None:
        raise CodegenError(f"generate_sources needs the function {prefix}ingredients")
    write_text(outdir / "fditk_block.h", block_header(ingredients, nv))
    config = (f"/* generated by fditk */\n#ifndef FDITK_CONFIG_H\n#define FDITK_CONFIG_H\n"
              f'#include "{base}.h"\n#define FDITK_NV {nv}\n'
              f"#define FDITK_INGREDIENTS {prefix}ingredients\n"
              f"#define FDITK_STEP {prefix}step\n#endif\n")
    write_text(outdir / "fditk_config.h", config)
    for name in ("fditk_residual.c", "fditk_residual.h"):
        write_text(outdir / name, _driver_source(name))
    return {"functions": outdir / f"{base}.c", "header": outdir / f"{base}.h",
            "driver": outdir / "fditk_residual.c", "driver_header": outdir / "fditk_residual.h",
            "config": outdir / "fditk_config.h", "block": outdir / "fditk_block.h"}


def block_header(ingredients, nv: int, block: int = BLOCK) -> str:
    """``fditk_block.h``: the ingredients for a block of samples and the recursion's update.

    Both are emitted from their SX graphs (:mod:`fditk.codegen.simd`):
    ``fditk_block_ingredients`` over ``block`` samples in structure-of-arrays layout,
    ``fditk_update1`` (:func:`fditk.residuals.recursion.update_function` of one joint:
    the update is joint by joint) for one sample, which the scan loops over the joints.
    """
    from fditk.codegen.simd import SIMD_MATH, emit_block, emit_scalar
    from fditk.residuals.recursion import update_function

    simd = "\n".join(f"#pragma omp declare simd notinbranch\nextern double {fn}(double);"
                      for fn in SIMD_MATH)
    return "\n".join([
        "/* generated by fditk: block ingredients and the recursion update (see "
        "fditk_residual.c) */",
        "#ifndef FDITK_BLOCK_H", "#define FDITK_BLOCK_H", "#include <math.h>",
        f"#define FDITK_BLOCK {int(block)}",
        "#if defined(FDITK_SIMD_MATH) && defined(__GNUC__) && defined(__x86_64__)",
        "/* glibc's vector math (libmvec, link -lmvec) for the loop over samples */",
        simd, "#endif",
        emit_block(ingredients, "fditk_block_ingredients"),
        "/* the update of one joint (every joint's is the same, K_i its own) */",
        emit_scalar(update_function(1), "fditk_update1"),
        "#endif", ""])


def _fast_allowed() -> bool:
    return os.environ.get("FDITK_SIMD", "1").strip().lower() not in ("0", "no", "off", "false")


def build_library(functions, prefix: str, nv: int, *, verbose=False) -> Path:
    """Generate, compile and cache a shared library; return its path.

    Built with :data:`FAST_FLAGS` (native vector instructions, libmvec, threads) when the
    compiler takes them, else with the portable :data:`CFLAGS` alone (a log note says
    so); both give the same numbers to rounding.  ``FDITK_SIMD=0`` forces the portable
    build.

    Raises
    ------
    CodegenError
        When no compiler is found or the build fails (callers fall back to the
        CasADi virtual machine).
    """
    cc = _require_compiler()
    with tempfile.TemporaryDirectory(prefix="fditk-cg-") as tmp:
        srcs = generate_sources(functions, prefix, nv, tmp)
        kw = dict(hashed=[srcs[k] for k in ("functions", "header", "config", "driver",
                                            "driver_header", "block")],
                  include=tmp, verbose=verbose)
        sources = [srcs["functions"], srcs["driver"]]
        if _fast_allowed():
            try:
                return _cached_build(cc, prefix, sources, flags=FAST_FLAGS, libs=FAST_LIBS,
                                     **kw)
            except CodegenError as exc:
                log.warning("the vectorised multi-core build failed; building the portable "
                            "library instead (same numbers, slower): %s", str(exc)[-300:])
        return _cached_build(cc, prefix, sources, **kw)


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


_PYSTEP = {}


def python_step_module():
    """The CPython extension ``fditk_pystep`` (``csrc/fditk_pystep.c``), built once per Python.

    Its ``Stepper`` calls a generated library's ``fditk_residual_step`` from Python through
    the buffer protocol, with no per-call allocation (the online residual's fast path).

    Raises
    ------
    CodegenError
        Without a compiler or Python's headers (callers keep the CasADi buffer path).
    """
    import importlib.machinery
    import importlib.util
    import sys
    import sysconfig

    if "module" in _PYSTEP:
        return _PYSTEP["module"]
    cc = _require_compiler()
    include = sysconfig.get_paths().get("include")
    if not include or not os.path.isfile(os.path.join(include, "Python.h")):
        raise CodegenError("Python's headers (Python.h) are not installed: install the "
                           "python3-dev package for the fast online step")
    tag = f"{sys.implementation.cache_tag}{sysconfig.get_config_var('EXT_SUFFIX')}"
    with tempfile.TemporaryDirectory(prefix="fditk-cg-") as tmp:
        c = Path(tmp) / "fditk_pystep.c"
        write_text(c, _driver_source("fditk_pystep.c") + f"/* {tag} {include} */\n")
        so = _cached_build(cc, "fditk_pystep_", [c], what="fditk_pystep.c", timeout=300,
                           flags=("-I", include))
    loader = importlib.machinery.ExtensionFileLoader("fditk_pystep", str(so))
    spec = importlib.util.spec_from_file_location("fditk_pystep", str(so), loader=loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    _PYSTEP["module"] = module
    return module
