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
import threading

from PySide6.QtCore import QObject, Signal

from core.session.editor_document import pose_checker

#: worlds of at most this many vertices get their checker at once (milliseconds)
SYNC_VERTICES = 3000

#: ``PoseRule.checker()`` while a build runs: the poses are being checked
PENDING = object()


class _Snapshot:
    """What ``pose_checker`` reads of an editor document: the world and the robot, copied."""

    def __init__(self, doc):
        world = copy.copy(doc.world)
        world.wall = copy.copy(doc.world.wall)
        world.wall.points = list(doc.world.wall.points)
        blocks = []
        for b in doc.world.blocks:
            c = copy.copy(b)
            c.points = list(b.points)
            blocks.append(c)
        world.blocks = blocks
        self.world = world
        self.robot = copy.copy(doc.robot)
        self.robot.shape = list(doc.robot.shape)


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
        self._threads: list[threading.Thread] = []
        self._done.connect(self._finished)

    def invalidate(self) -> None:
        """The world or the robot changed: the checker must be made again."""
        self._version += 1
        self._checker = None
        doc = self._doc_of()
        if doc.world.vertex_count() + len(doc.robot.shape) <= self.sync_vertices:
            self._pending = False
            return
        self._pending = True
        snap = _Snapshot(doc)
        version = self._version
        t = threading.Thread(target=self._run, args=(version, snap), name="pose-rule", daemon=True)
        self._threads = [x for x in self._threads if x.is_alive()] + [t]
        self.builds_off_thread += 1
        t.start()

    def _run(self, version: int, snap: _Snapshot) -> None:
        self.thread_ids.append(threading.get_ident())
        checker = pose_checker(snap)  # None when a polygon cannot be checked
        try:
            self._done.emit(version, checker)
        except RuntimeError:  # the editor was closed meanwhile
            pass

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
        """Join the running builds (tests and closing); True when none runs any more."""
        for t in list(self._threads):
            t.join(timeout)
        return not any(t.is_alive() for t in self._threads)
