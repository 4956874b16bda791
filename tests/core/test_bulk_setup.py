"""The checker's set-up in bulk (issue 27 item 1, issue 23 item 1): the non-convex blocks of a world
are ear cut and merged all at once (``pieces.nonconvex_pieces_many``, ``geometry.merge_triangles_flat``)
and the tables made with no per-piece Python (``checker._flatten`` / ``_pad_flat`` / ``_convex_rings``
/ ``_self_projections``, the fast path's rows on first use).

Pinned here: on generated non-convex polygons (seeded families, thousands of vertices in all) every
piece is convex, of at most ``MAX_PIECE_VERTICES`` vertices, the pieces tile the polygon (union equal
within 1e-9, areas summing to its area); the bulk merge gives the very pieces of the one-polygon
Hertel-Mehlhorn merge as it was written before (kept below as the reference); and a checker built
the new way answers every seeded pose and motion as one built from the reference decomposition and
the padded tables, on generated worlds, a generated SLAM map and the real maps."""
from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
import shapely

from core.motion import checker as ck, pieces as pc
from core.motion.checker import MotionChecker
from core.motion.pieces import MAX_PIECE_VERTICES
from core.world import geometry as geo
from core.world.model import Block, Robot, Wall, World

MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"


# --------------------------------------------------------------------------- generated polygons

def star(rng: random.Random, n: int, cx: float, cy: float, r: float):
    angles = sorted(rng.uniform(0, 2 * math.pi) for _ in range(n))
    radii = [r * rng.uniform(0.3, 1.0) for _ in angles]
    return [(cx + q * math.cos(a), cy + q * math.sin(a)) for a, q in zip(angles, radii)]


def traced(rng: np.random.Generator, cx: float, cy: float, cell: float, size: int = 8):
    """A traced-map-like block: the outline of a random union of grid cells (collinear runs,
    axis-aligned edges, coordinates on a map's grid)."""
    cells = rng.random((size, size)) < 0.55
    cells[size // 2 - 1:size // 2 + 1, size // 2 - 1:size // 2 + 1] = True
    u = shapely.union_all([shapely.box(cx + j * cell, cy + i * cell, cx + (j + 1) * cell, cy + (i + 1) * cell)
                           for i, j in zip(*np.nonzero(cells))])
    part = max(shapely.get_parts(u), key=lambda g: g.area)
    return [(float(x), float(y)) for x, y in list(part.exterior.coords)[:-1]]


def blob(rng: np.random.Generator, cx: float, cy: float, r: float):
    """A smooth non-convex outline: a union of random discs, simplified (many vertices, slanted)."""
    discs = [shapely.Point(cx + rng.normal(0, r), cy + rng.normal(0, r)).buffer(r * rng.uniform(0.4, 1.0), 12)
             for _ in range(int(rng.integers(3, 8)))]
    part = max(shapely.get_parts(shapely.union_all(discs)), key=lambda g: g.area)
    return [(float(x), float(y)) for x, y in list(part.exterior.coords)[:-1]]


def comb(rng: np.random.Generator, cx: float, cy: float):
    """A comb: many long teeth (a merge with long chains of diagonals at one vertex)."""
    teeth = int(rng.integers(5, 40))
    w, h = float(rng.uniform(0.05, 0.3)), float(rng.uniform(0.5, 3.0))
    pts = []
    for k in range(teeth):
        x = cx + 2 * k * w
        pts += [(x, cy - h), (x + w, cy - h)]
        if k < teeth - 1:
            pts += [(x + w, cy), (x + 2 * w, cy)]
    pts += [(cx + (2 * teeth - 1) * w, cy + 0.2), (cx, cy + 0.2)]
    return pts[::-1] if rng.random() < 0.5 else pts


def polygons(seed: int):
    """A seeded family of non-convex simple polygons, far from and near the origin."""
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    out = []
    for k in range(24):
        cx, cy = nrng.uniform(-3000, 3000, 2) if k % 3 == 0 else nrng.uniform(-20, 20, 2)
        kind = k % 4
        if kind == 0:
            pts = star(rng, rng.randint(5, 200), cx, cy, rng.uniform(0.05, 8))
        elif kind == 1:
            pts = traced(nrng, float(np.round(cx / 0.05) * 0.05), float(np.round(cy / 0.05) * 0.05), 0.05,
                         int(nrng.integers(4, 14)))
        elif kind == 2:
            pts = blob(nrng, cx, cy, float(nrng.uniform(0.2, 3)))
        else:
            pts = comb(nrng, cx, cy)
        if geo.to_shapely(pts).is_valid and not geo.is_convex(pts):
            out.append(pts)
    return out


def pieces_of(flat, counts):
    first = np.cumsum(counts) - counts
    return [[tuple(v) for v in flat[f:f + k].tolist()] for f, k in zip(first.tolist(), counts.tolist())]


def assert_tiles(points, pieces):
    poly = geo.to_shapely(points)
    scale = max(1.0, poly.area)
    for p in pieces:
        assert 3 <= len(p) <= MAX_PIECE_VERTICES
        assert geo.is_convex(p)
        assert geo.signed_area(p) > 0  # counter-clockwise
    union = shapely.union_all([geo.to_shapely(p) for p in pieces])
    assert poly.symmetric_difference(union).area <= 1e-9 * scale
    assert abs(sum(geo.area(p) for p in pieces) - poly.area) <= 1e-9 * scale  # no overlaps


@pytest.mark.parametrize("seed", range(10))
def test_bulk_decomposition_tiles_every_generated_polygon(seed):
    rings = polygons(seed)
    assert len(rings) >= 20
    pc._PIECES_CACHE.clear()
    made = pc.nonconvex_pieces_many(rings)
    for pts, (flat, counts) in zip(rings, made):
        assert_tiles(pts, pieces_of(flat, counts))


# --------------------------------------------------------------------------- the merge as it was

def reference_merge(xy, tris, max_vertices):
    """Hertel and Mehlhorn's merge of one polygon's triangulation as written before the bulk port
    (plain Python over every half-edge): the reference the bulk merge must equal."""
    inv = tris
    n_he = 3 * len(inv)
    origin = [v for t in inv for v in t]
    nxt = [(h - h % 3) + (h % 3 + 1) % 3 for h in range(n_he)]
    prv = [(h - h % 3) + (h % 3 + 2) % 3 for h in range(n_he)]
    dest = [origin[g] for g in nxt]
    alive = [True] * n_he
    twin = {(origin[h], dest[h]): h for h in range(n_he)}

    def convex_at(a_in, v, b_out):
        (x0, y0), (x1, y1), (x2, y2) = xy[a_in], xy[v], xy[b_out]
        return (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) >= 0.0

    for h in range(n_he):
        if not alive[h]:
            continue
        t = twin.get((dest[h], origin[h]))
        if t is None or not alive[t] or t < h:
            continue
        a, b = origin[h], origin[t]
        if not (convex_at(origin[prv[h]], a, origin[nxt[nxt[t]]])
                and convex_at(origin[prv[t]], b, origin[nxt[nxt[h]]])):
            continue
        ph, nh, pt, nt = prv[h], nxt[h], prv[t], nxt[t]
        nxt[ph], prv[nt] = nt, ph
        nxt[pt], prv[nh] = nh, pt
        alive[h] = alive[t] = False
    pieces = []
    seen = [False] * n_he
    for h in range(n_he):
        if not alive[h] or seen[h]:
            continue
        ring = []
        g = h
        while not seen[g]:
            seen[g] = True
            ring.append(g)
            g = nxt[g]
        pts = [(float(xy[origin[g]][0]), float(xy[origin[g]][1])) for g in ring]
        if len(pts) > 3:
            n = len(pts)
            out = [pts[i] for i in range(n)
                   if (pts[i][0] - pts[i - 1][0]) * (pts[(i + 1) % n][1] - pts[i][1])
                   - (pts[i][1] - pts[i - 1][1]) * (pts[(i + 1) % n][0] - pts[i][0]) != 0.0]
            pts = out if len(out) >= 3 else pts
        pieces.append(pts)
    return [q for p in pieces for q in geo.split_convex(p, max_vertices)]


def reference_pieces(pts):
    tri = pc.triangles(pts)
    if tri is None:
        return geo.convex_decomposition(geo.to_shapely(pts), MAX_PIECE_VERTICES)
    return reference_merge(tri[0], tri[1], MAX_PIECE_VERTICES)


@pytest.mark.parametrize("seed", range(10))
def test_bulk_merge_gives_the_pieces_of_the_one_polygon_merge(seed):
    """All polygons merged in one call give, polygon by polygon, the very pieces (same vertices in
    the same order) the reference merge gives each polygon on its own."""
    rings = polygons(seed)
    pc._PIECES_CACHE.clear()
    made = pc.nonconvex_pieces_many(rings)
    for pts, (flat, counts) in zip(rings, made):
        assert pieces_of(flat, counts) == reference_pieces(pts)


def test_a_batch_with_refused_ear_cuttings_decomposes_each_polygon_as_alone(monkeypatch):
    """Polygons whose ear cutting is wrong (here: made wrong on purpose for every third) go
    through GEOS; the others are not disturbed by them in the bulk proof and merge."""
    import mapbox_earcut

    rings = polygons(3)
    real = mapbox_earcut.triangulate_float64
    calls = {"n": 0}

    def sometimes_wrong(a, r):
        calls["n"] += 1
        t = np.asarray(real(a, r)).reshape(-1, 3)
        return (t[1:] if calls["n"] % 3 == 0 else t).reshape(-1).astype(np.uint32)  # a triangle missing

    monkeypatch.setattr(mapbox_earcut, "triangulate_float64", sometimes_wrong)
    got = pc.triangles_many(rings)
    assert sum(t is None for t in got) == len(rings) // 3
    pc._PIECES_CACHE.clear()
    made = pc.nonconvex_pieces_many(rings)
    for pts, t, (flat, counts) in zip(rings, got, made):
        pieces = pieces_of(flat, counts)
        assert_tiles(pts, pieces)
        if t is not None:
            assert pieces == reference_merge(t[0].tolist(), t[1].tolist(), MAX_PIECE_VERTICES)


def test_copies_of_one_shape_in_one_call_are_decomposed_once(monkeypatch):
    rings = polygons(6)[:3]
    copies = [[(x + dx, y) for x, y in r] for r in rings for dx in (0.0, 0.0, 0.0)]  # exact copies
    made = []
    real = pc._decompose_many
    monkeypatch.setattr(pc, "_decompose_many", lambda arrs, tick=None: made.append(len(arrs)) or real(arrs, tick))
    pc._PIECES_CACHE.clear()
    out = pc.nonconvex_pieces_many(copies)
    assert made == [3]
    for pts, (flat, counts) in zip(copies, out):
        assert_tiles(pts, pieces_of(flat, counts))


def test_the_cache_serves_a_shape_again_and_a_moved_copy_tiles_its_polygon():
    rings = polygons(5)[:6]
    pc._PIECES_CACHE.clear()
    first = pc.nonconvex_pieces_many(rings)
    moved = [[(x + 0.5, y - 0.25) for x, y in r] for r in rings]
    again = pc.nonconvex_pieces_many(rings + moved)
    assert len(pc._PIECES_CACHE) <= 12
    for (f0, c0), (f1, c1) in zip(first, again[:6]):  # from the cache: moved back to the rounding
        assert np.array_equal(c0, c1) and np.abs(f1 - f0).max() < 1e-9
    for pts, (f2, c2) in zip(moved, again[6:]):
        assert_tiles(pts, pieces_of(f2, c2))


# --------------------------------------------------------------------------- the bulk tables

@pytest.mark.parametrize("seed", range(5))
def test_bulk_convexity_is_is_convex(seed):
    """``_convex_rings`` answers ``geometry.is_convex`` on rings of every kind: convex, not,
    with collinear vertices, turns within ``EPS`` of zero, repeated vertices, slivers."""
    rng = np.random.default_rng(seed)
    rings = []
    for k in range(300):
        n = int(rng.integers(2, 20))
        kind = k % 5
        if kind == 0:  # convex: a regular polygon, maybe clockwise
            pts = geo.regular_polygon(max(3, n), float(rng.uniform(1e-4, 10)), tuple(rng.uniform(-100, 100, 2)))
            pts = pts[::-1] if rng.random() < 0.5 else pts
        elif kind == 1:  # random points
            pts = [tuple(p) for p in rng.uniform(-5, 5, (n, 2)).tolist()]
        elif kind == 2:  # a rectangle with collinear points on its edges
            pts = [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.5)]
        elif kind == 3:  # a dent within EPS (counts as no turn) or just beyond it
            d = float(rng.choice([1e-12, 5e-10, 2e-9, 1e-6]))
            pts = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.5, 1.0 - d), (0.0, 1.0)]
        else:  # repeated vertices
            pts = geo.regular_polygon(max(3, n), 1.0)
            pts = pts[:2] + pts[1:]
        rings.append(pts)
    flat, counts = ck._flatten(rings)
    assert ck._convex_rings(flat, counts).tolist() == [geo.is_convex(p) for p in rings]


