"""Exact continuous motion checks (core.motion.checker.MotionChecker)."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from core.world import geometry as geo
from core.motion.collision import ConfigurationChecker, convex_pieces
from core.motion.checker import MotionChecker, motion_free_reference
from core.world.model import Block, Pose, Robot, Wall, World


def room(blocks=(), wall=None):
    wall = wall or geo.rectangle(10, 8, (5, 4))
    return World(wall=Wall(name="w", points=wall), blocks=[Block(name=f"b{i}", points=b) for i, b in enumerate(blocks)])


ROBOT = Robot(shape=geo.rectangle(0.6, 0.4))  # half sizes 0.3 x 0.2


def both(world, robot=ROBOT):
    """The plain-Python fast path and the numpy path of the same checker."""
    return MotionChecker(world, robot), MotionChecker(world, robot, fast_path=False)


def test_corner_clip_is_caught():
    # a block whose corner the straight diagonal motion cuts, both ends free
    world = room([geo.rectangle(1, 1, (5, 5))])
    a, b = (3.9, 3.0, 0.0), (6.0, 5.4, 0.0)
    for mc in both(world):
        assert mc.pose_free(a) and mc.pose_free(b)
        assert not mc.motion_free(a, b)
    assert not motion_free_reference(world, ROBOT, a, b)
    # the same motion shifted away from the corner is free
    for mc in both(world):
        assert mc.motion_free((3.9, 2.0, 0.0), (6.0, 2.0, 0.0))


def test_thin_block_tunnel_is_caught():
    # a 1 mm thick block between two free poses: any sampling coarser than 1 mm would miss it
    world = room([[(5.0, 1.0), (5.001, 1.0), (5.001, 7.0), (5.0, 7.0)]])
    a, b = (4.0, 4.0, 0.0), (6.0, 4.0, 0.0)
    for mc in both(world):
        assert mc.pose_free(a) and mc.pose_free(b)
        assert not mc.motion_free(a, b)
        assert not mc.motion_free(a, (6.0, 4.0, 1.0))  # with a rotation, too


def test_touching_the_wall_is_allowed_touching_a_block_is_not():
    world = room([geo.rectangle(1, 1, (5, 4))])  # block x 4.5..5.5
    for mc in both(world):
        # edge on the wall boundary, sliding along it
        assert mc.pose_free((0.3, 0.2, 0.0))
        assert mc.motion_free((0.3, 0.2, 0.0), (3.0, 0.2, 0.0))
        assert not mc.pose_free((0.29, 1.0, 0.0))  # a little outside
        # edge on the block's edge: a collision; a millimetre away: free
        assert not mc.pose_free((4.2, 4.0, 0.0))
        assert mc.pose_free((4.199, 4.0, 0.0))
        assert not mc.motion_free((3.0, 4.0, 0.0), (4.2, 4.0, 0.0))
        assert mc.motion_free((3.0, 4.0, 0.0), (4.199, 4.0, 0.0))
    cc = ConfigurationChecker(world, ROBOT)  # agrees with the configuration checker
    assert cc.is_free(Pose(0.3, 0.2, 0)) and not cc.is_free(Pose(4.2, 4.0, 0))


def test_rotation_sweep_is_caught():
    # rotating in place by 90 degrees: the corners sweep a disc of radius 0.36 that a block
    # 0.33 from the centre intrudes on, although both end poses are free
    world = room([geo.rectangle(0.2, 0.2, (5 + 0.23 + 0.1, 4 + 0.23 + 0.1))])
    start, end = (5.0, 4.0, 0.0), (5.0, 4.0, math.pi / 2)
    for mc in both(world):
        assert mc.pose_free(start) and mc.pose_free(end)
        assert not mc.motion_free(start, end)
        assert not mc.rotation_free(5.0, 4.0, 0.0, math.pi / 2)
        # far from the block the same rotation is free
        assert mc.motion_free((2.0, 2.0, 0.0), (2.0, 2.0, math.pi / 2))


def test_rotation_takes_the_shorter_way_round():
    # block placed where only the long way round (through theta = pi/2) would sweep
    world = room([geo.rectangle(0.1, 0.1, (5.0, 4.0 + 0.35))])
    mc = MotionChecker(world, ROBOT)
    a, b = (5.0, 4.0, math.radians(-10)), (5.0, 4.0, math.radians(10))
    assert mc.motion_free(a, b)  # 20 degrees through 0
    assert not mc.motion_free((5.0, 4.0, math.radians(10)), (5.0, 4.0, math.radians(170)))


def test_non_convex_wall_inner_corner():
    # an L-shaped room: cutting its inner corner leaves the wall although both ends are inside
    wall = [(0, 0), (10, 0), (10, 4), (4, 4), (4, 10), (0, 10)]
    world = room(wall=wall)
    for mc in both(world):
        a, b = (8.0, 2.0, 0.0), (2.0, 8.0, 0.0)
        assert mc.pose_free(a) and mc.pose_free(b)
        assert not mc.motion_free(a, b)
        assert mc.motion_free(a, (2.0, 2.0, 0.0)) and mc.motion_free((2.0, 2.0, 0.0), b)
        assert mc.pose_free((9.7, 3.8, 0.0))  # touching two walls from inside


def test_non_convex_robot_and_block():
    l_block = [(6.2, 5.6), (7.4, 5.6), (7.4, 6.0), (6.6, 6.0), (6.6, 7.2), (6.2, 7.2)]
    assert len(convex_pieces(l_block)) >= 2
    peg = geo.square(0.1, (7.0, 6.8))  # sits in the U-shaped robot's notch
    world = room([l_block, peg])
    u_robot = Robot(shape=[(-0.3, -0.25), (0.3, -0.25), (0.3, 0.25), (0.15, 0.25), (0.15, -0.05), (-0.15, -0.05),
                           (-0.15, 0.25), (-0.3, 0.25)])
    assert len(convex_pieces(u_robot.shape)) >= 3
    for mc in both(world, u_robot):
        # in the L's notch, around the peg: the convex hull of either shape would collide
        assert mc.pose_free((7.0, 6.6, 0.0))
        assert not mc.pose_free((7.0, 6.8, 0.0))  # the peg touches the notch's bottom
        assert mc.pose_free((7.0, 6.79, 0.0))
        assert not mc.motion_free((7.0, 6.6, 0.0), (5.5, 6.6, 0.0))  # through the L's arm
        assert not mc.motion_free((7.0, 6.6, 0.0), (7.0, 6.6, 0.6))  # turning hits the peg
        assert mc.motion_free((7.0, 6.6, 0.0), (7.0, 6.6, 0.2))  # a small turn does not


def test_batch_equals_single():
    world = room([geo.rectangle(1, 1, (5, 5)), geo.triangle(1.5, (2.5, 2.5))])
    fast, slow = both(world)
    rng = np.random.default_rng(3)
    A = np.column_stack([rng.uniform(0, 10, 300), rng.uniform(0, 8, 300), rng.uniform(-3, 3, 300)])
    B = A + rng.normal(0, 1.0, (300, 3))
    single = np.array([fast.motion_free(a, b) for a, b in zip(A, B)])
    assert (single == slow.motions_free(A, B)).all()
    assert 20 < single.sum() < 290  # both outcomes occur


@settings(max_examples=60, deadline=None)
@given(st.floats(0.5, 9.5), st.floats(0.5, 7.5), st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5),
       st.floats(-2.5, 2.5))
def test_free_motion_has_only_free_samples(x, y, th, dx, dy, dth):
    """Whatever the exact check calls free is free at 200 sampled poses along the motion."""
    world = room([geo.rectangle(1, 1, (5, 4)), geo.triangle(1.2, (2.0, 6.0)), geo.rectangle(3, 0.05, (7.5, 2.0))])
    mc = MotionChecker(world, ROBOT)
    cc = ConfigurationChecker(world, ROBOT)
    a, b = (x, y, th), (x + dx, y + dy, th + dth)
    if mc.motion_free(a, b):
        d = geo.angle_diff(th, th + dth)
        for t in np.linspace(0, 1, 200):
            assert cc.is_free(Pose(x + dx * t, y + dy * t, th + d * t))


def test_translation_is_exact_against_shapely():
    """For translations the check equals shapely's swept hull test (no margin, no sampling)."""
    world = room([geo.rectangle(1, 1, (5, 4)), geo.regular_polygon(5, 0.7, (2.5, 5.5))])
    mc = MotionChecker(world, ROBOT)
    rng = np.random.default_rng(11)
    for _ in range(200):
        a = (rng.uniform(0.5, 9.5), rng.uniform(0.5, 7.5), rng.uniform(-3, 3))
        b = (a[0] + rng.normal(0, 2), a[1] + rng.normal(0, 2), a[2])
        assert mc.motion_free(a, b) == motion_free_reference(world, ROBOT, a, b)


def test_many_blocks_use_the_spatial_index():
    blocks = [geo.square(0.1, (0.5 + 0.3 * i, 0.5 + 0.3 * j)) for i in range(30) for j in range(25)]
    world = room(blocks)
    for mc in both(world, Robot(shape=geo.square(0.05))):
        assert mc.obs_tree is not None  # the STRtree broad phase, on both paths
        assert mc.motion_free((0.65, 0.2, 0.0), (0.65, 7.8, 0.0))  # along a free lane
        assert not mc.motion_free((0.65, 0.65, 0.0), (0.95, 0.95, 0.0))
