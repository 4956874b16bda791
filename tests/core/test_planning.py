"""Planners (RRT, RRT-Connect, RRT*), their stop conditions and progress, and RRPC."""
from __future__ import annotations

import math
import threading
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from core.world import geometry as geo
from core.world.model import Block, Kinematics, Pose
from core.planning import (PLANNERS, PlanningProblem, get_planner, path_is_valid, path_length, plan, rrpc)
from core.planning.paths import differential_motions
from core.world.project import read_project

ROOT = FsPath(__file__).resolve().parents[2]
SAMPLES = ROOT / "projects"
#: no correctness test is bounded by the clock: the planners stop on iterations (fixed seeds)
NO_TIME_LIMIT = 1e9


def load(name):
    return read_project(SAMPLES / f"{name}.mrp")


def problem(project, **kw):
    kw.setdefault("timeout", NO_TIME_LIMIT)
    kw.setdefault("max_iterations", 50_000)
    return PlanningProblem.from_project(project, **kw)


def enclosed(project):
    """The goal walled in by four blocks: no path exists."""
    p = project.copy()
    gx, gy = p.robot.goal.x, p.robot.goal.y
    r = p.robot.radius + 0.2
    p.world.blocks = [Block(name=f"cage{i}", points=pts) for i, pts in enumerate([
        geo.rectangle(2 * r + 0.2, 0.1, (gx, gy + r + 0.05)), geo.rectangle(2 * r + 0.2, 0.1, (gx, gy - r - 0.05)),
        geo.rectangle(0.1, 2 * r + 0.2, (gx - r - 0.05, gy)), geo.rectangle(0.1, 2 * r + 0.2, (gx + r + 0.05, gy))])]
    return p


def assert_valid_path(project, path):
    c = path.configurations
    s, g = project.robot.start, project.robot.goal
    assert (c[0].x, c[0].y, c[0].theta) == (s.x, s.y, s.theta)
    assert (c[-1].x, c[-1].y, c[-1].theta) == pytest.approx((g.x, g.y, g.theta), abs=1e-12)
    assert path_is_valid(project.world, project.robot, path)


def test_planner_names():
    assert set(PLANNERS) == {"rrt", "rrt-connect", "rrt-star"}
    with pytest.raises(ValueError):
        get_planner("nope")


@pytest.mark.parametrize("planner", ["rrt", "rrt-connect", "rrt-star"])
@pytest.mark.parametrize("name", ["room", "maze", "narrow", "differential"])
def test_every_planner_finds_valid_paths_on_the_samples(planner, name):
    project = load(name)
    step = 0.5 if name == "differential" else 2.0
    # direct=False: do not let the free straight start-goal motion of "narrow" make it trivial
    options = {"direct": planner == "rrt-star", "refine": 0.2}
    result = plan(problem(project, seed=3, step=step, options=options), planner)
    assert result.found and result.stop_reason == "found", result
    assert result.planner == planner and result.seed == 3
    assert result.path.planner == planner and result.path.kinematics == project.robot.kinematics.type
    assert result.tree_size >= 1 and result.iterations >= 0
    assert result.edges.ndim == 3 and result.edges.shape[1:] == (2, 2)
    assert_valid_path(project, result.path)


def test_direct_connection_when_the_straight_motion_is_free():
    project = load("narrow")
    project.robot.start, project.robot.goal = Pose(1, 5, 0), Pose(9, 5, 0)  # facing the gap, on one line
    result = plan(problem(project, seed=0), "rrt")
    assert result.found and len(result.path) == 2 and result.iterations == 0


@pytest.mark.parametrize("planner", ["rrt", "rrt-connect", "rrt-star"])
def test_same_seed_same_path(planner):
    project = load("room")
    # route_after None: the random search itself (rrt-connect's route is the same for every seed)
    kw = dict(step=1.5, options={"refine": 0.2, "route_after": None})
    a = plan(problem(project, seed=5, **kw), planner).path.as_array()
    b = plan(problem(project, seed=5, **kw), planner).path.as_array()
    c = plan(problem(project, seed=6, **kw), planner).path.as_array()
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


@pytest.mark.parametrize("planner", ["rrt", "rrt-connect", "rrt-star"])
def test_max_iterations(planner):
    result = plan(problem(enclosed(load("room")), seed=1, max_iterations=60), planner)
    assert not result.found and result.path is None
    assert result.stop_reason == "max-iterations" and result.iterations == 60


@pytest.mark.parametrize("planner", ["rrt", "rrt-connect", "rrt-star"])
def test_timeout(planner, fake_clock):
    """The time limit ends the run at the first check past it (a fake clock: every reading is 1 ms)."""
    result = plan(problem(enclosed(load("room")), seed=1, timeout=0.3, max_iterations=10 ** 9), planner)
    assert not result.found and result.stop_reason == "timeout"
    assert 0.3 <= result.plan_time <= 0.3 + 0.005
    assert 0 < result.iterations <= 300


