"""Worlds nobody here drew: the motion checks' broad phase on seeded random forests, the planners'
defaults, and valid paths on every benchmark family (bounded by iterations, fixed seeds)."""
from __future__ import annotations

import math
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World
from core.motion.checker import MotionChecker, motion_free_reference
from core.planning import DEFAULT_PLANNER, PlanningProblem, plan
from core.planning.base import STEP_SHARE
from core.motion.validator import MotionValidator

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import FAMILIES, make  # noqa: E402


def forest(n, seed, size=20.0):
    rng = np.random.default_rng(seed)
    blocks = []
    for i in range(n):
        cx, cy = rng.uniform(0.5, size - 0.5, 2)
        blocks.append(Block(name=f"b{i}", points=geo.place(geo.rectangle(*rng.uniform(0.1, 0.6, 2)), cx, cy,
                                                            rng.uniform(-math.pi, math.pi))))
    return World(wall=Wall(name="w", points=geo.rectangle(size, size, (size / 2, size / 2))), blocks=blocks)


@pytest.mark.parametrize("seed", [1, 2])
def test_broad_phase_keeps_long_motions_exact(seed):
    """Long diagonal motions through a forest of 300 rotated blocks: the one-motion path (STRtree
    + capsule filter) agrees with the numpy path on every motion and with shapely's reference on
    translations."""
    world = forest(300, seed)
    robot = Robot(shape=geo.rectangle(0.6, 0.4))
    fast, slow = MotionChecker(world, robot), MotionChecker(world, robot, fast_path=False)
    rng = np.random.default_rng(seed + 10)
    n = 300
    A = np.column_stack([rng.uniform(1, 19, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    ang = rng.uniform(-math.pi, math.pi, n)
    L = rng.uniform(0.2, 8.0, n)
    B = A + np.column_stack([L * np.cos(ang), L * np.sin(ang), np.where(np.arange(n) % 3 == 0, 0.8, 0.0)])
    one = np.array([fast.motion_free(a, b) for a, b in zip(A, B)])
    assert (one == slow.motions_free(A, B)).all()
    assert 0 < one.sum() < n  # both kinds occur
    for i in [i for i in range(n) if i % 3 != 0][:25]:
        assert one[i] == motion_free_reference(world, robot, A[i], B[i])


def test_default_step_is_a_fifth_of_the_worlds_diagonal():
    world = World(wall=Wall(name="w", points=geo.rectangle(30, 40, (15, 20))))
    pr = PlanningProblem(world=world, robot=Robot(), start=Pose(1, 1, 0), goal=Pose(29, 39, 0))
    assert pr.step is None and pr.step_m() == pytest.approx(STEP_SHARE * 50.0)
    assert PlanningProblem(world=world, robot=Robot(), start=Pose(1, 1, 0), goal=Pose(2, 2, 0), step=0.3).step_m() == 0.3
    assert pr.max_iterations is None


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_default_planner_finds_valid_paths_on_every_family(family):
    """Two seeds per family, bounded by iterations (the time limit is far away)."""
    for seed in (0, 1):
        project = make(family, seed)
        pr = PlanningProblem.from_project(project, seed=seed, timeout=600.0, max_iterations=100_000)
        r = plan(pr)
        assert r.found, (family, seed, r.stop_reason)
        assert r.planner == DEFAULT_PLANNER
        v = MotionValidator(project.world, project.robot)
        assert v.check_path(r.path, start=project.robot.start, goal=project.robot.goal).ok