def padded_reference(mc):
    """The tables as they were made: every piece padded, the projections by einsum."""
    proj = np.einsum("bmj,bkj->bmk", mc.obs_axes, mc.obs)
    return proj.min(-1), proj.max(-1)


def random_world(seed: int) -> tuple[World, Robot]:
    rng = random.Random(seed)
    nrng = np.random.default_rng(seed)
    size = 20.0
    blocks = []
    for i in range(30):
        cx, cy = rng.uniform(2, size - 2), rng.uniform(2, size - 2)
        kind = i % 4
        if kind == 0:
            pts = star(rng, rng.randint(6, 60), cx, cy, rng.uniform(0.3, 1.5))
        elif kind == 1:
            pts = traced(nrng, cx, cy, 0.2)
        elif kind == 2:
            pts = geo.regular_polygon(rng.randint(3, 40), rng.uniform(0.1, 0.8), (cx, cy), rng.uniform(0, 1))
        else:
            pts = geo.rectangle(rng.uniform(0.1, 2), rng.uniform(0.1, 2), (cx, cy))
        blocks.append(Block(name=f"b{i}", points=pts))
    wall = Wall(name="wall", points=star(rng, 30, size / 2, size / 2, size * 0.7) if seed % 2
                else [(0, 0), (size, 0), (size, size), (0, size)])
    robot = Robot(name="r", shape=[(-0.4, -0.25), (0.4, -0.25), (0.5, 0.0), (0.4, 0.25), (-0.4, 0.25), (-0.1, 0.0)])
    return World(wall=wall, blocks=blocks), robot


