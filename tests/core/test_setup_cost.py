"""The MotionValidator's set-up: the ear-cutting decomposition of non-convex blocks answers as
the GEOS one did, the prepared tables are shared per geometry and never served for an edited
world, and a ring that passes within 1e-15 m of itself decomposes (issues 23 and 27)."""
from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
import shapely

from core.motion import checker as ck, pieces as pc
from core.motion.checker import MotionChecker
from core.motion.pieces import MAX_PIECE_VERTICES, convex_pieces
from core.motion.validator import MotionValidator
from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World

MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"


def star(rng: random.Random, n: int, cx: float, cy: float, r: float):
    angles = sorted(rng.uniform(0, 2 * math.pi) for _ in range(n))
    radii = [r * rng.uniform(0.3, 1.0) for _ in angles]
    return [(cx + q * math.cos(a), cy + q * math.sin(a)) for a, q in zip(angles, radii)]


def rectilinear(rng: np.random.Generator, cx: float, cy: float, cell: float):
    """A traced-map-like block: the outline of a random union of grid cells (axis-aligned edges,
    collinear runs, the coordinates of a map's origin and resolution)."""
    cells = rng.random((6, 6)) < 0.55
    cells[2:4, 2:4] = True
    u = shapely.union_all([shapely.box(cx + j * cell, cy + i * cell, cx + (j + 1) * cell, cy + (i + 1) * cell)
                           for i, j in zip(*np.nonzero(cells))])
    part = max(shapely.get_parts(u), key=lambda g: g.area)
    return [(float(x), float(y)) for x, y in list(part.exterior.coords)[:-1]]


def assert_covers_exactly(points, pieces):
    poly = geo.to_shapely(points)
    union = shapely.union_all([geo.to_shapely(p) for p in pieces])
    assert abs(union.area - poly.area) <= 1e-9 * max(1.0, poly.area)
    assert poly.symmetric_difference(union).area <= 1e-9 * max(1.0, poly.area)
    for p in pieces:
        assert 3 <= len(p) <= MAX_PIECE_VERTICES
        assert geo.is_convex(p)


def geos_pieces(points):
    return geo.convex_decomposition(geo.to_shapely(points), MAX_PIECE_VERTICES)


@pytest.mark.parametrize("seed", range(12))
def test_ear_cutting_covers_stars_and_traced_blocks_exactly(seed):
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    polys = [star(rng, rng.randint(5, 120), rng.uniform(-500, 500), rng.uniform(-500, 500), rng.uniform(0.1, 5)),
             rectilinear(nrng, -12.8 + 0.05 * int(nrng.integers(0, 400)), -12.8 + 0.05 * int(nrng.integers(0, 400)),
                         0.05)]
    for pts in polys:
        if geo.is_convex(pts):
            continue
        tri = pc.triangles(pts)
        assert tri is not None, "ear cutting was refused on a plain simple polygon"
        pc._PIECES_CACHE.clear()
        assert_covers_exactly(pts, convex_pieces(pts))
        assert_covers_exactly(pts, geos_pieces(pts))


def test_a_bad_triangulation_is_refused():
    """The proof is a real check: a bow tie (not simple) is refused, so the GEOS path decides."""
    assert pc.triangles([(0, 0), (1, 1), (1, 0), (0, 1)]) is None
    assert pc.triangles([(0, 0), (1, 0), (2, 0)]) is None


