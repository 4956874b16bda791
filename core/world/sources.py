"""The entries of a project, read from a ``.mrp`` archive or an unpacked folder with bounds:
no member outside the archive, no symbolic link followed, no special file opened, at most
``MAX_ENTRIES`` entries of ``MAX_ENTRY_BYTES`` each and ``MAX_TOTAL_BYTES`` in all.  Owns the
limits of a project's size and the one rule for a member's name (:func:`safe_name`).
"""
from __future__ import annotations

import os
import posixpath
import stat
import zipfile
import zlib
from pathlib import Path as FsPath
from typing import Callable

from core.world.issues import ProjectError, ProjectIssue
from core.world.storage import open_regular as _open_regular, read_bounded as _read_bounded, reason as _reason

FORMAT_VERSION = 1
MAX_ENTRY_BYTES = 64 * 1024 * 1024  # one entry, unpacked
MAX_TOTAL_BYTES = 256 * 1024 * 1024  # the whole archive, unpacked
MAX_ENTRIES = 10_000
MAX_XML_BYTES = 32 * 1024 * 1024
#: the largest magnitude of any number in a project (metres, degrees, m/s ...): a world is a
#: floor plan, a few km at most; 1e5 m leaves room and keeps areas, grids and JSON finite
MAX_MAGNITUDE = 1e5
#: what reading a damaged archive member can raise (zipfile lets each codec's errors through)
_UNPACK_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError, RuntimeError,
                  NotImplementedError, ValueError, OverflowError, IndexError, KeyError, LookupError)



def safe_name(name: str) -> str | None:
    """The normalised member name, or None when it would leave the archive (or could not be a
    file name: a NUL byte, or text that is not UTF-8)."""
    if not name or name.startswith(("/", "\\")) or "\\" in name or (len(name) > 1 and name[1] == ":"):
        return None
    if "\x00" in name or not _utf8(name):
        return None
    norm = posixpath.normpath(name)
    if norm.startswith("..") or norm.startswith("/") or norm == ".":
        return None
    if any(part == ".." for part in name.split("/")):
        return None
    return norm



_safe_name = safe_name


def _utf8(name: str) -> bool:
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:  # a folder's name that is not UTF-8 comes as lone surrogates
        return False
    return True


def name_clashes(names) -> list[ProjectIssue]:
    """``textures`` and ``textures/t.png`` cannot both be entries: a folder cannot hold them (the
    one would be a file and a folder at once)."""
    names = set(names)
    out = []
    for n in sorted(names):
        parts = n.split("/")
        for k in range(1, len(parts)):
            prefix = "/".join(parts[:k])
            if prefix in names:
                out.append(ProjectIssue(prefix, None, f"is a file and also the folder of {n!r}; refused "
                                                      "(a project folder could not hold both)"))
                break
    return out


def hidden_names(names) -> list[ProjectIssue]:
    """Entries a folder project cannot hold: a name with a part starting with ``.`` is skipped
    when a folder is read (``.git``, our temporaries), so it would be lost on the way back."""
    return [ProjectIssue(n, None, "a name starting with '.' is skipped when a project folder is read, so a "
                                  "folder save would lose it; refused (rename it, or save as .mrp)")
            for n in sorted(names) if any(part.startswith(".") for part in n.split("/"))]