def slam_world():
    """A generated SLAM-like map (the benchmark's generator, 256 x 256 cells) as ``mrs import`` makes it."""
    import sys
    import tempfile

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from bench_maps import slam_grid, write_map
    from core.world.maps.build import import_map

    with tempfile.TemporaryDirectory() as tmp:
        w = import_map(write_map(Path(tmp), "slam", slam_grid(256, seed=4))).world
    return w, Robot(name="r", shape=[(-0.2, -0.15), (0.2, -0.15), (0.2, 0.15), (-0.2, 0.15)])


def worlds():
    for seed in range(4):
        yield f"random{seed}", *random_world(seed)
    yield "slam256", *slam_world()
    from core.world.maps.build import import_map

    for name in ("turtlebot3_world", "tb3_sandbox"):
        w = import_map(next((MAPS / name).glob("*.yaml"))).world
        yield name, w, Robot(name="r", shape=[(-0.12, -0.09), (0.12, -0.09), (0.12, 0.09), (-0.12, 0.09)])


class _ReferenceRows(dict):
    """The fast path's rows as they were made: the padded vertices and every padded axis."""

    def __init__(self, mc):
        super().__init__()
        aligned = (np.abs(mc.obs_axes[..., 0] * mc.obs_axes[..., 1]) < 1e-15).all(-1).tolist()
        axes = np.concatenate([mc.obs_axes, mc.obs_self_min[..., None], mc.obs_self_max[..., None]], -1).tolist()
        verts, box, strict = mc.obs.tolist(), mc.obs_box.tolist(), mc.obs_strict.tolist()
        for b in range(mc.n_obstacles):
            self[b] = (*box[b], verts[b], [] if aligned[b] else axes[b], strict[b])


