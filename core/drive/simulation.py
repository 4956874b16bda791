"""A path turned into frames for the SimulationControl (first, previous, next, last, run ...).

Frames are interpolated along the path with the robot's kinematics, as the project format
defines the motion between configurations:

- omnidirectional: x, y and theta change together, linearly, theta the shorter way round;
- differential: turn in place to the segment's heading, drive straight, and at the end turn in
  place to the goal's heading; two configurations at the same position: a turn in place to the
  second's theta.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from core.world.angles import diff as angle_diff, wrap as wrap_angle
from core.world.model import DIFFERENTIAL, Path, Pose


@dataclass(frozen=True)
class Frame:
    index: int
    pose: Pose
    segment: int  # index of the path configuration this frame moves away from
    motion: int = 0        # index into motion_segments(path, kinematics) of the motion it is on
    fraction: float = 0.0  # how far along that motion (0 ... 1)


def motion_segments(path: Path, kinematics: str) -> list[tuple[Pose, Pose, int]]:
    """The elementary motions of a path: (from, to, configuration index) with one kind of motion
    each (for differential robots: separate turns and straight drives)."""
    c = path.configurations
    out: list[tuple[Pose, Pose, int]] = []
    if kinematics != DIFFERENTIAL:
        return [(c[i], c[i + 1], i) for i in range(len(c) - 1)]
    heading = c[0].theta if c else 0.0
    for i in range(len(c) - 1):
        a, b = c[i], c[i + 1]
        if math.hypot(b.x - a.x, b.y - a.y) > 1e-12:
            h = math.atan2(b.y - a.y, b.x - a.x)
            if abs(angle_diff(heading, h)) > 1e-12:
                out.append((Pose(a.x, a.y, heading), Pose(a.x, a.y, h), i))
            out.append((Pose(a.x, a.y, h), Pose(b.x, b.y, h), i))
            heading = h
        elif i < len(c) - 2:
            # zero translation: a turn in place to the next configuration's theta (the validator's rule)
            if abs(angle_diff(heading, b.theta)) > 1e-12:
                out.append((Pose(a.x, a.y, heading), Pose(a.x, a.y, b.theta), i))
            heading = b.theta
        if i == len(c) - 2 and abs(angle_diff(heading, b.theta)) > 1e-12:
            out.append((Pose(b.x, b.y, heading), Pose(b.x, b.y, b.theta), i))
    return out


def interpolate(a: Pose, b: Pose, t: float) -> Pose:
    return Pose(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, wrap_angle(a.theta + angle_diff(a.theta, b.theta) * t))


class Simulation:
    """The frames of one path: ``len(sim)``, ``sim.frame(i)``, ``sim.pose(i)``."""

    def __init__(self, path: Path, kinematics: str = "omnidirectional", *, step: float = 0.05,
                 angular_step: float = math.radians(3)):
        if not path.configurations:
            raise ValueError("the path has no configurations")
        self.path = path
        self.kinematics = kinematics
        frames: list[Frame] = [Frame(0, path.configurations[0], 0)]
        for m, (a, b, seg) in enumerate(motion_segments(path, kinematics)):
            n = max(1, math.ceil(max(a.distance(b) / step, abs(angle_diff(a.theta, b.theta)) / angular_step)))
            for k in range(1, n + 1):
                frames.append(Frame(len(frames), interpolate(a, b, k / n), seg, m, k / n))
        last = path.configurations[-1]
        f = frames[-1]
        frames[-1] = Frame(f.index, Pose(last.x, last.y, last.theta), f.segment, f.motion, f.fraction)  # on the goal
        self.frames = frames

    def __len__(self) -> int:
        return len(self.frames)

    def frame(self, i: int) -> Frame:
        return self.frames[max(0, min(i, len(self.frames) - 1))]

    def pose(self, i: int) -> Pose:
        return self.frame(i).pose

    def progress(self, i: int) -> float:
        """Percent done at frame ``i``."""
        return 100.0 * i / (len(self.frames) - 1) if len(self.frames) > 1 else 100.0
