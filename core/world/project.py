"""Projects on disk, the public face: ``NAME.mrp`` (a ZIP of XML documents) or an unpacked folder.

The format is ``docs/spec/project-format.md``, version 1.  Reading is safe for untrusted
files: no DTDs or entities (``core.world.safexml``), no member outside the archive, a bound on the
unpacked size.  Every problem found is collected and reported as ``ENTRY:LINE: message``
(:class:`ProjectError` holds them all).  Saving is atomic: the new file is written beside the
old one and then moved over it.

The work is done by the modules beside this one, each owning one concern:
``issues`` (ProjectIssue, ProjectError), ``sources`` (bounded archive and folder entries),
``reader`` (XML reading and checking), ``writer`` (XML writing), ``storage`` (atomic writes,
the save lock, recovery, opening user-named files).  This module owns :func:`save_project` and
re-exports the rest, so ``from core.world.project import X`` keeps working.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path as FsPath

from core.world.issues import ProjectError, ProjectIssue
from core.world.model import Project
from core.world.reader import entries_problems, load_project, path_from_xml, read_project
from core.world.reader import MAX_COUNTS_PER_REV, MIN_POSITIVE
from core.world.sources import (FORMAT_VERSION, MAX_ENTRIES, MAX_ENTRY_BYTES, MAX_MAGNITUDE, MAX_TOTAL_BYTES,
                                MAX_XML_BYTES, safe_name)
from core.world.storage import (PathRefused, SaveLocked, _reason, _write_folder, _write_zip, atomic_write,
                                check_output, read_input, recover, refuse_foreign, save_lock)
from core.world.writer import (path_to_xml, path_xml, project_entries, resources_xml, robot_xml,
                               world_xml)

__all__ = ["FORMAT_VERSION", "MAX_COUNTS_PER_REV", "MIN_POSITIVE", "MAX_ENTRIES", "MAX_ENTRY_BYTES", "MAX_MAGNITUDE", "MAX_TOTAL_BYTES", "MAX_XML_BYTES",
           "PathRefused", "ProjectError", "ProjectIssue", "SaveLocked", "check_output", "read_input", "atomic_write", "load_project", "path_from_xml",
           "path_to_xml", "path_xml", "project_entries", "read_project", "recover", "resources_xml", "robot_xml",
           "safe_name", "save_lock", "save_project", "world_xml"]


def save_project(project: Project, location: str | os.PathLike, *, folder: bool | None = None,
                 overwrite: bool = False) -> None:
    """Write ``project`` atomically to a ``.mrp`` archive or (``folder=True``, or an existing
    folder, or a name without ``.mrp``) an unpacked folder: a crash at any moment leaves the old
    project or the new one, whole (a folder is written beside the old one and swapped in with
    renames; :func:`recover` finishes or undoes an interrupted swap on the next save).
    Two processes saving one project at the same time are kept apart by an advisory lock
    (:func:`save_lock`): the second gets a ``ProjectError`` saying so, and nothing is written.

    Nothing that is not ours is hurt: a symbolic link is followed (its target is written, the
    link stays); a folder that is not a project folder, a file that is not a project archive, a
    device, FIFO or socket is refused unless ``overwrite`` (then only a regular file or a
    folder is replaced).  And whatever saves opens again: the entries are read back from memory
    with the reader's own rules first, and a project the reader would refuse (a description
    grown past the entry limit by escaping, an attribute flood, a name clash, a limit that
    does not survive the conversion) is refused with the reader's messages, nothing written."""
    if not os.fspath(location):
        raise ProjectError("cannot save: no file named (an empty name)", entry="project")
    given = location
    location = FsPath(os.path.realpath(location))
    if folder is None:
        folder = location.is_dir() or location.suffix.lower() != ".mrp"
    try:
        entries = project_entries(project)
    except RecursionError:
        raise ProjectError("cannot save: elements nested too deep", entry=str(location)) from None
    problems = entries_problems(entries, location.name, folder=folder)
    if problems:
        raise ProjectError([ProjectIssue(location.name, None, "cannot save: the project would not open again "
                                                              "(nothing was written):"), *problems])
    try:
        location.parent.mkdir(parents=True, exist_ok=True)
        with save_lock(location):
            if overwrite:
                try:
                    st = os.stat(location)
                except FileNotFoundError:
                    st = None
                if st is not None and not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
                    refuse_foreign(location, folder, entries)  # a device, FIFO, socket: never
            else:
                refuse_foreign(location, folder, entries)
            if folder:
                _write_folder(location, entries)
            else:
                _write_zip(location, entries)
    except OSError as e:
        raise ProjectError(f"cannot save: {_reason(e)}", entry=str(given)) from None
    project.source = str(given)
