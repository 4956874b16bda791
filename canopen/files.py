"""Files the user names: the one rule for every input path and every output path.

* **input** (:func:`read_regular`, :func:`open_regular`, :func:`check_regular`): regular files
  only (never a device, FIFO, socket or folder), opened without blocking, read with a size limit;
* **output** (:func:`check_output`): symbolic links are followed (the link's target is written,
  the link stays); devices, FIFOs, sockets and folders are refused, and so is a missing folder;
* **atomic writes** (:func:`atomic_write`): a temporary of ours beside the target, synced and
  renamed over it, so a crash or a failure leaves the old file or the new one, never a part;
* **our temporaries** (:func:`temp_prefix`, :func:`temporaries`): every temporary beside a
  target NAME is called ``.NAME.PID.mrs-KIND.tmp`` (KIND eight letters, digits or ``_`` for a
  file; ``new-XXXXXXXX`` / ``old-XXXXXXXX`` for the two folders of a folder save, which
  ``core.world.storage`` makes).  Only names of that pattern are ever removed, and a file only
  when it is a regular file with one link.

It lives in ``canopen`` (standard library only) because the EDS and trace readers and the
telemetry writer here need it and ``canopen`` never imports ``core``; ``core.world.storage``
builds its project, script and output rules on it (and adds the project's crash recovery).
"""
from __future__ import annotations

import errno
import os
import re
import stat
import tempfile
import threading
from pathlib import Path as FsPath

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


# ------------------------------------------------------------------ output paths and atomic writes

#: the name of a temporary of ours after ``.NAME.``: ``PID.mrs-KIND.tmp``
TEMP_NAME = re.compile(r"(\d+)\.mrs-((?:new-|old-)?[A-Za-z0-9_]{8})\.tmp")
#: tests only: the path given here makes :func:`atomic_write` stop after its temporary is written
#: and synced (before the rename), write ``PID TEMPORARY`` to that path and wait until the path is
#: removed (tests kill the writer there; ``tests/core/test_cli_plan_supervisor.py``)
PAUSE_ENV = "MRS_TEST_PAUSE_IN_WRITE"


def check_output(path: str | os.PathLike, what: str = "file", show=repr) -> FsPath:
    """The path to write for the output ``path`` the user named: symbolic links resolved (so the
    link's target is written and the link stays); :class:`FileRefused` when the name is empty,
    when it exists and is not a regular file (a device, a FIFO, a socket, a folder), or when its
    folder does not exist.  ``show`` makes a path safe to print (``core`` passes its ``clean``)."""
    if not os.fspath(path) or not os.fspath(path).strip():
        raise FileRefused(f"no {what} named (an empty name)")
    real = FsPath(os.path.realpath(path))
    try:
        st = os.stat(real)
    except FileNotFoundError:
        if not os.path.isdir(real.parent):
            raise FileRefused(f"the folder {show(str(real.parent))} does not exist") from None
        return real
    if not stat.S_ISREG(st.st_mode):
        raise FileRefused(f"{kind(st.st_mode)}; refused (a {what} is written only to a regular file)")
    return real


def temp_prefix(target: FsPath) -> str:
    """The start of the name of this process's temporaries beside ``target``."""
    return f".{target.name}.{os.getpid()}.mrs-"


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (a zombie too: its pid is not reused until it is reaped)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # somebody else's live process
    return True


def is_own_file(path: str | os.PathLike) -> bool:
    """A regular file with one link (not a link, not a folder, not a hard link to something else)."""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return stat.S_ISREG(st.st_mode) and st.st_nlink == 1


def temporaries(target: FsPath, *, stale: bool = True, pid: int | None = None) -> list[tuple[FsPath, str, int]]:
    """Our temporaries beside ``target``: ``(path, KIND, PID)`` for the names of our pattern only;
    with ``stale``, only those whose process is gone; with ``pid``, only that process's."""
    prefix = "." + target.name + "."
    out = []
    try:
        names = os.listdir(target.parent)
    except OSError:
        return []
    for n in names:
        if not n.startswith(prefix):
            continue
        m = TEMP_NAME.fullmatch(n[len(prefix):])
        if m is None:
            continue  # not a name we make: never touched
        owner = int(m.group(1))
        if pid is not None and owner != pid or stale and pid_alive(owner):
            continue
        out.append((target.parent / n, m.group(2), owner))
    return out


def remove_temporary_files(target: FsPath, *, pid: int | None = None) -> list[FsPath]:
    """Remove the temporary files of ours beside ``target`` that a writer which is gone left (a
    killed or crashed :func:`atomic_write`): with ``pid``, that process's only -- the caller
    knows it has ended (a zombie keeps its pid until it is reaped); without, those of every
    process that no longer exists.  Only names of our pattern, only regular files with one link;
    never the folders of a folder save.  Returns what was removed; errors are ignored."""
    removed = []
    for p, k, _owner in temporaries(target, stale=pid is None, pid=pid):
        if k.startswith(("new-", "old-")) or not is_own_file(p):
            continue
        try:
            os.unlink(p)
            removed.append(p)
        except OSError:
            pass
    return removed


def set_mode(fd: int, target: FsPath) -> None:
    """Give a temporary file the mode the target has (or a new file would get): mkstemp's 0600
    would otherwise make every written file private to its owner."""
    try:
        mode = os.stat(target).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    if hasattr(os, "fchmod"):
        os.fchmod(fd, mode)


def _pause_for_tests(tmp: str) -> None:
    where = os.environ.get(PAUSE_ENV)
    if not where:
        return
    # the mark appears whole (made aside, then linked) and never replaces a file: both names
    # are made with O_EXCL, so an existing file there (not the test's) is left and no pause made
    part = where + ".part"
    try:
        fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    except OSError:
        return
    try:
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(f"{os.getpid()} {tmp}")
        os.link(part, where)
    except OSError:
        return
    finally:
        os.unlink(part)
    pause = threading.Event()  # real time: a test's pause, not a time the code measures
    while os.path.lexists(where):
        pause.wait(0.01)


def atomic_write(target: str | os.PathLike, data: bytes, *, what: str = "file", show=repr, before=None) -> FsPath:
    """Write ``data`` to the output ``target`` so that a crash or a failure leaves either the old
    or the new file (a temporary of ours beside it, synced, renamed over it; removed on failure).
    The output rule (:func:`check_output`) applies, before and again just before the rename.
    ``before(real_target)`` runs first (default: :func:`remove_temporary_files` of writers that
    are gone; ``core.world.storage`` passes its project recovery).  Returns the path written."""
    real = check_output(target, what, show)
    (before or remove_temporary_files)(real)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(real), suffix=".tmp", dir=real.parent)
    try:
        set_mode(fd, real)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        _pause_for_tests(tmp)
        check_output(real, what, show)  # it may have become something else meanwhile
        os.replace(tmp, real)
    except BaseException:
        if os.path.lexists(tmp):
            os.unlink(tmp)
        raise
    return real
