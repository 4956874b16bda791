"""Files on disk, for every module that reads or writes one.

Owns:

* the one rule for a file the user names as **input** (:func:`read_input`, :func:`open_regular`):
  a regular file (never a device, FIFO, socket or folder), opened without blocking, read with a
  size limit;
* the one rule for an **output** path (:func:`check_output`): symbolic links are followed (the
  link's target is written, the link stays), devices, FIFOs, sockets and folders are refused;
* atomic writes (:func:`atomic_write`) and writing a project's entries as an archive or a
  folder (:func:`write_zip`, :func:`write_folder`), refusing to replace what the project did
  not write unless told to (``overwrite=True``);
* the save lock (:func:`save_lock`: ``.NAME.lock``, made with ``O_CREAT|O_EXCL|O_NOFOLLOW``);
* our temporaries and crash recovery (:func:`recover`, run by saves only, never by a read).

Every temporary beside a target NAME is called ``.NAME.PID.mrs-KIND.tmp`` (KIND ``XXXXXXXX`` for
a file, ``new-XXXXXXXX`` / ``old-XXXXXXXX`` for the two folders of a folder swap); a new folder
also holds the marker file ``.mrs-save`` from its first moment until the swap is complete.
Nothing else is ever removed.

The input and output rules, atomic writes and the naming of our temporaries themselves live in
``canopen.files`` (standard library only: the EDS and trace readers and the telemetry writer of
``canopen`` use them, and ``canopen`` never imports ``core``); this module names the path in
their refusals (:class:`PathRefused`, text cleaned) and adds the project's recovery.
"""
from __future__ import annotations

import errno
import io
import os
import shutil
import stat
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path as FsPath

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX (Windows): saves are not locked there
    fcntl = None

from canopen import clock
import canopen.files as _files
from canopen.files import FileRefused, kind as _kind, open_regular, read_bounded, read_regular  # noqa: F401  (the input rule; sources.py takes these from here)
from canopen.files import is_own_file as _is_file, pid_alive as _pid_alive, set_mode as _set_mode
from core.world.issues import ProjectError
from core.world.text import clean

#: the marker file a new project folder holds until its save is complete
MARKER = ".mrs-save"
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_NONBLOCK = getattr(os, "O_NONBLOCK", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)


class PathRefused(OSError):
    """A path the user named is not something we may read or write (a device, a FIFO, a folder,
    a file the project did not write, too large ...).  An ``OSError`` whose ``strerror`` is the
    whole message, so every caller that reports ``OSError`` reports it."""

    def __init__(self, message: str, path: str | os.PathLike | None = None):
        super().__init__(errno.EINVAL, message)
        self.path = None if path is None else os.fspath(path)

    def __str__(self) -> str:
        return self.strerror


def reason(e: BaseException) -> str:
    return clean(getattr(e, "strerror", None) or e or type(e).__name__)


