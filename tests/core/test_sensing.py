"""The simulated range sensor against hand-computed ranges and an independent shapely ray cast."""
import math

import numpy as np
import pytest

from core.world import geometry as geo
from core.world.model import Block, Pose, Wall, World
from core.drive.sensing import RangeSensor, SegmentWorld, cast_reference


def square_world(blocks=()):
    return World(wall=Wall(name="wall", points=[(0, 0), (10, 0), (10, 10), (0, 10)]), blocks=list(blocks))


def four_rays(**kw):
    return RangeSensor(resolution=math.radians(90), noise_sd=0.0, **kw)


def test_ranges_to_the_wall_from_the_centre():
    s = four_rays()
    scan = s.scan(square_world(), Pose(5, 5, 0))
    assert np.degrees(scan.angles).tolist() == pytest.approx([-180, -90, 0, 90])
    assert scan.ranges == pytest.approx([5, 5, 5, 5])
    assert scan.hit.all()


def test_a_block_in_front_is_seen_first_and_the_heading_turns_the_rays():
    block = Block(name="b", points=[(6, 4), (7, 4), (7, 6), (6, 6)])
    s = four_rays()
    scan = s.scan(square_world([block]), Pose(5, 5, 0))
    assert scan.ranges[2] == pytest.approx(1.0)  # ahead (0°): the block's near face at x = 6
    turned = s.scan(square_world([block]), Pose(5, 5, math.pi / 2))
    assert turned.ranges[1] == pytest.approx(1.0)  # now the block is to the right (-90°)
    assert turned.ranges[2] == pytest.approx(5.0)


def test_a_diagonal_ray_meets_the_nearer_wall():
    s = RangeSensor(fov=math.radians(2), resolution=math.radians(1), noise_sd=0.0, range_max=20)  # -1°, 0°, 1°
    scan = s.scan(square_world(), Pose(2, 5, math.radians(135)))
    # heading 135° from (2, 5): x = 0 after 2/cos 45° = 2.828 m, y = 10 only after 7.07 m
    assert scan.angles[1] == 0.0
    assert scan.ranges[1] == pytest.approx(2 * math.sqrt(2))


def test_nothing_within_range_is_no_hit_and_too_close_is_no_hit():
    s = four_rays(range_max=3.0)
    scan = s.scan(square_world(), Pose(5, 5, 0))
    assert not scan.hit.any() and np.isinf(scan.ranges).all()
    near = four_rays(range_min=0.5, range_max=12.0).scan(square_world(), Pose(0.2, 5, 0))
    assert not near.hit[0]  # the wall 0.2 m behind is closer than range_min
    assert near.ranges[2] == pytest.approx(9.8)


def test_the_mount_offset_moves_the_sensor_on_the_robot():
    s = four_rays(mount=(0.5, 0.0, 0.0))
    scan = s.scan(square_world(), Pose(5, 5, math.pi / 2))  # the sensor sits 0.5 m ahead: at (5, 5.5)
    assert scan.origin[:2] == pytest.approx((5.0, 5.5))
    assert scan.ranges[2] == pytest.approx(4.5)
    assert scan.points()[2] == pytest.approx((5.0, 10.0))


def test_ray_count_follows_fov_and_resolution():
    assert RangeSensor().ray_count == 360
    assert RangeSensor(fov=math.radians(270)).ray_count == 271
    angles = RangeSensor(fov=math.radians(270)).angles()
    assert math.degrees(angles[0]) == pytest.approx(-135) and math.degrees(angles[-1]) == pytest.approx(135)


@pytest.mark.parametrize("bad", [dict(range_max=0), dict(range_min=9, range_max=8), dict(fov=7.0),
                                 dict(resolution=0.0), dict(rate=0), dict(noise_sd=-1), dict(range_max=math.inf)])
def test_bad_settings_are_refused_with_the_field_named(bad):
    with pytest.raises(ValueError) as e:
        RangeSensor(**bad)
    assert next(iter(bad)) in str(e.value)


def test_noise_is_seeded_and_has_the_configured_spread():
    s = RangeSensor(noise_sd=0.01)
    world = SegmentWorld.from_world(square_world())
    a = s.scan(world, Pose(5, 5, 0), rng=np.random.default_rng(3))
    b = s.scan(world, Pose(5, 5, 0), rng=np.random.default_rng(3))
    exact = s.scan(world, Pose(5, 5, 0))
    assert np.array_equal(a.ranges, b.ranges)
    err = a.ranges - exact.ranges
    assert abs(err.mean()) < 0.003 and 0.007 < err.std() < 0.013


def random_world(seed: int) -> World:
    """A generated world: a wall of 12 x 9 m and 6-20 blocks (rectangles, rotated n-gons and stars)."""
    rng = np.random.default_rng(seed)
    blocks = []
    for i in range(int(rng.integers(6, 21))):
        c = (float(rng.uniform(1, 11)), float(rng.uniform(1, 8)))
        kind = rng.integers(3)
        if kind == 0:
            pts = geo.rectangle(float(rng.uniform(0.2, 2)), float(rng.uniform(0.2, 2)), c)
        elif kind == 1:
            pts = geo.regular_polygon(int(rng.integers(3, 9)), float(rng.uniform(0.2, 1)), c, float(rng.uniform(0, 3)))
        else:
            pts = geo.star(int(rng.integers(4, 8)), float(rng.uniform(0.5, 1.2)), float(rng.uniform(0.15, 0.4)), c)
        blocks.append(Block(name=f"b{i}", points=pts))
    return World(wall=Wall(name="wall", points=[(0, 0), (12, 0), (12, 9), (0, 9)]), blocks=blocks)


@pytest.mark.parametrize("seed", range(12))
def test_vectorised_cast_equals_shapely_ray_by_ray_on_generated_worlds(seed):
    world = random_world(seed)
    rng = np.random.default_rng(1000 + seed)
    segs = SegmentWorld.from_world(world)
    for _ in range(3):
        x, y = float(rng.uniform(0.5, 11.5)), float(rng.uniform(0.5, 8.5))
        directions = rng.uniform(-math.pi, math.pi, 90)
        ours = segs.cast(x, y, directions, 6.0)
        ref = cast_reference(world, x, y, directions, 6.0)
        assert np.array_equal(np.isinf(ours), np.isinf(ref))
        finite = np.isfinite(ref)
        assert ours[finite] == pytest.approx(ref[finite], abs=1e-9)


def test_only_the_chosen_blocks_are_seen():
    hidden = Block(name="h", points=[(6, 4), (7, 4), (7, 6), (6, 6)])
    world = square_world([hidden])
    s = four_rays()
    assert s.scan(SegmentWorld.from_world(world, blocks=[]), Pose(5, 5, 0)).ranges[2] == pytest.approx(5.0)
    assert s.scan(world, Pose(5, 5, 0)).ranges[2] == pytest.approx(1.0)
