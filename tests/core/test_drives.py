"""core.drive.drives: profiles, kinematics, set-points and odometry (no bus)."""
from __future__ import annotations

import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
# tests/canopen (no __init__.py) would shadow the canopen package when tests/ is on sys.path
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import numpy as np  # noqa: E402
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.drive.drives import (DriveError, Profile, arc_deviation, check_robot, counts_per_metre, export_script,
                         forward_kinematics, inverse_kinematics, jacobian, odometry, odometry_path, plan_drives,
                         se2_exp, se2_log)
from core.world.geometry import angle_diff
from core.world.model import Drive, Kinematics, Limits, Path, Pose, Robot
from core.world.project import read_project
from canopen.script import CommandParser


def omni_robot():
    return read_project(ROOT / "projects" / "room.mrp").robot


def diff_robot():
    return read_project(ROOT / "projects" / "differential.mrp").robot


# ----------------------------------------------------------------------------- profiles
@pytest.mark.parametrize("v, a", [(0.5, 0.5), (10.0, 0.5), (0.1, 100.0), (1.0, 1.0)])
def test_profile_is_rest_to_rest_within_limits(v, a):
    p = Profile.fit(v, a)
    assert p.s(0) == 0 and p.s(p.duration) == pytest.approx(1.0)
    t = np.linspace(0, p.duration, 4001)
    s = np.array([p.s(x) for x in t])
    ds = np.diff(s) / np.diff(t)
    assert np.all(np.diff(s) >= -1e-12)
    assert ds.max() <= v * (1 + 1e-6)
    dds = np.diff(ds) / np.diff(t)[1:]
    assert np.abs(dds).max() <= a * 1.01
    # the fastest profile: either reaches v (trapezoid) or accelerates all the way (triangle)
    if v * v / a >= 1:
        assert p.duration == pytest.approx(2 * math.sqrt(1 / a))
    else:
        assert p.duration == pytest.approx(v / a + 1 / v)


# ----------------------------------------------------------------------------- kinematics
def test_omni_jacobian():
    r = omni_robot()
    J = jacobian(r)
    # rotation in place: every wheel rolls R * w
    assert np.allclose(J @ [0, 0, 1.0], [0.2, 0.2, 0.2])
    # forward motion: wheel at angle a rolls -sin(a)
    assert np.allclose(J @ [1.0, 0, 0], [-math.sin(math.radians(a)) for a in (90, 210, 330)])
    assert np.allclose(J @ [0, 1.0, 0], [math.cos(math.radians(a)) for a in (90, 210, 330)])


def test_differential_jacobian():
    r = diff_robot()
    J = jacobian(r)
    assert np.allclose(J @ [1.0, 0, 0], [1, 1])                 # straight: both wheels forward
    assert np.allclose(J @ [0, 0, 1.0], [-0.25, 0.25])          # turn left: left back, right forward


@given(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3, 3))
@settings(max_examples=60, deadline=None)
def test_inverse_then_forward_is_identity_omni(vx, vy, w):
    r = omni_robot()
    assert np.allclose(forward_kinematics(r, inverse_kinematics(r, (vx, vy, w))), (vx, vy, w), atol=1e-9)


@given(st.floats(-2, 2), st.floats(-3, 3))
@settings(max_examples=40, deadline=None)
def test_inverse_then_forward_is_identity_differential(vx, w):
    r = diff_robot()
    assert np.allclose(forward_kinematics(r, inverse_kinematics(r, (vx, 0.0, w))), (vx, 0.0, w), atol=1e-9)


@given(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1), st.floats(-5, 5), st.floats(-5, 5),
       st.floats(-3.1, 3.1))
@settings(max_examples=80, deadline=None)
def test_se2_log_exp_round_trip(x0, y0, t0, x1, y1, t1):
    a, b = Pose(x0, y0, t0), Pose(x1, y1, t1)
    c = se2_exp(a, se2_log(a, b))
    assert math.hypot(c.x - b.x, c.y - b.y) < 1e-7
    assert abs(angle_diff(c.theta, b.theta)) < 1e-9


