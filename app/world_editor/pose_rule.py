"""The World editor's pose rule (is the start / goal free?) after an edit, without pausing the window.

The rule is the MotionValidator's (``core.motion.validator``: the one "is this pose free" rule).
Building it for a whole 1 850-block imported map takes 0.1-0.6 s of work that holds the GIL (the
checker's tables), and the editor used to do that after every edit: on the GUI thread first, then
on a worker thread, which still paused the window for up to 300-500 ms (the GIL).  Only the blocks
within the footprint's reach of a pose can change its answer (``core.motion.validator.near_blocks``;
``near_validator`` is that local validator in one piece), so the editor asks, for the start and the
goal (and any pose a drag previews), the wall's validator and the validators of the few blocks
near the pose: :class:`LocalPoseChecker`.  The blocks' bounding boxes and those validators are kept
between edits (an edit assigns a new point list: only that block's box and validator are made
again), so an edit costs the boxes' test and at most the edited block's set-up: milliseconds, on
the GUI thread.

Only when what is still to be made is big (more than ``local_sync_vertices`` vertices near
the poses: a huge wall, a huge block just edited) is it made by a worker thread on a snapshot taken at the edit;
until then the poses show as being checked, and a newer edit drops an older result.
``whole_world`` brings back the previous way (the whole world's rule, built off the GUI thread for
big worlds), for the benchmark's side-by-side run (``bench/bench_editor_edit.py``).
"""
from __future__ import annotations

import copy
import queue
import threading
from collections import OrderedDict

import numpy as np
from PySide6.QtCore import QObject, Signal

from core.motion.checker import PoseContacts
from core.motion.validator import MotionValidator, footprint_reach, near_blocks
from core.session.editor_document import pose_checker
from core.world import geometry as geo
from core.world.model import Pose, Wall, World

#: with ``whole_world``: a world of at most this many vertices is checked at once, on the GUI thread
SYNC_VERTICES = 3000
#: at most this many vertices still to prepare near the poses (the wall's, the blocks' not kept) are
#: prepared at once, on the GUI thread; more go to the worker thread.  Moving the 1 852-block map's
#: 2 409-vertex traced border (8 edits each, alternating): prepared by the thread, the window's
#: longest pause p50 18 ms (max 73), on the GUI thread 51 ms (max 124), load ~3; at load ~12 no
#: better either way (the repaint's calls into Python-made items wait for the GIL the worker holds)
LOCAL_SYNC_VERTICES = 1000

#: ``PoseRule.checker()`` while a build runs: the poses are being checked
PENDING = object()

#: validators kept between edits (the wall's, and one per block near a pose asked)
KEEP_VALIDATORS = 512


def _pose_key(pose) -> tuple[float, float, float]:
    if isinstance(pose, Pose):
        return (float(pose.x), float(pose.y), float(pose.theta))
    return (float(pose[0]), float(pose[1]), float(pose[2]))


class ValidatorCache:
    """``MotionValidator`` s kept between edits, each keyed on the point list it was made of (an
    edit assigns a new list, so an edited block or wall is never answered from here) and the
    footprint and clearance: the wall's alone, and one per block (with a plain box for a wall)."""

    def __init__(self, keep: int = KEEP_VALIDATORS):
        self.keep = keep
        self._d: OrderedDict = OrderedDict()
        self._lock = threading.Lock()  # a worker fills it, the GUI thread reads
        self.made = 0  # validators made (the tests and the benchmark look)

    @staticmethod
    def _key(kind, points, robot):
        return (kind, id(points), tuple(map(tuple, robot.shape)), float(getattr(robot, "clearance", 0.0)))

    def has(self, kind, points, robot) -> bool:
        with self._lock:
            got = self._d.get(self._key(kind, points, robot))
        return got is not None and got[0] is points

    def get(self, kind, points, robot, make):
        key = self._key(kind, points, robot)
        with self._lock:
            got = self._d.get(key)
            if got is not None and got[0] is points:  # the list is held: its id is not reused
                self._d.move_to_end(key)
                return got[1]
        v = make()
        with self._lock:
            self.made += 1
            self._d[key] = (points, v)
            while len(self._d) > self.keep:
                self._d.popitem(last=False)
        return v


