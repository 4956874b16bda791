"""One pose rule (core.motion.collision): the World editor, Build RRT, the pose tool and ``mrs
check`` (``ConfigurationChecker``) and the planners (``MotionValidator.is_valid``,
``MotionChecker.pose_free``) give the same answer for every pose, on generated worlds, at
poses placed a hair from block and wall edges, where two separate rules used to part."""
from __future__ import annotations

import math
import random

import pytest

from core.motion.checker import MotionChecker, ShapelyPoseReference
from core.motion.collision import ConfigurationChecker
from core.motion.pieces import MOTION_EPS
from core.motion.validate import validate
from core.motion.validator import MotionValidator
from core.world import geometry as geo
from core.world.model import Block, Pose, Project, Robot, Wall, World

#: how far from an edge the generated poses are put (metres; negative: into the obstacle)
OFFSETS = (0.0, 1e-12, -1e-12, 5e-10, -5e-10, 1e-9, -1e-9, 2e-9, -2e-9, 1e-6, -1e-6, 1e-3, -1e-3)


def _world(rng: random.Random) -> World:
    """A 12 x 10 room (or an L-shaped one) with a few rectangles, triangles, stars and polygons."""
    if rng.random() < 0.5:
        wall = geo.rectangle(12, 10, (6, 5))
    else:
        wall = [(0.0, 0.0), (12.0, 0.0), (12.0, 4.0), (5.0, 4.0), (5.0, 10.0), (0.0, 10.0)]
    blocks = []
    for i in range(rng.randint(1, 5)):
        cx, cy = rng.uniform(1.5, 10.5), rng.uniform(1.5, 8.5)
        kind = rng.choice(["rect", "tri", "star", "poly"])
        if kind == "rect":
            pts = geo.rotate(geo.rectangle(rng.uniform(0.3, 2), rng.uniform(0.3, 2), (cx, cy)), rng.uniform(0, math.pi),
                             (cx, cy))
        elif kind == "tri":
            pts = geo.triangle(rng.uniform(0.5, 2), (cx, cy))
        elif kind == "star":
            pts = geo.star(rng.randint(4, 7), rng.uniform(0.6, 1.2), rng.uniform(0.2, 0.5), (cx, cy))
        else:
            pts = geo.regular_polygon(rng.randint(5, 9), rng.uniform(0.3, 1.0), (cx, cy), rng.uniform(0, 1))
        blocks.append(Block(name=f"b{i}", points=pts))
    return World(wall=Wall(name="wall", points=wall), blocks=blocks)


ROBOTS = [geo.rectangle(0.6, 0.4), [(-0.3, -0.2), (0.3, -0.2), (0.0, 0.3)],
          [(-0.3, -0.3), (0.3, -0.3), (0.3, 0.3), (0.1, 0.3), (0.1, -0.1), (-0.3, -0.1)]]  # an L: non-convex


def _near_edge_poses(world: World, robot: Robot, rng: random.Random, n: int):
    """Poses with one footprint vertex ``offset`` off a random edge of a block or of the wall
    (along the edge's normal), the offset from OFFSETS."""
    shapes = [world.wall.points] + [b.points for b in world.blocks]
    out = []
    for _ in range(n):
        pts = rng.choice(shapes)
        i = rng.randrange(len(pts))
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % len(pts)]
        t = rng.random()
        ex, ey = bx - ax, by - ay
        L = math.hypot(ex, ey)
        nx, ny = -ey / L, ex / L
        d = rng.choice(OFFSETS)
        px, py = ax + t * ex + d * nx, ay + t * ey + d * ny
        th = rng.uniform(-math.pi, math.pi)
        vx, vy = rng.choice(robot.shape)
        c, s = math.cos(th), math.sin(th)
        out.append(Pose(px - (c * vx - s * vy), py - (s * vx + c * vy), th))
    return out


