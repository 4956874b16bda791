"""The one validity object (core.motion.validator.MotionValidator) and the limits every stage honours:
seeds of any sign, a deadline for set-up, search and RRPC, ``--out ""``."""
from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.world import geometry as geo
from core.cli import main
from core.world.model import Block, Kinematics, Path, Pose, Project, Robot, Wall, World
from core.planning import PLANNERS, PlanningProblem, plan, rrpc
from core.planning.base import make_rng
from core.world.project import read_project, save_project
from core.motion.validator import PATH_BATCH, MotionValidator

ROOT = FsPath(__file__).resolve().parents[2]
ROOM = ROOT / "projects" / "room.mrp"
ROBOT = Robot(shape=geo.rectangle(0.6, 0.4))  # half sizes 0.3 x 0.2


def corridor(length=60.0, blocks=()):
    """A 2 m wide corridor along x."""
    return World(wall=Wall(name="w", points=geo.rectangle(length, 2.0, (length / 2, 1.0))),
                 blocks=[Block(name=f"b{i}", points=b) for i, b in enumerate(blocks)])


# --------------------------------------------------------------------------- the object itself

def test_is_valid_and_check_motion_with_last_valid():
    world = corridor(20, [geo.rectangle(1, 2, (10, 1))])  # a block across the corridor at x 9.5..10.5
    v = MotionValidator(world, ROBOT)
    assert v.is_valid((5, 1, 0)) and not v.is_valid((10, 1, 0)) and not v.is_valid((0.1, 1, 0))
    ok, last = v.check_motion((2, 1, 0), (8, 1, 0))
    assert ok and last == (8.0, 1.0, 0.0)
    ok, last = v.check_motion((2, 1, 0), (15, 1, 0))
    assert not ok
    # the robot's front (x + 0.3) stops where the block begins (x 9.5), not further, not much earlier
    assert last[0] == pytest.approx(9.2, abs=1e-6) and last[1] == 1.0
    assert v.motion_free((2, 1, 0), last)
    assert not v.motion_free((2, 1, 0), (last[0] + 1e-5, 1, 0))
    ok, last = v.check_motion((10, 1, 0), (2, 1, 0))  # starting in the block: no valid configuration
    assert not ok and last is None


def test_differential_motion_turns_first_and_respects_max_turn():
    robot = Robot(shape=geo.rectangle(0.6, 0.4), kinematics=Kinematics("differential", math.radians(30), turn_in_place=False))
    v = MotionValidator(corridor(20), robot)
    assert v.check_motion((2, 1, 0), (5, 1.5, 0))[0]  # a turn of 9.5 degrees, then the drive
    ok, last = v.check_motion((2, 1, 0), (2, 1.5, 0))  # sideways: a 90 degree turn
    assert not ok and last is None
    # the turn to the goal's theta is exempt only as the final turn
    assert not v.check_motion((5, 1, 0), (5, 1, math.pi / 2))[0]
    assert v.check_motion((5, 1, 0), (5, 1, math.pi / 2), final=True)[0]
    # in place in a 2 m corridor a 0.6 m robot turns freely; a 2.1 m one does not
    long_robot = Robot(shape=geo.rectangle(2.1, 0.3), kinematics=Kinematics("differential", None))
    ok, last = MotionValidator(corridor(20), long_robot).check_motion((5, 1, 0), (5, 1, math.pi / 2), final=True)
    assert not ok and last is not None and 0 < abs(last[2]) < math.pi / 2


def test_path_check_is_one_linear_pass_naming_the_first_failing_motion():
    world = corridor(60, [geo.rectangle(0.2, 0.2, (40.0, 1.6))])  # a small block near the upper side
    v = MotionValidator(world, ROBOT)
    n = 3000
    xs = np.linspace(1.0, 59.0, n)
    ys = np.full(n, 1.0)
    k = int(np.searchsorted(xs, 40.0))
    ys[k] = 1.45  # one configuration bumps into the block
    path = np.column_stack([xs, ys, np.zeros(n)])
    before = v.checks
    check = v.check_path(path)
    assert not check.ok and len(check.problems) == 1
    # the first motion that fails ends at or just before the bump, never later
    m = check.first_failing_motion
    assert k - 3 <= m <= k and check.problems[0].index == m + 1
    assert f"from configuration #{m} to #{m + 1}" in check.problems[0].message
    # linear: every motion at most once, and nothing beyond the batch that failed
    assert v.checks - before <= min(n - 1, m + PATH_BATCH)
    assert v.motion_free(path[m], check.last_valid) and v.is_valid(check.last_valid)
    # a valid path: every motion exactly once
    path[k, 1] = 1.0
    before = v.checks
    assert v.check_path(path).ok
    assert v.checks - before == n - 1


