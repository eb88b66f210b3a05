"""Writing files: the one safe writer every output of fditk goes through.

:func:`atomic_write` publishes a file atomically (a temporary file in the same folder,
then ``os.replace``), so a reader never sees half a file and an interrupted run leaves
the old file as it was.  :func:`check_output_path` is the rule for user-named outputs.
"""
from __future__ import annotations

import errno
import io as _io
import json
import os
import stat as _stat
import tempfile
from pathlib import Path

import numpy as np

from fditk.errors import OutputExistsError, OutputWriteError

__all__ = ["plan_outputs", "check_output_path", "atomic_write", "atomic_write_with", "write_text",
           "write_json", "write_csv", "jsonable", "dumps_json", "OutputTransaction",
           "STDOUT_NAMES", "is_stdout", "stdout_to"]

#: Output paths that mean "standard output" (``-`` as in every Unix tool, and the
#: device names a shell offers for it).
STDOUT_NAMES = ("-", "/dev/stdout", "/dev/fd/1", "/proc/self/fd/1")

#: Where an output named ``-`` goes (:func:`stdout_to`); ``None``: ``sys.stdout``.
_STDOUT = None


def is_stdout(path) -> bool:
    """Whether an output path means standard output (one of :data:`STDOUT_NAMES`)."""
    return path is not None and str(path) in STDOUT_NAMES


class stdout_to:
    """``with stdout_to(stream):`` outputs named ``-`` are written to ``stream`` (a text
    stream with a ``buffer``, or a binary one), e.g. the real standard output while the
    command line sends its human text to standard error."""

    def __init__(self, stream):
        self.stream = stream

    def __enter__(self):
        global _STDOUT
        self.previous, _STDOUT = _STDOUT, self.stream
        return self

    def __exit__(self, *exc):
        global _STDOUT
        _STDOUT = self.previous
        return False


def _emit_stdout(data: bytes):
    """Write ``data`` to the standard output of :func:`stdout_to` (``sys.stdout``)."""
    import sys

    stream = _STDOUT if _STDOUT is not None else sys.stdout
    if hasattr(stream, "flush"):
        stream.flush()
    raw = getattr(stream, "buffer", None)
    if raw is None:                              # a text stream only (a test's capture)
        stream.write(data.decode("utf-8", errors="replace"))
        stream.flush()
        return
    raw.write(data)
    raw.flush()

#: Errors of the machine's storage that a write can meet (not fditk's bugs).
_STORAGE_ERRNOS = {getattr(errno, n) for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS", "EIO")
                   if hasattr(errno, n)}


