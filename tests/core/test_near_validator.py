"""``core.motion.validator.near_validator`` (what the World editor asks after an edit): the
MotionValidator of the wall and the blocks near a pose gives, at that pose, exactly the whole
world's answer -- free or not, inside the wall, which blocks are hit -- on generated worlds (dense
blocks, huge simplified blocks, L-shaped walls, clearances, non-convex footprints) and imported
ROS maps, at random poses and at poses a hair from block and wall edges."""
from __future__ import annotations

import glob
import math
import os
import random

import numpy as np
import pytest

from core.motion import validator as vmod
from core.motion.pieces import SIMPLIFY_ABOVE
from core.motion.validator import MotionValidator, block_boxes, footprint_reach, near_blocks, near_validator
from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World

DATA = os.path.join(os.path.dirname(__file__), "..", "data", "maps")
OFFSETS = (0.0, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6, -1e-6, 1e-3, -1e-3, 0.02, -0.02)
ROBOTS = [geo.rectangle(0.6, 0.4), [(-0.3, -0.2), (0.3, -0.2), (0.0, 0.3)],
          [(-0.3, -0.3), (0.3, -0.3), (0.3, 0.3), (0.1, 0.3), (0.1, -0.1), (-0.3, -0.1)]]  # an L: non-convex


def _world(rng: random.Random, n: int) -> World:
    """A 30 x 20 hall (or an L of it) crowded with ``n`` rectangles, stars and polygons, and now and
    then one huge wavy block (more than SIMPLIFY_ABOVE vertices: it is simplified, grown a little)."""
    if rng.random() < 0.5:
        wall = geo.rectangle(30, 20, (15, 10))
    else:
        wall = [(0.0, 0.0), (30.0, 0.0), (30.0, 8.0), (12.0, 8.0), (12.0, 20.0), (0.0, 20.0)]
    blocks = []
    for i in range(n):
        cx, cy = rng.uniform(0.5, 29.5), rng.uniform(0.5, 19.5)
        kind = rng.choice(["rect", "star", "poly"])
        if kind == "rect":
            pts = geo.rotate(geo.rectangle(rng.uniform(0.2, 1.5), rng.uniform(0.2, 1.5), (cx, cy)),
                             rng.uniform(0, math.pi), (cx, cy))
        elif kind == "star":
            pts = geo.star(rng.randint(4, 7), rng.uniform(0.4, 1.0), rng.uniform(0.15, 0.35), (cx, cy))
        else:
            pts = geo.regular_polygon(rng.randint(5, 9), rng.uniform(0.2, 0.8), (cx, cy), rng.uniform(0, 1))
        blocks.append(Block(name=f"b{i}", points=pts))
    if rng.random() < 0.3:
        cx, cy, k = rng.uniform(5, 25), rng.uniform(5, 15), SIMPLIFY_ABOVE + 500
        wavy = [(cx + (2 + 0.05 * math.sin(37 * t)) * math.cos(t), cy + (2 + 0.05 * math.sin(37 * t)) * math.sin(t))
                for t in (2 * math.pi * j / k for j in range(k))]
        blocks.append(Block(name="wavy", points=wavy))
    return World(wall=Wall(name="wall", points=wall), blocks=blocks)


def _poses(world: World, robot: Robot, rng: random.Random, n: int):
    """Half uniform over the hall, half with a footprint vertex ``offset`` off a block or wall edge."""
    x0, y0, x1, y1 = geo.bounds(world.wall.points)
    shapes = [world.wall.points] + [b.points for b in world.blocks]
    out = []
    for k in range(n):
        th = rng.uniform(-math.pi, math.pi)
        if k % 2:
            out.append(Pose(rng.uniform(x0 - 0.5, x1 + 0.5), rng.uniform(y0 - 0.5, y1 + 0.5), th))
            continue
        pts = rng.choice(shapes)
        i = rng.randrange(len(pts))
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % len(pts)]
        ex, ey = bx - ax, by - ay
        L = math.hypot(ex, ey)
        d, t = rng.choice(OFFSETS), rng.random()
        px, py = ax + t * ex - d * ey / L, ay + t * ey + d * ex / L
        vx, vy = rng.choice(robot.shape)
        c, s = math.cos(th), math.sin(th)
        out.append(Pose(px - (c * vx - s * vy), py - (s * vx + c * vy), th))
    return out