class LocalPoseChecker:
    """``ConfigurationChecker``'s questions (``contacts``, ``inside_wall``, ``colliding_blocks``,
    ``is_free``, ``footprint``) for one world and robot, answered at each pose by the
    MotionValidator's arithmetic on the wall and the blocks near the pose only
    (``core.motion.validator.near_blocks``): inside the wall is the wall's validator's answer, the
    blocks hit are those whose own validator finds a contact (a block's pieces are made and
    checked on their own, and whether the footprint touches one never depends on the wall or the
    other blocks), free is "inside and no block" (``PoseContacts.free``).  The validators come
    from a :class:`ValidatorCache` shared between edits: an edit makes only the edited block's
    again.  Block indices are into ``world.blocks``; the answer is the whole world's validator's
    (``tests/app/test_world_editor_pose_rule.py``, ``tests/core/test_near_validator.py``)."""

    def __init__(self, world, robot, boxes: np.ndarray, cache: ValidatorCache | None = None):
        self.world = world
        self.robot = robot
        self.boxes = boxes
        self.cache = cache if cache is not None else ValidatorCache()
        self._reach = footprint_reach(robot)

    def _near(self, pose) -> list[int]:
        return near_blocks(self.robot, [_pose_key(pose)], self.boxes)

    def size(self, *poses) -> int:
        """The vertices the answers at ``poses`` still have to be prepared for (the wall and the
        blocks near them whose validators are not kept yet)."""
        blocks, cache, robot = self.world.blocks, self.cache, self.robot
        n = 0 if cache.has("wall", self.world.wall.points, robot) else len(self.world.wall.points)
        near = sorted({i for p in poses for i in self._near(p)})
        return n + sum(len(blocks[i].points) for i in near if not cache.has("block", blocks[i].points, robot))

    def _wall(self) -> MotionValidator:
        wall = self.world.wall
        return self.cache.get("wall", wall.points, self.robot,
                              lambda: MotionValidator(World(wall=wall, blocks=[]), self.robot))

    def _block(self, i: int) -> MotionValidator:
        b = self.world.blocks[i]
        x0, y0, x1, y1 = (float(v) for v in self.boxes[i])
        m = self._reach + 1.0  # a plain wall around the block: it plays no part in a block's contacts

        def make():
            box = Wall(points=[(x0 - m, y0 - m), (x1 + m, y0 - m), (x1 + m, y1 + m), (x0 - m, y1 + m)])
            return MotionValidator(World(wall=box, blocks=[b]), self.robot)

        return self.cache.get("block", b.points, self.robot, make)

    def prepare(self, poses) -> None:
        """Make (or find kept) every validator the answers at ``poses`` need."""
        self._wall()
        for p in poses:
            for i in self._near(p):
                self._block(i)

    def contacts(self, pose) -> PoseContacts:
        q = _pose_key(pose)
        inside = self._wall().pose_contacts(q).inside_wall
        hits = tuple(i for i in self._near(q) if self._block(i).pose_contacts(q).blocks)
        return PoseContacts(inside, hits)

    def inside_wall(self, pose) -> bool:
        return self._wall().pose_contacts(_pose_key(pose)).inside_wall

    def colliding_blocks(self, pose) -> list[int]:
        return list(self.contacts(pose).blocks)

    def is_free(self, pose) -> bool:
        return self.contacts(pose).free

    def footprint(self, pose):
        return geo.to_shapely(self.robot.footprint_at(pose))


class _Snapshot:
    """What the rule reads of an editor document: the world and the robot as they are at the
    edit.  The block list is copied (insertions and removals change it in place); the blocks and
    their point lists are shared: every edit assigns a new list (``EditorDocument.set_points``),
    and an edit made while a worker reads makes its result stale anyway (a newer version)."""

    def __init__(self, doc):
        self.world = copy.copy(doc.world)
        self.world.blocks = list(doc.world.blocks)
        self.world.wall = copy.copy(doc.world.wall)
        self.robot = copy.copy(doc.robot)