def _same_file(a: Path, b: Path) -> bool:
    """True when ``a`` and ``b`` name one file (after links, hard links included)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.abspath(os.path.realpath(a)) == os.path.abspath(os.path.realpath(b))


def plan_outputs(outputs: dict, inputs=(), *, force=False, folders=(),
                 force_hint="force=True") -> dict:
    """Check every output of a command before it computes anything.

    The rule for every output: never one of the inputs (the same file after resolving
    links, hard links included), never two outputs on one path, never replace an existing
    file without ``force``, never replace anything that is not a regular file, and the
    folder it goes to must be creatable and writable.

    Parameters
    ----------
    outputs : dict name -> path or None
        The outputs (``None``: not asked for); ``name`` is how errors call it (e.g.
        ``"--json"``).
    inputs : sequence of path
        Every file the command reads.
    force : bool
        Replace existing output files (still never an input, a folder or a special file).
    folders : sequence of str
        The names in ``outputs`` that are folders (reports): such a path may exist as a
        folder; a non-empty one is reused only with ``force``.
    force_hint : str
        How the caller says "force" in messages (the CLI passes ``"--force"``).

    Returns
    -------
    dict name -> Path
        The outputs asked for.

    Raises
    ------
    OutputExistsError
    """
    planned = {}
    ins = [Path(i) for i in inputs if i is not None]
    to_stdout = [name for name, path in outputs.items() if is_stdout(path)]
    if len(to_stdout) > 1:
        raise OutputExistsError(f"{' and '.join(to_stdout)} both name standard output (-); "
                                "give all but one of them a file path")
    for name, path in outputs.items():
        if path is None:
            continue
        if is_stdout(path):
            if name in folders:
                raise OutputExistsError(f"{name} {path}: is a folder of files and cannot go to "
                                        "standard output; name a folder")
            planned[name] = Path("-")
            continue
        path = Path(path)
        is_folder = name in folders
        for src in ins:
            if _same_file(path, src):
                raise OutputExistsError(f"{name} {path}: that is an input file of this command "
                                        f"({src}); outputs never replace inputs: choose "
                                        "another path")
            if is_folder and path.is_dir() and src.exists() and _inside(src, path):
                raise OutputExistsError(f"{name} {path}: the folder holds an input file of this "
                                        f"command ({src}), which the report could replace; "
                                        "choose another folder", parameter="force")
        for other, opath in planned.items():
            if str(opath) != "-" and _same_file(path, opath):
                raise OutputExistsError(f"{name} {path} and {other} {opath} name the same "
                                        "file; give each output its own path")
        if is_folder:
            if path.exists() and not path.is_dir():
                raise OutputExistsError(f"{name} {path}: exists and is not a folder; choose a "
                                        "folder path for the report")
            if path.is_dir() and any(path.iterdir()) and not force:
                raise OutputExistsError(f"{name} {path}: the folder exists and is not empty; "
                                        f"pass {force_hint} to write the report into it, or "
                                        "choose another folder")
        elif path.exists() or path.is_symlink():
            if path.is_dir():
                raise OutputExistsError(f"{name} {path}: is a folder; name a file")
            if not path.is_file():
                raise OutputExistsError(f"{name} {path}: is not a regular file (a FIFO, a "
                                        "device or a broken link); fditk replaces only "
                                        "regular files: choose another path")
            if not force:
                raise OutputExistsError(f"{name} {path} exists; pass {force_hint} to replace "
                                        "it or choose another path", parameter="force")
        _check_writable(name, path if is_folder else path.parent)
        planned[name] = path
    return planned


def _inside(child: Path, folder: Path) -> bool:
    try:
        Path(os.path.realpath(child)).relative_to(os.path.realpath(folder))
        return True
    except ValueError:
        return False


def _check_writable(name, folder: Path):
    """The nearest existing ancestor of ``folder`` must be a writable folder."""
    f = Path(os.path.abspath(folder))
    while not f.exists():
        if f.is_symlink():
            raise OutputExistsError(f"{name}: {f} is a broken link; fix or remove it")
        f = f.parent
    if not f.is_dir():
        raise OutputExistsError(f"{name}: {f} is a file, so no folder can be made there; "
                                "choose another path")
    if not os.access(f, os.W_OK | os.X_OK):
        raise OutputExistsError(f"{name}: the folder {f} is not writable (permission denied); "
                                "choose another path")


def check_output_path(path, inputs=(), force=False, *, name="output",
                      force_hint="force=True") -> Path:
    """:func:`plan_outputs` for one file output."""
    return plan_outputs({name: path}, inputs, force=force, force_hint=force_hint)[name]


def atomic_write(path, data, *, force=True, mode=None, journal=True) -> Path:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    data : bytes or str
    force : bool
        Replace an existing file (default); with ``False`` an existing file raises
        :class:`FileExistsError`.
    mode : int, optional
        The file's mode (e.g. ``0o600``); default what a plain ``open()`` gives, or the
        mode of the file it replaces.
    journal : bool
        Part of the open :class:`OutputTransaction` (default); ``False`` for files that
        are not a command's outputs (the compiled-code cache).
    """
    if isinstance(data, str):
        data = data.encode("utf-8")

    def fill(tmp):
        with open(tmp, "wb") as fh:
            fh.write(data)
    return atomic_write_with(path, fill, force=force, mode=mode, journal=journal)


