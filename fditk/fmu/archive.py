"""FMU archives are untrusted input: checked before anything in them is read, unpacked
into a private folder that is always removed.

The rules (:func:`check_fmu_archive`): a readable zip of at most :data:`MAX_ENTRIES`
entries unpacking to at most :data:`MAX_FMU_BYTES`; every entry name relative, with
forward slashes only, no ``..`` component, no drive letter, no link; a
``modelDescription.xml`` of at most :data:`MAX_DESCRIPTION_BYTES`.  Unpacking
(:func:`extract_fmu`) counts the bytes it writes, so an entry whose header lies about
its size is stopped too.
"""
from __future__ import annotations

import os
import shutil
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path

from fditk.errors import FMUError

__all__ = ["MAX_FMU_BYTES", "MAX_ENTRIES", "check_fmu_archive", "extract_fmu"]

#: The most an FMU may unpack to (bytes): fditk's are a few MB, large third-party ones
#: tens of MB.
MAX_FMU_BYTES = 256 << 20
#: The most entries an FMU may hold.
MAX_ENTRIES = 10_000
#: The largest model description read (bytes).
MAX_DESCRIPTION_BYTES = 64 << 20


def _bad_name(name: str) -> str | None:
    """Why an entry name may not be unpacked, or None."""
    if "\\" in name:
        return "has a backslash (FMU entry names use '/')"
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        return "is an absolute path"
    if ".." in name.split("/"):
        return "climbs out of the archive ('..')"
    if "\x00" in name:
        return "holds a NUL byte"
    return None


def check_fmu_archive(path) -> list:
    """Check an FMU file before it is read (see the module's rules); returns its entries.

    Raises
    ------
    FMUError
        Naming the file and the entry (or the size) that is refused.
    """
    path = Path(path)
    if path.is_dir():
        raise FMUError(f"{path}: is a folder; name the .fmu file")
    if not path.is_file():
        raise FMUError(f"{path}: no such FMU")
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
        raise FMUError(f"{path}: not a readable FMU (not a zip archive: {exc})") from None
    if len(infos) > MAX_ENTRIES:
        raise FMUError(f"{path}: {len(infos)} entries, more than an FMU holds (at most "
                       f"{MAX_ENTRIES}); not unpacked")
    total = 0
    for info in infos:
        why = _bad_name(info.filename)
        if why:
            raise FMUError(f"{path}: entry {info.filename!r} {why}; refused, nothing unpacked")
        if stat.S_ISLNK(info.external_attr >> 16):
            raise FMUError(f"{path}: entry {info.filename!r} is a symbolic link; refused, "
                           "nothing unpacked")
        total += info.file_size
    if total > MAX_FMU_BYTES:
        raise FMUError(f"{path}: unpacks to {total} bytes, more than {MAX_FMU_BYTES} (a zip "
                       "bomb?); refused, nothing unpacked")
    desc = [i for i in infos if i.filename == "modelDescription.xml"]
    if not desc:
        raise FMUError(f"{path}: not a readable FMU (no modelDescription.xml)")
    if desc[0].file_size > MAX_DESCRIPTION_BYTES:
        raise FMUError(f"{path}: modelDescription.xml is {desc[0].file_size} bytes, more "
                       f"than {MAX_DESCRIPTION_BYTES}; refused")
    return infos


def extract_fmu(path) -> str:
    """Unpack a checked FMU into a new private folder (mode 0700) and return it; the caller
    removes it (on failure here it is removed before the error is raised)."""
    path = Path(path)
    infos = check_fmu_archive(path)
    root = Path(tempfile.mkdtemp(prefix="fditk-fmu-"))
    written = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in infos:
                dest = root / info.filename
                if info.is_dir():
                    dest.mkdir(parents=True, exist_ok=True)
                    continue
                dest.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(dest, "wb") as out:
                    while True:
                        chunk = src.read(1 << 20)
                        if not chunk:
                            break
                        written += len(chunk)
                        if written > MAX_FMU_BYTES:
                            raise FMUError(f"{path}: unpacks to more than {MAX_FMU_BYTES} "
                                           "bytes (its sizes lie: a zip bomb?); refused")
                        out.write(chunk)
                if info.external_attr >> 16 & 0o111:
                    os.chmod(dest, 0o700)
    except FMUError:
        shutil.rmtree(root, ignore_errors=True)
        raise
    except (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError,
            NotImplementedError) as exc:
        shutil.rmtree(root, ignore_errors=True)
        raise FMUError(f"{path}: cannot be unpacked ({type(exc).__name__}: {exc})") from None
    except BaseException:
        shutil.rmtree(root, ignore_errors=True)
        raise
    return str(root)
