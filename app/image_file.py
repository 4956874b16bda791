"""Pictures the studio writes (screenshots, exported views): through the one output rule.

``QImage.save`` / ``QPixmap.save`` open the path themselves: a FIFO blocks them, a device node is
written into, a symlink is replaced.  :func:`save_image` encodes the picture in memory and writes
it with :func:`core.world.storage.atomic_write` (``check_output``: regular files only, symlinks
followed, atomically)."""
from __future__ import annotations

import os

from PySide6.QtCore import QBuffer, QByteArray, QIODevice

from core.world.storage import PathRefused, atomic_write, check_output


def save_image(image, path: str | os.PathLike, fmt: str | None = None) -> str:
    """Write ``image`` (a QImage or QPixmap) to ``path`` as ``fmt`` (default: the path's suffix,
    else PNG); returns the path written.  Raises :class:`PathRefused` / ``OSError`` with the reason."""
    target = check_output(path, "picture")
    fmt = (fmt or os.path.splitext(str(target))[1].lstrip(".") or "png").upper()
    data = QByteArray()
    buf = QBuffer(data)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    ok = image.save(buf, fmt)
    buf.close()
    if not ok:
        raise PathRefused(f"the picture cannot be encoded as {fmt}", path)
    atomic_write(target, bytes(data.data()))
    return str(target)