def atomic_write_with(path, fill, *, force=True, mode=None, journal=True) -> Path:
    """Publish a file that ``fill(tmp_path)`` writes, atomically (see :func:`atomic_write`):
    for writers that stream to a path of their own (pyarrow, gzip)."""
    if is_stdout(path):
        return _write_stdout(fill, journal)
    final = Path(path)
    path = OutputTransaction.where(final) if journal else final
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass force=True to replace it or choose another "
                              "path", parameter="force")
    if journal:
        OutputTransaction.will_write(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    except OSError as exc:
        raise _storage_error(final, exc) from None
    os.close(fd)
    try:
        fill(tmp)
        # mkstemp makes the file private (0600): give it the mode a plain open() would
        # (0666 less the umask), or keep the mode of the file it replaces
        if mode is None:
            mode = _stat.S_IMODE(os.stat(path).st_mode) if path.is_file() else \
                0o666 & ~_umask()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputExistsError):
            raise _storage_error(final, exc) from None
        raise
    return final


def _write_stdout(fill, journal) -> Path:
    """An output named ``-``: ``fill`` writes a private temporary file whose bytes go to
    standard output, at the end of the open :class:`OutputTransaction` (nothing is
    printed by a command that fails), at once without one."""
    fd, tmp = tempfile.mkstemp(prefix=".fditk-stdout.", suffix=".part")
    os.close(fd)
    try:
        fill(tmp)
        with open(tmp, "rb") as fh:
            data = fh.read()
    finally:
        os.unlink(tmp)
    tx = OutputTransaction._open if journal else None
    if tx is not None:
        tx.to_stdout.append(data)
    else:
        _emit_stdout(data)
    return Path("-")


def _storage_error(path, exc):
    """An OSError of the storage as an :class:`OutputWriteError` naming the output; any
    other OSError as it is."""
    code = getattr(exc, "errno", None)
    if code not in _STORAGE_ERRNOS and not isinstance(exc, PermissionError):
        return exc
    hint = {errno.ENOSPC: "free some space or choose another place",
            errno.EFBIG: "the file is larger than this file system or a limit allows",
            errno.EROFS: "the file system is read-only: choose another place"}.get(
        code, "choose a place you can write" if isinstance(exc, PermissionError)
        else "free some space or choose another place")
    err = OutputWriteError(f"{path}: cannot be written ({exc.strerror or exc}); {hint} "
                           "(nothing half-written is left)")
    err.errno = code
    return err


class OutputTransaction:
    """The outputs of one command, all or nothing.

    While a transaction is open (``with OutputTransaction(folders) as tx:``), every file
    fditk's writers publish is recorded, and files under each of ``folders`` (the report
    folders) are written into a hidden temporary sibling instead, which is renamed to the
    folder when the command ends well (the folder appears whole).  When the command
    fails or is interrupted, the temporary siblings are removed, and so is every file the
    command created and every folder it made (a file it replaced with ``force`` is
    the new, complete one: each file is replaced atomically).

    Parameters
    ----------
    folders : sequence of path
        Folders whose files appear together at the end.
    """

    _open: "OutputTransaction | None" = None

    def __init__(self, folders=()):
        self.folders = [Path(os.path.abspath(f)) for f in folders if f is not None]
        self.staged = {}
        self.created = []
        self.made_dirs = []
        self.to_stdout = []

    def __enter__(self):
        for f in self.folders:
            self.staged[f] = Path(tempfile.mkdtemp(dir=_nearest_existing(f.parent),
                                                   prefix=f".{f.name}.", suffix=".part"))
        self._made(self.folders)
        OutputTransaction._open = self
        return self

    def _made(self, paths):
        """Record the folders that do not exist yet on the way to ``paths``."""
        for p in paths:
            missing = []
            d = Path(os.path.abspath(p))
            while not d.exists() and d != d.parent:
                missing.append(d)
                d = d.parent
            self.made_dirs += [m for m in missing if m not in self.made_dirs]

    @classmethod
    def where(cls, path: Path) -> Path:
        """Where a file for ``path`` is written now: in the staging sibling for a path in
        a staged folder."""
        tx = cls._open
        if tx is None:
            return path
        full = Path(os.path.abspath(path))
        for final, stage in tx.staged.items():
            try:
                return stage / full.relative_to(final)
            except ValueError:
                continue
        return path

    @classmethod
    def will_write(cls, path: Path):
        tx = cls._open
        if tx is None:
            return
        full = Path(os.path.abspath(path))
        if any(_within(full, s) for s in tx.staged.values()):
            return
        tx._made([full.parent])
        if not full.exists():
            tx.created.append(full)

    def __exit__(self, kind, exc, tb):
        OutputTransaction._open = None
        if kind is None:
            try:
                self._publish()
            except OSError as err:
                self._undo()
                raise _storage_error(next(iter(self.staged), "report"), err) from None
            for data in self.to_stdout:
                _emit_stdout(data)
        else:
            self._undo()
        return False

    def _publish(self):
        import shutil

        for final, stage in self.staged.items():
            if not any(stage.iterdir()):
                shutil.rmtree(stage, ignore_errors=True)
                continue
            if final.is_dir() and not final.is_symlink() and not any(final.iterdir()):
                os.rmdir(final)
            if not final.exists():
                final.parent.mkdir(parents=True, exist_ok=True)
                os.rename(stage, final)
                continue
            for src in sorted(stage.rglob("*")):          # a folder kept with force
                dest = final / src.relative_to(stage)
                if src.is_dir():
                    dest.mkdir(exist_ok=True)
                elif os.stat(src).st_dev == os.stat(dest.parent).st_dev:
                    os.replace(src, dest)
                else:                                      # a folder linked elsewhere
                    shutil.copy2(src, dest.with_name(f".{dest.name}.part"))
                    os.replace(dest.with_name(f".{dest.name}.part"), dest)
            shutil.rmtree(stage, ignore_errors=True)
        self.staged.clear()

    def _undo(self):
        import shutil

        for stage in self.staged.values():
            shutil.rmtree(stage, ignore_errors=True)
        for f in self.created:
            try:
                os.unlink(f)
            except OSError:
                pass
        for d in sorted(self.made_dirs, key=lambda p: len(p.parts), reverse=True):
            try:
                os.rmdir(d)                   # only when empty: nothing else is touched
            except OSError:
                pass