def test_arc_deviation():
    assert arc_deviation(Pose(0, 0, 0), Pose(2, 0, 0)) == 0
    # chord 2 m turning 90 degrees: radius sqrt(2), sagitta r(1-cos 45°)
    d = arc_deviation(Pose(0, 0, 0), Pose(2, 0, math.pi / 2))
    assert d == pytest.approx(math.sqrt(2) * (1 - math.cos(math.pi / 4)))


def test_check_robot_errors():
    r = omni_robot()
    r.drives = r.drives[:2]
    with pytest.raises(DriveError, match="at least 3 drives"):
        check_robot(r)
    r = omni_robot()
    r.drives[1].node = r.drives[0].node
    with pytest.raises(DriveError, match="share a node id"):
        check_robot(r)
    r = diff_robot()
    r.drives.append(Drive(node=9))
    with pytest.raises(DriveError, match="needs 2 drives"):
        check_robot(r)
    r = omni_robot()
    for d in r.drives:
        d.angle = 0.0
    with pytest.raises(DriveError, match="do not span"):
        check_robot(r)
    with pytest.raises(DriveError, match="no configurations"):
        plan_drives(omni_robot(), Path([]))


# ----------------------------------------------------------------------------- trajectories
def hand_path(robot):
    s, g = robot.start, robot.goal
    return Path([s, Pose((s.x + g.x) / 2, s.y + 0.5, 1.0), g])


@pytest.mark.parametrize("robot_fn", [omni_robot, diff_robot])
def test_trajectory_respects_limits_and_ends_at_goal(robot_fn):
    r = robot_fn()
    r.limits = Limits(max_velocity=0.4, max_acceleration=0.3, max_angular_velocity=1.0,
                      max_angular_acceleration=2.0)
    path = hand_path(r)
    tr = plan_drives(r, path)
    t = np.linspace(0, tr.duration, 6001)
    poses = [tr.pose_at(x) for x in t]
    dt = t[1] - t[0]
    v = [math.hypot(b.x - a.x, b.y - a.y) / dt for a, b in zip(poses, poses[1:])]
    w = [abs(angle_diff(a.theta, b.theta)) / dt for a, b in zip(poses, poses[1:])]
    assert max(v) <= 0.4 * 1.01 and max(w) <= 1.0 * 1.01
    end = tr.pose_at(tr.duration + 1)
    assert end.distance(path.configurations[-1]) < 1e-9
    # from the rounded set-points, odometry recovers the goal within a millimetre
    samples = [tr.start_counts] + [m.targets for m in tr.motions]
    final = odometry(r, r.start, samples)[-1]
    assert final.distance(r.goal) < 0.001 and abs(angle_diff(final.theta, r.goal.theta)) < math.radians(0.05)


def test_omni_motions_stay_near_the_planned_segments():
    r = omni_robot()
    path = hand_path(r)
    tr = plan_drives(r, path, max_deviation=0.01)
    assert any(m.kind == "move+turn" for m in tr.motions)
    segs = path.configurations
    for t in np.linspace(0, tr.duration, 3000):
        p = tr.pose_at(t)
        d = min(_dist_to_segment(p, segs[i], segs[i + 1]) for i in range(len(segs) - 1))
        assert d <= 0.0101


def _dist_to_segment(p, a, b):
    ax, ay, bx, by = a.x, a.y, b.x, b.y
    L2 = (bx - ax) ** 2 + (by - ay) ** 2
    u = 0 if L2 == 0 else max(0, min(1, ((p.x - ax) * (bx - ax) + (p.y - ay) * (by - ay)) / L2))
    return math.hypot(p.x - ax - u * (bx - ax), p.y - ay - u * (by - ay))


def test_differential_motions_are_turns_and_straight_moves():
    r = diff_robot()
    tr = plan_drives(r, hand_path(r))
    kinds = {m.kind for m in tr.motions}
    assert kinds <= {"turn", "move"} and kinds == {"turn", "move"}
    for m in tr.motions:
        if m.kind == "turn":
            assert m.travel[0] == pytest.approx(-m.travel[1])
        else:
            assert m.travel[0] == pytest.approx(m.travel[1])


