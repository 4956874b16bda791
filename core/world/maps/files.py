"""Reading and writing the files of a map import or export: bounded, regular files only.

One small place for the checks every map file goes through: an input is opened without
blocking, must be a regular file (never a device, FIFO or socket) and is read up to a limit; an
output must not be a special file or a folder, and a file that exists is only replaced when the
caller says so (``force``).  Symlinks are followed to their target, never replaced.
"""
from __future__ import annotations

import os
import stat
import tempfile

from core.world.text import clean, quote


class MapError(Exception):
    """Bad map input or output: ``FILE: field: message`` (the file and field named)."""

    def __init__(self, file: str | os.PathLike | None, message: str, field: str | None = None):
        self.file = None if file is None else os.fspath(file)
        self.field = field
        self.message = message
        where = clean(self.file) if self.file is not None else "mrs"
        super().__init__(f"{where}: {field + ': ' if field else ''}{clean(message)}")


def read_regular(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, or :class:`MapError`."""
    path = os.fspath(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise MapError(path, f"the {what} does not exist") from None
    except IsADirectoryError:
        raise MapError(path, f"the {what} is a folder, not a file") from None
    except OSError as e:
        raise MapError(path, f"cannot open the {what}: {e.strerror or e}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if stat.S_ISDIR(st.st_mode):
            raise MapError(path, f"the {what} is a folder, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise MapError(path, f"the {what} is not a regular file (a device, FIFO or socket); refused")
        if st.st_size > limit:
            raise MapError(path, f"the {what} is {st.st_size} bytes, over the limit of {limit}")
        try:
            data = f.read(limit + 1)
        except OSError as e:
            raise MapError(path, f"cannot read the {what}: {e.strerror or e}") from None
    if len(data) > limit:
        raise MapError(path, f"the {what} has grown over the limit of {limit} bytes")
    return data


def check_output(path: str | os.PathLike, *, force: bool = False, option: str = "--out") -> str:
    """``path`` (symlinks followed to their target) if it may be written, else :class:`MapError`.

    Refused: an empty name, a folder that does not exist, a device, FIFO, socket or folder, and
    an existing file unless ``force``."""
    path = os.fspath(path)
    if not path.strip():
        raise MapError(None, "needs a file name (got an empty one)", option)
    target = os.path.realpath(path)
    parent = os.path.dirname(target) or "."
    if not os.path.isdir(parent):
        raise MapError(path, f"the folder {quote(parent)} does not exist", option)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return target
    except OSError as e:
        raise MapError(path, f"cannot check the file: {e.strerror or e}", option) from None
    if stat.S_ISDIR(st.st_mode):
        raise MapError(path, "is a folder, not a file; refused", option)
    if not stat.S_ISREG(st.st_mode):
        raise MapError(path, "is not a regular file (a device, FIFO or socket); refused", option)
    if not force:
        raise MapError(path, "the file exists; give --force to replace it", option)
    return target


def write_file(target: str, data: bytes) -> None:
    """Write ``data`` to ``target`` (checked with :func:`check_output`) through a temporary file
    beside it, so that a failure leaves the old file or none."""
    fd, tmp = tempfile.mkstemp(prefix=".mrs-map-", suffix=".tmp", dir=os.path.dirname(target) or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
