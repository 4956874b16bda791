"""Paths as the planners handle them: (N, 3) arrays of (x, y, theta[rad]), their length, and
turning them into ``Path`` objects.  What makes a path valid is ``core.motion.validator``'s rule
(``MotionValidator``); ``path_is_valid`` asks it.
"""
from __future__ import annotations

import math

import numpy as np

from core.world.angles import wrap  # noqa: F401  (the angle rule; planners' name for it)
from core.world.model import DIFFERENTIAL, Path, Pose, Robot, World
from core.motion.validator import SAME_POINT, TURN_EPS, MotionValidator, differential_motions, path_array  # noqa: F401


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


def path_is_valid(world: World, robot: Robot, path, *, checker: MotionValidator | None = None) -> bool:
    """Is ``path`` (a ``Path``, a list of ``Pose`` or an (N, 3) array) valid for ``robot`` in
    ``world``?  The rule is ``core.motion.validator.MotionValidator.check_path``'s (pass ``checker``, a
    validator, to reuse one)."""
    return (checker or MotionValidator(world, robot)).path_valid(path)
