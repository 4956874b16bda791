"""The World editor's pose rule (is the start / goal free?) built off the GUI thread for big worlds.

The rule is :func:`core.session.editor_document.pose_checker` (a ``ConfigurationChecker`` over the
MotionValidator: the one "is this pose free" rule).  Preparing it takes about 1 s on a 1 500-block
imported map; the editor used to do that on the GUI thread after every edit.  Now a world of more
than ``sync_vertices`` vertices gets its checker from a worker thread, built on a snapshot of the
world and the robot taken when the edit happened (a copy of every polygon's point list: the
editor's later edits cannot change what the thread reads).  Until it is ready the editor shows the
poses as being checked; an edit made meanwhile starts a newer build and the older result is dropped.
Small worlds are checked at once, as before.
"""
from __future__ import annotations

import copy
import queue
import threading

from PySide6.QtCore import QObject, Signal

from core.session.editor_document import pose_checker

#: worlds of at most this many vertices get their checker at once (milliseconds)
SYNC_VERTICES = 3000

#: ``PoseRule.checker()`` while a build runs: the poses are being checked
PENDING = object()


class _Snapshot:
    """What ``pose_checker`` reads of an editor document: the world and the robot as they are at
    the edit.  The block list is copied (insertions and removals change it in place); the blocks
    and their point lists are shared: every edit assigns a new list (``EditorDocument.set_points``),
    and an edit made while the thread reads makes its result stale anyway (a newer version)."""

    def __init__(self, doc):
        self.world = copy.copy(doc.world)
        self.world.blocks = list(doc.world.blocks)
        self.robot = copy.copy(doc.robot)


class PoseRule(QObject):
    """The checker of ``doc`` (rebuilt after :meth:`invalidate`); ``ready`` is emitted in the GUI
    thread when a build off it has finished (and was not replaced meanwhile)."""

    ready = Signal()
    _done = Signal(int, object)

    def __init__(self, doc_of, parent=None, *, sync_vertices: int = SYNC_VERTICES):
        super().__init__(parent)
        self._doc_of = doc_of  # a callable: the editor's current document
        self.sync_vertices = sync_vertices
        self._checker = None
        self._version = 0
        self._pending = False
        self.builds_off_thread = 0  # how many builds ran in a worker (the tests look)
        self.thread_ids: list[int] = []
        self._jobs: queue.Queue = queue.Queue()
        self._idle = threading.Event()
        self._idle.set()
        self._worker: threading.Thread | None = None
        self._done.connect(self._finished)

    def _small(self, doc) -> bool:
        blocks = doc.world.blocks
        if len(blocks) > self.sync_vertices // 3:  # at least 3 vertices a block: surely big
            return False
        return doc.world.vertex_count() + len(doc.robot.shape) <= self.sync_vertices

    def invalidate(self) -> None:
        """The world or the robot changed: the checker must be made again."""
        self._version += 1
        self._checker = None
        doc = self._doc_of()
        if self._small(doc):
            self._pending = False
            return
        self._pending = True
        self._idle.clear()
        self._jobs.put((self._version, _Snapshot(doc)))  # never waits: one worker takes the newest
        self.builds_off_thread += 1
        if self._worker is None or not self._worker.is_alive():
            self._worker = threading.Thread(target=self._work, name="pose-rule", daemon=True)
            self._worker.start()

    def _work(self) -> None:
        self.thread_ids.append(threading.get_ident())
        while True:
            try:
                version, snap = self._jobs.get(timeout=30.0)
            except queue.Empty:
                return  # idle: the next edit starts a new worker
            while True:  # only the newest edit matters
                try:
                    version, snap = self._jobs.get_nowait()
                except queue.Empty:
                    break
            checker = pose_checker(snap)  # None when a polygon cannot be checked
            if self._jobs.empty():
                self._idle.set()
            try:
                self._done.emit(version, checker)
            except RuntimeError:  # the editor was closed meanwhile
                return

    def _finished(self, version: int, checker) -> None:
        if version != self._version:
            return  # a newer edit replaced it
        self._checker = checker
        self._pending = False
        self.ready.emit()

    def pending(self) -> bool:
        """Is the checker being built off the GUI thread?"""
        return self._pending

    def checker(self):
        """The checker, :data:`PENDING` while it is built, or None when the world cannot be checked."""
        if self._pending:
            return PENDING
        if self._checker is None:
            self._checker = pose_checker(self._doc_of())
        return self._checker

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the worker has answered the newest edit (its answer may still be queued for
        the GUI thread); True when it has."""
        return self._idle.wait(timeout)
