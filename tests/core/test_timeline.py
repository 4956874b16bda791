"""core.drive.playback.Timeline: real-time playback with the drives' timing, on seeded random paths."""
from __future__ import annotations

import math
import random

import pytest

from core.drive.drives import plan_drives, time_parametrise
from core.world.model import DIFFERENTIAL, Drive, Kinematics, Limits, Path, Pose, Robot
from core.drive.playback import Timeline
from core.drive.simulation import Simulation


def _robot(kind: str) -> Robot:
    r = Robot(limits=Limits(max_velocity=0.4, max_acceleration=0.3))
    if kind == DIFFERENTIAL:
        r.kinematics = Kinematics(type=DIFFERENTIAL)
        r.drives = [Drive(node=1, angle=math.radians(90), distance=0.25, radius=0.06),
                    Drive(node=2, angle=math.radians(-90), distance=0.25, radius=0.06)]
    else:
        r.drives = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    return r


def _path(seed: int, n: int) -> Path:
    rng = random.Random(seed)
    poses = [Pose(rng.uniform(0, 10), rng.uniform(0, 8), rng.uniform(-math.pi, math.pi)) for _ in range(n)]
    if n > 2:
        poses.insert(2, Pose(poses[1].x, poses[1].y, poses[1].theta))  # a motion that does not move
    return Path(poses)


@pytest.mark.parametrize("kind", ["omnidirectional", DIFFERENTIAL])
@pytest.mark.parametrize("seed", range(6))
def test_timeline_matches_the_drives_timing_and_the_frames(kind, seed):
    robot = _robot(kind)
    path = _path(seed, 2 + seed)
    sim = Simulation(path, kind)
    tl = Timeline(sim, robot)
    assert tl.duration == pytest.approx(plan_drives(robot, path).duration)  # the drives' time
    times = tl.frame_times
    assert len(times) == len(sim) and times[0] == 0.0 and times[-1] == pytest.approx(tl.duration)
    assert all(b >= a for a, b in zip(times, times[1:]))
    for i in range(len(sim)):
        p, q = tl.pose_at(times[i]), sim.pose(i)
        assert math.hypot(p.x - q.x, p.y - q.y) < 0.02          # arcs stay within max_deviation
        assert abs(math.remainder(p.theta - q.theta, 2 * math.pi)) < 0.02
        assert times[tl.frame_at(times[i])] == pytest.approx(times[i])
    end = tl.pose_at(tl.duration + 5)
    assert end.as_tuple() == pytest.approx(path.configurations[-1].as_tuple())


def test_the_speed_follows_the_limits():
    robot = _robot("omnidirectional")
    path = Path([Pose(0, 0, 0), Pose(8, 0, 0)])        # long: reaches the top speed
    tl = Timeline(Simulation(path), robot)
    v, a = robot.limits.max_velocity, robot.limits.max_acceleration
    assert tl.duration == pytest.approx(8 / v + v / a)   # trapezoid: accelerate, cruise, brake
    mid = tl.duration / 2
    speed = (tl.pose_at(mid + 0.05).x - tl.pose_at(mid - 0.05).x) / 0.1
    assert speed == pytest.approx(v, rel=1e-6)
    assert tl.pose_at(0.5).x == pytest.approx(0.5 * a * 0.25)


def test_profile_time_at_inverts_s():
    for piece in time_parametrise(_robot("omnidirectional"), _path(3, 5)):
        prof = piece.profile
        for k in range(11):
            t = prof.duration * k / 10
            assert prof.time_at(prof.s(t)) == pytest.approx(t, abs=1e-9)


def test_a_robot_without_drives_plays_with_the_default_limits():
    path = Path([Pose(1, 1, 0), Pose(3, 1, 0)])
    tl = Timeline(Simulation(path), Robot())
    assert tl.duration > 0 and tl.pose_at(tl.duration).x == pytest.approx(3)
    single = Timeline(Simulation(Path([Pose(1, 1, 0)])), Robot())
    assert single.duration == 0 and single.frame_at(3.0) == 0
