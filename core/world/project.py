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
from pathlib import Path as FsPath

from core.world.issues import ProjectError, ProjectIssue
from core.world.model import Project
from core.world.reader import load_project, path_from_xml, read_project
from core.world.sources import (FORMAT_VERSION, MAX_ENTRIES, MAX_ENTRY_BYTES, MAX_MAGNITUDE, MAX_TOTAL_BYTES,
                                MAX_XML_BYTES, safe_name)
from core.world.storage import (SaveLocked, _reason, _write_folder, _write_zip, atomic_write, recover,
                                save_lock)
from core.world.writer import (path_to_xml, path_xml, project_entries, resources_xml, robot_xml,
                               world_xml)

__all__ = ["FORMAT_VERSION", "MAX_ENTRIES", "MAX_ENTRY_BYTES", "MAX_MAGNITUDE", "MAX_TOTAL_BYTES", "MAX_XML_BYTES",
           "ProjectError", "ProjectIssue", "SaveLocked", "atomic_write", "load_project", "path_from_xml",
           "path_to_xml", "path_xml", "project_entries", "read_project", "recover", "resources_xml", "robot_xml",
           "safe_name", "save_lock", "save_project", "world_xml"]


def save_project(project: Project, location: str | os.PathLike, *, folder: bool | None = None) -> None:
    """Write ``project`` atomically to a ``.mrp`` archive or (``folder=True``, or an existing
    folder, or a name without ``.mrp``) an unpacked folder: a crash at any moment leaves the old
    project or the new one, whole (a folder is written beside the old one and swapped in with
    renames; :func:`recover` finishes or undoes an interrupted swap on the next open or save).
    Two processes saving one project at the same time are kept apart by an advisory lock
    (:func:`save_lock`): the second gets a ``ProjectError`` saying so, and nothing is written."""
    location = FsPath(location)
    if folder is None:
        folder = location.is_dir() or location.suffix.lower() != ".mrp"
    try:
        entries = project_entries(project)
    except RecursionError:
        raise ProjectError("cannot save: elements nested too deep", entry=str(location)) from None
    try:
        location.parent.mkdir(parents=True, exist_ok=True)
        with save_lock(location):
            if folder:
                _write_folder(location, entries)
            else:
                _write_zip(location, entries)
    except OSError as e:
        raise ProjectError(f"cannot save: {_reason(e)}", entry=str(location)) from None
    project.source = str(location)