def test_a_wrong_ear_cutting_answer_is_caught_and_geos_decides(monkeypatch):
    """Each part of the proof fails on its own kind of wrong answer, and convex_pieces still
    covers the polygon exactly (through GEOS)."""
    import mapbox_earcut

    pts = star(random.Random(5), 40, 3.0, -2.0, 1.5)
    real = mapbox_earcut.triangulate_float64
    good = np.asarray(real(np.asarray(pts), np.array([len(pts)], dtype=np.uint32))).reshape(-1, 3)
    wrongs = {
        "a triangle missing": good[1:].reshape(-1),
        "a triangle twice": np.concatenate([good[1:], good[1:2]]).reshape(-1),
        "one flipped": np.concatenate([good[:1, ::-1], good[1:]]).reshape(-1),
        "a fan from a reflex vertex": np.array([[0, i, i + 1] for i in range(1, len(pts) - 1)]).reshape(-1),
    }
    for what, tris in wrongs.items():
        monkeypatch.setattr(mapbox_earcut, "triangulate_float64", lambda a, r, tris=tris: tris.astype(np.uint32))
        assert pc.triangles(pts) is None, what
        pc._PIECES_CACHE.clear()
        assert_covers_exactly(pts, convex_pieces(pts))
    monkeypatch.setattr(mapbox_earcut, "triangulate_float64", real)
    assert pc.triangles(pts) is not None


def random_world(seed: int) -> tuple[World, Robot]:
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    size = 20.0
    blocks = []
    for i in range(14):
        cx, cy = rng.uniform(2, size - 2), rng.uniform(2, size - 2)
        pts = star(rng, rng.randint(6, 40), cx, cy, rng.uniform(0.4, 1.8)) if i % 2 else rectilinear(nrng, cx, cy, 0.25)
        blocks.append(Block(name=f"b{i}", points=pts))
    wall = Wall(name="wall", points=star(rng, 24, size / 2, size / 2, size * 0.7) if seed % 2
                else [(0, 0), (size, 0), (size, size), (0, size)])
    return World(wall=wall, blocks=blocks), Robot(name="r", shape=[(-0.4, -0.25), (0.4, -0.25), (0.5, 0.0),
                                                                   (0.4, 0.25), (-0.4, 0.25), (-0.1, 0.0)])


def worlds():
    for seed in range(4):
        yield f"random{seed}", *random_world(seed)
    from core.world.maps.build import import_map

    for name in ("turtlebot3_world", "tb3_sandbox"):
        yaml = next((MAPS / name).glob("*.yaml"))
        w = import_map(yaml).world
        yield name, w, Robot(name="r", shape=[(-0.12, -0.09), (0.12, -0.09), (0.12, 0.09), (-0.12, 0.09)])


