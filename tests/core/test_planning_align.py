"""The aligned step of RRT-Connect (omnidirectional): when every candidate step towards a sample is
blocked, the tree turns in place to the heading of travel and drives at it -- what a long robot
needs in a door that only a turned robot fits.  Bounded by iterations and fixed seeds."""
from __future__ import annotations

import math
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World
from core.planning import PlanningProblem, plan
from core.planning.rrt_connect import ALIGN, RRTConnect, _OmniOps
from core.planning.space import make_space
from core.planning.tree import Tree
from core.motion.validator import MotionValidator

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402


def door_world():
    """A wall at x = 5 with a 0.55 m door at y = 4; the 0.9 x 0.3 m robot fits it only turned."""
    blocks = [Block(name="lo", points=geo.rectangle(0.2, 3.725, (5.0, 3.725 / 2))),
              Block(name="hi", points=geo.rectangle(0.2, 3.725, (5.0, 8.0 - 3.725 / 2)))]
    return World(wall=Wall(name="w", points=geo.rectangle(12, 8, (6, 4))), blocks=blocks)


def problem(world, start, goal, **options):
    return PlanningProblem(world=world, robot=Robot(shape=geo.rectangle(0.9, 0.3)), start=Pose(*start),
                           goal=Pose(*goal), seed=1, options=options, max_iterations=200, timeout=600.0)


def test_aligned_heading_is_the_travel_direction_or_its_opposite_whichever_is_nearer():
    space = make_space(problem(door_world(), (2, 4, math.pi / 2), (9, 4, math.pi / 2)))
    a = np.array([2.0, 4.0, 0.3])
    assert space.aligned(a, np.array([9.0, 4.0, 1.0]))[2] == pytest.approx(0.0)
    a = np.array([2.0, 4.0, 2.9])  # nearer to pi than to 0: the opposite heading
    assert abs(space.aligned(a, np.array([9.0, 4.0, 1.0]))[2]) == pytest.approx(math.pi)
    assert tuple(space.aligned(a, np.array([2.0, 6.0, 0.0]))[:2]) == (2.0, 4.0)  # a turn in place


def test_blocked_step_turns_in_place_and_drives_through_the_door():
    """From (4, 4) heading along the wall, the step through the door is blocked as a translation
    and as a turning step; the aligned step adds the turn as a vertex and drives through."""
    pr = problem(door_world(), (4.0, 4.0, math.pi / 2), (9, 4, math.pi / 2))
    space = make_space(pr)
    space.translate_first = True
    space.rng = np.random.default_rng(0)
    space.rotate_probability = 1.0
    ops = _OmniOps(space)
    tree = Tree(np.array([4.0, 4.0, math.pi / 2]), space)
    target = np.array([6.5, 4.0, math.pi / 2])
    space.align = 0.0
    assert ops.extend(tree, 0, target, 2.88, False)[0] is None and len(tree) == 1
    space.align = 1.0
    q, parent = ops.extend(tree, 0, target, 2.88, False)
    assert q is not None and parent == 1 and len(tree) == 2
    turn = tree.nodes[1]
    assert tuple(turn[:2]) == (4.0, 4.0) and turn[2] == pytest.approx(0.0)
    assert q[0] > 5.1 and q[2] == pytest.approx(0.0)  # through the door, still turned
    v = MotionValidator(pr.world, pr.robot)
    assert v.path_valid(np.array([tree.nodes[0], turn, q]))


def test_align_is_the_default_and_can_be_turned_off(monkeypatch):
    """rrt-connect sets the space's align from the option (default ALIGN); a space made for the
    thesis's RRT never takes the aligned step."""
    assert ALIGN == 1.0
    seen = []
    real = _OmniOps.extend

    def spy(self, *a, **k):
        seen.append(self.space.align)
        return real(self, *a, **k)

    monkeypatch.setattr(_OmniOps, "extend", spy)
    for opts, want in (({}, ALIGN), ({"align": 0.0}, 0.0)):
        seen.clear()
        RRTConnect().solve(problem(door_world(), (2, 4, 0), (9, 3, 1.0), direct=False, **opts))
        assert seen and set(seen) == {want}
    assert make_space(problem(door_world(), (2, 4, 0), (9, 4, 0))).align == 0.0


def test_door_family_needs_the_aligned_step():
    """The benchmark's door family: with the aligned step (the default) RRT-Connect finds the door
    within 1500 iterations on these seeds; without it (the old rule) on none of them."""
    for seed in (0, 1, 2, 3, 5, 8):
        project = make("door", seed)
        v = MotionValidator(project.world, project.robot)
        r = plan(PlanningProblem.from_project(project, seed=seed, timeout=600.0, max_iterations=1500), "rrt-connect")
        assert r.found, seed
        assert v.check_path(r.path, start=project.robot.start, goal=project.robot.goal).ok
        old = plan(PlanningProblem.from_project(project, seed=seed, timeout=600.0, max_iterations=1500,
                                                options={"align": 0.0}), "rrt-connect")
        assert not old.found, seed
