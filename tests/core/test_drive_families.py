"""The drive loop on generated worlds (``bench/drive_families.py``), one fixed seed per failure
class of issue 22: each solvable one is reached without touching the real world, each closed one
ends with a proved "no path" and the drives stopped.  Bounded by simulated time, re-plans and
planner iterations, never by the clock (the ``--timeout`` test uses the fake clock)."""
from __future__ import annotations

import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "bench"))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import drive_families  # noqa: E402
from core.drive.loop import DriveConfig, run_drive  # noqa: E402
from core.drive.replan import PROOF_DISC  # noqa: E402
from core.motion.collision import MotionChecker  # noqa: E402
from core.world import geometry as geo  # noqa: E402
from core.world.model import Block, Drive, Limits, Pose, Project, Robot, Wall, World  # noqa: E402
from lower_bound import disc_shortest_path  # noqa: E402

CFG = DriveConfig(max_time=200.0, max_replans=30, max_iterations=5000)


def real_collisions(project, trajectory) -> int:
    arr = np.array([p.as_tuple() for p in trajectory])
    return int((~MotionChecker(project.world, project.robot).motions_free(arr[:-1], arr[1:])).sum())


def stop_slack(result) -> list[float]:
    """Obstacle distance - braking distance of every stop decision that had a collision ahead."""
    return [e.data["obstacle_m"] - e.data["braking_m"] for e in result.events
            if e.kind == "obstacle" and e.data.get("action") == "stop" and e.data.get("obstacle_m") is not None]


# family, seed: each failed in the measurements (or in bench/bench_drive.py before the fix)
SOLVABLE = [
    ("thin-wall", 1),       # "the robot stands within the safety margin" after a late stop
    ("gap", 3),             # the 1 m gap, same
    ("near-start", 3),      # an unknown block 3 cm from the start: "no path" at t = 0
    ("near-start", 1),      # 8 cm
    ("sliver", 2),          # an unknown block sticking out of a known one
    ("maze", 1),            # hidden walls in a maze: many re-plans, then a false "no path"
    ("pillars", 1),         # a room of hidden pillars
    ("u-trap", 1),
    ("u-trap-diff", 2),     # the differential U-trap
    ("detour-diff", 1),
]


@pytest.mark.parametrize("family,seed", SOLVABLE, ids=[f"{f}-{s}" for f, s in SOLVABLE])
def test_a_solvable_generated_world_is_reached_without_touching_the_real_world(family, seed):
    p = drive_families.make(family, seed)
    r = run_drive(p, seed=seed, config=CFG)
    assert r.reached, r.message
    assert r.drives_stopped and real_collisions(p, r.trajectory) == 0
    assert r.final_pose.distance(p.robot.goal) <= 0.01
    assert r.replans <= 5                                     # commit and repair: no thrashing
    assert all(s >= 0 for s in stop_slack(r))                 # every stop decided in time
    bound = disc_shortest_path(p)
    assert bound is not None and r.distance_m <= 1.6 * bound


def test_an_unknown_block_at_the_start_is_escaped_at_reduced_speed():
    p = drive_families.make("near-start", 3)                  # 3 cm: inside the 5 cm margin at t = 0
    r = run_drive(p, seed=3, config=CFG)
    assert r.reached, r.message
    kinds = [e.kind for e in r.events]
    assert kinds[1] == "escape" and r.escapes >= 1
    assert real_collisions(p, r.trajectory) == 0


@pytest.mark.parametrize("family,seed", [("enclosed", 1), ("enclosed", 2), ("door-closed", 1)])
def test_a_closed_generated_world_ends_with_a_proved_no_path(family, seed):
    p = drive_families.make(family, seed)
    r = run_drive(p, seed=seed, config=CFG)
    assert r.stop_reason == "no-path" and not r.reached, r.message
    assert r.proof is not None and r.proof["proof"] == PROOF_DISC
    assert r.drives_stopped and real_collisions(p, r.trajectory) == 0
    assert r.replans <= 10
    assert r.as_json()["proof"]["proof"] == PROOF_DISC


def test_a_way_too_narrow_for_the_robot_but_not_for_its_disc_is_not_called_no_path():
    """A 0.41 m gap: the 0.4 m inscribed disc passes (nothing is proved), the robot with its 1 cm
    arc deviation does not: the run ends "not-found" (the planners' budget), never "no path"."""
    p = _narrow(0.41)
    r = run_drive(p, seed=1, config=DriveConfig(max_time=60.0, max_iterations=300, e_max=5))
    assert r.stop_reason == "not-found" and r.proof is None and "not proved" in r.message
    assert r.drives_stopped