def _worlds(count, clearances=(0.0,)):
    for seed in range(count):
        rng = random.Random(seed)
        world = _world(rng)
        robot = Robot(name="r", shape=rng.choice(ROBOTS), start=Pose(1, 1, 0), goal=Pose(2, 1, 0),
                      clearance=clearances[seed % len(clearances)])
        yield seed, rng, world, robot


def test_every_user_gets_the_same_answer_near_edges():
    poses_seen = free_seen = parted = 0
    for seed, rng, world, robot in _worlds(40, clearances=(0.0, 0.0, 0.05)):
        cc = ConfigurationChecker(world, robot)
        validator = MotionValidator(world, robot)  # what the planners ask (with the robot's clearance)
        checked = Robot(name="c", shape=validator.shape)  # the footprint the checks use
        old_rule = ShapelyPoseReference(world, checked)  # what the editor, Build RRT and mrs check asked before
        planners = MotionChecker(world, checked)
        numpy_path = MotionChecker(world, checked, fast_path=False)
        for pose in _near_edge_poses(world, checked, rng, 60):
            q = pose.as_tuple()
            free = cc.is_free(pose)
            assert free == validator.is_valid(q) == planners.pose_free(q), (seed, q)
            # the diagnostics are the rule taken apart: free is "inside and no block"
            inside, hits = cc.inside_wall(pose), cc.colliding_blocks(pose)
            assert free == (inside and not hits), (seed, q, inside, hits)
            assert cc.contacts(pose).free == free
            # the same with the checker made to use numpy throughout (for diagnostics)
            assert numpy_path.pose_contacts(q) == planners.pose_contacts(q), (seed, q)
            poses_seen += 1
            free_seen += free
            parted += old_rule.is_free(pose) != free
    assert poses_seen == 40 * 60 and 50 < free_seen < poses_seen - 50  # both answers occur
    assert parted > 10  # the poses do probe the band where the two former rules gave different answers


def test_away_from_the_tolerance_the_rule_is_shapelys():
    """Where shapely's exact predicates give the same answer for the footprint grown and shrunk
    by 100 MOTION_EPS, the rule gives it too: it is the spec's rule (covered by the wall,
    sharing no point with a block) up to the checks' tolerance."""
    band = 100 * MOTION_EPS
    compared = 0
    for seed, rng, world, robot in _worlds(40):
        cc = ConfigurationChecker(world, robot)
        ref = ShapelyPoseReference(world, robot)
        for pose in _near_edge_poses(world, robot, rng, 60):
            fp = ref.footprint(pose)
            grown, shrunk = fp.buffer(band, join_style="mitre"), fp.buffer(-band, join_style="mitre")
            if ref.wall.covers(grown) == ref.wall.covers(shrunk):
                assert cc.inside_wall(pose) == ref.wall.covers(fp), (seed, pose)
                compared += 1
            for i, block in enumerate(ref.blocks):
                if block.intersects(grown) == block.intersects(shrunk):
                    assert (i in cc.colliding_blocks(pose)) == block.intersects(fp), (seed, pose, i)
                    compared += 1
    assert compared > 40 * 60


@pytest.mark.parametrize("seed", range(6))
def test_mrs_check_reports_a_start_exactly_when_the_planners_refuse_it(seed):
    rng = random.Random(1000 + seed)
    world = _world(rng)
    robot = Robot(name="r", shape=ROBOTS[seed % len(ROBOTS)], start=Pose(1, 1, 0), goal=Pose(2, 1, 0),
                  clearance=0.05 if seed % 2 else 0.0)
    validator = MotionValidator(world, robot)
    for pose in _near_edge_poses(world, Robot(shape=validator.shape), rng, 25):
        robot.start = pose
        issues = [i.message for i in validate(Project(world=world, robot=robot)) if i.message.startswith("start")]
        assert (not issues) == validator.is_valid(pose.as_tuple()), (seed, pose, issues)