@pytest.mark.parametrize("planner", ["rrt", "rrt-connect", "rrt-star"])
def test_abort_from_another_thread_and_progress(planner):
    abort = threading.Event()
    reports = []

    asked_at = []

    def progress(p):
        reports.append(p)
        if p.iterations >= 100 and not abort.is_set():
            asked_at.append(p.iterations)
            abort.set()

    result = plan(problem(enclosed(load("room")), seed=2, max_iterations=10 ** 6), planner,
                  progress=progress, abort=abort, report_interval=0.0)
    assert result.stop_reason == "aborted" and not result.found
    # prompt: the planner stops at its next iteration after the flag is raised
    assert asked_at and result.iterations <= asked_at[0] + 1
    assert reports and all(r.new_edges.ndim == 3 and r.new_edges.shape[1:] == (2, 2) for r in reports)
    assert all(r.tree in (0, 1) for r in reports)
    # the reported edges add up to the final tree (RRT* may rewire some of them later)
    assert sum(len(r.new_edges) for r in reports) == len(result.edges)
    assert max(r.iterations for r in reports) <= result.iterations


def test_abort_is_prompt():
    abort = threading.Event()
    abort.set()
    result = plan(problem(load("maze"), seed=0, options={"direct": False}), "rrt", abort=abort)
    assert result.stop_reason == "aborted" and result.iterations == 0


def test_progress_rate_is_bounded(fake_clock):
    reports = []
    result = plan(problem(enclosed(load("room")), seed=2, timeout=0.5, max_iterations=10 ** 9), "rrt",
                  progress=reports.append, report_interval=0.1)
    assert result.stop_reason == "timeout" and result.iterations > 100
    # at most one report per interval (+ the final one), and there are reports
    assert 3 <= len(reports) <= result.plan_time / 0.1 + 2
    times = [r.elapsed for r in reports[:-1]]
    assert all(b - a >= 0.1 for a, b in zip(times, times[1:]))


def test_rrt_options_bend_gaussian_variable_step():
    project = load("room")
    opts = {"bend": 0.5, "gaussian_probability": 0.3, "gaussian_sigma": 1.0, "min_step": 0.1}
    result = plan(problem(project, seed=4, step=0.8, goal_bias=0.2, options=opts), "rrt")
    assert result.found
    assert_valid_path(project, result.path)


def test_differential_turn_limit_respected():
    project = load("differential")
    mt = project.robot.kinematics.max_turn
    for planner in PLANNERS:
        result = plan(problem(project, seed=1, step=0.5, options={"refine": 0.2}), planner)
        assert result.found, planner
        arr = result.path.as_array()
        heading = arr[0, 2]
        for i in range(len(arr) - 1):
            d = arr[i + 1, :2] - arr[i, :2]
            h = math.atan2(d[1], d[0])
            assert abs(geo.angle_diff(heading, h)) <= mt + 1e-9, (planner, i)
            heading = h
        opt = rrpc(problem(project, seed=1), result.path, e_max=40)
        assert path_is_valid(project.world, project.robot, opt.path)


def test_path_is_valid_differential_semantics():
    project = load("differential")
    robot = project.robot  # max-turn 30 degrees
    ok = [(1, 6, 0), (1.8, 6, 0), (2.6, 6.4, 0), (2.6, 6.4, math.radians(170))]  # the last turn is exempt
    assert path_is_valid(project.world, robot, np.array(ok, float))
    sharp = [(1, 6, 0), (1.8, 6, 0), (1.8, 6.8, 0)]  # a 90-degree turn in the middle
    assert not path_is_valid(project.world, robot, np.array(sharp, float))
    first = [(1, 6, 0), (1.5, 6.5, 0)]  # the first turn (45 degrees from the start's heading) counts
    assert not path_is_valid(project.world, robot, np.array(first, float))
    A, B, okay = differential_motions(np.array(ok, float), robot.kinematics.max_turn)
    assert okay and len(A) == 4  # 2 drives, 1 turn between them, the final turn
    # the same sharp path is fine for an omnidirectional robot
    omni = project.robot.__class__(shape=robot.shape, kinematics=Kinematics())
    assert path_is_valid(project.world, omni, np.array(sharp, float))


def test_path_is_valid_rejects_collisions():
    project = load("room")
    # straight through block1 (x 2..2.5, y 0..5)
    assert not path_is_valid(project.world, project.robot, np.array([(1, 1, 0), (4, 1, 0)], float))
    assert path_is_valid(project.world, project.robot, np.array([(1, 1, 0), (1, 6, 0)], float))
    assert not path_is_valid(project.world, project.robot, [])


