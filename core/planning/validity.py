"""Valid paths (``shared/spec/project-format.md``): every configuration free and every motion
between consecutive configurations sweeping only free configurations, continuously.

Motion semantics:

* ``omnidirectional``: x, y and theta change together, linearly, theta the shorter way round;
* ``differential``: turn in place to the segment's heading, then drive straight; each such turn is
  at most ``max-turn``; the final turn in place to the goal's theta is exempt from the limit.

Paths are handled here as (N, 3) arrays of (x, y, theta[rad]).
"""
from __future__ import annotations

import math

import numpy as np

from ..collision import MotionChecker
from ..model import DIFFERENTIAL, Path, Pose, Robot, World

#: angular tolerance (radians) when comparing a turn with max-turn
TURN_EPS = 1e-9
#: positions closer than this are the same point (no straight motion between them)
SAME_POINT = 1e-12


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def path_array(path) -> np.ndarray:
    if isinstance(path, Path):
        return path.as_array()
    if len(path) and isinstance(path[0], Pose):
        return np.array([p.as_tuple() for p in path], dtype=float).reshape(-1, 3)
    return np.asarray(path, dtype=float).reshape(-1, 3)


def dedupe(arr: np.ndarray, differential: bool) -> np.ndarray:
    """Drop inner configurations that repeat the previous one (for a differential robot: the
    previous position, since an inner configuration's heading follows from the segments)."""
    a = np.asarray(arr, dtype=float)
    if len(a) < 3:
        return a
    keep = [0]
    for i in range(1, len(a)):
        p = a[keep[-1]]
        same_xy = math.hypot(a[i, 0] - p[0], a[i, 1] - p[1]) <= SAME_POINT
        if same_xy and (differential or abs(a[i, 2] - p[2]) <= 1e-15):
            if i == len(a) - 1:
                if len(keep) > 1:
                    keep[-1] = i  # the goal itself stays
                else:
                    keep.append(i)
            continue
        keep.append(i)
    return a[keep]


def to_path(arr: np.ndarray, robot: Robot, planner: str | None = None, seed: int | None = None) -> Path:
    arr = dedupe(arr, robot.kinematics.type == DIFFERENTIAL)
    return Path(configurations=[Pose(float(x), float(y), float(t)) for x, y, t in np.asarray(arr)],
                robot=robot.name, kinematics=robot.kinematics.type, planner=planner, seed=seed)


def path_length(arr: np.ndarray) -> float:
    a = np.asarray(arr, dtype=float)
    if len(a) < 2:
        return 0.0
    return float(np.hypot(*(a[1:, :2] - a[:-1, :2]).T).sum())


def differential_motions(arr: np.ndarray, max_turn: float | None):
    """The elementary motions of a differential path: (A, B, ok) where A, B are (M, 3) arrays of
    motion end poses and ``ok`` is False when a (non-final) turn exceeds ``max_turn``."""
    a = np.asarray(arr, dtype=float)
    A: list[tuple[float, float, float]] = []
    B: list[tuple[float, float, float]] = []
    ok = True
    heading = float(a[0, 2])
    for i in range(len(a) - 1):
        x0, y0 = a[i, 0], a[i, 1]
        x1, y1 = a[i + 1, 0], a[i + 1, 1]
        if math.hypot(x1 - x0, y1 - y0) > SAME_POINT:
            h = math.atan2(y1 - y0, x1 - x0)
            turn = (h - heading + math.pi) % (2 * math.pi) - math.pi
            if max_turn is not None and abs(turn) > max_turn + TURN_EPS:
                ok = False
            if turn != 0.0:
                A.append((x0, y0, heading))
                B.append((x0, y0, heading + turn))
            A.append((x0, y0, h))
            B.append((x1, y1, h))
            heading = h
    # the final turn to the goal's theta (exempt from the limit)
    x, y, th = a[-1]
    turn = (th - heading + math.pi) % (2 * math.pi) - math.pi
    if turn != 0.0:
        A.append((x, y, heading))
        B.append((x, y, heading + turn))
    if not A:
        A.append(tuple(a[-1]))
        B.append(tuple(a[-1]))
    return np.asarray(A, dtype=float), np.asarray(B, dtype=float), ok


def path_motions(arr: np.ndarray, robot: Robot):
    a = path_array(arr)
    if robot.kinematics.type == DIFFERENTIAL:
        return differential_motions(a, robot.kinematics.max_turn)
    if len(a) == 1:
        return a, a, True
    return a[:-1], a[1:], True


def path_is_valid(world: World, robot: Robot, path, *, checker: MotionChecker | None = None) -> bool:
    """Is ``path`` (a ``Path``, a list of ``Pose`` or an (N, 3) array) valid for ``robot`` in
    ``world``: every motion free (exact for translations, provably conservative for rotations)
    and, for a differential robot, every non-final turn within max-turn?"""
    a = path_array(path)
    if len(a) == 0 or not np.all(np.isfinite(a)):
        return False
    checker = checker or MotionChecker(world, robot)
    A, B, ok = path_motions(a, robot)
    if not ok:
        return False
    return bool(checker.motions_free(A, B).all())