@pytest.mark.parametrize("name,world,robot", list(worlds()), ids=lambda v: v if isinstance(v, str) else "")
def test_the_bulk_set_up_answers_as_the_reference(name, world, robot, monkeypatch):
    """A checker made the new way and one made from the reference decomposition (one polygon at
    a time, the Python merge) with the reference fast-path rows (padded) agree on 600 seeded poses
    and 300 motions, on both paths; and its tables are the reference's."""
    ck.clear_prepared()
    pc._PIECES_CACHE.clear()
    new = MotionChecker(world, robot, cache=False)
    with monkeypatch.context() as m:
        m.setattr(pc, "nonconvex_pieces_many",
                  lambda rings, tick=None: [ck._flatten(reference_pieces([tuple(p) for p in np.asarray(r).tolist()]))
                                            for r in rings])
        m.setattr(ck, "nonconvex_pieces_many", pc.nonconvex_pieces_many)
        old = MotionChecker(world, robot, cache=False)
    old._fast.obstacles = (_ReferenceRows(old) if old._fast.tree is not None
                           else [_ReferenceRows(old)[b] for b in range(old.n_obstacles)])
    assert new.n_obstacles == old.n_obstacles > 0
    key = lambda mc: sorted((mc.obs_owner[b], mc.obs[b].tobytes()) for b in range(mc.n_obstacles))  # noqa: E731
    assert key(new) == key(old)
    assert np.array_equal(ck._unit_normals(np.roll(new.obs, -1, axis=1) - new.obs), new.obs_axes)
    lo, hi = padded_reference(new)
    assert np.array_equal(lo, new.obs_self_min) and np.array_equal(hi, new.obs_self_max)
    rng = np.random.default_rng(11)
    x0, y0, x1, y1 = (float(v) for v in shapely.bounds(geo.to_shapely(world.wall.points)))
    lo3, hi3 = np.array([x0, y0, -math.pi]), np.array([x1, y1, math.pi])
    Q = lo3 + rng.random((600, 3)) * (hi3 - lo3)
    A = Q[:300]
    B = A + np.column_stack([rng.normal(0, 0.05 * (x1 - x0), 300), rng.normal(0, 0.05 * (y1 - y0), 300),
                             rng.normal(0, 1.0, 300)])
    free = [new.pose_free(q) for q in Q]
    assert free == [old.pose_free(q) for q in Q]
    assert 0 < sum(free) < len(free)
    assert [new.pose_contacts(q) for q in Q[:100]] == [old.pose_contacts(q) for q in Q[:100]]
    moves = [new.motion_free(a, b) for a, b in zip(A, B)]
    assert moves == [old.motion_free(a, b) for a, b in zip(A, B)]
    assert 0 < sum(moves) < len(moves)
    assert new.motions_free(A, B).tolist() == old.motions_free(A, B).tolist()  # the numpy path
