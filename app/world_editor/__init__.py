"""The World editor (the thesis's figure 29): edit the wall, blocks, robot footprint, start and goal.

``WorldEditor(engine, parent=None)`` is a QMainWindow over a :class:`core.engine.MobileRobotEngine`.
"""
try:  # PySide6 6.12 on Python 3.11 leaks references of None on every void Qt call
    from ..rrt_refguard import protect as _protect
except ImportError:  # pragma: no cover - the guard moved; the same few lines
    import ctypes
    import sys

    def _protect():
        if sys.version_info >= (3, 12) or hasattr(sys, "gettotalrefcount"):
            return False
        for obj in (None, True, False):
            refcnt = ctypes.c_ssize_t.from_address(id(obj))
            if refcnt.value < (1 << 40):
                refcnt.value += 1 << 40
        return True

_protect()

from .window import WorldEditor  # noqa: E402

__all__ = ["WorldEditor"]