def test_path_ends_are_checked_with_one_tolerance():
    v = MotionValidator(corridor(20), ROBOT)
    path = [Pose(1, 1, 0), Pose(5, 1, 0)]
    assert v.check_path(path, start=Pose(1, 1, 0), goal=Pose(5, 1, 0)).ok
    assert v.check_path(path, start=Pose(1 + 5e-7, 1, 0), goal=Pose(5, 1, 1e-7)).ok
    check = v.check_path(path, start=Pose(1, 1, 0), goal=Pose(5, 1.01, 0))
    assert [p.index for p in check.problems] == [1] and "goal" in check.problems[0].message
    check = v.check_path([Pose(1, 1, 0), Pose(math.nan, 1, 0)])
    assert not check.ok and "finite" in check.problems[0].message
    assert not v.check_path([]).ok


def test_differential_path_reports_the_turn_that_breaks_max_turn():
    robot = Robot(shape=geo.rectangle(0.6, 0.4), kinematics=Kinematics("differential", math.radians(30), turn_in_place=False))
    v = MotionValidator(corridor(20), robot)
    path = [(1, 1, 0), (3, 1, 0), (5, 1, 0), (5, 1.5, 0), (7, 1.5, 0)]  # a 90 degree turn at #2
    check = v.check_path(path)
    assert check.first_failing_motion == 2 and "max-turn" in check.problems[0].message


# --------------------------------------------------------------------------- every user asks it

class Phantom:
    """A block that only MotionValidator knows of (every validator made while this is installed
    sees it; the project's world does not have it): whoever decides validity by asking the
    validator keeps clear of it, a rule of its own would not know it is there."""

    def __init__(self, monkeypatch, block: Block):
        import dataclasses

        self.block = block
        orig = MotionValidator.__init__

        def init(self_, world, robot, **kwargs):
            orig(self_, dataclasses.replace(world, blocks=[*world.blocks, block]), robot, **kwargs)

        monkeypatch.setattr(MotionValidator, "__init__", init)