def _narrow(gap: float) -> Project:
    w, h = 8.0, 4.0
    y0 = h / 2 - gap / 2
    blocks = [Block(name="k1", points=geo.rectangle(0.2, y0, (4.0, y0 / 2))),
              Block(name="k2", points=geo.rectangle(0.2, h - y0 - gap, (4.0, (h + y0 + gap) / 2)))]
    drives = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), start=Pose(1.0, 2.0, 0.0), goal=Pose(7.0, 2.0, 0.0),
                  drives=drives, limits=Limits())
    return Project(name="narrow", world=World(wall=Wall(points=geo.rectangle(w, h, (w / 2, h / 2))), blocks=blocks),
                   robot=robot)


def _corner() -> Project:
    """Two 0.55 m corridors meeting at a right angle: the 0.4 m inscribed disc (and the 0.4 m wide
    robot, straight) fits, but the 0.6 m long robot cannot turn the corner with its 5 cm margin:
    nothing proves it, so a sampling planner searches until its budget or the deadline."""
    boxes = [(0.01, 0.01, 5.99, 1.0), (0.01, 1.55, 3.45, 5.99), (4.0, 1.0, 5.99, 5.99)]
    blocks = [Block(name=f"k{i}", points=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)]) for i, (x0, y0, x1, y1) in enumerate(boxes)]
    drives = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), start=Pose(1.0, 1.275, 0.0),
                  goal=Pose(3.725, 5.0, math.pi / 2), drives=drives, limits=Limits())
    return Project(name="corner", world=World(wall=Wall(points=geo.rectangle(6, 6, (3, 3))), blocks=blocks), robot=robot)


def test_the_timeout_bounds_the_initial_plan(fake_clock):
    """With a planner budget far beyond any time limit, ``timeout`` still ends the run, during the
    initial plan (no motion), with the drives standing -- on the fake clock."""
    p = _corner()
    r = run_drive(p, seed=1, config=DriveConfig(timeout=5.0, max_iterations=10 ** 9))
    assert r.stop_reason == "timeout" and r.drives_stopped, r.message
    assert "plan" not in [e.kind for e in r.events] and len(r.trajectory) == 1


def test_a_passage_narrower_than_the_diagonal_is_taken_by_the_narrow_route_without_sampling():
    """Enclosed seed 5: the unseen part of the enclosure's wall leaves a way in that the robot fits
    through lengthwise but its circumscribed disc does not; the route of a narrower disc with
    exactly checked headings answers (it used to be three RRT-Connect searches of 0.3-1 s of CPU),
    and the run still ends with the proof."""
    p = drive_families.make("enclosed", 5)
    r = run_drive(p, seed=5, config=CFG)
    assert r.stop_reason == "no-path" and r.proof is not None and r.proof["proof"] == PROOF_DISC, r.message
    assert "narrow" in r.replan_kinds and "rrt" not in r.replan_kinds and "bare" not in r.replan_kinds
    assert r.drives_stopped and real_collisions(p, r.trajectory) == 0


@pytest.mark.parametrize("gap,theta", [(0.5, math.pi / 2), (0.5, 0.0), (0.47, 1.0)])
def test_the_narrow_route_turns_the_footprint_lengthwise_where_only_that_fits(gap, theta):
    from core.drive.guide import narrow_route_path, route_path
    from core.drive.maps import inscribed_radius
    from core.motion.validator import MotionValidator

    p = _narrow(gap)
    start, goal = Pose(1.0, 2.0, theta), Pose(7.0, 2.0, theta)
    v = MotionValidator(p.world, p.robot)
    assert route_path(p.world, v, start, goal) is None              # the circumscribed disc is stuck
    path = narrow_route_path(p.world, v, start, goal, inscribed_radius(p.robot))
    assert path is not None and v.path_valid(path)
    c = path.configurations
    assert c[0].as_tuple() == start.as_tuple() and c[-1].as_tuple() == goal.as_tuple()
    # the motion through the gap (x 2..6) translates lengthwise (heading 0 or pi at both ends)
    through = [(a, b) for a, b in zip(c[:-1], c[1:]) if a.x <= 2.0 and b.x >= 6.0]
    assert len(through) == 1
    assert all(abs(math.sin(q.theta)) < 1e-9 for q in through[0])


def test_the_narrow_route_says_none_where_the_footprint_does_not_fit_either():
    from core.drive.guide import narrow_route_path
    from core.drive.maps import inscribed_radius
    from core.motion.validator import MotionValidator

    p = _narrow(0.41)                                              # the 0.4 m wide robot + 2 cm does not pass
    v = MotionValidator(p.world, p.robot)
    assert narrow_route_path(p.world, v, p.robot.start, p.robot.goal, inscribed_radius(p.robot)) is None