def _compare(world: World, robot: Robot, poses, full: MotionValidator):
    """(poses compared, free ones, mismatches); the local validator made once per pose."""
    boxes = block_boxes(world)
    free = bad = 0
    for pose in poses:
        q = pose.as_tuple()
        local, index = near_validator(world, robot, [q], boxes=boxes)
        want = full.pose_contacts(q)
        got = local.pose_contacts(q)
        mapped = (got.inside_wall, tuple(index[i] for i in got.blocks))
        ok = mapped == (want.inside_wall, want.blocks) and local.is_valid(q) == full.is_valid(q) == want.free
        bad += not ok
        free += want.free
    return len(poses), free, bad


def _cases(count: int):
    for seed in range(count):
        rng = random.Random(seed)
        world = _world(rng, rng.randint(20, 90))
        robot = Robot(name="r", shape=rng.choice(ROBOTS), clearance=(0.0, 0.0, 0.1)[seed % 3])
        yield seed, rng, world, robot


def test_the_local_validator_answers_as_the_whole_worlds():
    seen = free = 0
    for seed, rng, world, robot in _cases(24):
        full = MotionValidator(world, robot)
        poses = _poses(world, Robot(shape=full.shape), rng, 40)
        n, f, bad = _compare(world, robot, poses, full)
        assert bad == 0, seed
        seen, free = seen + n, free + f
    assert seen == 24 * 40 and 0.1 * seen < free < 0.9 * seen  # both answers occur often


def test_the_local_validator_holds_only_the_blocks_near():
    rng = random.Random(7)
    world = _world(rng, 300)
    robot = Robot(name="r", shape=ROBOTS[0])
    pose = (15.0, 10.0, 0.3)
    local, index = near_validator(world, robot, [pose])
    r = footprint_reach(robot)
    assert 0 < len(index) < 40 and len(local.world.blocks) == len(index)
    for i in index:  # every block taken is within reach ...
        x0, y0, x1, y1 = geo.bounds(world.blocks[i].points)
        assert x0 <= pose[0] + r and x1 >= pose[0] - r and y0 <= pose[1] + r and y1 >= pose[1] - r
    left = [i for i in range(len(world.blocks)) if i not in index]  # ... and every one left out beyond it
    for i in left:
        x0, y0, x1, y1 = geo.bounds(world.blocks[i].points)
        assert x0 > pose[0] + r or x1 < pose[0] - r or y0 > pose[1] + r or y1 < pose[1] - r
    other = (1.0, 1.0, 0.0)
    both = near_blocks(robot, [pose, other], block_boxes(world))
    assert both == sorted(set(index) | set(near_validator(world, robot, [other])[1]))  # two poses: the union


def test_a_reach_too_short_would_be_caught(monkeypatch):
    """The comparison probes the reach: with the margin cut by 0.3 m, answers part."""
    monkeypatch.setattr(vmod, "NEAR_SLACK", -0.3)
    parted = 0
    for seed, rng, world, robot in _cases(6):
        full = MotionValidator(world, robot)
        parted += _compare(world, robot, _poses(world, Robot(shape=full.shape), rng, 40), full)[2]
    assert parted > 0


@pytest.mark.parametrize("yaml", sorted(glob.glob(os.path.join(DATA, "*", "*.yaml"))),
                         ids=lambda p: os.path.basename(os.path.dirname(p)))
def test_imported_maps(yaml):
    from core.world.maps.build import import_map, make_project

    project = make_project(import_map(yaml))
    world, robot = project.world, project.robot
    full = MotionValidator(world, robot)
    rng = random.Random(len(world.blocks))
    n, free, bad = _compare(world, robot, _poses(world, Robot(shape=full.shape), rng, 60), full)
    assert bad == 0 and n == 60


def test_boxes_must_match_the_blocks():
    world = World(wall=Wall(points=geo.rectangle(10, 10, (5, 5))),
                  blocks=[Block(name="a", points=geo.rectangle(1, 1, (5, 5)))])
    with pytest.raises(ValueError, match="1 blocks"):
        near_validator(world, Robot(), [(5, 5, 0)], boxes=np.zeros((2, 4)))