class PoseRule(QObject):
    """The pose rule of ``doc`` (made again after :meth:`invalidate`); ``ready`` is emitted in the
    GUI thread when a build off it has finished (and was not replaced meanwhile)."""

    ready = Signal()
    _done = Signal(int, object)

    def __init__(self, doc_of, parent=None, *, sync_vertices: int = SYNC_VERTICES,
                 local_sync_vertices: int = LOCAL_SYNC_VERTICES, whole_world: bool = False):
        super().__init__(parent)
        self._doc_of = doc_of  # a callable: the editor's current document
        self.sync_vertices = sync_vertices
        self.local_sync_vertices = local_sync_vertices
        #: the previous way: the whole world's rule (``pose_checker``), off the GUI thread when big
        self.whole_world = whole_world
        self._checker = None
        self._version = 0
        self._pending = False
        self._boxes: dict[int, tuple[object, tuple]] = {}  # id(block) -> (its point list, its box)
        #: the validators kept between edits (the wall's, the blocks' near the poses)
        self.validators = ValidatorCache()
        self.builds_off_thread = 0  # how many builds ran in a worker (the tests look)
        self.thread_ids: list[int] = []
        self._jobs: queue.Queue = queue.Queue()
        self._idle = threading.Event()
        self._idle.set()
        self._worker: threading.Thread | None = None
        self._done.connect(self._finished)

    # ------------------------------------------------------------------ the blocks' boxes
    def boxes(self, blocks) -> np.ndarray:
        """The blocks' bounding boxes ((N, 4)); a block's box is made again only when its point
        list was replaced (every edit assigns a new one)."""
        old, new, rows = self._boxes, {}, []
        for b in blocks:
            pts = b.points
            got = old.get(id(b))
            if got is None or got[0] is not pts:
                a = np.asarray(pts, dtype=float).reshape(-1, 2)
                got = (pts, (float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 0].max()), float(a[:, 1].max()))
                       if len(a) else (np.inf, np.inf, -np.inf, -np.inf))
            new[id(b)] = got  # the point list is held here: a recycled id never matches it
            rows.append(got[1])
        self._boxes = new
        return np.array(rows, dtype=float).reshape(-1, 4)

    # ------------------------------------------------------------------ building
    def _small(self, doc) -> bool:
        blocks = doc.world.blocks
        if len(blocks) > self.sync_vertices // 3:  # at least 3 vertices a block: surely big
            return False
        return doc.world.vertex_count() + len(doc.robot.shape) <= self.sync_vertices

    def invalidate(self, *, poses_only: bool = False) -> None:
        """The world, the robot or (``poses_only``) only the start or the goal changed: the rule
        must be made again (the whole world's rule, ``whole_world``, answers every pose as it is)."""
        if poses_only and self.whole_world:
            return
        kept = self._checker if poses_only and not self._pending else None
        self._version += 1
        self._checker = None
        doc = self._doc_of()
        if isinstance(kept, LocalPoseChecker):  # the same world and footprint: only the poses asked differ
            poses = [doc.robot.start, doc.robot.goal]
            try:
                big = kept.size(*poses) > self.local_sync_vertices
            except Exception:
                big = False
            if not big:
                self._pending = False
                self._checker = kept
                return
            self._start(self._version, (kept, poses))
            return
        if self.whole_world:
            if self._small(doc):
                self._pending = False
                return
            self._start(self._version, _Snapshot(doc))
            return
        snap = _Snapshot(doc)
        try:
            checker = LocalPoseChecker(snap.world, snap.robot, self.boxes(snap.world.blocks), self.validators)
            poses = [snap.robot.start, snap.robot.goal]
            big = checker.size(*poses) > self.local_sync_vertices
        except Exception:  # an invalid polygon or pose: the poses cannot be checked
            checker, big = None, False
        if not big:
            self._pending = False
            self._checker = checker  # the validators are made when the poses are asked
            return
        self._start(self._version, (checker, poses))

    def _start(self, version, job) -> None:
        self._pending = True
        self._idle.clear()
        self._jobs.put((version, job))  # never waits: one worker takes the newest
        self.builds_off_thread += 1
        if self._worker is None or not self._worker.is_alive():
            self._worker = threading.Thread(target=self._work, name="pose-rule", daemon=True)
            self._worker.start()

    def _work(self) -> None:
        self.thread_ids.append(threading.get_ident())
        while True:
            try:
                version, job = self._jobs.get(timeout=30.0)
            except queue.Empty:
                return  # idle: the next edit starts a new worker
            while True:  # only the newest edit matters
                try:
                    version, job = self._jobs.get_nowait()
                except queue.Empty:
                    break
            if isinstance(job, _Snapshot):
                checker = pose_checker(job)  # None when a polygon cannot be checked
            else:
                checker, poses = job
                try:
                    checker.prepare(poses)
                except Exception:  # an invalid polygon near a pose: asked again, it says so
                    pass
            try:
                self._done.emit(version, checker)  # posted to the GUI thread before ``wait`` returns
            except RuntimeError:  # the editor was closed meanwhile
                self._idle.set()
                return
            if self._jobs.empty():
                self._idle.set()

    def _finished(self, version: int, checker) -> None:
        if version != self._version:
            return  # a newer edit replaced it
        self._checker = checker
        self._pending = False
        self.ready.emit()

    # ------------------------------------------------------------------ asking
    def pending(self) -> bool:
        """Is the rule being built off the GUI thread?"""
        return self._pending

    def checker(self):
        """The checker, :data:`PENDING` while it is built, or None when the world cannot be checked."""
        if self._pending:
            return PENDING
        if self._checker is None:
            if self.whole_world:
                self._checker = pose_checker(self._doc_of())
            else:
                doc = self._doc_of()
                try:
                    self._checker = LocalPoseChecker(doc.world, doc.robot, self.boxes(doc.world.blocks), self.validators)
                except Exception:
                    return None
        return self._checker

    def answers_at_once(self, pose) -> bool:
        """Can ``pose`` (e.g. a drag's preview) be answered on the GUI thread without a pause: the
        rule is not being built and its local world there is small (or already made)?"""
        if self._pending:
            return False
        c = self.checker()
        if not isinstance(c, LocalPoseChecker):
            return True
        try:
            return c.size(pose) <= self.local_sync_vertices
        except Exception:
            return True  # it says "cannot be checked" at once

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the worker has answered the newest edit (its answer may still be queued for
        the GUI thread); True when it has."""
        return self._idle.wait(timeout)