def test_counts_per_revolution():
    r = omni_robot()
    # a rotation by 2*pi*wheel_radius/R radians turns each wheel exactly once
    d = r.drives[0]
    angle = 2 * math.pi * d.radius / d.distance
    tr = plan_drives(r, Path([Pose(1, 1, 0), Pose(1, 1, angle)]))
    assert [m.kind for m in tr.motions] == ["turn"]
    assert tr.final_counts() == [4096, 4096, 4096]
    assert counts_per_metre(d) == pytest.approx(4096 / (2 * math.pi * 0.05))


def test_wheel_profiles_are_scaled_to_their_travel():
    r = omni_robot()
    tr = plan_drives(r, hand_path(r))
    prev = tr.start_counts
    for m in tr.motions:
        for i in range(3):
            delta = abs(m.targets[i] - prev[i])
            if delta > 1000:
                assert m.velocity[i] / delta == pytest.approx(m.profile.v, rel=1e-3)
                assert m.acceleration[i] / delta == pytest.approx(m.profile.a, rel=1e-3)
        prev = m.targets


def test_time_scale_only_changes_time():
    r = omni_robot()
    a, b = plan_drives(r, hand_path(r)), plan_drives(r, hand_path(r), time_scale=10)
    assert [m.targets for m in a.motions] == [m.targets for m in b.motions]
    assert b.duration == pytest.approx(a.duration / 10)


def test_counts_at_follows_the_targets():
    r = diff_robot()
    tr = plan_drives(r, hand_path(r))
    assert tr.counts_at(0) == [0.0, 0.0]
    assert tr.counts_at(tr.duration + 1) == [float(c) for c in tr.final_counts()]
    t_end_first = tr.motions[0].duration
    assert tr.counts_at(t_end_first) == pytest.approx(tr.motions[0].targets)


def test_odometry_path():
    r = diff_robot()
    tr = plan_drives(r, hand_path(r))
    p = odometry_path(r, r.start, [tr.counts_at(t) for t in np.linspace(0, tr.duration, 50)])
    assert len(p) == 50 and p.planner == "odometry" and p.configurations[-1].distance(r.goal) < 0.01


# ----------------------------------------------------------------------------- the exported script
def test_export_script_compiles_and_contains_the_sequence():
    project = read_project(ROOT / "projects" / "room.mrp")
    text = export_script(project, hand_path(project.robot))
    p = CommandParser(None)
    p.set_source(text)
    assert p.compile() == []
    names = [c.name for c in p.commands]
    assert names[:2] == ["Open", "Init"] and names[-1] == "Close"
    for n in (1, 2, 3):
        # the setup goes through the CiA 402 commands (issue 15), in this order, once per drive
        setup = [(c.name, c.args) for c in p.commands
                 if c.name.startswith("Drive") and c.name != "DriveWaitTarget" and c.args[0] == n]
        assert setup == [("DriveEnable", (n, 5000)), ("DriveHoming", (n, 35, 5000)),
                         ("DriveMode", (n, 1, 5000))]
        assert f"PdoWrite {n} 1 0x1F 0x00" in text
    # no controlword by hand over SDO: only the synchronised moves write it, by RPDO1
    assert not [c for c in p.commands if c.name == "SdoWrite" and c.args[1] == 0x6040]
    no_home = CommandParser(None)
    no_home.set_source(export_script(project, hand_path(project.robot), home=False))
    assert no_home.compile() == []
    assert not [c for c in no_home.commands if c.name == "DriveHoming" or c.args[1:2] == (0x607C,)]
    motions = plan_drives(project.robot, hand_path(project.robot)).motions
    assert names.count("Sync") == 2 * len(motions)
    # each motion waits for every drive's target reached, then checks its position within the window
    assert names.count("DriveWaitTarget") == 3 * len(motions) and "Sleep" not in names
    assert "SdoWrite 1 0x607A 0 i32" in text and "0x6081" in text and "0x6083" in text


def test_export_without_path_says_so():
    project = read_project(ROOT / "projects" / "room.mrp")
    project.path = None
    with pytest.raises(DriveError, match="no path"):
        export_script(project)


def test_export_bad_robot():
    project = read_project(ROOT / "projects" / "room.mrp")
    project.robot.kinematics = Kinematics(type="differential")
    with pytest.raises(DriveError, match="needs 2 drives"):
        export_script(project, hand_path(project.robot))
