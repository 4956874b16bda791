"""The one validity rule: is a configuration, a motion or a path of the robot valid?

``MotionValidator`` is the single object the planners, RRPC, ``mrs check`` and the world editor
ask (OMPL's shape: ``is_valid(q)`` like a StateValidityChecker, ``check_motion(a, b) -> (ok,
last_valid)`` like a MotionValidator), with the robot's kinematics
(``docs/spec/project-format.md``, "valid path"):

* ``omnidirectional``: x, y and theta change together, linearly, theta the shorter way round;
* ``differential``: turn in place to the segment's heading, then drive straight; a motion between
  two configurations at the same position is a turn in place to the second's theta.  With the
  thesis's variant (``turn-in-place="false"``) each such turn is at most ``max-turn``, the final
  turn in place to the goal's theta exempt; by default (``Kinematics.turn_limit`` None) turns are
  unlimited.

The checks themselves are exact and continuous (``core.motion.checker.MotionChecker``: exact for
translations, provably conservative for rotations).  A path check is one linear pass: the
elementary motions of the whole path in batches, stopping at the first batch that fails, and
naming the first failing motion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core.motion.checker import MotionChecker
from core.motion.pieces import DEFAULT_ROTATION_TOLERANCE
from core.world.angles import wrap
from core.world.model import DIFFERENTIAL, Path, Pose, Robot, World
from canopen import clock

#: angular tolerance (radians) when comparing a turn with max-turn
TURN_EPS = 1e-9
#: positions closer than this are the same point (no straight motion between them)
SAME_POINT = 1e-12
#: a stored path must start at the start and end at the goal within this (metres; radians for theta)
END_TOLERANCE = 1e-6
#: elementary motions checked per batch by ``check_path`` (a failure early in a long path stops soon)
PATH_BATCH = 256
#: bisection steps for ``check_motion``'s last valid configuration (2**-30 of the motion)
LAST_VALID_STEPS = 30


def path_array(path) -> np.ndarray:
    """A ``Path``, a list of ``Pose`` or anything (N, 3)-shaped as an (N, 3) float array."""
    if isinstance(path, Path):
        return path.as_array()
    if len(path) and isinstance(path[0], Pose):
        return np.array([p.as_tuple() for p in path], dtype=float).reshape(-1, 3)
    return np.asarray(path, dtype=float).reshape(-1, 3)


def differential_motions(arr: np.ndarray, max_turn: float | None, *, owners: bool = False):
    """The elementary motions of a differential path: (A, B, ok) where A, B are (M, 3) arrays of
    motion end poses and ``ok`` is False when a (non-final) turn exceeds ``max_turn``.  With
    ``owners``, also (M,) the index i of the path motion (configuration i -> i + 1) each belongs
    to, and the index of the first motion whose turn exceeds the limit (None if none)."""
    a = np.asarray(arr, dtype=float)
    A: list[tuple[float, float, float]] = []
    B: list[tuple[float, float, float]] = []
    own: list[int] = []
    first_bad: int | None = None
    heading = float(a[0, 2])
    for i in range(len(a) - 1):
        x0, y0 = a[i, 0], a[i, 1]
        x1, y1 = a[i + 1, 0], a[i + 1, 1]
        if math.hypot(x1 - x0, y1 - y0) > SAME_POINT:
            h = math.atan2(y1 - y0, x1 - x0)
            turn = wrap(h - heading)
            if max_turn is not None and abs(turn) > max_turn + TURN_EPS and first_bad is None:
                first_bad = i
            if turn != 0.0:
                A.append((x0, y0, heading))
                B.append((x0, y0, heading + turn))
                own.append(i)
            A.append((x0, y0, h))
            B.append((x1, y1, h))
            own.append(i)
            heading = h
        elif i < len(a) - 2:
            # a motion of zero translation: the turn in place to the next configuration's theta
            turn = wrap(float(a[i + 1, 2]) - heading)
            if max_turn is not None and abs(turn) > max_turn + TURN_EPS and first_bad is None:
                first_bad = i
            if turn != 0.0:
                A.append((x0, y0, heading))
                B.append((x0, y0, heading + turn))
                own.append(i)
            heading = float(a[i + 1, 2])
    # the final turn to the goal's theta (exempt from the limit)
    x, y, th = a[-1]
    turn = wrap(th - heading)
    if turn != 0.0:
        A.append((x, y, heading))
        B.append((x, y, heading + turn))
        own.append(max(0, len(a) - 2))
    if not A:
        A.append(tuple(a[-1]))
        B.append(tuple(a[-1]))
        own.append(max(0, len(a) - 2))
    A_, B_ = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    if owners:
        return A_, B_, first_bad is None, np.asarray(own, dtype=np.int64), first_bad
    return A_, B_, first_bad is None


@dataclass
class PathProblem:
    """One thing wrong with a path: ``index`` is the configuration it is at (for a motion: the
    configuration the motion ends at), ``motion`` the failing motion's index (configuration
    ``motion`` -> ``motion + 1``) or None."""

    index: int
    message: str
    motion: int | None = None


@dataclass
class PathCheck:
    problems: list[PathProblem] = field(default_factory=list)
    #: the last valid configuration along the first failing motion (None: none, or no failure)
    last_valid: tuple | None = None

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def first_failing_motion(self) -> int | None:
        return next((p.motion for p in self.problems if p.motion is not None), None)


class MotionValidator:
    """Validity of configurations, motions and paths for one world and one robot."""

    def __init__(self, world: World, robot: Robot, *, rotation_tolerance: float = DEFAULT_ROTATION_TOLERANCE,
                 deadline: float | None = None, clearance: float | None = None):
        """``deadline`` (a ``clock.perf_counter()`` value) bounds the preparation: past it,
        ``core.motion.checker.SetupTimeout`` is raised.  ``clearance`` (metres; None: the
        robot's ``clearance``) is kept from every block and the wall: the checks use the
        footprint grown by it (``clearance_shape``)."""
        self.world = world
        self.robot = robot
        self.clearance = float(getattr(robot, "clearance", 0.0) if clearance is None else clearance)
        if not (math.isfinite(self.clearance) and self.clearance >= 0):
            raise ValueError(f"clearance must be a non-negative number of metres, is {self.clearance!r}")
        #: the footprint the checks use: the robot's, grown by the clearance
        self.shape = clearance_shape(robot.shape, self.clearance)
        checked = robot if self.shape is robot.shape else _with_shape(robot, self.shape)
        self._motion = MotionChecker(world, checked, rotation_tolerance=rotation_tolerance, deadline=deadline)
        self.differential = robot.kinematics.type == DIFFERENTIAL
        mt = robot.kinematics.turn_limit
        self.max_turn = None if mt is None else float(mt)
        #: the footprint's largest vertex radius (metres)
        self.radius = self._motion.radius

    @property
    def checks(self) -> int:
        """Elementary motions checked so far (statistics)."""
        return self._motion.checks

    # ------------------------------------------------------------------ configurations
    def is_valid(self, q) -> bool:
        """Is the robot at configuration ``q`` (a ``Pose`` or (x, y, theta)) free?"""
        return self._motion.pose_free(q)

    pose_free = is_valid

    def pose_contacts(self, q):
        """Why ``q`` is or is not valid (``core.motion.checker.PoseContacts``: inside the wall?
        which blocks?), by the arithmetic of ``is_valid``, with the clearance's footprint."""
        return self._motion.pose_contacts(q)

    def poses_valid(self, Q) -> np.ndarray:
        return self._motion.poses_free(Q)

    # ------------------------------------------------------------------ elementary motions
    # (x, y and theta linearly, theta the shorter way round: what every kinematics is made of)
    def motion_free(self, a, b) -> bool:
        return self._motion.motion_free(a, b)

    def motions_free(self, A, B) -> np.ndarray:
        """Which of the elementary motions A[i] -> B[i] ((N, 3) arrays) are free, in one batch."""
        return self._motion.motions_free(A, B)

    def all_free(self, A, B) -> bool:
        """Are all elementary motions A[i] -> B[i] free (stopping early where that pays)?"""
        return self._motion.all_free(A, B)

    # ------------------------------------------------------------------ robot motions
    def elementary(self, a, b, *, final: bool = False):
        """The elementary motions of the robot's motion from ``a`` to ``b`` and whether its turns
        respect max-turn.  Omnidirectional: the one motion.  Differential: the turn in place at a
        to the heading towards b (limited), the drive, and with ``final`` the (exempt) turn to b's
        theta; with a and b at one place, the turn in place to b's theta (limited unless final)."""
        a, b = _as_tuple(a), _as_tuple(b)
        if not self.differential:
            return [a], [b], True
        dx, dy = b[0] - a[0], b[1] - a[1]
        mt = self.max_turn
        if math.hypot(dx, dy) <= SAME_POINT:
            t = wrap(b[2] - a[2])
            ok = final or mt is None or abs(t) <= mt + TURN_EPS
            return [a], [(a[0], a[1], a[2] + t)], ok
        h = math.atan2(dy, dx)
        t = wrap(h - a[2])
        ok = mt is None or abs(t) <= mt + TURN_EPS
        A, B = [], []
        if t != 0.0:
            A.append(a)
            B.append((a[0], a[1], a[2] + t))
        A.append((a[0], a[1], h))
        B.append((b[0], b[1], h))
        if final:
            t2 = wrap(b[2] - h)
            if t2 != 0.0:
                A.append((b[0], b[1], h))
                B.append((b[0], b[1], h + t2))
        return A, B, ok

    def check_motion(self, a, b, *, final: bool = False) -> tuple[bool, tuple | None]:
        """OMPL's ``checkMotion(s1, s2, lastValid)``: ``(True, b)`` when the robot's motion from
        ``a`` to ``b`` is valid, else ``(False, last_valid)`` with the last configuration along
        it that is still reached through free motion (to 2**-30 of the failing elementary
        motion), or None when ``a`` itself is not free or a turn breaks max-turn at ``a``."""
        A, B, ok = self.elementary(a, b, final=final)
        if not ok:
            return False, None
        for p, q in zip(A, B):
            if not self._motion.motion_free(p, q):
                return False, self._last_valid(p, q)
        return True, _as_tuple(b)

    def _last_valid(self, p, q) -> tuple | None:
        p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
        if not self._motion.pose_free(p):
            return None
        d = q - p
        d[2] = wrap(d[2])
        lo, hi = 0.0, 1.0
        for _ in range(LAST_VALID_STEPS):
            mid = 0.5 * (lo + hi)
            if self._motion.motion_free(p, p + d * mid):
                lo = mid
            else:
                hi = mid
        r = p + d * lo
        return (float(r[0]), float(r[1]), float(wrap(r[2])))

    # ------------------------------------------------------------------ paths
    def path_motions(self, path):
        """Elementary motions of a whole path: (A, B, owner, first_bad_turn) -- owner[i] is the
        path motion (configuration k -> k + 1) motion i belongs to."""
        a = path_array(path)
        if self.differential:
            return differential_motions(a, self.max_turn, owners=True)
        if len(a) == 1:
            return a, a, True, np.zeros(1, dtype=np.int64), None
        return a[:-1], a[1:], True, np.arange(len(a) - 1), None

    def check_path(self, path, *, start=None, goal=None) -> PathCheck:
        """Every problem of ``path`` in one linear pass: not finite, not at ``start`` / ``goal``
        (when given, within ``END_TOLERANCE``), and the first motion that collides, leaves the
        wall or (differential) turns more than max-turn."""
        a = path_array(path)
        out = PathCheck()
        if len(a) == 0:
            out.problems.append(PathProblem(0, "the path has no configurations"))
            return out
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if len(bad):
            out.problems.append(PathProblem(int(bad[0]), f"configuration #{int(bad[0])} is not a finite number"))
            return out
        if start is not None and not _same(a[0], start):
            s = _as_tuple(start)
            out.problems.append(PathProblem(0, "the path does not start at the robot's start "
                                            f"(x={s[0]:g} y={s[1]:g} theta={math.degrees(s[2]):g})"))
        if goal is not None and not _same(a[-1], goal):
            g = _as_tuple(goal)
            out.problems.append(PathProblem(len(a) - 1, "the path does not end at the robot's goal "
                                            f"(x={g[0]:g} y={g[1]:g} theta={math.degrees(g[2]):g})"))
        A, B, _, owner, bad_turn = self.path_motions(a)
        first = None
        for s in range(0, len(A), PATH_BATCH):
            if bad_turn is not None and int(owner[s]) > bad_turn:
                break  # a turn before this batch already fails
            free = self._motion.motions_free(A[s:s + PATH_BATCH], B[s:s + PATH_BATCH])
            if not free.all():
                first = s + int(np.argmin(free))
                break
        collide_at = None if first is None else int(owner[first])
        if bad_turn is not None and (collide_at is None or bad_turn <= collide_at):
            k = bad_turn
            what = "turns more than max-turn"
        elif collide_at is not None:
            k = collide_at
            what = "collides or leaves the wall"
            out.last_valid = self._last_valid(A[first], B[first])
        else:
            return out
        end = min(k + 1, len(a) - 1)
        out.problems.append(PathProblem(end, f"the motion from configuration #{k} to #{end} {what}", motion=k))
        return out

    def path_valid(self, path) -> bool:
        """Is every motion of ``path`` free and (differential) every non-final turn within max-turn?"""
        return self.check_path(path).ok


#: the validator the next project check makes, once ``keep_next`` asked for it (for ``take``)
_KEPT: list = []
_KEEPING: list = [False]


def keep_next() -> None:
    """The next project check (``core.motion.validate``) keeps the validator it makes, so that
    whoever plans on the project just read (``mrs plan``) prepares the world once, not twice
    (nobody else asks: the studio holds no second copy of a large world)."""
    _KEEPING[0] = True


def keep(validator: "MotionValidator") -> None:
    if _KEEPING[0]:
        _KEPT[:] = [validator]
        _KEEPING[0] = False


def take(world: World, robot: Robot, clearance: float) -> "MotionValidator | None":
    """The kept validator when it was made for exactly these objects and this clearance (it is
    handed out once; a world edited since would be another check's business), else None."""
    kept = _KEPT[:]
    _KEPT.clear()
    _KEEPING[0] = False
    for v in kept:
        if v.world is world and v.robot is robot and v.clearance == clearance:
            return v
    return None


def clearance_shape(shape, clearance: float):
    """The footprint ``shape`` grown by ``clearance`` metres (``shape`` itself for 0): mitred
    corners (at most 10 x the clearance out, then bevelled), so the grown polygon contains every
    point within ``clearance`` of the footprint -- a motion of it that is free keeps at least the
    clearance (near a corner up to its mitre more)."""
    if clearance <= 0:
        return shape
    from core.world import geometry as geo

    return geo.offset(shape, clearance, join="mitre")


def _with_shape(robot: Robot, shape) -> Robot:
    import dataclasses

    return dataclasses.replace(robot, shape=list(shape), clearance=0.0)


def _as_tuple(p) -> tuple:
    if isinstance(p, Pose):
        return (float(p.x), float(p.y), float(p.theta))
    return (float(p[0]), float(p[1]), float(p[2]))


def _same(q, pose) -> bool:
    p = _as_tuple(pose)
    return (abs(q[0] - p[0]) <= END_TOLERANCE and abs(q[1] - p[1]) <= END_TOLERANCE
            and abs(wrap(q[2] - p[2])) <= END_TOLERANCE)


#: beyond the footprint's reach (its largest vertex radius, with the clearance and the rotation
#: margin), blocks this much farther away are still taken into ``near_validator`` (metres): the
#: simplification of a huge block grows it by at most ``core.motion.pieces.SIMPLIFY_MAX`` (2 mm)
NEAR_SLACK = 0.01


def footprint_reach(robot: Robot, *, clearance: float | None = None,
                    rotation_tolerance: float = DEFAULT_ROTATION_TOLERANCE) -> float:
    """How far from a pose's position anything the pose check looks at can be (metres): no
    obstacle piece whose box stays farther than this from (x, y) ever changes the answer."""
    c = float(getattr(robot, "clearance", 0.0) if clearance is None else clearance)
    shape = np.asarray(clearance_shape(robot.shape, c), dtype=float).reshape(-1, 2)
    return float(np.hypot(shape[:, 0], shape[:, 1]).max()) + float(rotation_tolerance) + NEAR_SLACK


def block_boxes(world: World) -> np.ndarray:
    """The blocks' bounding boxes as an (N, 4) array of (x0, y0, x1, y1)."""
    out = np.empty((len(world.blocks), 4))
    for i, b in enumerate(world.blocks):
        a = np.asarray(b.points, dtype=float).reshape(-1, 2)
        out[i] = (a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max())
    return out


def near_blocks(robot: Robot, poses, boxes: np.ndarray, *, clearance: float | None = None,
                rotation_tolerance: float = DEFAULT_ROTATION_TOLERANCE) -> list[int]:
    """The indices of the blocks (by their (N, 4) ``boxes``, ``block_boxes``) within
    ``footprint_reach`` of one of ``poses``: the only ones a pose check there looks at."""
    P = np.array([_as_tuple(p) for p in poses], dtype=float).reshape(-1, 3)
    box = np.asarray(boxes, dtype=float).reshape(-1, 4)
    near = np.zeros(len(box), dtype=bool)
    if len(box) and len(P):
        r = footprint_reach(robot, clearance=clearance, rotation_tolerance=rotation_tolerance)
        for x, y, _ in P:
            near |= ~((box[:, 2] < x - r) | (box[:, 0] > x + r) | (box[:, 3] < y - r) | (box[:, 1] > y + r))
    return np.flatnonzero(near).tolist()


def near_validator(world: World, robot: Robot, poses, *, boxes: np.ndarray | None = None,
                   rotation_tolerance: float = DEFAULT_ROTATION_TOLERANCE,
                   clearance: float | None = None) -> tuple["MotionValidator", list[int]]:
    """A validator that answers ``is_valid`` / ``pose_contacts`` at ``poses`` (x, y, theta rows or
    ``Pose``) exactly as ``MotionValidator(world, robot)`` does, made of the wall and only the
    blocks ``near_blocks`` finds: every check is per convex piece of one block (a block is
    decomposed on its own), and the broad phase already leaves out every piece out of reach, so
    the other blocks never change an answer there.  Its set-up costs what the nearby blocks cost,
    not the whole world (the World editor asks it after every edit of a big map).  Returned with
    the world indices of its blocks: its ``pose_contacts(q).blocks`` index that list.  ``boxes``:
    ``block_boxes(world)``, when the caller keeps them between edits."""
    import copy

    box = block_boxes(world) if boxes is None else np.asarray(boxes, dtype=float).reshape(-1, 4)
    if len(box) != len(world.blocks):
        raise ValueError(f"{len(box)} boxes for {len(world.blocks)} blocks")
    index = near_blocks(robot, poses, box, clearance=clearance, rotation_tolerance=rotation_tolerance)
    local = copy.copy(world)
    local.blocks = [world.blocks[i] for i in index]
    return MotionValidator(local, robot, rotation_tolerance=rotation_tolerance, clearance=clearance), index
