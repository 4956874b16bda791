"""The maps' messages on the project's file rules: bounded, regular files only.

Every rule has one owner and is only translated here into a :class:`MapError` naming the file
and the field: the input rule (a regular file, never a device, FIFO, socket or folder, opened
without blocking, read up to a limit) is ``canopen.files.read_regular`` through
:func:`core.world.storage.read_input`; the output rule (no special file or folder, the folder
must exist, an empty name refused, symlinks followed to their target) is
:func:`core.world.storage.check_output`; the atomic write is :func:`core.world.storage.atomic_write`.
Only the maps' own rule lives here: a file that exists is replaced only with ``--force``.
"""
from __future__ import annotations

import os

from core.world.text import clean


class MapError(Exception):
    """Bad map input or output: ``FILE: field: message`` (the file and field named)."""

    def __init__(self, file: str | os.PathLike | None, message: str, field: str | None = None):
        self.file = None if file is None else os.fspath(file)
        self.field = field
        self.message = message
        where = clean(self.file) if self.file is not None else "mrs"
        super().__init__(f"{where}: {field + ': ' if field else ''}{clean(message)}")


def read_regular(path: str | os.PathLike, limit: int, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, or :class:`MapError`: the one
    input rule of the project (:func:`core.world.storage.read_input`) with the map's messages."""
    from core.world.storage import PathRefused, read_input

    path = os.fspath(path)
    try:
        return read_input(path, limit, what)
    except PathRefused as e:
        raise MapError(path, str(e)) from None
    except FileNotFoundError:
        raise MapError(path, f"the {what} does not exist") from None
    except OSError as e:
        raise MapError(path, f"cannot read the {what}: {e.strerror or e}") from None


def check_output(path: str | os.PathLike, *, force: bool = False, option: str = "--out") -> str:
    """``path`` (symlinks followed to their target) if it may be written, else :class:`MapError`:
    the project's output rule (:func:`core.world.storage.check_output`: no device, FIFO, socket
    or folder, the folder must exist), and an existing file only with ``force``."""
    from core.world.storage import PathRefused, check_output as storage_check

    path = os.fspath(path)
    try:
        target = storage_check(path, "map" if option == "--out" and path.lower().endswith((".yaml", ".yml", ".pgm")) else "file")
    except PathRefused as e:
        raise MapError(path if path.strip() else None, str(e), option) from None
    if target.exists() and not force:
        raise MapError(path, "the file exists; give --force to replace it", option)
    return str(target)


def write_file(target: str, data: bytes) -> None:
    """Write ``data`` to ``target`` (checked with :func:`check_output`) by the project's one
    atomic write (:func:`core.world.storage.atomic_write`: a temporary of ours beside it, checked
    again before the rename), so that a failure leaves the old file or none."""
    from core.world.storage import PathRefused, atomic_write

    try:
        atomic_write(target, data)
    except PathRefused as e:
        raise MapError(target, str(e)) from None
