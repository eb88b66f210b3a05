"""Writing files: the one safe writer every output of fditk goes through.

:func:`atomic_write` publishes a file atomically (a temporary file in the same folder,
then ``os.replace``), so a reader never sees half a file and an interrupted run leaves
the old file as it was.  :func:`check_output_path` is the rule for user-named outputs.
"""
from __future__ import annotations

import io as _io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from fditk.errors import OutputExistsError

__all__ = ["check_output_path", "atomic_write", "write_text", "write_json", "write_csv"]


def check_output_path(path, inputs=(), force=False) -> Path:
    """Refuse to write over an input file, or over an existing file without ``force``."""
    path = Path(path)
    for src in inputs:
        if src and os.path.exists(src) and path.exists() and os.path.samefile(src, path):
            raise OutputExistsError(f"{path}: refusing to overwrite an input file; choose "
                                  "another output path")
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass force=True to replace it or choose another "
                              "path")
    return path


def atomic_write(path, data, *, force=True) -> Path:
    """Write ``data`` (bytes, or str as UTF-8) to ``path`` atomically.

    Parameters
    ----------
    path : path-like
    data : bytes or str
    force : bool
        Replace an existing file (default); with ``False`` an existing file raises
        :class:`FileExistsError`.
    """
    path = Path(path)
    if path.exists() and not force:
        raise OutputExistsError(f"{path} exists; pass force=True to replace it or choose another "
                              "path")
    if isinstance(data, str):
        data = data.encode("utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_text(path, text: str, *, force=True) -> Path:
    """:func:`atomic_write` of a text."""
    return atomic_write(path, text, force=force)


def write_json(path, obj, *, force=True) -> Path:
    """Strict JSON (no NaN or infinity: a non-finite number is an error) written atomically."""
    return atomic_write(path, json.dumps(obj, indent=2, allow_nan=False) + "\n", force=force)


def write_csv(path, columns: dict, digits: int = 17, *, force=True) -> Path:
    """Write equal-length 1-D arrays as CSV columns (``digits`` significant digits, default full)."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    buf = _io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(names), comments="",
               fmt=f"%.{int(digits)}g")
    return atomic_write(path, buf.getvalue(), force=force)