def read_input(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """The bytes of the file the user named: refused with :class:`PathRefused` when it is not a
    regular file (checked before it is opened, and again on the open descriptor) or larger than
    ``limit`` bytes; other ``OSError`` as the system gives them.  Never blocks, never reads more
    than ``limit + 1`` bytes.  The rule itself is ``canopen.files.read_regular`` (the EDS and
    trace readers use it too); this names the path in the refusal."""
    try:
        return read_regular(path, limit, what)
    except FileRefused as e:
        raise PathRefused(e.strerror, path if os.fspath(path) else None) from None


def check_output(path: str | os.PathLike, what: str = "file") -> FsPath:
    """The path to write for the output ``path`` the user named: symbolic links resolved (so the
    link's target is written and the link stays), refused with :class:`PathRefused` when it is
    empty, when it exists and is not a regular file (a device, a FIFO, a socket, a folder), or
    when its folder does not exist.  The one rule for every output path (``--out``, ``--csv``,
    ``--log``, the studio's exports, project saves)."""
    try:  # the rule itself is canopen.files.check_output (the telemetry writer uses it too)
        return _files.check_output(path, what, show=clean)
    except FileRefused as e:
        raise PathRefused(e.strerror, path if os.fspath(path).strip() else None) from None


# ------------------------------------------------------------------ the save lock

class SaveLocked(ProjectError):
    """Another process is saving the same project right now."""


def _lock_path(target: FsPath) -> FsPath:
    target = FsPath(os.path.realpath(target))
    return target.with_name(f".{target.name}.lock")


def _ours(fd: int) -> bool:
    """A lock file of ours: a regular file with one link, holding nothing but a pid."""
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1 or st.st_size > 32:
        return False
    content = os.pread(fd, 33, 0).strip()
    return content == b"" or content.isdigit()


@contextmanager
def save_lock(location: str | os.PathLike):
    """Hold the advisory lock of the project at ``location`` (``fcntl.flock`` on
    ``.NAME.lock`` beside it, created with ``O_CREAT|O_EXCL|O_NOFOLLOW``, which holds the
    holder's pid and is removed afterwards) for the duration of the block; raises
    :class:`SaveLocked` at once when another process holds it.  A lock file a killed saver left
    (nobody holds it, it holds only a pid) is taken over; anything else by that name (a symbolic
    link, a file with other content or other links) is refused, never opened for writing.
    Without ``fcntl`` (not POSIX) there is no lock."""
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    path = _lock_path(FsPath(location))

    def in_the_way(why: str):
        return ProjectError(f"cannot save: {clean(path.name)} is in the way ({why}; not made by this program); "
                            "nothing was written: remove it or save elsewhere", entry=str(location))

    for _ in range(100):  # each round loses a race against another saver; bounded
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC, 0o644)
        except FileExistsError:
            try:  # a lock file exists: held by a live saver, or left by a dead one
                fd = os.open(path, os.O_RDWR | _NOFOLLOW | _NONBLOCK | _CLOEXEC)
            except FileNotFoundError:
                continue
            except OSError as e:
                if e.errno == errno.ELOOP:
                    raise in_the_way("a symbolic link") from None
                raise
            try:
                if not _ours(fd):
                    raise in_the_way("not a lock file of ours")
            except BaseException:
                os.close(fd)
                raise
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
            same = os.lstat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    else:  # pragma: no cover - a hundred lost races in a row
        raise SaveLocked("cannot save: the lock file keeps changing; nothing was written", entry=str(location))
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
    """Remove the lock file a killed saver left (nobody holds its lock, it holds only a pid)."""
    if fcntl is None:  # pragma: no cover
        return
    path = target.with_name(f".{target.name}.lock")
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW | _NONBLOCK | _CLOEXEC)
    except OSError:
        return
    try:
        if _ours(fd):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if os.lstat(path).st_ino == os.fstat(fd).st_ino:
                os.unlink(path)
    except OSError:
        pass  # held (a save is running, maybe our own) or gone
    finally:
        os.close(fd)


# ------------------------------------------------------------------ temporaries and recovery

_temp_prefix = _files.temp_prefix


def _temporaries(target: FsPath, *, stale: bool = True) -> list[tuple[FsPath, str]]:
    """Our temporaries beside ``target`` (only names of our pattern; with ``stale``, only those
    whose saving process is gone), with their KIND (``canopen.files.temporaries``)."""
    return [(p, k) for p, k, _pid in _files.temporaries(target, stale=stale)]


def remove_temporaries_of(location: str | os.PathLike, pid: int) -> list[FsPath]:
    """Remove the temporary files of ours that the ended process ``pid`` left beside the output
    ``location`` (a writer killed inside :func:`atomic_write`; ``mrs plan``'s supervisor calls
    this once its worker is gone, before reaping it, so that the pid cannot have been reused).
    Only names ``.NAME.PID.mrs-XXXXXXXX.tmp`` with that pid, only regular files with one link;
    nothing else, and never the folders of a folder save.  Returns what was removed."""
    try:
        target = FsPath(os.path.realpath(location))
    except (OSError, ValueError):
        return []
    return _files.remove_temporary_files(target, pid=pid) if target.name else []


def _is_dir(path: FsPath) -> bool:
    try:
        return stat.S_ISDIR(os.lstat(path).st_mode)
    except OSError:
        return False


def _has_marker(folder: FsPath) -> bool:
    return _is_dir(folder) and _is_file(folder / MARKER)


#: how long a reader waits for a folder swap to end, and a swap for the readers of the old folder
#: (each a short, bounded read) to finish: rounds of a growing pause, about 10 s in all
_WAIT_ROUNDS = 200


