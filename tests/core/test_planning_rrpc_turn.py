"""RRPC's turn-aware extension (MERGE_PASS, restarts; ``TURN_AWARE``) for differential robots."""
from __future__ import annotations

import math
import threading
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.planning import TURN_AWARE, PlanningProblem, path_is_valid, plan, rrpc
from core.planning.rrpc import _Remover, merge_pass
from core.planning.space import make_checker
from core.planning.paths import differential_motions
from core.world.project import read_project

ROOT = FsPath(__file__).resolve().parents[2]


def load(name):
    return read_project(ROOT / "projects" / f"{name}.mrp")


def raw_path(project, seed):
    pr = PlanningProblem.from_project(project, seed=seed, step=0.5, timeout=1e9, max_iterations=10 ** 6,
                                      options={"direct": False})
    r = plan(pr, "rrt")
    assert r.found
    return pr, r.path


def assert_valid(project, path):
    c = path.configurations
    s, g = project.robot.start, project.robot.goal
    assert (c[0].x, c[0].y, c[0].theta) == (s.x, s.y, s.theta)
    assert (c[-1].x, c[-1].y, c[-1].theta) == pytest.approx((g.x, g.y, g.theta), abs=1e-12)
    assert path_is_valid(project.world, project.robot, path)
    _, _, ok = differential_motions(path.as_array(), project.robot.kinematics.max_turn)
    assert ok  # every non-final turn within max-turn


@pytest.mark.timeout(600)  # the hang guard: 3.5 s here, 61 s with both cores busy (load 10)
def test_turn_aware_is_valid_never_worse_and_reproducible():
    project = load("differential")
    assert project.robot.kinematics.type == "differential"
    fewer = 0
    for seed in (0, 1, 2):
        pr, raw = raw_path(project, seed)
        thesis = rrpc(pr, raw, seed=seed)
        turn = rrpc(pr, raw, seed=seed, **TURN_AWARE)
        assert_valid(project, turn.path)
        assert turn.raw_count == len(raw) and turn.count == len(turn.path)
        assert turn.count <= thesis.count  # the thesis's run is one of the candidates
        assert turn.length <= turn.raw_length + 1e-9
        fewer += turn.count < thesis.count
        again = rrpc(pr, raw, seed=seed, **TURN_AWARE)
        assert np.array_equal(again.path.as_array(), turn.path.as_array())  # same seed, same result
        # inner configurations carry the heading they arrive with
        a = turn.path.as_array()
        h = np.arctan2(np.diff(a[:, 1]), np.diff(a[:, 0]))
        assert np.allclose(np.cos(a[1:-1, 2] - h[:-1]), 1.0)
    assert fewer >= 2  # the merges do remove configurations the thesis's passes keep


def stuck(P, remover):
    """Remove configurations in order while any removal keeps the path valid: FIRST_PASS with
    unlimited patience ends here."""
    P = list(P)
    changed = True
    while changed:
        changed = False
        for i in range(1, len(P) - 1):
            if remover.can_remove(P, i):
                del P[i]
                changed = True
                break
    return P


def test_merge_pass_shortens_a_path_no_single_removal_can():
    project = load("differential")
    pr, raw = raw_path(project, 4)
    remover = _Remover(pr, make_checker(pr))
    P = [tuple(map(float, q)) for q in raw.as_array()]
    P = stuck(P, remover)
    assert not any(remover.can_remove(P, i) for i in range(1, len(P) - 1))
    merged = merge_pass(list(P), 50, np.random.default_rng(4), remover)
    assert len(merged) < len(P)
    assert path_is_valid(project.world, project.robot, np.asarray(merged))
    assert merged[0] == P[0] and merged[-1] == P[-1]


def test_merge_pass_never_breaks_validity():
    project = load("differential")
    pr, raw = raw_path(project, 6)
    remover = _Remover(pr, make_checker(pr))
    P = [tuple(map(float, q)) for q in raw.as_array()]
    for seed in range(4):
        out = merge_pass(list(P), 30, np.random.default_rng(seed), remover)
        assert 2 <= len(out) <= len(P)
        assert path_is_valid(project.world, project.robot, np.asarray(out))


def test_merge_rounds_are_a_no_op_for_an_omnidirectional_robot():
    project = load("room")
    pr, raw = raw_path(project, 3)
    plain = rrpc(pr, raw, seed=3)
    assert np.array_equal(rrpc(pr, raw, seed=3, merge_rounds=3).path.as_array(), plain.path.as_array())
    best = rrpc(pr, raw, seed=3, restarts=3)  # the first of the three runs is the plain one
    assert best.count <= plain.count and path_is_valid(project.world, project.robot, best.path)


def test_turn_aware_abort_gives_a_valid_path():
    project = load("differential")
    pr, raw = raw_path(project, 1)
    abort = threading.Event()
    abort.set()
    out = rrpc(pr, raw, seed=1, abort=abort, **TURN_AWARE)
    assert_valid(project, out.path)
    assert out.count <= out.raw_count


def test_window_check_rejects_a_turn_above_the_limit():
    project = load("differential")
    pr, _ = raw_path(project, 0)
    remover = _Remover(pr, make_checker(pr))
    s = project.robot.start
    mt = project.robot.kinematics.max_turn
    # start heading 0: a first segment at max-turn + 5 degrees is not allowed, at max-turn - 5 it is
    far = math.radians(5)
    P = [(s.x, s.y, s.theta), (s.x + 0.2, s.y, 0.0), (s.x + 0.4, s.y, 0.0)]
    bad = (s.x + 0.1 * math.cos(mt + far), s.y + 0.1 * math.sin(mt + far))
    good = (s.x + 0.1 * math.cos(mt - far), s.y + 0.1 * math.sin(mt - far))
    assert not remover.window_ok(P, 0, 1, [bad])
    assert remover.window_ok(P, 0, 2, [good]) == path_is_valid(
        project.world, project.robot, np.array([P[0], (*good, mt - far), P[2]]))


def test_shorten_sweep_makes_a_turn_limited_path_shorter_and_keeps_it_valid():
    from core.planning.paths import path_length

    project = load("differential")
    pr, raw = raw_path(project, 5)
    remover = _Remover(pr, make_checker(pr))
    P = [tuple(map(float, q)) for q in raw.as_array()]
    before = path_length(np.asarray(P))
    out = remover.shorten(list(P))
    assert len(out) == len(P) and out[0] == P[0] and out[-1] == P[-1]
    assert path_length(np.asarray(out)) < before
    assert path_is_valid(project.world, project.robot, np.asarray(out))
    assert remover.shorten(list(P)) == out  # deterministic


def test_the_studio_and_mrs_optimise_a_differential_robot_turn_aware_and_others_as_the_thesis():
    from core.planning import optimise

    root = FsPath(__file__).resolve().parents[2] / "projects"
    for name, extension_expected in (("differential.mrp", True), ("room.mrp", False)):
        project = read_project(root / name)
        problem = PlanningProblem.from_project(project, seed=4, step=0.5, timeout=1e9)  # bounded by iterations
        raw = plan(problem, "rrt").path
        thesis = rrpc(problem, raw, seed=4)
        ours = optimise(problem, raw, seed=4)
        if extension_expected:
            assert ours.count <= thesis.count
        else:  # the thesis's passes, then SHORTEN (core.planning.shorten) unless turned off
            assert optimise(problem, raw, seed=4, shorten=False).path.configurations == thesis.path.configurations
            assert ours.rrpc_count == thesis.count and ours.length <= thesis.length + 1e-9
        assert path_is_valid(project.world, project.robot, ours.path)
