"""The thesis's five collision primitives and the polygon tools, on convex and non-convex shapes."""
from __future__ import annotations

import math

import pytest

from core.world import geometry as geo

L_SHAPE = [(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)]  # non-convex


def test_point_segment():
    assert geo.point_segment((1, 1), (0, 0), (2, 2))
    assert not geo.point_segment((1, 1.01), (0, 0), (2, 2))
    assert not geo.point_segment((3, 3), (0, 0), (2, 2))


def test_segment_segment_crossing_touching_and_apart():
    assert geo.segment_segment((0, 0), (2, 2), (0, 2), (2, 0))
    assert geo.segment_segment((0, 0), (1, 0), (1, 0), (1, 1))  # touching at an end
    assert not geo.segment_segment((0, 0), (1, 0), (0, 1), (1, 1))


def test_point_polygon_in_the_notch_of_a_non_convex_polygon_is_outside():
    assert geo.point_polygon((0.5, 3), L_SHAPE)
    assert not geo.point_polygon((3, 3), L_SHAPE)  # the convex hull would say inside
    assert geo.point_polygon((4, 0.5), L_SHAPE)  # on the boundary


def test_segment_polygon_through_the_notch_misses():
    assert not geo.segment_polygon((2, 2), (3.5, 3.5), L_SHAPE)
    assert geo.segment_polygon((2, 2), (2, -1), L_SHAPE)


def test_polygon_polygon_non_convex():
    sq = geo.square(1, (2.5, 2.5))  # sits in the notch
    assert not geo.polygon_polygon(sq, L_SHAPE)
    assert geo.polygon_polygon(geo.translate(sq, -1.0, 0), L_SHAPE)  # touches x=1
    assert not geo.polygons_overlap(geo.translate(sq, -1.0, 0), L_SHAPE)


def test_transforms_keep_area_and_rotate_about_the_centroid():
    sq = geo.square(2, (5, 5))
    r = geo.rotate(sq, math.pi / 4)
    assert geo.area(r) == pytest.approx(4)
    assert geo.centroid(r) == pytest.approx((5, 5))
    assert geo.area(geo.scale(sq, 2)) == pytest.approx(16)
    assert geo.bounds(geo.translate(sq, 1, -1)) == pytest.approx((5, 3, 7, 5))


def test_place_puts_the_robot_frame_at_the_pose():
    fp = geo.place([(1, 0), (0, 1), (-1, 0)], 10, 20, math.pi / 2)
    assert [c for p in fp for c in p] == pytest.approx([10, 21, 9, 20, 10, 19])


@pytest.mark.parametrize("points,ok", [
    (geo.triangle(1), True), (geo.square(1), True), (geo.regular_polygon(7, 1), True),
    (geo.circle(1), True), (geo.star(5, 2, 1), True), (L_SHAPE, True),
])
def test_primitives_are_simple_polygons(points, ok):
    assert geo.is_simple(points) is ok


def test_primitive_sizes():
    assert geo.area(geo.square(2)) == pytest.approx(4)
    assert geo.area(geo.triangle(2)) == pytest.approx(math.sqrt(3))
    assert geo.area(geo.circle(1, segments=256)) == pytest.approx(math.pi, rel=1e-3)
    assert len(geo.star(5, 2, 1)) == 10 and not geo.is_convex(geo.star(5, 2, 1))
    assert geo.is_convex(geo.regular_polygon(6, 1))


def test_offset_grows_by_the_distance():
    grown = geo.offset(geo.square(2), 0.5)
    assert geo.bounds(grown) == pytest.approx((-1.5, -1.5, 1.5, 1.5))
    assert geo.area(geo.offset(geo.square(2), -0.5)) == pytest.approx(1)
    with pytest.raises(ValueError):
        geo.offset(geo.square(2), -2)


@pytest.mark.parametrize("points,problem", [
    ([(0, 0), (1, 0)], "at least 3 points"),
    ([(0, 0), (2, 2), (2, 0), (0, 2)], "intersects itself"),
    ([(0, 0), (1, 1), (2, 2)], "zero area"),
    ([(0, 0), (float("nan"), 0), (1, 1)], "finite"),
])
def test_polygon_problems_are_named(points, problem):
    assert problem in geo.polygon_problem(points)


def test_angles_wrap_the_short_way():
    assert geo.angle_diff(math.radians(170), math.radians(-170)) == pytest.approx(math.radians(20))
    assert geo.wrap_angle(math.pi) == pytest.approx(-math.pi)