def _flock_waiting(fd: int, how: int) -> bool:
    """``flock(fd, how)``, waiting a bounded while (never forever: a stopped process may hold
    it); False when it was not granted."""
    if fcntl is None:  # pragma: no cover - not POSIX
        return True
    for k in range(_WAIT_ROUNDS):
        try:
            fcntl.flock(fd, how | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            clock.sleep(min(0.001 * (k + 1), 0.1))
        except OSError:
            return False
    return False


def hold_for_reading(folder: str | os.PathLike) -> int | None:
    """An open descriptor of the project folder ``folder`` holding a shared ``flock`` on it, so
    that no save swaps it away while it is read (:func:`write_folder` takes the exclusive lock
    of the old folder for its two renames); None when it is not a folder.  The descriptor also
    keeps the folder's inode from being reused, so a reader can tell whether ``folder`` still
    names it.  Nothing is written."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | _CLOEXEC)
    except OSError:
        return None
    try:
        if not stat.S_ISDIR(os.fstat(fd).st_mode):
            os.close(fd)
            return None
    except OSError:
        os.close(fd)
        return None
    _flock_waiting(fd, fcntl.LOCK_SH if fcntl is not None else 0)
    return fd


def saving_beside(location: str | os.PathLike) -> bool:
    """Whether a live process has a folder save of ours under way beside ``location``."""
    target = FsPath(os.path.realpath(location))
    return bool(target.name) and any(k.startswith(("new-", "old-")) for _p, k in _temporaries(target, stale=False)
                                     if _pid_alive(int(_p.name[len(target.name) + 2:].split(".", 1)[0])))


def interrupted_swap(location: str | os.PathLike) -> FsPath | None:
    """Where the project NAME is while a killed folder save left it between its two renames
    (NAME missing, the complete new folder beside it), for a reader that must not repair
    anything; None when there is no such swap."""
    target = FsPath(os.path.realpath(location))
    if os.path.lexists(target) or not target.name:
        return None
    temps = dict((p.name, (p, k)) for p, k in _temporaries(target))  # a live saver's: wait for it instead
    for p, kind in temps.values():
        if kind.startswith("old-"):
            new = p.with_name(p.name.replace(".mrs-old-", ".mrs-new-", 1))
            return new if _has_marker(new) else p
    return None


def recover(location: str | os.PathLike) -> None:
    """Finish or undo a folder save that was interrupted, then remove stale temporaries of
    ours.  Run by saves (never by a read: reading changes nothing on disk).

    A folder save renames NAME to ``.NAME.PID.mrs-old-X.tmp`` only once the complete new folder
    ``.NAME.PID.mrs-new-X.tmp`` (holding the marker ``.mrs-save``) exists, so: NAME missing with
    both present -> the new one becomes NAME; an ``old`` folder beside a NAME that holds the
    marker (the swap was done, the clean-up was not) -> its hidden entries (``.git`` ...) move
    into NAME and it goes.  A stale ``new`` folder (holding the marker) and a stale temporary
    file of ours go.  Anything else -- a name of another pattern, an ``old`` folder beside a
    NAME that is not ours, a ``new`` folder without the marker -- is left alone.  Errors are
    ignored (a read-only place is still readable)."""
    try:
        target = FsPath(os.path.realpath(location))
        if not target.name:
            return
        _remove_stale_lock(target)
        stale = _temporaries(target)
        for p, kind in stale:
            if not kind.startswith("old-") or not _is_dir(p):
                continue
            new = p.with_name(p.name.replace(".mrs-old-", ".mrs-new-", 1))
            if not os.path.lexists(target):
                if _has_marker(new):
                    os.rename(new, target)
                else:
                    os.rename(p, target)  # nothing newer: the old one comes back
                    continue
                _fsync_dir(target.parent)
            if _has_marker(target):
                _carry_hidden(p, target)
                shutil.rmtree(p, ignore_errors=True)
        for p, kind in stale:
            if not os.path.lexists(p):
                continue
            if kind.startswith("new-"):
                if _has_marker(p):
                    shutil.rmtree(p, ignore_errors=True)
                elif _is_dir(p):
                    try:  # killed before the marker was written: empty, so nothing is lost
                        os.rmdir(p)
                    except OSError:
                        pass
            elif not kind.startswith("old-") and _is_file(p):
                os.unlink(p)
        if _has_marker(target) and not any(k.startswith("old-") for _p, k in _temporaries(target, stale=False)):
            os.unlink(target / MARKER)  # the last step of a finished swap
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
                if e.name != MARKER and not os.path.lexists(dest) and dest.parent.is_dir():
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


# ------------------------------------------------------------------ what may be replaced

def _is_project_archive(path: FsPath) -> bool:
    try:
        f = open_regular(path)
        if f is None:
            return False
        with f, zipfile.ZipFile(f) as zf:
            return any(i.filename == "project.xml" for i in zf.infolist()[:10_000])
    except Exception:  # noqa: BLE001 - any damage: not (recognisably) a project
        return False


def _foreign_files(folder: FsPath, entries: dict[str, bytes]) -> list[str]:
    """The non-hidden names in ``folder`` that a project folder would not hold: everything when
    it has no ``project.xml`` (it is not a project folder), else nothing (every file of a
    project folder is the project's, read as one of its entries)."""
    try:
        names = sorted(n for n in os.listdir(folder) if not n.startswith("."))
    except OSError:
        return []
    if not names or "project.xml" in names and _is_file(folder / "project.xml"):
        return []
    return names


def refuse_foreign(location: FsPath, folder: bool, entries: dict[str, bytes]) -> None:
    """Raise :class:`PathRefused` when saving to ``location`` would replace or delete what no
    project wrote: a folder that is not a project folder (it holds files and no project.xml), a
    file that is not a project archive, a folder where an archive goes or the other way round."""
    try:
        st = os.stat(location)
    except FileNotFoundError:
        return
    if folder:
        if not stat.S_ISDIR(st.st_mode):
            raise PathRefused(f"{_kind(st.st_mode) if not stat.S_ISREG(st.st_mode) else 'a file'} is there, "
                              "not a project folder; refused (nothing was written)", location)
        foreign = _foreign_files(location, entries)
        if foreign:
            shown = ", ".join(clean(n, 60) for n in foreign[:5]) + (" ..." if len(foreign) > 5 else "")
            raise PathRefused(f"the folder is not a project folder (it holds {shown} and no project.xml); "
                              "saving would delete those files, so nothing was written: save into a new or "
                              "empty folder (or overwrite it explicitly)", location)
        return
    if not stat.S_ISREG(st.st_mode):
        raise PathRefused(f"{_kind(st.st_mode)}; refused (a project archive is written only to a regular file)",
                          location)
    if st.st_size and not _is_project_archive(location):
        raise PathRefused("the file there is not a project archive; nothing was written: save under another "
                          "name (or overwrite it explicitly)", location)


# ------------------------------------------------------------------ writing

def write_zip(location: FsPath, entries: dict[str, bytes]) -> None:
    """The entries as a ZIP archive at ``location``, atomically (a temporary beside it, synced,
    renamed over it)."""
    location = FsPath(os.path.realpath(location))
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


def write_folder(location: FsPath, entries: dict[str, bytes]) -> None:
    """All or nothing: the whole new folder is written and synced beside the old one (holding
    the marker from its first moment), then the two are swapped with two renames, the old one
    removed and the marker last; a crash anywhere is finished by :func:`recover`, and a reader
    in between sees the old or the new project (``core.world.sources``)."""
    location = FsPath(os.path.realpath(location))
    location.parent.mkdir(parents=True, exist_ok=True)
    recover(location)
    exists = os.path.lexists(location)
    if exists and not location.is_dir():
        raise NotADirectoryError(20, f"{location.name} exists and is not a folder")
    umask = os.umask(0)
    os.umask(umask)
    new = FsPath(tempfile.mkdtemp(prefix=_temp_prefix(location) + "new-", suffix=".tmp", dir=location.parent))
    old = new.with_name(new.name.replace(".mrs-new-", ".mrs-old-", 1))
    swapped = False
    try:
        fd = os.open(new / MARKER, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(f"a folder save of Mobile Robot Studio in progress (pid {os.getpid()})\n".encode("ascii"))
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
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW, mode)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for d in dirs:
            _fsync_dir(d)
        guard = None
        if exists:  # readers of the old folder finish first; new readers wait for the renames
            guard = os.open(location, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | _CLOEXEC)
        try:
            if guard is not None and not _flock_waiting(guard, fcntl.LOCK_EX if fcntl is not None else 0):
                raise PathRefused("cannot save: the folder is being read and does not become free; nothing "
                                  "was written, save again", location)
            # rename() silently replaces an empty folder at its destination: neither name may hold
            # anything we did not make (another process's folder planted there meanwhile)
            if exists:
                if os.path.lexists(old):
                    raise PathRefused(f"{old.name} appeared beside the project; nothing was written", old)
                os.rename(location, old)
                _fsync_dir(location.parent)
            if os.path.lexists(location):
                raise PathRefused("something else appeared at the project's name while saving; "
                                  "nothing was written", location)
            os.rename(new, location)
            swapped = True
        finally:
            if guard is not None:
                os.close(guard)
        _fsync_dir(location.parent)
        if exists:
            _carry_hidden(old, location)
            shutil.rmtree(old, ignore_errors=True)
        os.unlink(location / MARKER)
    except BaseException:
        if not swapped:
            if exists and not os.path.lexists(location) and os.path.isdir(old):
                os.rename(old, location)
            shutil.rmtree(new, ignore_errors=True)
        raise


def atomic_write(target: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``target`` so that a crash leaves either the old or the new file.  The
    output rule of :func:`check_output` applies: a symbolic link's target is written (the link
    stays); a device, FIFO, socket or folder is refused with :class:`PathRefused` (an
    ``OSError``).  The write itself is ``canopen.files.atomic_write``; here it runs the
    project's recovery first (:func:`recover`) and names the path in a refusal."""
    try:
        _files.atomic_write(target, data, show=clean, before=recover)
    except FileRefused as e:
        raise PathRefused(e.strerror, target if os.fspath(target).strip() else None) from None


# names of the first split, kept for callers inside core.world
_read_bounded, _reason, _open_regular = read_bounded, reason, open_regular
_write_zip, _write_folder = write_zip, write_folder