@pytest.mark.parametrize("name,world,robot", list(worlds()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_new_decomposition_answers_as_the_geos_one(name, world, robot, monkeypatch):
    """Every pose and motion the old validator (GEOS's decomposition) called free is free now and
    vice versa: 400 poses and 200 motions per world, seeded, on generated worlds and real maps."""
    ck.clear_prepared()
    pc._PIECES_CACHE.clear()
    new = MotionValidator(world, robot)
    with monkeypatch.context() as m:
        m.setattr(pc, "triangles", lambda pts: None)  # the decomposition as before: GEOS only
        m.setattr(pc, "triangles_many", lambda rings, tick=None: [None] * len(rings))
        pc._PIECES_CACHE.clear()
        old = MotionChecker(world, robot, cache=False)
    pc._PIECES_CACHE.clear()
    assert new._motion.n_obstacles > 0
    rng = np.random.default_rng(7)
    x0, y0, x1, y1 = world.bounds()
    lo, hi = np.array([x0, y0, -math.pi]), np.array([x1, y1, math.pi])
    Q = lo + rng.random((400, 3)) * (hi - lo)
    A = Q[:200]
    B = A + np.column_stack([rng.normal(0, 0.1 * (x1 - x0), 200), rng.normal(0, 0.1 * (y1 - y0), 200),
                             rng.normal(0, 1.0, 200)])
    free_new = [new.is_valid(q) for q in Q]
    assert free_new == [old.pose_free(q) for q in Q]
    assert 0 < sum(free_new) < len(Q)  # the poses test something: some free, some not
    assert [new.motion_free(a, b) for a, b in zip(A, B)] == [old.motion_free(a, b) for a, b in zip(A, B)]
    assert new.motions_free(A, B).tolist() == old.motions_free(A, B).tolist()  # the numpy path too


def test_the_prepared_tables_are_shared_for_one_geometry_and_never_stale():
    world, robot = random_world(3)
    ck.clear_prepared()
    first = MotionValidator(world, robot)
    again = MotionValidator(world, robot)
    assert again._motion._fast is first._motion._fast  # served from the cache
    twin = World(wall=Wall(points=list(world.wall.points)), blocks=[Block(name=b.name, points=list(b.points))
                                                                    for b in world.blocks])
    assert MotionValidator(twin, robot)._motion._fast is first._motion._fast  # same coordinates, another object
    again.is_valid((1.0, 1.0, 0.0))
    assert first.checks == 0  # the statistics are each checker's own

    # an edit in place: a pose inside a new block is free before and not after
    rng = np.random.default_rng(1)
    for _ in range(1000):
        q = (float(rng.uniform(2, 18)), float(rng.uniform(2, 18)), 0.0)
        if first.is_valid(q):
            break
    assert first.is_valid(q)
    x, y = q[0], q[1]
    world.blocks[0].points[:] = [(x - 0.05, y - 0.05), (x + 0.05, y - 0.05), (x + 0.05, y + 0.05), (x - 0.05, y + 0.05)]
    edited = MotionValidator(world, robot)
    assert edited._motion._fast is not first._motion._fast
    assert not edited.is_valid(q)
    assert not MotionChecker(world, robot, cache=False).pose_free(q)
    assert first.is_valid(q)  # the old checker keeps the geometry it was made for

    # a different robot footprint is a different geometry
    bigger = Robot(name="r", shape=[(2 * px, 2 * py) for px, py in robot.shape])
    assert MotionValidator(world, bigger)._motion._fast is not edited._motion._fast
    assert len(ck._PREPARED) <= ck.PREPARED_KEEP


def near_self_touching_rings(count: int):
    """Rings whose spike's tip lies 0-3 ulps (<= 7e-16 m) above a slanted edge, the first vertex
    far away: valid as given, but relative to the first vertex (rounded to ~1e-13 m) the tip can
    cross the edge, and GEOS then raised "Unable to find a convex corner" (issue 27)."""
    rng = np.random.default_rng(2027)
    out = []
    while len(out) < count:
        left, y0 = float(rng.uniform(1.0, 3000.0)), float(rng.uniform(-3000, 3000))
        s, vx = float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.2, 0.8))
        g = float(np.spacing(1.0) * rng.integers(0, 4))

        def ly(x):
            return y0 + s * (x + left)

        top = max(ly(-left), ly(1.0)) + 1.0
        pts = [(-left, y0), (1.0, ly(1.0)), (1.0, top), (vx + 0.05, top), (vx, ly(vx) + g), (vx - 0.05, top),
               (-left, top)]
        if len(set(pts)) == len(pts) and geo.to_shapely(pts).is_valid:
            out.append(pts)
    return out


def test_a_ring_within_1e_15_m_of_itself_decomposes():
    rings = near_self_touching_rings(200)
    broken = 0
    for pts in rings:
        x0, y0 = pts[0]
        rel = [(x - x0, y - y0) for x, y in pts]
        if not geo.to_shapely(rel).is_valid:
            broken += 1
        pc._PIECES_CACHE.clear()
        pieces = convex_pieces(pts)  # raised "Unable to find a convex corner" before
        assert_covers_exactly(pts, pieces)
    assert broken > 0, "the generated rings no longer reproduce the rounding"


def test_the_setup_deadline_still_bounds_an_uncached_preparation(fake_clock):
    world, robot = random_world(0)
    ck.clear_prepared()
    with pytest.raises(ck.SetupTimeout):
        MotionChecker(world, robot, deadline=fake_clock() - 1.0)
    assert not ck._PREPARED  # nothing half-made is kept
