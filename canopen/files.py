"""Opening a file the user named, for reading: regular files only (never a device, FIFO, socket
or folder), opened without blocking, read with a size limit.

The one rule for every input path.  It lives in ``canopen`` (standard library only) because the
EDS and trace readers here need it and ``canopen`` never imports ``core``;
``core.world.storage`` builds its project and script inputs on it.
"""
from __future__ import annotations

import errno
import os
import stat

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class FileRefused(OSError):
    """The path is not a file we may read (a device, a FIFO, a socket, a folder, too large).
    An ``OSError`` whose ``strerror`` is the whole message."""

    def __init__(self, message: str):
        super().__init__(errno.EINVAL, message)

    def __str__(self) -> str:
        return self.strerror


def kind(mode: int) -> str:
    """What a non-regular file is, in words ("a FIFO", "a folder" ...)."""
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def read_bounded(f, limit: int, chunk: int = 1 << 20) -> bytes:
    """At most ``limit`` bytes, in chunks: memory follows the data, not a size field."""
    parts, n = [], 0
    while n < limit:
        b = f.read(min(chunk, limit - n))
        if not b:
            break
        parts.append(b)
        n += len(b)
    return b"".join(parts)


def open_regular(path: str | os.PathLike, *, follow: bool = True):
    """``path`` opened for reading if it is a regular file (else None), without ever blocking
    (a FIFO opened without O_NONBLOCK waits for a writer forever)."""
    fd = os.open(path, os.O_RDONLY | _NONBLOCK | _CLOEXEC | (0 if follow else _NOFOLLOW))
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    return os.fdopen(fd, "rb")


def check_regular(path: str | os.PathLike, what: str = "file") -> None:
    """Raise :class:`FileRefused` unless ``path`` is a regular file (following links); other
    ``OSError`` (no such file, no permission) as the system gives them.  For readers that open
    the file themselves (python-can's trace readers)."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise FileRefused(f"{kind(st.st_mode)}, not a {what}; refused")


def size_text(n: int) -> str:
    return f"{n // 2**20} MiB" if n >= 2**20 else f"{n} bytes"


def read_regular(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` (checked before it is opened and again on the open
    descriptor), at most ``limit`` of them: :class:`FileRefused` when it is not a regular file or
    is larger; other ``OSError`` as the system gives them.  Never blocks, never reads more than
    ``limit + 1`` bytes."""
    if not os.fspath(path):
        raise FileRefused(f"no {what} named (an empty name)")
    check_regular(path, what)
    f = open_regular(path)
    if f is None:
        raise FileRefused(f"not a regular file, not a {what}; refused")
    with f:
        data = read_bounded(f, limit + 1)
    if len(data) > limit:
        raise FileRefused(f"the {what} is larger than {size_text(limit)}; refused")
    return data
