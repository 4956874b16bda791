"""Differential robots turn in place (issue 23): by default a differential drive turns on the spot by
any angle, checked exactly (the swept footprint of the rotation); ``turn-in-place="false"`` keeps
the thesis's max-turn.  A turn in place is exported as opposite wheel travels and simulated end to
end (``mrs plan`` -> ``mrs export-script`` -> ``mrs script run --simulate-drives``)."""
from __future__ import annotations

import json
import math
import statistics
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.cli import main
from core.drive.drives import odometry, plan_drives
from core.drive.simulation import motion_segments
from core.motion.validator import MotionValidator, differential_motions
from core.planning import PlanningProblem, optimise, plan
from core.planning.disc import disc_shortest_path
from core.world import geometry as geo
from core.world.model import Kinematics, Path, Pose, Project, Robot, Wall, World
from core.world.project import ProjectError, read_project, save_project

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402


def corridor_robot(turn_in_place: bool, shape=None) -> tuple[World, Robot]:
    world = World(wall=Wall(name="w", points=geo.rectangle(20, 2, (10, 1))), blocks=[])
    robot = Robot(name="r", shape=shape or geo.rectangle(0.6, 0.4), start=Pose(2, 1, 0), goal=Pose(2, 1, math.pi),
                  kinematics=Kinematics("differential", math.radians(30), turn_in_place=turn_in_place))
    return world, robot


def test_a_turn_above_max_turn_is_a_turn_in_place_by_default_and_refused_by_the_thesis_variant():
    back = np.array([(2, 1, 0), (6, 1, 0), (3, 1, 0)])  # drive east, turn round (180 degrees), drive west
    world, robot = corridor_robot(True)
    assert robot.kinematics.turn_limit is None
    assert MotionValidator(world, robot).path_valid(back)
    world, thesis = corridor_robot(False)
    assert thesis.kinematics.turn_limit == pytest.approx(math.radians(30))
    check = MotionValidator(world, thesis).check_path(back)
    assert not check.ok and "max-turn" in check.problems[0].message


def test_a_motion_of_zero_translation_is_the_exactly_checked_rotation_to_its_theta():
    # explicit turn in place: (6, 1) twice, the second with the heading the robot leaves with
    spin = np.array([(2, 1, 0), (6, 1, 0), (6, 1, math.pi), (3, 1, math.pi)])
    A, B, ok = differential_motions(spin, None)
    rot = [(a, b) for a, b in zip(A, B) if a[0] == b[0] and a[1] == b[1]]
    assert ok and len(rot) == 1 and abs(rot[0][1][2] - rot[0][0][2]) == pytest.approx(math.pi)
    world, robot = corridor_robot(True)
    assert MotionValidator(world, robot).path_valid(spin)
    # a 2.1 m robot cannot turn round in the 2 m corridor: the swept rotation collides
    world, long_robot = corridor_robot(True, geo.rectangle(2.1, 0.3))
    v = MotionValidator(world, long_robot)
    assert v.path_valid(np.array([(2, 1, 0), (6, 1, 0)]))
    assert not v.path_valid(spin)
    # the simulation (playback, drives) makes the same motions: a turn of pi at (6, 1), no drive
    path = Path([Pose(*q) for q in spin])
    kinds = [(a.x == b.x and a.y == b.y) for a, b, _ in motion_segments(path, "differential")]
    assert kinds == [False, True, False]


def test_turn_in_place_is_read_and_written_and_a_bad_value_is_named(tmp_path):
    p = read_project(ROOT / "projects" / "differential.mrp")
    assert p.robot.kinematics.turn_in_place is False  # the thesis's sample keeps max-turn
    p.robot.kinematics.turn_in_place = True
    save_project(p, tmp_path / "a", folder=True)
    text = (tmp_path / "a" / "robot.xml").read_text()
    assert "turn-in-place" not in text  # the default is not written
    assert read_project(tmp_path / "a").robot.kinematics.turn_in_place is True
    (tmp_path / "a" / "robot.xml").write_text(text.replace('type="differential"', 'type="differential" turn-in-place="maybe"'))
    with pytest.raises(ProjectError) as e:
        read_project(tmp_path / "a")
    assert any("robot.xml" in str(i) and "turn-in-place='maybe'" in str(i) for i in e.value.issues)


def _turned(P, v):
    """Turns (radians) at the inner configurations and at the start of the path, as the robot makes them."""
    A, B, _ = differential_motions(P, None)
    return [abs(b[2] - a[2]) for a, b in zip(A, B) if a[0] == b[0] and a[1] == b[1]]


