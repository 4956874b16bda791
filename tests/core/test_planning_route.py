"""The search's disc route (``rrt_connect``: after some iterations, the circumscribed disc's route
around the blocks, checked exactly) and the motion checks' fast path it leans on: generated worlds
with seeds, every returned motion checked by the independent numpy path, same seed -> same path,
and a route that collides is never returned."""
from __future__ import annotations

import math
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.motion.checker import MotionChecker
from core.motion.validator import MotionValidator
from core.planning import PlanningProblem, plan
from core.planning import disc as disc_mod
from core.planning import rrt_connect

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402


def exact_numpy_ok(project, path) -> bool:
    """Every motion of ``path`` free by the numpy path of the exact check (not the fast path the
    planner used)."""
    slow = MotionChecker(project.world, project.robot, fast_path=False, cache=False)
    P = path.as_array()
    return bool(slow.motions_free(P[:-1], P[1:]).all()) and bool(slow.pose_free(P[0]))


@pytest.mark.parametrize("family,seed", [("spiral", s) for s in range(4)] + [("room", 0), ("bug-trap", 3),
                                                                              ("maze", 5), ("thin-walls", 7)])
def test_the_route_solves_corridors_at_once_and_every_motion_is_free(family, seed):
    """A spiral corridor took the trees thousands of iterations; the route ends the search at the
    iteration it is tried, and its path passes the exact check (both paths of the checker) from
    the start to the goal."""
    project = make(family, seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600.0, max_iterations=200_000)
    r = plan(pr, "rrt-connect")
    assert r.found
    v = MotionValidator(project.world, project.robot)
    assert v.check_path(r.path, start=project.robot.start, goal=project.robot.goal).ok
    assert exact_numpy_ok(project, r.path)
    if family == "spiral":  # solved by the route, at the iteration it is tried
        assert r.iterations == rrt_connect._route_at(pr, False) <= 2 * rrt_connect.ROUTE_AFTER


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_seed_same_path_with_the_route(seed):
    project = make("spiral", seed)
    a = plan(PlanningProblem.from_project(project, seed=seed, timeout=600.0)).path.as_array()
    b = plan(PlanningProblem.from_project(make("spiral", seed), seed=seed, timeout=600.0)).path.as_array()
    assert np.array_equal(a, b)


def test_a_colliding_route_is_never_returned(monkeypatch):
    """The route is a polygon offset's answer: the planner uses it only when the exact check
    passes it.  A route straight through the blocks is refused and the search goes on."""
    project = make("room", 0)
    s, g = project.robot.start, project.robot.goal
    calls = []

    def straight(validator, start, goal, **kw):
        calls.append(kw)
        return np.array([[s.x, s.y, s.theta], [g.x, g.y, g.theta]])

    monkeypatch.setattr(disc_mod, "disc_route", straight)
    v = MotionValidator(project.world, project.robot)
    assert not v.path_valid(np.array([[s.x, s.y, s.theta], [g.x, g.y, g.theta]]))  # it collides
    at = rrt_connect._route_at(PlanningProblem.from_project(project), False)
    for seed in range(6):
        r = plan(PlanningProblem.from_project(project, seed=seed, timeout=600.0, max_iterations=100_000))
        assert r.found and v.check_path(r.path, start=s, goal=g).ok
        assert r.iterations != at  # never ended by the refused route
    assert calls and all(kw.get("hulls") is False for kw in calls)  # it was tried


def test_route_after_none_is_the_random_search():
    """Option ``route_after`` None: no route (seed-dependent paths, as before)."""
    project = make("room", 0)
    paths = [plan(PlanningProblem.from_project(project, seed=s, timeout=600.0, max_iterations=100_000,
                                               options={"route_after": None})).path.as_array() for s in (1, 4)]
    assert paths[0].shape != paths[1].shape or not np.array_equal(*paths)
    assert rrt_connect._route_at(PlanningProblem.from_project(project, options={"route_after": None}), False) == -1
    # a world of many block vertices never tries it (the offsets would cost more than the search)
    big = make("forest400", 0)
    assert rrt_connect._route_at(PlanningProblem.from_project(big), False) == -1


