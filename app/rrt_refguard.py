"""Work-around for a reference-count bug of PySide6 6.12 on Python 3.11.

Measured in this environment (PySide6-Essentials 6.12.0, CPython 3.11.7): every call of a
Qt method that returns ``void`` (``QWidget.update()``, ``QTimer.setInterval()``,
``QGraphicsPathItem.setPath()`` ...) *decrements* the reference count of ``None`` once without
having incremented it.  After a few thousand such calls (``sys.getrefcount(None)`` starts near
4 500) CPython aborts with ``Fatal Python error: none_dealloc: deallocating None``, typically
while the Build RRT window animates a tree.  Python 3.12+ makes ``None``/``True``/``False``
immortal, so the bug is harmless there.

:func:`protect` gives those three singletons a huge extra reference count (2**40) so that the
leak can never reach zero in the life of a process.  It does nothing on Python >= 3.12.  This
belongs in ``app/__init__.py`` (or PySide6 should be pinned to a version without the bug); it
lives here until the lead decides, and ``app.build_rrt`` calls it on import.
"""
from __future__ import annotations

import ctypes
import sys

_EXTRA = 1 << 40


def protect() -> bool:
    """Make ``None``, ``True`` and ``False`` effectively immortal; True when applied."""
    if sys.version_info >= (3, 12) or hasattr(sys, "gettotalrefcount"):  # immortal, or a debug build
        return False
    for obj in (None, True, False):
        refcnt = ctypes.c_ssize_t.from_address(id(obj))  # ob_refcnt is PyObject's first field
        if refcnt.value < _EXTRA:
            refcnt.value += _EXTRA
    return True


def protected() -> bool:
    return sys.version_info >= (3, 12) or sys.getrefcount(None) > _EXTRA // 2