def _phantom_on(path, size=0.3) -> Block:
    """A small square block centred on the middle configuration of ``path``."""
    c = path.configurations[len(path.configurations) // 2]
    if len(path.configurations) % 2 == 0:  # between the two middle ones
        d = path.configurations[len(path.configurations) // 2 - 1]
        c = Pose((c.x + d.x) / 2, (c.y + d.y) / 2, 0)
    return Block(name="phantom", points=geo.rectangle(size, size, (c.x, c.y)))


def _valid_with(project, block, path) -> bool:
    import dataclasses

    r = project.robot
    world = dataclasses.replace(project.world, blocks=[*project.world.blocks, block])
    return MotionValidator(world, r).check_path(path, start=r.start, goal=r.goal).ok


def _room_path(seed=1):
    project = read_project(ROOM)
    result = plan(PlanningProblem.from_project(project, seed=seed, step=1.0, timeout=1e9, max_iterations=20_000),
                  "rrt-connect")
    assert result.found
    return project, result.path


@pytest.mark.parametrize("planner", PLANNERS)
def test_planners_and_rrpc_avoid_what_only_the_validator_knows(planner, monkeypatch):
    project, free_path = _room_path()
    phantom = _phantom_on(free_path)
    assert not _valid_with(project, phantom, free_path)  # the phantom is in the way of the first plan
    Phantom(monkeypatch, phantom)
    pr = PlanningProblem.from_project(project, seed=1, step=1.0, timeout=1e9, max_iterations=20_000)
    result = plan(pr, planner)
    assert result.found
    assert isinstance(pr.validator, MotionValidator)
    assert _valid_with(project, phantom, result.path)
    short = rrpc(pr, result.path, e_max=5)
    assert _valid_with(project, phantom, short.path)


def test_mrs_check_takes_the_validators_verdict(tmp_path, monkeypatch, capsys):
    project, free_path = _room_path()
    project.path = free_path
    location = tmp_path / "p"
    save_project(project, location, folder=True)
    assert main(["check", str(location)]) == 0  # valid in the project's world
    capsys.readouterr()
    phantom = _phantom_on(free_path)
    Phantom(monkeypatch, phantom)
    code = main(["check", str(location)])
    out, err = capsys.readouterr()
    assert code != 0
    r = project.robot
    expected = MotionValidator(project.world, r).check_path(free_path, start=r.start, goal=r.goal)
    assert not expected.ok and expected.problems[0].message in err


def test_the_world_editor_uses_the_validator(monkeypatch):
    """The World editor's path-invalidation rule (Qt-free, core.session.editor_document; the
    window's Apply is tested in tests/app/test_world_editor.py)."""
    from core.session.editor_document import drop_invalid_path

    project, free_path = _room_path()
    project.path = free_path
    assert drop_invalid_path(project) is False and project.path is free_path
    Phantom(monkeypatch, _phantom_on(free_path))
    assert drop_invalid_path(project) is True and project.path is None


def test_no_module_checks_validity_on_its_own():
    """Only core/motion/validator.py makes the motion checker; nobody reaches into its private parts."""
    offenders = []
    for f in list((ROOT / "core").rglob("*.py")) + list((ROOT / "app").rglob("*.py")):
        rel = f.relative_to(ROOT).as_posix()
        text = f.read_text(encoding="utf-8")
        if rel not in ("core/motion/checker.py", "core/motion/validator.py", "core/motion/collision.py") and re.search(r"MotionChecker\(", text):
            offenders.append(f"{rel}: makes a MotionChecker")
        if rel != "core/motion/checker.py" and re.search(r"\._fast\b", text):
            offenders.append(f"{rel}: uses the checker's private _fast")
    assert offenders == []


# --------------------------------------------------------------------------- seeds of any sign

def test_the_cli_planner_names_are_the_planners():
    from core.planning import DEFAULT_PLANNER, PLANNERS
    from core.planning_names import DEFAULT_PLANNER as NAME, PLANNER_NAMES

    assert PLANNER_NAMES == PLANNERS and NAME == DEFAULT_PLANNER


def test_mrs_starts_without_numpy_shapely_or_the_planners():
    """``mrs --help`` and building the parser import none of the heavy modules (start-up time is
    measured in docs/cli.md, not asserted)."""
    import subprocess

    code = ("import sys, core.cli; core.cli.build_parser(); "
            "print(sorted(m for m in ('numpy', 'shapely', 'core.planning', 'core.world.project') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"


def test_seeds_of_any_sign_give_distinct_reproducible_streams():
    draws = {s: make_rng(s).random(4).tolist() for s in (0, 1, -1, 2 ** 70, -(2 ** 70))}
    assert len({tuple(d) for d in draws.values()}) == len(draws)
    assert make_rng(-1).random(4).tolist() == draws[-1]


@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize("seed", [-1, -(2 ** 63) - 5])
def test_every_planner_accepts_negative_seeds(planner, seed):
    project = read_project(ROOM)
    runs = [plan(PlanningProblem.from_project(project, seed=seed, step=1.0, timeout=120, max_iterations=20_000),
                 planner) for _ in range(2)]
    assert all(r.found for r in runs)
    assert runs[0].path.as_array().tolist() == runs[1].path.as_array().tolist()
    out = rrpc(PlanningProblem.from_project(project, seed=seed), runs[0].path, e_max=10)
    assert MotionValidator(project.world, project.robot).path_valid(out.path)


def test_mrs_plan_takes_a_negative_seed(capsys):
    assert main(["plan", str(ROOM), "--seed", "-12", "--planner", "rrt-connect"]) == 0
    assert "seed -12" in capsys.readouterr().out


# --------------------------------------------------------------------------- bounded by the limits

def test_rrpc_stops_at_its_deadline_with_a_valid_path():
    """A deadline already passed: RRPC tries nothing, however large E_max (not a time assertion:
    the number of removal tests made is zero)."""
    project = read_project(ROOM)
    pr = PlanningProblem.from_project(project, seed=2, step=1.0, timeout=120, max_iterations=20_000)
    raw = plan(pr, "rrt").path
    out = rrpc(pr, raw, e_max=10 ** 9, deadline=time.perf_counter() - 1.0)
    assert out.count == len(raw) and pr.validator.path_valid(out.path)
    diff = read_project(ROOT / "projects" / "differential.mrp")
    pd = PlanningProblem.from_project(diff, seed=2, timeout=120, max_iterations=50_000)
    raw = plan(pd, "rrt-connect").path
    from core.planning import optimise

    out = optimise(pd, raw, e_max=10 ** 9, deadline=time.perf_counter() - 1.0)
    assert out.count == len(raw) and pd.validator.path_valid(out.path)


def test_planner_set_up_counts_against_the_time_limit():
    """A world of many non-convex blocks with a deadline that has passed: set-up stops at once
    with a time-out instead of decomposing every block."""
    star = [(math.cos(a) * (0.3 if i % 2 else 0.1), math.sin(a) * (0.3 if i % 2 else 0.1))
            for i, a in enumerate(np.linspace(0, 2 * math.pi, 40, endpoint=False))]
    blocks = [Block(name=f"s{i}", points=[(x + 2 + i, y + 4) for x, y in star]) for i in range(8)]
    project = Project(world=World(wall=Wall(points=geo.rectangle(12, 8, (6, 4))), blocks=blocks),
                      robot=Robot(shape=geo.rectangle(0.4, 0.3), start=Pose(1, 1, 0), goal=Pose(11, 7, 0)))
    for planner in PLANNERS:
        pr = PlanningProblem.from_project(project, seed=0, timeout=1e-9)
        r = plan(pr, planner)
        assert not r.found and r.stop_reason == "timeout" and r.iterations == 0
        assert "time limit" in r.message


def test_mrs_plan_gives_rrpc_the_commands_deadline(monkeypatch, capsys):
    import core.planning

    seen = {}
    real = core.planning.optimise

    def spy(problem, path, **kw):
        seen.update(kw, called=time.perf_counter())
        return real(problem, path, **kw)

    monkeypatch.setattr(core.planning, "optimise", spy)
    assert main(["plan", str(ROOM), "--timeout", "40", "--rrpc-errors", "1000000"]) == 0
    # the command's deadline, set when it started, i.e. before RRPC was called
    assert seen["deadline"] is not None and seen["deadline"] <= seen["called"] + 40


@pytest.mark.parametrize("out", ["", "   "])
def test_mrs_plan_refuses_an_empty_out(out, capsys):
    assert main(["plan", str(ROOM), "--out", out]) == 2
    assert "--out" in capsys.readouterr().err
