"""Checks on what a command reads and where it writes, before any work starts.

Every failure is an :class:`InputError` whose message names the file (or option) and says what
is wrong with it in one line; the commands print it and exit with status 2
(:mod:`pipeline.errors`).
"""

from __future__ import annotations

import codecs
import math
import os
import stat
from pathlib import Path

from .errors import InputError

MAX_TEXT_BYTES = 1 << 20  # a sweep file is a page of YAML; anything larger is not one

_BOMS = ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
         (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16"))


def _regular_file(path: Path, what: str) -> os.stat_result:
    try:
        st = os.stat(path)  # follows links; a loop is ELOOP
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e.strerror})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a directory, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        # a FIFO or device would block or never end; refuse before opening it
        raise InputError(f"{path}: not a regular file (a FIFO, socket or device), not a {what}")
    return st


def read_text_file(path: str | Path, *, what: str = "sweep file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a small regular file (a leading UTF-8 byte-order mark is dropped)."""
    path = Path(path)
    st = _regular_file(path, what)
    if st.st_size > max_bytes:
        raise InputError(f"{path}: {st.st_size} bytes; a {what} is a text file of at most {max_bytes} bytes")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read {what} ({e.strerror})") from None
    for bom, enc in _BOMS:
        if data.startswith(bom):
            raise InputError(f"{path}: not a UTF-8 text file (it starts with a {enc} byte-order mark); "
                             f"save the {what} as UTF-8")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not a UTF-8 text file (byte {e.start} is 0x{data[e.start]:02x}); "
                         f"a {what} is UTF-8 text") from None
    if "\x00" in text:
        raise InputError(f"{path}: not a text file (it contains NUL bytes); a {what} is UTF-8 text")
    return text.removeprefix("\ufeff")


def readable_file(path: str | Path, what: str) -> Path:
    """``path`` if it is a readable regular file (any size)."""
    path = Path(path)
    _regular_file(path, what)
    if not os.access(path, os.R_OK):
        raise InputError(f"{path}: cannot read {what} (permission denied)")
    return path


def writable_file(path: str | Path, option: str) -> Path:
    """``path`` if a file can be created or replaced there (checked before the work starts)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{option} {path}: is a directory; give a file name")
    if path.exists() and not path.is_file():
        # a FIFO, socket or device would be replaced by a regular file (as root even /dev/null)
        raise InputError(f"{option} {path}: not a regular file (a FIFO, socket or device); give a file name")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{option} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: folder {parent} is not writable")
    return path


def writable_dir(path: str | Path, option: str) -> Path:
    """``path`` if it is, or can be made, a writable folder (nothing is created here)."""
    path = Path(path)
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise InputError(f"{option} {path}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: {probe} is not writable")
    return path


def positive_int(value, option: str, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise InputError(f"{option} must be an integer >= 1, got {value!r}")
    if maximum is not None and value > maximum:
        raise InputError(f"{option} must be <= {maximum}, got {value!r}")
    return value


def positive_float(value, option: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value) or value <= 0:
        raise InputError(f"{option} must be finite and > 0, got {value!r}")
    return float(value)


def memory_size(value, option: str) -> int:
    """Bytes of a memory limit in Dask's syntax (``"4GiB"``, ``"500MB"``), at least 128 MiB."""
    from dask.utils import parse_bytes

    try:
        n = parse_bytes(value)
    except (ValueError, TypeError):
        raise InputError(f"{option} {value!r}: not a size (e.g. 4GiB, 500MB)") from None
    if n < 2**27:
        raise InputError(f"{option} {value!r}: below 128 MiB, too small for a worker process")
    return n
