"""The cache of compiled C libraries: the compiler, a cache folder of the user's, and
:func:`cached_build`, which compiles sources once into it.

Code is loaded only from a cache folder, and only files, that belong to the current user
and that nobody else can write; else the build goes to a private folder of the process.
Each library has a sidecar ``<name>.so.sha256`` (its sha256 and size); a cached library
that does not match it (truncated, overwritten, or without a sidecar) is rebuilt with a
warning-level log note instead of being loaded, which would crash the process.  Used by
the code generation (:mod:`fditk.codegen`) and the fast CSV parser
(:mod:`fditk.io.fastcsv`).
"""
from __future__ import annotations

import hashlib
import logging
import os
import shutil
import stat
import subprocess
import tempfile
from pathlib import Path

from fditk.errors import CodegenError
from fditk.io.files import atomic_write

__all__ = ["CFLAGS", "cache_dir", "trusted_cache_dir", "compiler", "require_compiler",
           "cached_build"]

log = logging.getLogger("fditk")

#: Compiler flags for the shared libraries.
CFLAGS = ("-O3", "-shared", "-fPIC")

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


def require_compiler() -> str:
    cc = compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set FDITK_CC or CC, or install gcc)")
    return cc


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


def cached_build(cc, stem, sources, *, hashed=None, include=None, what="the generated C",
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