def _within(child: Path, folder: Path) -> bool:
    try:
        child.relative_to(folder)
        return True
    except ValueError:
        return False


def _nearest_existing(folder: Path) -> Path:
    f = Path(os.path.abspath(folder))
    while not f.exists():
        f = f.parent
    return f


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_text(path, text: str, *, force=True) -> Path:
    """:func:`atomic_write` of a text."""
    return atomic_write(path, text, force=force)


def jsonable(obj):
    """``obj`` with NumPy scalars and arrays as plain numbers and lists, paths as strings, and
    every non-finite number as ``None`` (JSON ``null``: a value that is not defined)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps_json(obj) -> str:
    """Strict JSON text of ``obj`` (see :func:`jsonable`): never a bare NaN or Infinity."""
    return json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"


def write_json(path, obj, *, force=True) -> Path:
    """Strict JSON (:func:`dumps_json`) written atomically."""
    return atomic_write(path, dumps_json(obj), force=force)


def write_csv(path, columns: dict, digits: int = 17, *, force=True) -> Path:
    """Write equal-length 1-D arrays as CSV columns, atomically; gzip-compressed when the
    name ends in ``.gz``.

    With full precision (``digits`` >= 17, the default) each number is written in its
    shortest form that reads back to the same float (pyarrow's writer, streamed: millions
    of rows per second); fewer ``digits`` rounds to that many significant digits (%g).
    """
    names = list(columns)
    arrays = [np.ascontiguousarray(columns[k], dtype=float).reshape(-1) for k in names]
    gz = str(path).endswith(".gz")
    head = (",".join(names) + "\n").encode()

    def fill(tmp):
        import pyarrow as pa

        with pa.output_stream(tmp, compression="gzip" if gz else None) as out:
            out.write(head)
            if int(digits) >= 17:
                import pyarrow.csv as pacsv

                table = pa.table(dict(zip(map(str, range(len(names))), arrays)))
                pacsv.write_csv(table, out, pacsv.WriteOptions(include_header=False,
                                                               batch_size=1 << 16))
            elif arrays:
                buf = _io.BytesIO()
                np.savetxt(buf, np.column_stack(arrays), delimiter=",",
                           fmt=f"%.{int(digits)}g")
                out.write(buf.getvalue())
    return atomic_write_with(path, fill, force=force)