@pytest.mark.parametrize("name", ["room", "maze", "differential"])
def test_rrpc_reduces_and_keeps_validity(name):
    project = load(name)
    pr = problem(project, seed=8, step=0.5 if name != "maze" else 1.0)
    raw = plan(pr, "rrt").path
    opt = rrpc(pr, raw, e_max=50)
    assert opt.raw_count == len(raw) and opt.count == len(opt.path)
    assert opt.count < opt.raw_count and opt.length <= opt.raw_length + 1e-9
    assert opt.raw_length == pytest.approx(path_length(raw.as_array()))
    assert opt.reduction > (0.5 if name != "differential" else 0.1)
    assert_valid_path(project, opt.path)
    again = rrpc(pr, raw, e_max=50)
    assert np.array_equal(again.path.as_array(), opt.path.as_array())  # reproducible


def test_rrpc_on_a_two_point_path():
    project = load("narrow")
    project.robot.start, project.robot.goal = Pose(1, 5, 0), Pose(9, 5, 0)  # the straight motion is free
    pr = problem(project)
    raw = plan(pr, "rrt").path
    opt = rrpc(pr, raw)
    assert opt.count == 2 and opt.path.as_array().tolist() == raw.as_array().tolist()


def test_unfree_start_is_not_found():
    project = load("room")
    project.robot.start = Pose(2.2, 1.0, 0.0)  # inside block1
    for planner in PLANNERS:
        r = plan(problem(project, max_iterations=10 ** 6), planner)
        assert not r.found and r.iterations == 0 and r.tree_size <= 1
        assert r.message == "the start configuration is not free"


def test_rrpc_refined_schedule_is_valid_and_not_longer():
    from core.planning import REFINED

    project = load("room")
    pr = problem(project, seed=2, step=0.5, options={"direct": False})
    raw = plan(pr, "rrt").path
    thesis = rrpc(pr, raw)
    refined = rrpc(pr, raw, schedule=REFINED)
    assert path_is_valid(project.world, project.robot, refined.path)
    assert refined.length < raw.length() and refined.count < refined.raw_count
    assert np.array_equal(rrpc(pr, raw, schedule=REFINED).path.as_array(), refined.path.as_array())
    assert thesis.count >= 2 and refined.length <= thesis.length * 1.05


@pytest.mark.parametrize("name", ["maze", "differential"])
def test_nearest_vertex_index_equals_brute_force(name):
    from core.planning.space import make_space
    from core.planning.tree import Tree

    project = load(name)
    space = make_space(problem(project))
    rng = np.random.default_rng(5)
    tree = Tree(np.zeros(3), space)
    for q in rng.uniform([0, 0, -3], [20, 20, 3], (5000, 3)):  # beyond the brute-force size, with a tail
        tree.add(q, 0)
    for q in rng.uniform([-1, -1, -3], [21, 21, 3], (200, 3)):
        d2 = space.distances(tree.nodes[: tree.n], q)
        assert tree.nearest(q) == int(np.argmin(d2))
        assert tree.near(q, 0.8).tolist() == np.nonzero(d2 <= 0.64)[0].tolist()


@settings(max_examples=12, deadline=None)
@given(st.lists(st.tuples(st.floats(2.0, 8.0), st.floats(1.5, 6.5), st.floats(0.2, 2.0), st.floats(0.2, 2.0),
                          st.booleans()), min_size=1, max_size=6),
       st.sampled_from(["rrt", "rrt-connect"]), st.integers(0, 1000))
def test_random_worlds_every_returned_path_is_valid(blocks, planner, seed):
    """Random worlds: whatever a planner returns is valid under the exact check and free at
    dense samples of its motions."""
    from core.motion.collision import ConfigurationChecker
    from core.drive.simulation import Simulation

    project = load("room")
    project.world.blocks = [Block(name=f"r{i}", points=geo.triangle(max(w, h), (x, y)) if tri else
                                  geo.rectangle(w, h, (x, y))) for i, (x, y, w, h, tri) in enumerate(blocks)]
    cc = ConfigurationChecker(project.world, project.robot)
    assume(cc.is_free(project.robot.start) and cc.is_free(project.robot.goal))
    result = plan(problem(project, seed=seed, step=1.5, max_iterations=3000), planner)
    if not result.found:  # bounded by iterations, never by the clock
        assert result.stop_reason == "max-iterations" and result.path is None and result.iterations == 3000
    else:
        assert_valid_path(project, result.path)
        sim = Simulation(result.path, project.robot.kinematics.type, step=0.02, angular_step=math.radians(1))
        assert all(cc.is_free(sim.pose(i)) for i in range(len(sim)))


def test_rrpc_abort_returns_a_valid_path_at_once():
    project = load("maze")
    pr = problem(project, seed=1, step=1.0)
    raw = plan(pr, "rrt").path
    abort = threading.Event()
    abort.set()
    out = rrpc(pr, raw, e_max=10 ** 6, abort=abort)
    assert out.count == out.raw_count  # stopped before its first removal: nothing removed
    assert np.array_equal(out.path.as_array(), raw.as_array())
    assert path_is_valid(project.world, project.robot, out.path)
