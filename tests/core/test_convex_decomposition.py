"""``geometry.convex_decomposition``: constrained Delaunay triangles merged a la Hertel-Mehlhorn.

On seeded random simple polygons (star-shaped with random radii, so nobody here picked them),
polygons with holes, and a 2 000-vertex star: the pieces are convex, counter-clockwise, do not
overlap and cover the polygon exactly; and there are at most 2r + 1 of them (r reflex vertices),
the Hertel-Mehlhorn bound.
"""
from __future__ import annotations

import math
import random

import pytest
import shapely

from core.world import geometry as geo


def random_star(rng: random.Random, n: int) -> list[tuple[float, float]]:
    radii = [rng.uniform(0.2, 3.0) for _ in range(n)]
    return [(r * math.cos(2 * math.pi * i / n), r * math.sin(2 * math.pi * i / n)) for i, r in enumerate(radii)]


def reflex_count(points) -> int:
    pts = points if geo.signed_area(points) > 0 else points[::-1]
    n = len(pts)
    out = 0
    for i in range(n):
        (x0, y0), (x1, y1), (x2, y2) = pts[i - 1], pts[i], pts[(i + 1) % n]
        out += (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) < 0
    return out


def assert_exact_cover(poly, pieces):
    assert pieces
    for p in pieces:
        assert len(p) >= 3 and geo.is_convex(p), p
        assert geo.signed_area(p) > 0, "pieces are counter-clockwise"
    total = sum(geo.area(p) for p in pieces)
    assert math.isclose(total, poly.area, rel_tol=1e-9), "the pieces overlap or miss some area"
    union = shapely.union_all([geo.to_shapely(p) for p in pieces])
    assert union.symmetric_difference(poly).area <= 1e-9 * poly.area


@pytest.mark.parametrize("seed", range(40))
def test_random_simple_polygons_are_covered_by_at_most_2r_plus_1_convex_pieces(seed):
    rng = random.Random(seed)
    pts = random_star(rng, rng.randint(4, 80))
    poly = geo.to_shapely(pts)
    assert poly.is_valid
    pieces = geo.convex_decomposition(poly)
    assert_exact_cover(poly, pieces)
    assert len(pieces) <= 2 * reflex_count(pts) + 1


def test_a_convex_polygon_is_one_piece():
    pieces = geo.convex_decomposition(geo.regular_polygon(50, 2.0))
    assert len(pieces) == 1 and len(pieces[0]) == 50


@pytest.mark.parametrize("seed", range(5))
def test_polygons_with_holes(seed):
    rng = random.Random(100 + seed)
    hole = geo.to_shapely([(x + 5, y + 5) for x, y in random_star(rng, 30)])
    poly = shapely.box(0, 0, 10, 10).difference(hole)
    assert poly.geom_type == "Polygon" and len(poly.interiors) == 1
    assert_exact_cover(poly, geo.convex_decomposition(poly))


def test_a_2000_vertex_star_is_covered_exactly():
    star = geo.star(1000, 10.0, 9.0)  # 1000 tips around a convex core
    poly = geo.to_shapely(star)
    pieces = geo.convex_decomposition(poly)
    assert_exact_cover(poly, pieces)
    assert len(pieces) <= 2 * 1000 + 1


@pytest.mark.parametrize("n, m", [(50, 16), (17, 16), (16, 16), (2000, 3), (7, 4)])
def test_split_convex_covers_the_polygon_with_small_pieces(n, m):
    pts = geo.regular_polygon(n, 3.0, (1.0, 2.0))
    pieces = geo.split_convex(pts, m)
    assert all(3 <= len(p) <= m for p in pieces)
    assert_exact_cover(geo.to_shapely(pts), pieces)


def test_a_2000_vertex_block_prepares_with_bounded_memory_and_the_same_answers():
    """One big convex piece would be padded into every obstacle piece (gigabytes for this star);
    with the pieces capped, preparing takes a few MiB and the answers match shapely's."""
    import tracemalloc

    import numpy as np

    from core.motion.checker import ShapelyPoseReference
    from core.motion.collision import MAX_PIECE_VERTICES, MotionChecker, convex_pieces
    from core.world.model import Block, Pose, Robot, Wall, World

    star = geo.star(1000, 5.0, 4.0, (10, 10))
    assert all(len(p) <= MAX_PIECE_VERTICES for p in convex_pieces(star))
    world = World(wall=Wall(points=geo.square(40, (10, 10))), blocks=[Block(name="b", points=star)])
    robot = Robot(shape=geo.rectangle(0.4, 0.3), start=Pose(-5, -5, 0), goal=Pose(25, 25, 0))
    tracemalloc.start()
    try:
        mc = MotionChecker(world, robot)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 256 * 2**20, f"{peak / 2**20:.0f} MiB"
    rng = random.Random(7)
    poses = np.array([(rng.uniform(4, 16), rng.uniform(4, 16), rng.uniform(-math.pi, math.pi)) for _ in range(300)])
    reference = ShapelyPoseReference(world, robot)  # shapely's answers (ConfigurationChecker is the exact rule now)
    expected = [not reference.colliding_blocks(Pose(*p)) for p in poses]
    assert list(mc.poses_free(poses)) == expected
    assert True in expected and False in expected
