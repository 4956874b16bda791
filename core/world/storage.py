"""Files on disk, for every module that reads or writes one: atomic writes (``atomic_write``),
the save lock (``save_lock``), crash recovery of an interrupted folder save and our temporaries
(``recover``), writing a project's entries as an archive or a folder, and the one rule for
opening a file the user names: a regular file, opened without blocking, read with a size limit.
"""
from __future__ import annotations

import io
import os
import shutil
import stat
import tempfile
import time
import zipfile
from contextlib import contextmanager
from pathlib import Path as FsPath

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX (Windows): saves are not locked there
    fcntl = None

from core.world.issues import ProjectError
from core.world.text import clean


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


def reason(e: BaseException) -> str:
    return clean(getattr(e, "strerror", None) or e or type(e).__name__)


def open_regular(path: FsPath, *, follow: bool = True):
    """``path`` opened for reading if it is a regular file (else None), without ever blocking
    (a FIFO opened without O_NONBLOCK waits for a writer forever)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | (0 if follow else getattr(os, "O_NOFOLLOW", 0))
    fd = os.open(path, flags)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    return os.fdopen(fd, "rb")



_read_bounded, _reason, _open_regular = read_bounded, reason, open_regular


class SaveLocked(ProjectError):
    """Another process is saving the same project right now."""


def _lock_path(target: FsPath) -> FsPath:
    target = FsPath(os.path.realpath(target))
    return target.with_name(f".{target.name}.lock")


@contextmanager
def save_lock(location: str | os.PathLike):
    """Hold the advisory lock of the project at ``location`` (``fcntl.flock`` on
    ``.NAME.lock`` beside it, which holds the holder's pid and is removed afterwards) for the
    duration of the block; raises :class:`SaveLocked` at once when another process holds it.
    The kernel releases the lock of a process that dies; the file it leaves is removed by the
    next :func:`recover`.  Without ``fcntl`` (not POSIX) there is no lock."""
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    path = _lock_path(FsPath(location))
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise SaveLocked(f"cannot save: another process{who} is saving this project right now; "
                             "nothing was written, save again when it is done",
                             entry=str(location)) from None
        except BaseException:
            os.close(fd)
            raise
        try:  # the file may have been removed (and made anew) between our open and our lock
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
        yield
    finally:
        try:
            os.unlink(path)  # still ours: nobody else can hold it now
        except OSError:
            pass
        os.close(fd)


def _remove_stale_lock(target: FsPath) -> None:
    """Remove the lock file a killed saver left (nobody holds its lock)."""
    if fcntl is None:  # pragma: no cover
        return
    path = target.with_name(f".{target.name}.lock")
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if os.stat(path).st_ino == os.fstat(fd).st_ino:
            os.unlink(path)
    except OSError:
        pass  # held (a save is running, maybe our own) or gone
    finally:
        os.close(fd)


# ------------------------------------------------------------------ temporaries and recovery
# Every temporary we make beside a target NAME is called ".NAME.PID.KIND.tmp" (PID: the saving
# process; KIND: "XXXXXXXX" for a file, "new-XXXXXXXX" / "old-XXXXXXXX" for the two folders of a
# folder swap).  A temporary whose process is gone is stale: the next open or save of NAME
# removes it, after finishing an interrupted folder swap.

def _temp_prefix(target: FsPath) -> str:
    return f".{target.name}.{os.getpid()}."


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # somebody else's live process
    return True


def _stale_temporaries(target: FsPath) -> list[tuple[FsPath, str]]:
    """Our temporaries beside ``target`` whose saving process is gone, with their KIND."""
    prefix = "." + target.name + "."
    out = []
    try:
        names = os.listdir(target.parent)
    except OSError:
        return []
    for n in names:
        if not (n.startswith(prefix) and n.endswith(".tmp")):
            continue
        pid_s, _, kind = n[len(prefix):-len(".tmp")].partition(".")
        if pid_s.isdigit() and kind:
            if _pid_alive(int(pid_s)):
                continue
        else:  # the unnamed temporaries of older versions: stale when an hour old
            try:
                if time.time() - os.lstat(target.parent / n).st_mtime < 3600:
                    continue
            except OSError:
                continue
            kind = ""
        out.append((target.parent / n, kind))
    return out


def _remove(path: FsPath) -> None:
    try:
        if stat.S_ISDIR(os.lstat(path).st_mode):
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.unlink(path)
    except FileNotFoundError:
        pass


def recover(location: str | os.PathLike) -> None:
    """Finish or undo a folder save that was interrupted, then remove stale temporaries of ours.

    A folder save renames NAME to ``.NAME.PID.old-X.tmp`` only once the complete new folder
    ``.NAME.PID.new-X.tmp`` exists, so: NAME missing with both present -> the new one becomes
    NAME; an ``old`` folder beside NAME -> its hidden entries (``.git`` ...) move into NAME and
    it goes.  Everything else of ours that is stale is removed.  Errors are ignored (a read-only
    place is still readable)."""
    try:
        target = FsPath(os.path.realpath(location))
        if not target.name:
            return
        _remove_stale_lock(target)
        stale = _stale_temporaries(target)
        if not stale:
            return
        by_name = {p.name: (p, kind) for p, kind in stale}
        for p, kind in stale:
            if not kind.startswith("old-"):
                continue
            new = p.with_name(p.name.replace(".old-", ".new-", 1))
            if not os.path.lexists(target):
                if new.name in by_name and new.is_dir():
                    os.rename(new, target)
                else:
                    os.rename(p, target)  # nothing newer: the old one comes back
                    continue
                _fsync_dir(target.parent)
            if target.is_dir():
                _carry_hidden(p, target)
            _remove(p)
        for p, _kind in stale:
            if os.path.lexists(p):
                _remove(p)
    except OSError:
        pass


def _carry_hidden(old: FsPath, new: FsPath) -> None:
    """Move what the reader skips (hidden entries such as ``.git``) from ``old`` into ``new``."""
    todo = [""]
    while todo:
        rel = todo.pop()
        try:
            listing = list(os.scandir(old / rel if rel else old))
        except OSError:
            continue
        for e in listing:
            r = f"{rel}/{e.name}" if rel else e.name
            if e.name.startswith("."):
                dest = new / r
                if not os.path.lexists(dest) and dest.parent.is_dir():
                    os.rename(e.path, dest)
            elif e.is_dir(follow_symlinks=False) and (new / r).is_dir():
                todo.append(r)


def _fsync_dir(path: FsPath) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_zip(location: FsPath, entries: dict[str, bytes]) -> None:
    location.parent.mkdir(parents=True, exist_ok=True)
    recover(location)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(location), suffix=".tmp", dir=location.parent)
    try:
        _set_mode(fd, location)
        with os.fdopen(fd, "wb") as f:
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
                for name, data in entries.items():
                    info = zipfile.ZipInfo(name, date_time=(2008, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    zf.writestr(info, data)
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, location)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write_folder(location: FsPath, entries: dict[str, bytes]) -> None:
    """All or nothing: the whole new folder is written and synced beside the old one, then the
    two are swapped with two renames; a crash between them is finished by :func:`recover`."""
    location = FsPath(os.path.realpath(location))
    location.parent.mkdir(parents=True, exist_ok=True)
    recover(location)
    exists = os.path.lexists(location)
    if exists and not location.is_dir():
        raise NotADirectoryError(20, f"{location.name} exists and is not a folder")
    umask = os.umask(0)
    os.umask(umask)
    new = FsPath(tempfile.mkdtemp(prefix=_temp_prefix(location) + "new-", suffix=".tmp", dir=location.parent))
    old = new.with_name(new.name.replace(".new-", ".old-", 1))
    swapped = False
    try:
        os.chmod(new, (os.stat(location).st_mode & 0o7777) if exists else (0o777 & ~umask))
        dirs = {new}
        for name, data in entries.items():
            target = new / name
            if not target.parent.is_dir():
                target.parent.mkdir(parents=True, exist_ok=True)
                for p in target.parents:
                    if p == new:
                        break
                    dirs.add(p)
            try:
                mode = os.stat(location / name).st_mode & 0o7777
            except OSError:
                mode = 0o666 & ~umask
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for d in dirs:
            _fsync_dir(d)
        if exists:
            os.rename(location, old)
            _fsync_dir(location.parent)
        os.rename(new, location)
        swapped = True
        _fsync_dir(location.parent)
        if exists:
            _carry_hidden(old, location)
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        if not swapped:
            if exists and not os.path.lexists(location) and os.path.isdir(old):
                os.rename(old, location)
            shutil.rmtree(new, ignore_errors=True)
        raise


def _set_mode(fd: int, target: FsPath) -> None:
    """Give the temporary file the mode the target has (or a new file would get): mkstemp's 0600
    would otherwise make every saved project private to its owner."""
    try:
        mode = os.stat(target).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    if hasattr(os, "fchmod"):
        os.fchmod(fd, mode)


def atomic_write(target: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``target`` so that a crash leaves either the old or the new file."""
    target = FsPath(target)
    recover(target)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(target), suffix=".tmp", dir=target.parent)
    try:
        _set_mode(fd, target)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise

