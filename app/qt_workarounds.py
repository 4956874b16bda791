"""Two process-wide Qt work-arounds, applied when the ``app`` package is imported.

1. **PySide6 6.12 on Python 3.11 leaks references to None.**  Every call of a ``void`` C++ method
   (``QWidget.update``, ``QLabel.setText``, ``QMatrix4x4.translate`` ...) drops a reference to
   ``None`` that it never took.  pyqtgraph's GL items make dozens of such calls per item per frame,
   so a rotating scene, an animated RRT tree or a long highlighted script ends in
   ``Fatal Python error: none_dealloc`` within a minute.  Measured here with PySide6-Essentials
   6.12.0 and CPython 3.11.7; PySide6 6.11.3 does not leak, and on Python 3.12+ ``None`` is
   immortal.  When the leak is detected, ``None`` (and ``True``/``False``) get a reference count
   so large that it can never reach zero -- what Python 3.12 does by design.

3. **Python's cyclic garbage collector must not run in a worker thread** of the studio (see
   :class:`MainThreadGC`, installed by ``app.studio`` when the QApplication exists).

2. **pyqtgraph caches its compiled shader programs per process**, so every OpenGL view must share
   one set of GL objects: Qt is asked for shared contexts.  That works only before the
   QApplication exists, which is why it happens at import time.
"""
from __future__ import annotations

import ctypes
import gc
import sys

_EXTRA = 1 << 40


def void_calls_leak_none() -> bool:
    """Does this PySide6 drop a reference to None on a void call?  (Gives back what it took.)"""
    if sys.version_info >= (3, 12):
        return False
    from PySide6.QtCore import QPointF

    probe = QPointF()
    before = sys.getrefcount(None)
    for _ in range(16):
        probe.setX(1.0)
    lost = before - sys.getrefcount(None)
    for _ in range(max(0, lost)):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(None))
    return lost >= 16


def protect_singletons() -> bool:
    """Make None, True and False effectively immortal if the leak is there; True when applied."""
    if protected() or hasattr(sys, "gettotalrefcount") or not void_calls_leak_none():
        return False
    for obj in (None, True, False):
        ctypes.c_ssize_t.from_address(id(obj)).value += _EXTRA  # ob_refcnt is PyObject's first field
    return True


def protected() -> bool:
    """True when None can no longer be freed by the leak (Python 3.12+, or the guard applied)."""
    return sys.version_info >= (3, 12) or sys.getrefcount(None) > _EXTRA // 2


def share_gl_contexts() -> None:
    from PySide6.QtCore import QCoreApplication, Qt

    if QCoreApplication.instance() is None:
        QCoreApplication.setAttribute(Qt.ApplicationAttribute.AA_ShareOpenGLContexts, True)


def apply() -> None:
    protect_singletons()
    share_gl_contexts()


class MainThreadGC:
    """Python's cyclic garbage collector, run only in the GUI thread, and never for long.

    Automatic collection runs in whichever thread happens to allocate: a worker thread (a map
    import, a script run, the live-pose sampler) then destroys the Qt objects of unreachable
    cycles -- widgets of a closed window -- outside the GUI thread.  Qt forbids that, and with
    PySide6 it deadlocks: the worker holds the object's Qt lock and waits for the GIL, the GUI
    thread holds the GIL and waits for the lock (seen in the suite: a closed dialog's widgets
    collected in the map-import thread).  So automatic collection is turned off and a timer
    in the GUI thread collects each generation when its count passes the interpreter's own
    threshold.  Reference counting still frees everything outside cycles at once.

    A full (generation 2) collection walks every tracked object: in the studio with a project
    open that is 120 000 objects (PySide6, pyqtgraph, numpy, the model) and 190-400 ms on
    the GUI thread (measured at load 5) -- a freeze.  CPython's own collector skips a full
    collection unless the long-lived objects grew by a quarter, which this timer cannot see.
    Two rules take its place: :meth:`freeze` (the studio calls it once its window is up)
    moves what lives at start-up out of the collector's way (``gc.freeze``: never collected,
    never walked), and a full collection runs at most ``1 / full_share`` times its own last
    duration after the previous one (a generation-1 collection in between), so full
    collections take at most ``full_share`` of the GUI thread's time.
    """

    def __init__(self, interval_ms: int = 100, *, full_share: float = 0.02, clock=None):
        import time

        from PySide6.QtCore import QTimer

        self.threshold = gc.get_threshold()
        self.was_enabled = gc.isenabled()
        self.full_share = float(full_share)
        self.clock = clock or time.perf_counter
        self.full_not_before = float("-inf")  # no full collection before this clock reading
        self.frozen = False
        gc.disable()
        self.timer = QTimer()
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.collect)
        self.timer.start()

    def due(self, now: float | None = None) -> int | None:
        """The generation a collection at clock reading ``now`` would take (None: nothing due)."""
        c0, c1, c2 = gc.get_count()
        t0, t1, t2 = self.threshold
        if c0 <= t0:
            return None
        gen = 2 if c2 > t2 else 1 if c1 > t1 else 0
        if gen == 2 and (self.clock() if now is None else now) < self.full_not_before:
            gen = 1  # the last full collection was recent for its cost
        return gen

    def collect(self) -> int:
        """Collect the generation that is due (in this thread); returns the objects freed."""
        t = self.clock()
        gen = self.due(t)
        if gen is None:
            return 0
        n = gc.collect(gen)
        if gen == 2:
            now = self.clock()
            self.full_not_before = now + (now - t) / max(self.full_share, 1e-9)
        return n

    def freeze(self) -> None:
        """Collect everything once, then keep what is alive now out of every later collection
        (the start-up's modules, classes and windows: they live as long as the studio)."""
        gc.collect()
        gc.freeze()
        self.frozen = True

    def stop(self) -> None:
        """Stop the timer, collect once here and give collection back to the interpreter."""
        self.timer.stop()
        gc.unfreeze()  # (a studio made in a test froze its start-up: the next test starts clean)
        self.frozen = False
        gc.collect()
        if self.was_enabled:
            gc.enable()


_main_thread_gc: MainThreadGC | None = None


def collect_in_main_thread(interval_ms: int = 100) -> MainThreadGC:
    """Install :class:`MainThreadGC` once for the process (call it in the GUI thread, after the
    QApplication exists); returns it."""
    global _main_thread_gc
    if _main_thread_gc is None:
        _main_thread_gc = MainThreadGC(interval_ms)
    return _main_thread_gc
