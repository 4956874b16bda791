"""FEWEST (``core.planning.shorten.fewest_turns``) and the turn-aware RRPC that ends with it, for
differential robots: exact, within max-turn, no new segment under 1 cm, the fewest configurations
a subsequence allows (against brute force), never worse than the merges alone."""
from __future__ import annotations

import itertools
import math
import sys
import threading
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.planning import FEWEST_ONLY, MERGE_ONLY, TURN_AWARE, PlanningProblem, plan, rrpc
from core.planning.base import Stop
from core.planning.shorten import MIN_SEGMENT, fewest_turns
from core.planning.space import problem_validator
from core.motion.validator import differential_motions

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402  (the generated world families, seeded)

NEVER = Stop(None, None)


def raw(project, seed, planner="rrt-connect", **kw):
    pr = PlanningProblem.from_project(project, seed=seed, timeout=1e9, max_iterations=200_000, **kw)
    r = plan(pr, planner)
    assert r.found
    return pr, r.path.as_array()


def shorts(P) -> int:
    P = np.asarray(P)
    return int((np.hypot(*np.diff(P[:, :2], axis=0).T) < MIN_SEGMENT).sum())


def assert_valid(pr, v, P, raw_path):
    P = np.asarray(P)
    assert np.array_equal(P[0], raw_path[0]) and np.allclose(P[-1], raw_path[-1], atol=1e-12)
    assert v.path_valid(P)  # the one rule: exact motions, every non-final turn within max-turn
    _, _, ok = differential_motions(P, pr.robot.kinematics.max_turn)
    assert ok


def brute_force_fewest(P, v):
    """The fewest configurations of any valid subsequence of P (start and goal kept) with no new
    segment under MIN_SEGMENT: every subset of the inner configurations, smallest first."""
    inner = range(1, len(P) - 1)
    own = {(i, i + 1) for i in range(len(P) - 1)}
    for r in range(0, len(P) - 1):
        for keep in itertools.combinations(inner, r):
            idx = [0, *keep, len(P) - 1]
            seg = np.hypot(*np.diff(P[idx, :2], axis=0).T)
            if any(s < MIN_SEGMENT and (a, b) not in own for s, a, b in zip(seg, idx[:-1], idx[1:])):
                continue
            Q = P[idx].copy()
            if v.path_valid(Q):
                return len(idx)
    return len(P)


@pytest.mark.parametrize("family,seed", [("door-differential", 0), ("door-differential", 2),
                                         ("forest100-differential", 2), ("forest100-differential", 4)])
def test_fewest_without_cuts_is_the_fewest_a_subsequence_allows(family, seed):
    project = make(family, seed)
    pr, P = raw(project, seed)
    assert 5 <= len(P) <= 14  # brute force stays small: at most 2**12 subsets
    v = problem_validator(pr)
    F = fewest_turns(P, v, pr.robot.kinematics.max_turn, NEVER, pieces=1)
    best = brute_force_fewest(P, v)
    assert best < len(P)  # there is something to find
    assert F is not None and len(F) == best
    assert_valid(pr, v, F, P)


def test_fewest_straightens_a_zig_zag_into_the_fewest_turns_the_limit_allows():
    """An empty room, a raw path that zig-zags +-20 degrees about the line from start to goal:
    with a 30 degree limit the straight drive is allowed (start heading along it), so 2 remain."""
    project = make("door-differential", 0)
    project.world.blocks = []
    s, g = project.robot.start, project.robot.goal
    s.theta = math.atan2(g.y - s.y, g.x - s.x)
    project.robot.kinematics.max_turn = math.radians(30)
    pr = PlanningProblem.from_project(project, seed=0)
    v = problem_validator(pr)
    n = 12
    pts = [(s.x + (g.x - s.x) * k / n, s.y + (g.y - s.y) * k / n) for k in range(n + 1)]
    d = np.array([-(g.y - s.y), g.x - s.x]) / math.hypot(g.x - s.x, g.y - s.y)
    P = np.array([(x + (0.15 * d[0] if k % 2 else 0), y + (0.15 * d[1] if k % 2 else 0), 0.0)
                  for k, (x, y) in enumerate(pts)])
    P[0, 2], P[-1, 2] = s.theta, g.theta
    for i in range(1, len(P) - 1):
        P[i, 2] = math.atan2(P[i, 1] - P[i - 1, 1], P[i, 0] - P[i - 1, 0])
    assert v.path_valid(P)
    F = fewest_turns(P, v, pr.robot.kinematics.max_turn, NEVER)
    assert F is not None and len(F) == 2
    assert_valid(pr, v, F, P)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("family", ["door-differential", "forest100-differential"])
def test_turn_aware_is_valid_never_worse_than_the_merges_and_leaves_no_short_segment(family):
    for seed in (1, 3):
        project = make(family, seed)
        pr, P = raw(project, seed)
        v = problem_validator(pr)
        thesis = rrpc(pr, P, seed=seed, validator=v)
        merge = rrpc(pr, P, seed=seed, validator=v, **MERGE_ONLY)
        fewest = rrpc(pr, P, seed=seed, validator=v, **FEWEST_ONLY)
        turn = rrpc(pr, P, seed=seed, validator=v, **TURN_AWARE)
        out = turn.path.as_array()
        assert_valid(pr, v, out, P)
        assert_valid(pr, v, fewest.path.as_array(), P)
        assert turn.count <= merge.count <= thesis.count + 1.5 * shorts(thesis.path.as_array())
        assert turn.count <= fewest.count  # its chain from the thesis's run is FEWEST_ONLY's
        assert shorts(out) <= shorts(P)  # no segment under 1 cm that the raw path did not have
        again = rrpc(pr, P, seed=seed, validator=v, **TURN_AWARE)
        assert np.array_equal(again.path.as_array(), out)  # same seed, same result


def test_fewest_stops_at_once_when_told():
    project = make("door-differential", 3)
    pr, P = raw(project, 3)
    stop = threading.Event()
    stop.set()
    assert fewest_turns(P, problem_validator(pr), pr.robot.kinematics.max_turn, Stop(stop, None)) is None


def test_sideways_candidates_never_lose_and_stay_valid():
    project = make("forest100-differential", 1)
    pr, P = raw(project, 1)
    v = problem_validator(pr)
    mt = pr.robot.kinematics.max_turn
    plain = fewest_turns(P, v, mt, NEVER, reach=4)  # the same shortcuts, without the sideways copies
    side = fewest_turns(P, v, mt, NEVER, offsets=(0.05, 0.15), reach=4)
    assert plain is not None and side is not None
    assert len(side) <= len(plain) and shorts(side) == 0
    assert_valid(pr, v, side, P)


@pytest.mark.timeout(600)
def test_turn_aware_reaches_the_thesis_reduction_on_thesis_style_raw_paths():
    """The thesis measured 54 % (50 -> 23) on its RRT's raw paths (step 0.5 m): the differential
    sample's, with RRT at step 0.5 m, seeds 0 and 3 (on seed 3 the merges alone stop at 53 %)."""
    from core.world.project import read_project

    project = read_project(ROOT / "projects" / "differential.mrp")
    for seed in (0, 3):
        pr, P = raw(project, seed, planner="rrt", step=0.5)
        v = problem_validator(pr)
        turn = rrpc(pr, P, seed=seed, validator=v, **TURN_AWARE)
        assert turn.reduction >= 0.54
        assert_valid(pr, v, turn.path.as_array(), P)
