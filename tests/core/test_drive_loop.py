"""Drive, sense, re-plan (core.drive.loop) on simulated CiA 402 drives over a virtual CAN bus.

Every run is bounded by simulated time and planner iterations (never by wall-clock time); the
driven trajectory is checked against the REAL world (every block, known or not) with the exact
continuous motion checker."""
from __future__ import annotations

import math
import pathlib
import sys
import threading

ROOT = pathlib.Path(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import shapely  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.motion.collision import MotionChecker  # noqa: E402
from core.drive.loop import (DriveConfig, DriveSetupError, free_space_disconnected, run_drive,  # noqa: E402
                             stopping_distance)
from core.world.geometry import angle_diff  # noqa: E402
from core.world.model import Block, Drive, Limits, Pose, Project, Robot, Wall, World  # noqa: E402
from core.world.project import read_project  # noqa: E402
from core.drive.seen_map import SeenMap  # noqa: E402
from core.drive.sensing import RangeSensor  # noqa: E402

SHORT = DriveConfig(max_time=120.0, max_iterations=5000)


def omni_robot(start: Pose, goal: Pose) -> Robot:
    drives = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    return Robot(name="omni", shape=geo.rectangle(0.6, 0.4), start=start, goal=goal, drives=drives, limits=Limits())


def corridor(length: float = 8.0, width: float = 3.0, blocks=()) -> Project:
    world = World(wall=Wall(name="w", points=geo.rectangle(length, width, (length / 2, width / 2))), blocks=list(blocks))
    return Project(name="t", world=world,
                   robot=omni_robot(Pose(1.0, width / 2, 0.0), Pose(length - 1.0, width / 2, 0.0)))


def real_collisions(project: Project, trajectory) -> int:
    """Motions between consecutive driven poses that are not free in the real world."""
    arr = np.array([p.as_tuple() for p in trajectory])
    checker = MotionChecker(project.world, project.robot)
    return int((~checker.motions_free(arr[:-1], arr[1:])).sum())


def assert_dense(trajectory) -> None:
    for a, b in zip(trajectory, trajectory[1:]):
        assert a.distance(b) <= 0.05 and abs(math.degrees(angle_diff(a.theta, b.theta))) <= 5.0


def wall_of_points(x: float, y0: float, y1: float) -> np.ndarray:
    ys = np.arange(y0, y1 + 1e-9, 0.02)
    return np.column_stack([np.full_like(ys, x), ys])


# ------------------------------------------------------------------ the stopping rule
def test_stopping_distance_is_the_documented_formula():
    robot = omni_robot(Pose(), Pose())
    cfg = DriveConfig()
    v, a, w, al = 0.5, 0.5, math.radians(90), math.radians(180)
    react = 1 / 10 + 0.02
    expected = v * v / (2 * a) + v * react + robot.radius * (w * w / (2 * al) + w * react)
    assert stopping_distance(robot, cfg) == pytest.approx(expected)


def test_a_sensor_too_short_to_stop_in_is_refused():
    p = corridor()
    with pytest.raises(DriveSetupError, match="cannot stop within the sensor's range"):
        run_drive(p, config=DriveConfig(sensor=RangeSensor(range_max=0.5, range_min=0.05)))


def test_a_margin_below_the_arc_deviation_is_refused():
    with pytest.raises(DriveSetupError, match="safety margin"):
        run_drive(corridor(), config=DriveConfig(margin=0.005))


def test_the_robot_stops_before_an_obstacle_that_closes_the_way():
    """An obstacle injected across the corridor 2.5 m ahead of the robot once it moves: the robot
    stops by quick stop before touching it, the run ends with no path, the drives stand."""
    p = corridor(length=12.0)
    injected = {}

    def inject(t, seen):
        if t >= 1.0 and not injected:
            injected["x"] = 1.0 + 2.5
            seen.add_points(wall_of_points(injected["x"], 0.0, 3.0))

    r = run_drive(p, seed=2, config=SHORT, inject=inject)
    assert r.stop_reason == "no-path" and not r.reached
    assert "no path" in r.message and r.drives_stopped
    kinds = [e.kind for e in r.events]
    assert "obstacle" in kinds and "stop" in kinds
    obstacle = shapely.LineString([(injected["x"], 0.0), (injected["x"], 3.0)])
    gap = min(geo.to_shapely(p.robot.footprint_at(q)).distance(obstacle) for q in r.trajectory)
    assert gap >= DriveConfig().margin
    stop = next(e for e in r.events if e.kind == "stop")
    assert stop.data["stop_distance_m"] <= stopping_distance(p.robot, DriveConfig())


def test_replans_around_an_injected_obstacle_and_reaches_the_goal():
    p = corridor(length=10.0, width=4.0)
    seen_at = {}

    def inject(t, seen):
        if t >= 0.5 and not seen_at:
            seen_at["t"] = t
            seen.add_points(wall_of_points(5.0, 0.0, 2.6))      # closes the lower 2.6 m of the corridor

    r = run_drive(p, seed=4, config=SHORT, inject=inject)
    assert r.reached, r.message
    assert r.replans >= 1 and len(r.replan_times_s) == r.replans and len(r.paths) == r.replans + 1
    assert real_collisions(p, r.trajectory) == 0
    blocker = shapely.LineString([(5.0, 0.0), (5.0, 2.6)])
    assert min(geo.to_shapely(p.robot.footprint_at(q)).distance(blocker) for q in r.trajectory) > 0.05
    assert r.final_pose.distance(p.robot.goal) <= 0.01


def test_abort_stops_the_drives():
    p = corridor(length=12.0)
    cancel = threading.Event()

    def observer(kind, data):
        if kind == "scan" and data["time"] >= 2.0:
            cancel.set()

    r = run_drive(p, seed=1, config=SHORT, cancel=cancel, observer=observer)
    assert r.stop_reason == "aborted" and not r.reached
    assert r.drives_stopped
    assert [e.kind for e in r.events][-2:] == ["stop", "aborted"]
    # stopped within the stopping distance of where the abort was seen (2 s at most 1 m in)
    assert r.final_pose.x < 1.0 + 1.0 + stopping_distance(p.robot, DriveConfig())


def test_same_seed_same_run():
    p = read_project(ROOT / "projects" / "corridor-closed.mrp")
    a = run_drive(p, seed=5, config=SHORT)
    b = run_drive(p, seed=5, config=SHORT)
    assert [q.as_tuple() for q in a.trajectory] == [q.as_tuple() for q in b.trajectory]
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    assert a.seen_polygons == b.seen_polygons


# ------------------------------------------------------------------ the samples
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_detour_sample_reaches_the_goal_without_touching_the_real_world(seed):
    p = read_project(ROOT / "projects" / "corridor-detour.mrp")
    assert any(not b.known for b in p.world.blocks)
    r = run_drive(p, seed=seed, config=DriveConfig(max_time=300.0))
    assert r.reached, r.message
    assert r.replans >= 1                      # the crate is beyond the sensor's range at the start
    assert real_collisions(p, r.trajectory) == 0
    assert_dense(r.trajectory)
    assert r.drives_stopped


def test_the_closed_sample_ends_with_no_path_and_the_drives_stopped():
    p = read_project(ROOT / "projects" / "corridor-closed.mrp")
    r = run_drive(p, seed=1, config=SHORT)
    assert r.stop_reason == "no-path" and not r.reached
    assert r.message.startswith("no path:")
    assert r.drives_stopped
    assert real_collisions(p, r.trajectory) == 0


# ------------------------------------------------------------------ the pieces
def test_free_space_disconnection_is_proved_only_when_the_way_is_closed():
    robot = omni_robot(Pose(1, 1.5, 0), Pose(9, 1.5, 0))
    closed = World(wall=Wall(points=geo.rectangle(10, 3, (5, 1.5))),
                   blocks=[Block(points=[(5, 0), (5.5, 0), (5.5, 3), (5, 3)])])
    gap = World(wall=closed.wall, blocks=[Block(points=[(5, 0), (5.5, 0), (5.5, 2.3), (5, 2.3)])])
    tight = World(wall=closed.wall, blocks=[Block(points=[(5, 0), (5.5, 0), (5.5, 2.7), (5, 2.7)])])
    assert free_space_disconnected(closed, robot, robot.start, robot.goal)
    assert not free_space_disconnected(gap, robot, robot.start, robot.goal)          # 0.7 m: room to pass
    assert free_space_disconnected(tight, robot, robot.start, robot.goal)            # 0.3 m < the 0.4 m robot


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_known_edges_are_explained_and_unknown_ones_are_seen(seed):
    rng = np.random.default_rng(seed)
    x0, y0 = rng.uniform(3, 7), rng.uniform(2, 6)
    hidden = Block(name="hidden", points=geo.rectangle(0.6, 0.6, (x0, y0)), known=False)
    known = Block(name="known", points=geo.rectangle(0.5, 0.5, (x0 - 1.5, y0 + 1.0)))
    world = World(wall=Wall(points=geo.rectangle(10, 8, (5, 4))), blocks=[known, hidden])
    sensor = RangeSensor()
    seen = SeenMap(world.known_world(), tolerance=SeenMap.tolerance_for(sensor.noise_sd),
                   inflation=SeenMap.inflation_for(sensor.noise_sd, 0.05))
    pose = Pose(1.0, 1.0, 0.3)
    for _ in range(5):
        seen.add(sensor.scan(world, pose, rng=rng))
    assert len(seen) > 0
    hidden_poly = geo.to_shapely(hidden.points)
    c = seen.cell
    for ix, iy in seen.cells:             # every seen cell is at the hidden block, none at the known edges
        assert shapely.box(ix * c, iy * c, (ix + 1) * c, (iy + 1) * c).distance(hidden_poly) <= 0.05
    grown = shapely.union_all([shapely.box(*b) for b in seen.cell_boxes()]).buffer(seen.inflation)
    polys = shapely.union_all([shapely.Polygon(p) for p in seen.polygons()])
    assert polys.buffer(1e-9).covers(grown)


@pytest.mark.parametrize("seed", [0, 1])
def test_generated_rooms_with_unknown_boxes_never_touch_the_real_world(seed):
    """Rooms with a few random known and unknown boxes (none under the start or the goal): the run
    reaches the goal or says no path, the drives stand at the end, and the driven trajectory
    never touches the real world."""
    rng = np.random.default_rng(100 + seed)
    start, goal = Pose(1.0, 1.0, 0.0), Pose(9.0, 7.0, math.pi / 2)
    keep_out = shapely.union_all([shapely.Point(start.x, start.y).buffer(1.0), shapely.Point(goal.x, goal.y).buffer(1.0)])
    blocks = []
    while len(blocks) < 6:
        c = (float(rng.uniform(1.5, 8.5)), float(rng.uniform(1.5, 6.5)))
        pts = geo.rectangle(float(rng.uniform(0.3, 1.2)), float(rng.uniform(0.3, 1.2)), c)
        if geo.to_shapely(pts).intersects(keep_out):
            continue
        blocks.append(Block(name=f"b{len(blocks)}", points=pts, known=len(blocks) % 2 == 0))
    p = Project(name="g", world=World(wall=Wall(points=geo.rectangle(10, 8, (5, 4))), blocks=blocks),
                robot=omni_robot(start, goal))
    r = run_drive(p, seed=seed, config=DriveConfig(max_time=200.0, max_iterations=5000))
    assert r.stop_reason in ("reached", "no-path"), r.message
    assert r.drives_stopped
    assert real_collisions(p, r.trajectory) == 0
    if r.reached:
        assert r.final_pose.distance(goal) <= 0.01


def test_a_goal_inside_the_safety_margin_ends_with_no_path_and_says_why():
    p = corridor(length=8.0)
    p.robot.goal = Pose(8.0 - 0.32, 1.5, 0.0)        # 2 cm from the wall: valid, but inside the 5 cm margin
    r = run_drive(p, seed=1, config=SHORT)
    assert r.stop_reason == "no-path" and r.drives_stopped
    assert "the goal lies within the safety margin (0.05 m)" in r.message
    assert r.trajectory == [p.robot.start] or len(r.trajectory) == 1


@pytest.mark.parametrize("kind", ["omni", "differential"])
def test_a_quick_stop_brakes_every_wheel_together_along_the_current_arc(kind):
    """Mid-way through a motion that turns while it moves, the quick stop (6085h per drive from
    quick_stop_decelerations, controlword by RPDO1 at one SYNC) stops all wheels at the same SYNC
    and the robot keeps its twist's direction while braking (it stays on the current arc)."""
    from core.drive.loop import CanDrives, quick_stop_decelerations
    from core.drive.drives import forward_kinematics, counts_per_metre, plan_drives
    from core.world.model import Kinematics, Path

    if kind == "omni":
        robot = omni_robot(Pose(0, 0, 0), Pose(3, 1, 1.0))
        path = Path([Pose(0, 0, 0), Pose(3, 1, 1.0)])
    else:
        robot = omni_robot(Pose(0, 0, 0), Pose(3, 0, 0))
        robot.kinematics = Kinematics(type="differential")
        robot.drives = [Drive(node=1, angle=math.radians(90), distance=0.25, radius=0.06),
                        Drive(node=2, angle=math.radians(-90), distance=0.25, radius=0.06)]
        path = Path([Pose(0, 0, 0), Pose(0, 0, 1.2)])                  # a turn in place
    traj = plan_drives(robot, path, max_deviation=1.0)
    m = traj.motions[0]
    cpm = np.array([counts_per_metre(d) for d in robot.drives])
    with CanDrives(robot) as d:
        d.set_point(m.targets, m.velocity, m.acceleration)
        for _ in range(int(m.duration / 2 / 0.02)):
            d.advance(0.02)
            d.sync()
        vel = np.array(d.velocities, dtype=float)
        before = forward_kinematics(robot, vel / cpm)
        t_stop, dec = quick_stop_decelerations(robot, vel)
        assert t_stop > 0.05
        d.quick_stop(dec)
        stopped_at = []
        prev = np.array(d.positions, dtype=float)
        for k in range(int(t_stop / 0.02) + 20):
            d.advance(0.02)
            d.sync()
            pos = np.array(d.positions, dtype=float)
            step = forward_kinematics(robot, (pos - prev) / cpm)
            if np.linalg.norm(pos - prev) > 50:     # well above count rounding (equal decelerations: cos 0.08)
                cos = step @ before / (np.linalg.norm(step) * np.linalg.norm(before))
                assert cos > 0.99
            prev = pos
            stopped_at.append([v == 0 for v in d.velocities])
        first = [next(i for i, s in enumerate(stopped_at) if s[j]) for j in range(len(robot.drives))]
        assert max(first) - min(first) <= 1                 # every wheel stands within one 20 ms step
        assert abs(max(first) * 0.02 - t_stop) <= 0.05
        assert d.standing()


def test_the_simulated_time_limit_ends_the_run_with_the_drives_stopped():
    r = run_drive(corridor(length=12.0), seed=1, config=DriveConfig(max_time=2.0))
    assert r.stop_reason == "time-limit" and not r.reached and r.drives_stopped
    assert 2.0 <= r.sim_time_s <= 2.0 + 3.0          # the limit, then the quick stop
    assert [e.kind for e in r.events][-2:] == ["stop", "time-limit"]
