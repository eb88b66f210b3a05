"""The fast CSV log parser (C, ``fditk/io/csrc/fastcsv.c``): the common case of a log
(ASCII, ``,`` separated, decimal numbers) parsed in one pass straight into the arrays
the caller hands out, every value the double ``strtod`` (and Python's ``float``) gives.

Compiled once into fditk's library cache (:func:`fditk.codegen.build.trusted_cache_dir`, sha256
checked); without a C compiler, or with ``FDITK_FASTCSV=0``, :func:`library` is None and
the readers use pyarrow's.  A file the parser does not take (any other form of a number,
a wrong number of fields, a non-finite value ...) is left to the careful reader, which
names the line and column, so no message depends on this module.
"""
from __future__ import annotations

import ctypes
import logging
import os
from importlib import resources

import numpy as np

__all__ = ["library", "parse_into", "count_lines"]

log = logging.getLogger("fditk")

_LIB = None
_TRIED = False


def library():
    """The loaded parser (a ``ctypes.CDLL``), or None without a compiler (or when
    ``FDITK_FASTCSV=0``); built on first use into the cache."""
    global _LIB, _TRIED
    if os.environ.get("FDITK_FASTCSV", "1") == "0":
        return None
    if _TRIED:
        return _LIB
    _TRIED = True
    try:
        from fditk.io.ccache import cached_build, compiler
        from fditk.errors import CodegenError

        cc = compiler()
        if cc is None:
            log.info("no C compiler: CSV logs are read with pyarrow")
            return None
        src = resources.files("fditk.io").joinpath("csrc", "fastcsv.c")
        with resources.as_file(src) as path:
            try:
                so = cached_build(cc, "fditk_fastcsv_", [path], what="the CSV parser")
            except CodegenError as exc:
                log.warning("the fast CSV parser could not be built (%s); CSV logs are "
                            "read with pyarrow", exc)
                return None
        lib = ctypes.CDLL(str(so))
    except OSError as exc:
        log.warning("the fast CSV parser could not be loaded (%s); CSV logs are read with "
                    "pyarrow", exc)
        return None
    lib.fditk_count_lines.restype = ctypes.c_long
    lib.fditk_count_lines.argtypes = [ctypes.c_void_p, ctypes.c_long]
    lib.fditk_parse_csv.restype = ctypes.c_long
    lib.fditk_parse_csv.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long,
                                    ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long,
                                    ctypes.c_void_p]
    lib.fditk_parse_double.restype = ctypes.c_int
    lib.fditk_parse_double.argtypes = [ctypes.c_char_p, ctypes.c_long,
                                       ctypes.POINTER(ctypes.c_double)]
    lib.fditk_skip_double.restype = ctypes.c_int
    lib.fditk_skip_double.argtypes = [ctypes.c_char_p, ctypes.c_long]
    _LIB = lib
    return lib


def count_lines(buf: np.ndarray) -> int:
    """The number of ``\\n`` in a uint8 buffer."""
    return int(library().fditk_count_lines(buf.ctypes.data, buf.size))


def parse_into(buf: np.ndarray, dests, maxrows: int):
    """Parse the data lines in ``buf`` (uint8 array) into ``dests``.

    Parameters
    ----------
    buf : (nbytes,) uint8 array
        The text after the header line.
    dests : list of float64 arrays or None
        One per column, in file order: row ``k`` of the column goes to ``dest[k]`` (a 1-D
        view, any stride, at least ``maxrows`` long); for None the column's fields are
        checked as any other (the same fields refused) but neither converted nor kept.
    maxrows : int

    Returns
    -------
    int or tuple
        The number of rows, or ``(row, column)`` of the first field not taken (0-based
        data row, empty lines not counted; ``column == len(dests)``: too many fields).
    """
    lib = library()
    ncol = len(dests)
    base = (ctypes.c_void_p * ncol)(*[None if d is None else d.ctypes.data for d in dests])
    stride = (ctypes.c_long * ncol)(*[0 if d is None else d.strides[0] // 8 for d in dests])
    for d in dests:
        if d is None:
            continue
        if d.dtype != np.float64 or d.ndim != 1 or d.strides[0] % 8 or d.shape[0] < maxrows:
            raise ValueError("parse_into needs 1-D float64 views of at least maxrows values")
    bad = (ctypes.c_long * 2)()
    n = lib.fditk_parse_csv(buf.ctypes.data, buf.size, ncol, base, stride, maxrows, bad)
    return int(n) if n >= 0 else (int(bad[0]), int(bad[1]))

