"""Mobile Robot Studio: app."""
import sys as _sys


def _guard_none_refcount() -> bool:
    """Work around PySide6/shiboken builds (seen with 6.12.0 on Python 3.11) whose void methods
    return ``None`` without a new reference: every call like ``widget.setObjectName(...)`` then
    lowers None's reference count by one, and after a few thousand calls the interpreter aborts
    with "Fatal Python error: none_dealloc".  On Python 3.12+ None is immortal and nothing happens.
    If the leak is detected, None's count is raised so far that it can never reach zero.
    Returns True when the guard was applied."""
    if _sys.version_info >= (3, 12):
        return False
    try:
        import ctypes

        from PySide6.QtCore import QObject
    except Exception:  # pragma: no cover - no Qt, nothing to guard
        return False
    probe = QObject()
    before = _sys.getrefcount(None)
    for _ in range(16):
        probe.setObjectName("probe")
    if before - _sys.getrefcount(None) < 16:
        return False
    ctypes.c_ssize_t.from_address(id(None)).value += 1 << 40
    return True


NONE_GUARD_APPLIED = _guard_none_refcount()