@pytest.mark.parametrize("family", ["clutter", "nonconvex", "forest25", "spiral", "warehouse"])
def test_fast_path_agrees_with_the_numpy_path_on_generated_worlds(family):
    """The one-motion path (translations on half the points, parallel axes once, a turning hull by
    its own edges) against the numpy path: translations, turns, turns in place and poses, long and
    short, on worlds of non-convex blocks (padded convex pieces) and rectangles."""
    for seed in (0, 1):
        project = make(family, seed)
        fast = MotionChecker(project.world, project.robot, cache=False)
        slow = MotionChecker(project.world, project.robot, fast_path=False, cache=False)
        rng = np.random.default_rng([seed, 99])
        x0, y0, x1, y1 = project.world.bounds()
        n = 600
        A = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(-math.pi, math.pi, n)])
        L = rng.choice([0.0, 0.3, 1.5, 6.0], n)
        ang = rng.uniform(-math.pi, math.pi, n)
        turn = rng.choice([0.0, 0.0, 0.4, 1.5, -2.5], n)
        B = A + np.column_stack([L * np.cos(ang), L * np.sin(ang), turn])
        one = np.array([fast.motion_free(a, b) for a, b in zip(A, B)])
        assert (one == slow.motions_free(A, B)).all(), family
        assert 0 < one.sum() < n  # both kinds occur
        poses = np.array([fast.pose_free(a) for a in A])
        assert (poses == slow.poses_free(A)).all()


def test_the_route_keeps_the_clearance():
    """With a clearance the route is the grown footprint's: every motion keeps it (the exact check
    of the clearance's validator), and the plain footprint's check passes too."""
    project = make("spiral", 2)
    pr = PlanningProblem.from_project(project, seed=2, timeout=600.0, max_iterations=200_000, clearance=0.1)
    r = plan(pr)
    assert r.found
    grown = MotionValidator(project.world, project.robot, clearance=0.1)
    assert grown.check_path(r.path, start=project.robot.start, goal=project.robot.goal).ok
    assert MotionValidator(project.world, project.robot).path_valid(r.path)


@pytest.mark.parametrize("family,seed", [("blocks1500", 0), ("forest800", 1), ("forest400", 2), ("forest100", 3),
                                         ("clutter", 4), ("warehouse", 5)])
def test_the_route_gives_up_early_only_where_the_free_space_has_too_many_corners(family, seed, monkeypatch):
    """``disc_route`` skips the union when the isolated grown obstacles alone give more corners
    than it takes: the bound never exceeds the corners the union gives, and the route (or None)
    is the one the union gives."""
    import shapely

    project = make(family, seed)
    v = MotionValidator(project.world, project.robot)
    s, g = np.array(project.robot.start.as_tuple()), np.array(project.robot.goal.as_tuple())
    seen = {}
    real = disc_mod._isolated_holes

    def spy(wall, grown):
        seen["bound"] = 2 + 3 * real(wall, grown)
        free = wall.difference(shapely.union_all(grown))
        from shapely.geometry.polygon import orient
        corners = 2
        for poly in shapely.get_parts(free):
            poly = orient(poly, 1.0)
            for ring in [poly.exterior, *poly.interiors]:
                V = np.asarray(ring.coords)[:-1]
                e1, e2 = V - np.roll(V, 1, 0), np.roll(V, -1, 0) - V
                corners += int((e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0).sum())
        seen["corners"] = corners
        return real(wall, grown)

    monkeypatch.setattr(disc_mod, "_isolated_holes", spy)
    early = disc_mod.disc_route(v, s, g)
    assert seen["bound"] <= seen["corners"]
    monkeypatch.setattr(disc_mod, "_isolated_holes", lambda wall, grown: 0)  # never early
    full = disc_mod.disc_route(v, s, g)
    assert (early is None and full is None) or np.array_equal(early, full)
    if family == "blocks1500":
        assert seen["bound"] > disc_mod.ROUTE_MAX_VERTICES  # the early exit is taken there
