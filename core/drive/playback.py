"""Playback in real time: where the robot is ``t`` seconds into its path, and which frame that is.

The timing is the one the drives run (:func:`core.drive.drives.time_parametrise`: every motion a
constant-twist piece with the fastest trapezoidal profile under ``robot.limits``), so a path
played at 1x takes exactly as long as the generated drive script.  A :class:`Timeline` maps
time to the continuous pose and to the :class:`~core.drive.simulation.Simulation`'s frames (the
thesis's frame stepping), both ways.  No Qt here.
"""
from __future__ import annotations

import bisect
import math

from core.drive.drives import TimedPiece, se2_exp, time_parametrise
from core.world.model import Pose, Robot
from core.drive.simulation import Simulation


class Timeline:
    """``duration`` [s]; ``pose_at(t)``; ``frame_at(t)``; ``time_of_frame(i)``."""

    def __init__(self, sim: Simulation, robot: Robot | None = None):
        self.sim = sim
        self.robot = robot if robot is not None else Robot()
        self.pieces: list[TimedPiece] = time_parametrise(self.robot, sim.path, kinematics=sim.kinematics)
        self.duration = (self.pieces[-1].t0 + self.pieces[-1].duration) if self.pieces else 0.0
        self._starts = [p.t0 for p in self.pieces]
        self.frame_times = self._frame_times()

    def _frame_times(self) -> list[float]:
        by_motion: dict[int, list[TimedPiece]] = {}
        for p in self.pieces:
            by_motion.setdefault(p.motion, []).append(p)
        # a motion without pieces (no movement) takes no time: it sits where the next one starts
        next_start: dict[int, float] = {}
        t_next = self.duration
        last_motion = self.sim.frames[-1].motion if self.sim.frames else 0
        for m in range(last_motion, -1, -1):
            if m in by_motion:
                t_next = by_motion[m][0].t0
            next_start[m] = t_next
        out = []
        for i, f in enumerate(self.sim.frames):
            if i == 0:
                out.append(0.0)
                continue
            pieces = by_motion.get(f.motion)
            if not pieces:
                t = next_start.get(f.motion, self.duration)
            else:
                p = next((q for q in pieces if f.fraction <= q.u1 + 1e-12), pieces[-1])
                span = p.u1 - p.u0
                local = (f.fraction - p.u0) / span if span > 0 else 1.0
                t = p.t0 + p.profile.time_at(local)
            out.append(max(t, out[-1]))  # never backwards (rounding at piece borders)
        if len(out) > 1:
            out[-1] = self.duration
        return out

    def clamp(self, t: float) -> float:
        return min(max(float(t), 0.0), self.duration)

    def pose_at(self, t: float) -> Pose:
        """The planned pose ``t`` seconds after the start (continuous, between frames too)."""
        if not self.pieces:
            return self.sim.pose(len(self.sim) - 1)
        t = self.clamp(t)
        if t >= self.duration:
            return self.sim.pose(len(self.sim) - 1)
        k = max(0, bisect.bisect_right(self._starts, t) - 1)
        p = self.pieces[k]
        s = p.profile.s(t - p.t0)
        return se2_exp(p.start, tuple(s * c for c in p.twist))

    def frame_at(self, t: float) -> int:
        """The last frame reached at time ``t``."""
        return max(0, bisect.bisect_right(self.frame_times, self.clamp(t) + 1e-12) - 1)

    def time_of_frame(self, i: int) -> float:
        return self.frame_times[max(0, min(int(i), len(self.frame_times) - 1))]


def distance_to_path(path, x: float, y: float) -> float:
    """How far (x, y) lies from the planned path's polyline [m] (the live deviation)."""
    c = path.configurations if path is not None else []
    if not c:
        return float("nan")
    if len(c) == 1:
        return math.hypot(x - c[0].x, y - c[0].y)
    best = math.inf
    for a, b in zip(c, c[1:]):
        dx, dy = b.x - a.x, b.y - a.y
        L2 = dx * dx + dy * dy
        u = 0.0 if L2 == 0 else min(1.0, max(0.0, ((x - a.x) * dx + (y - a.y) * dy) / L2))
        best = min(best, math.hypot(x - (a.x + u * dx), y - (a.y + u * dy)))
    return best


__all__ = ["Timeline", "distance_to_path"]