class _Source:
    """The entries of an archive or a folder, read lazily with size limits."""

    def __init__(self, location: FsPath):
        self.location = location
        self.label = location.name or str(location)
        self.entries: dict[str, Callable[[], bytes]] = {}
        self.sizes: dict[str, int] = {}
        self.verb = "cannot unpack"  # "cannot read" for a folder
        self._files: list = []  # what close() closes (an archive's file and ZipFile)

    def close(self) -> None:
        for f in self._files:
            try:
                f.close()
            except OSError:
                pass
        self._files.clear()

    @classmethod
    def from_entries(cls, entries: dict[str, bytes], label: str, issues: list[ProjectIssue]) -> "_Source":
        """The entries a save is about to write, as the reader would see them on disk: the one
        set of rules for reading and saving (every save is read back from memory first)."""
        src = cls(FsPath(label))
        for raw, data in entries.items():
            name = safe_name(raw)
            if name is None:
                issues.append(ProjectIssue(raw, None, "an entry name outside the project, not UTF-8, or with a "
                                                      "NUL byte; refused"))
                continue
            if name != raw or name in src.entries:
                issues.append(ProjectIssue(raw, None, f"the project would hold {name!r} twice; refused"))
                continue
            src._add(name, len(data), "entry is", issues, lambda data=data: data)
        issues.extend(name_clashes(src.entries))
        return src

    @classmethod
    def open(cls, location: FsPath, issues: list[ProjectIssue]) -> "_Source | None":
        src = cls(location)
        if src._open(issues) is None:
            src.close()
            return None
        return src

    def _open(self, issues: list[ProjectIssue]) -> "_Source | None":
        src, location = self, self.location
        try:
            st = os.stat(location)  # never blocks, not even on a FIFO
        except FileNotFoundError:
            issues.append(ProjectIssue(src.label, None, "no such file or folder"))
            return None
        except (OSError, ValueError) as e:
            issues.append(ProjectIssue(src.label, None, f"cannot read: {_reason(e)}"))
            return None
        if stat.S_ISDIR(st.st_mode):
            src.verb = "cannot read"
            return src if src._open_folder(issues) else None
        if not stat.S_ISREG(st.st_mode):
            issues.append(ProjectIssue(src.label, None, "not a regular file or folder (a device, FIFO or socket); "
                                       "refused"))
            return None
        try:
            # opened without blocking and checked again: it may have become a FIFO since stat()
            f = _open_regular(location)
            if f is None:
                issues.append(ProjectIssue(src.label, None, "not a regular file; refused"))
                return None
            src._files.append(f)
            zf = zipfile.ZipFile(f)
            src._files.insert(0, zf)
            infos = zf.infolist()
        except zipfile.BadZipFile:
            issues.append(ProjectIssue(src.label, None, "not a project file: a .mrp must be a ZIP archive"))
            return None
        except OSError as e:
            issues.append(ProjectIssue(src.label, None, f"cannot read: {_reason(e)}"))
            return None
        except UnicodeDecodeError:
            issues.append(ProjectIssue(src.label, None, "damaged archive: a member name flagged UTF-8 is not UTF-8"))
            return None
        except _UNPACK_ERRORS as e:
            issues.append(ProjectIssue(src.label, None, f"damaged archive: {_reason(e)}"))
            return None
        if len(infos) > MAX_ENTRIES:
            issues.append(ProjectIssue(src.label, None, f"the archive has more than {MAX_ENTRIES} entries"))
            return None
        total = 0
        ok = True
        for info in infos:
            raw = info.filename
            if not raw:
                issues.append(ProjectIssue(src.label, None, "the archive has a member with an empty name; refused"))
                ok = False
                continue
            if raw.endswith("/"):
                continue  # a folder entry
            name = _safe_name(raw)
            if name is None:
                issues.append(ProjectIssue(raw, None, "archive member would unpack outside the project "
                                           "(absolute name or '..'); refused"))
                ok = False
                continue
            if name in src.entries:
                also = f" (also as {raw!r})" if raw != name else ""
                issues.append(ProjectIssue(raw, None, f"the archive holds {name!r} twice{also}; refused"))
                ok = False
                continue
            if not src._add(name, info.file_size, "entry unpacks to", issues,
                            lambda info=info, name=name: _read_member(zf, info, name)):
                ok = False
                continue
            total += info.file_size
        if total > MAX_TOTAL_BYTES:
            issues.append(ProjectIssue(src.label, None, f"the archive unpacks to more than {MAX_TOTAL_BYTES // 2**20} MiB; refused"))
            return None
        clashes = name_clashes(src.entries)
        if clashes:
            issues.extend(clashes)
            ok = False
        return src if ok or src.entries else None

    def _add(self, name: str, size: int, what: str, issues: list[ProjectIssue],
             reader: Callable[[], bytes]) -> bool:
        """Admit one entry of ``size`` bytes (the size rule of archives and folders alike)."""
        if size > MAX_ENTRY_BYTES:
            issues.append(_too_big(name, f"{what} {size // 2**20} MiB"))
            return False
        self.sizes[name] = size
        self.entries[name] = reader
        return True

    def _open_folder(self, issues: list[ProjectIssue]) -> bool:
        """Walk the folder (no symbolic link followed, hidden entries skipped), refusing what is too
        big or cannot be read; an unreadable sub-folder is an error, not a silent gap."""
        total = 0
        todo = [""]
        ok = True
        while todo:
            rel_dir = todo.pop()
            here = self.location / rel_dir if rel_dir else self.location
            try:
                with os.scandir(here) as it:
                    listing = sorted(it, key=lambda e: e.name)
            except OSError as e:
                issues.append(ProjectIssue(rel_dir or self.label, None, f"cannot read the folder: {_reason(e)}"))
                ok = False
                continue
            for e in listing:
                rel = f"{rel_dir}/{e.name}" if rel_dir else e.name
                if e.name.startswith("."):
                    continue  # .git and friends, our own temporaries
                if not _utf8(rel):
                    issues.append(ProjectIssue(rel, None, "the file name is not UTF-8 text (a project's names "
                                                          "are UTF-8); rename it"))
                    ok = False
                    continue
                try:
                    if e.is_symlink():
                        issues.append(ProjectIssue(rel, None, "symbolic links are not followed"))
                        continue
                    if e.is_dir(follow_symlinks=False):
                        todo.append(rel)
                        continue
                    st = e.stat(follow_symlinks=False)
                except OSError as err:
                    issues.append(ProjectIssue(rel, None, f"cannot read: {_reason(err)}"))
                    ok = False
                    continue
                if not stat.S_ISREG(st.st_mode):
                    issues.append(ProjectIssue(rel, None, "not a regular file (a device, FIFO or socket); refused"))
                    ok = False
                    continue
                if not self._add(rel, st.st_size, "file is", issues,
                                 lambda p=FsPath(e.path), rel=rel: _read_file(p, rel)):
                    ok = False
                    continue
                total += st.st_size
                if len(self.entries) > MAX_ENTRIES:
                    issues.append(ProjectIssue(self.label, None, f"more than {MAX_ENTRIES} files"))
                    return False
                if total > MAX_TOTAL_BYTES:
                    issues.append(ProjectIssue(self.label, None, "the project folder is larger than "
                                               f"{MAX_TOTAL_BYTES // 2**20} MiB"))
                    return False
        return ok or bool(self.entries)


def _too_big(name: str, what: str) -> ProjectIssue:
    """The one rule for an entry's size, in archives and folders alike."""
    return ProjectIssue(name, None, f"{what}, more than the limit of {MAX_ENTRY_BYTES // 2**20} MiB; refused")



def _read_file(path: FsPath, rel: str) -> bytes:
    """Read a folder's file, never more than the limit even when it grew since the walk."""
    f = _open_regular(path, follow=False)
    if f is None:
        raise ProjectError([ProjectIssue(rel, None, "not a regular file; refused")])
    with f:
        data = _read_bounded(f, MAX_ENTRY_BYTES + 1)
    if len(data) > MAX_ENTRY_BYTES:
        raise ProjectError([_too_big(rel, "file has grown")])
    return data


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> bytes:
    """Read a member, never more than the limit even when its header lies about the size."""
    with zf.open(info) as f:
        data = _read_bounded(f, MAX_ENTRY_BYTES + 1)
    if len(data) > MAX_ENTRY_BYTES:
        raise ProjectError([_too_big(name, "entry unpacks to more than its header says")])
    return data