@pytest.mark.timeout(900)
def test_differential_families_turn_in_place_and_come_near_the_bound():
    """Generated piano/office worlds, differential robots (max-turn 45 degrees, turning in place):
    every final path valid, some turn beyond max-turn (in place), and the median length within
    1.25 x the inscribed disc's shortest path -- iterations and seeds bound the work, no clock."""
    ratios, big_turns = [], 0
    for family, seed in [("piano-differential", 1), ("piano-differential", 2), ("office-differential", 1),
                         ("office-differential", 2), ("piano-differential", 3)]:
        project = make(family, seed)
        pr = PlanningProblem.from_project(project, seed=seed, timeout=1e9, max_iterations=200_000)
        r = plan(pr)
        assert r.found, (family, seed)
        o = optimise(pr, r.path, seed=seed)
        P = o.path.as_array()
        assert pr.validator.path_valid(P) and not o.cut_by_deadline
        big_turns += sum(t > math.radians(45) + 1e-6 for t in _turned(P[:-1], pr.validator))
        ratios.append(o.length / disc_shortest_path(project))
    assert big_turns > 0
    assert statistics.median(ratios) <= 1.25, ratios


def _behind_project() -> Project:
    """A differential robot (2 wheels) in a room, its goal behind it: the shortest way turns round first."""
    p = read_project(ROOT / "projects" / "differential.mrp")
    p.robot.kinematics = Kinematics("differential", math.radians(30))  # turns in place (the default)
    p.world.blocks = []
    p.robot.start = Pose(5.0, 5.0, 0.0)
    p.robot.goal = Pose(1.5, 5.0, math.pi)
    p.path = None
    return p


def test_a_turn_in_place_is_opposite_wheel_travels_and_odometry_reaches_the_goal():
    p = _behind_project()
    path = Path([p.robot.start, Pose(5.0, 5.0, math.pi), p.robot.goal])  # turn round on the spot, drive
    assert MotionValidator(p.world, p.robot).path_valid(path)
    traj = plan_drives(p.robot, path)
    turns = [m for m in traj.motions if m.kind == "turn"]
    assert turns and all(abs(m.travel[0] + m.travel[1]) < 1e-9 and abs(m.travel[0]) > 0.1 for m in turns)
    counts = [traj.start_counts] + [m.targets for m in traj.motions]
    end = odometry(p.robot, p.robot.start, counts)[-1]
    g = p.robot.goal
    assert math.hypot(end.x - g.x, end.y - g.y) < 0.01 and abs(math.remainder(end.theta - g.theta, 2 * math.pi)) < 0.01


def test_plan_export_and_simulate_a_turn_in_place_end_to_end(tmp_path, capsys):
    p = _behind_project()
    location = tmp_path / "behind"
    save_project(p, location, folder=True)
    out_path = tmp_path / "path.xml"
    assert main(["plan", str(location), "--seed", "3", "--timeout", "1e9", "--max-iterations", "100000",
                 "--out", str(out_path), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["verified"] is True
    rows = np.array([[x, y, math.radians(t)] for x, y, t in res["path"]])
    # no loop: the goal is straight behind, the path turns round at once and drives there
    assert res["length_m"] == pytest.approx(math.dist(rows[0, :2], rows[-1, :2]), rel=0.02)
    script = tmp_path / "behind.cos"
    assert main(["export-script", str(location), "--path", str(out_path), "--out", str(script),
                 "--time-scale", "40"]) == 0
    capsys.readouterr()
    assert main(["script", "run", str(script), "--simulate-drives", "1,2", "-q"]) == 0


def test_optimise_runs_fewest_for_a_robot_that_turns_in_place_and_turn_aware_for_the_thesis_variant():
    from core.planning import FEWEST_ONLY, TURN_AWARE, rrpc

    for turn_in_place, extra in ((True, FEWEST_ONLY), (False, TURN_AWARE)):
        project = make("door-differential", 1)
        project.robot.kinematics.turn_in_place = turn_in_place
        pr = PlanningProblem.from_project(project, seed=1, timeout=1e9, max_iterations=100_000)
        raw = plan(pr).path
        ours = optimise(pr, raw, seed=1)
        assert ours.path.configurations == rrpc(pr, raw, seed=1, **extra).path.configurations
        assert pr.validator.path_valid(ours.path)
