"""An occupancy grid traced into simplified polygons with holes.

Tracing is contourpy's marching squares on the 0/1 grid of blocked cells, sampled at the cells'
centres, ``filled`` above ``level`` (default 0.95): one pass over the whole grid in compiled code
returns every outline with its holes.  Between a blocked centre (1) and a free one (0) the outline
crosses at ``1 - level`` of a cell from the blocked centre, so it runs close to the blocked
cells' centres, the best estimate of where the scanned surface is (0.5 would trace the cells'
boundaries).  A level above 0.5 joins blocked cells side by side; a lone cell is a small
diamond, a wall one cell thick a band a tenth of a cell wide.  The outlines are then simplified
by shapely (Douglas-Peucker, topology preserved) within ``simplify`` cells (default a quarter),
the error measured, not assumed.  Specks (groups of fewer blocked cells than a given count) are
dropped and holes of fewer free cells filled, or both kept, as the caller chooses.

The error budget of a round trip (``core.world.maps.export`` marks a cell occupied when an
obstacle comes within half a cell of its centre): a blocked centre lies within 0.5 cell of an
obstacle, the outline within ``1 - level`` of a blocked centre and the simplification moves it by
at most ``simplify``: 0.5 + 0.05 + 0.25 = 0.8 cell along an edge; the corner cut where two
obstacles meet at a concave corner stays under ``1.5 - level / 2`` (1.03 in the limit, 0.96
measured); the other way, an obstacle's point lies within about 0.71 cell (a cell's half
diagonal, at a sharp tip) plus the simplification of the outline.  Tested both ways at one cell
on seeded worlds (``tests/core/test_maps_export.py``; docs/maps.md).

``bench/bench_maps.py`` compares this with the other well-kept way, a shapely union of one box
per blocked cell (far slower on SLAM maps), and with the previous, per-polygon version of this
module (docs/maps.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


#: the default contour level: close to the blocked cells' centres (module docstring: the error budget)
LEVEL = 0.95
#: the default simplification tolerance (cells)
SIMPLIFY = 0.25


@dataclass
class Trace:
    """What :func:`trace` found: polygons (shapely, in metres, map frame before the origin)."""

    polygons: list = field(default_factory=list)
    #: the largest distance between a traced outline and its simplified form (metres)
    simplification_error: float = 0.0
    #: area of the blocked cells, of the traced outlines and of what was kept (m^2)
    cell_area: float = 0.0
    traced_area: float = 0.0
    kept_area: float = 0.0
    specks_dropped: int = 0
    holes_filled: int = 0


def trace(blocked: np.ndarray, resolution: float, *, simplify: float = SIMPLIFY, speck_area: float = 1.0,
          keep_specks: bool = False, level: float = LEVEL, cancelled=None) -> Trace:
    """Polygons covering the ``True`` cells of ``blocked`` (rows bottom to top: row 0 at y = 0).

    ``simplify`` is the tolerance in cells (0: none); a group of blocked cells (side by side)
    of fewer than ``speck_area`` cells is a speck, dropped, and a hole (free cells, side by side
    or corner to corner, walled in) of fewer cells is filled, unless ``keep_specks``; ``level``
    is the contour's level between a blocked cell's centre (1) and a free one's (0), above 0.5
    (module docstring).  ``cancelled`` (a callable) is asked between steps; it returning True
    raises :class:`Cancelled`.

    Every step is vectorised: specks and holes are found on the grid (scipy's labelling), contourpy
    traces the whole grid once into one array of rings, shapely builds all the polygons in one
    call (``from_ragged_array``) and simplifies them in one call, and the error is measured on
    all rings at once (:func:`_errors`)."""
    import contourpy
    import shapely

    if not (0.5 < level < 1.0):
        raise ValueError("level must be between 0.5 and 1")
    blocked = np.asarray(blocked, dtype=bool)
    h, w = blocked.shape
    cell2 = resolution * resolution
    out = Trace(cell_area=float(np.count_nonzero(blocked)) * cell2)
    if not blocked.any():
        return out
    # a blocked frame of one cell around the grid: what touches the map's edge joins the frame,
    # whose outline is then simplified freely and cut back to the map's extent exactly (the wall)
    z = np.ones((h + 2, w + 2), dtype=np.float64)
    z[1:-1, 1:-1] = blocked
    if speck_area > 0:
        out.specks_dropped, out.holes_filled = _clean(z, speck_area, keep_specks)
    _check(cancelled)
    xs = (np.arange(w + 2) - 0.5) * resolution  # cell centres, the padding at -0.5 and w + 0.5
    ys = (np.arange(h + 2) - 0.5) * resolution
    gen = contourpy.contour_generator(xs, ys, z, name="serial", fill_type=contourpy.FillType.ChunkCombinedOffsetOffset,
                                      chunk_size=0)
    pts_l, offs_l, outer_l = gen.filled(level, 2.0)
    del z, gen
    _check(cancelled)
    if not pts_l or pts_l[0] is None or len(pts_l[0]) == 0:
        return out
    pts, offs, outer = pts_l[0], offs_l[0].astype(np.int64), outer_l[0].astype(np.int64)
    n_rings, n_polys = len(offs) - 1, len(outer) - 1
    ring_poly = np.repeat(np.arange(n_polys), np.diff(outer))
    is_outer = np.zeros(n_rings, dtype=bool)
    is_outer[outer[:-1]] = True
    ring_area = np.abs(_ring_areas(pts, offs))
    # the frame's outline is the one reaching into the padding (x < 0); it is the only outline
    # that can leave the map's extent, so only its area inside the extent needs shapely
    ring_minx = np.minimum.reduceat(pts[:, 0], offs[:-1])
    frame = np.zeros(n_polys, dtype=bool)
    frame[ring_poly[is_outer & (ring_minx < 0.0)]] = True
    net = np.zeros(n_polys)
    np.add.at(net, ring_poly, np.where(is_outer, ring_area, -ring_area))
    extent = shapely.box(0.0, 0.0, w * resolution, h * resolution)
    if frame.any():
        fp = np.flatnonzero(frame)
        net[fp] = shapely.area(shapely.intersection(_polygons(pts, offs, outer, fp), extent))
    out.traced_area = float(net.sum())
    keep_poly = ~frame | (net > 1e-12 * cell2)  # the frame alone: nothing touches the map's edge
    keep_ring = keep_poly[ring_poly]
    _check(cancelled)
    if not keep_poly.any():
        return out
    # the kept rings as one ragged array again
    idx = _ranges(offs[:-1][keep_ring], np.diff(offs)[keep_ring])
    coords = pts[idx]
    new_offs = np.concatenate([[0], np.cumsum(np.diff(offs)[keep_ring])])
    kept_ring_poly = ring_poly[keep_ring]
    new_outer = np.concatenate([[0], np.cumsum(np.bincount(kept_ring_poly, minlength=n_polys)[keep_poly])])
    polys = shapely.from_ragged_array(shapely.GeometryType.POLYGON, coords, (new_offs, new_outer))
    is_frame = frame[keep_poly]
    del pts, idx
    _check(cancelled)
    if simplify > 0:
        limit = simplify * resolution
        tol = np.full(len(polys), limit)
        simple = shapely.simplify(polys, tol, preserve_topology=True)
        errs = _errors(polys, simple, coords, new_offs, new_outer)
        for _ in range(12):
            over = errs > limit * (1 + 1e-9)
            if not over.any():
                break
            tol[over] *= 0.5
            simple[over] = shapely.simplify(polys[over], tol[over], preserve_topology=True)
            errs[over] = [_polygon_error(p, q) for p, q in zip(polys[over], simple[over])]
        over = errs > limit * (1 + 1e-9)
        simple[over], errs[over] = polys[over], 0.0  # never simplified beyond the limit
        out.simplification_error = float(np.max(errs)) if len(errs) else 0.0
        polys = simple
    _check(cancelled)
    if is_frame.any():  # cut back to the map's edge
        polys[is_frame] = shapely.intersection(polys[is_frame], extent)
    polys = polys[~shapely.is_empty(polys)]
    bad = ~shapely.is_valid(polys)
    if bad.any():
        polys[bad] = shapely.make_valid(polys[bad])
    parts = shapely.get_parts(polys)
    types = shapely.get_type_id(parts)
    parts = parts[types == shapely.GeometryType.POLYGON]
    parts = parts[shapely.area(parts) > 0]
    out.polygons = parts.tolist()
    out.kept_area = float(shapely.area(parts).sum())
    return out


def _clean(z: np.ndarray, speck_area: float, keep_specks: bool) -> tuple[int, int]:
    """Drop the specks and fill the small holes of the framed 0/1 grid ``z`` in place; their counts.

    A level above 0.5 joins blocked cells side by side (four-connected) and free cells also corner
    to corner (eight-connected), so the groups are counted so; a group touching the frame is
    never a speck, a free group on the grid's edge never a hole.  Groups of one or two cells (the
    default speck area, 3) are found by counting neighbours in numpy (:func:`_lone_and_pairs`);
    larger speck areas label the groups with scipy (``ndimage.label``), whose import alone costs
    more than a small map's whole import."""
    if keep_specks:
        return 0, 0
    edge = np.zeros(z.shape, dtype=bool)
    edge[1, :] = edge[-2, :] = edge[:, 1] = edge[:, -2] = True
    if speck_area <= 3:
        cells, dropped = _lone_and_pairs(z > 0.5, eight=False, sizes=int(math.ceil(speck_area)) - 1)
        z[cells] = 0.0
        cells, filled = _lone_and_pairs(z < 0.5, eight=True, sizes=int(math.ceil(speck_area)) - 1, edge=edge)
        z[cells] = 1.0
        return dropped, filled
    from scipy import ndimage

    labels, n = ndimage.label(z > 0.5)  # four-connected; the frame's group holds the corner
    size = np.bincount(labels.ravel(), minlength=n + 1)
    small = size < speck_area
    small[0] = small[labels[0, 0]] = False
    dropped = int(small.sum())
    if dropped:
        z[small[labels]] = 0.0
    del labels
    labels, n = ndimage.label(z < 0.5, structure=np.ones((3, 3), dtype=bool))
    size = np.bincount(labels.ravel(), minlength=n + 1)
    small = size < speck_area
    small[0] = False
    small[np.unique(labels[edge])] = False  # free groups on the grid's edge are not holes
    filled = int(small.sum())
    if filled:
        z[small[labels]] = 1.0
    return dropped, filled


def _lone_and_pairs(m: np.ndarray, *, eight: bool, sizes: int, edge: np.ndarray | None = None):
    """The cells of ``m``'s groups of one cell (``sizes`` >= 1) and of two (``sizes`` >= 2), and
    how many groups; a group with a cell on ``edge`` does not count.  A lone cell has no
    neighbour in ``m``; a pair is two neighbours that have no other."""
    out = np.zeros(m.shape, dtype=bool)
    if sizes < 1:
        return out, 0
    offsets = [(-1, 0), (1, 0), (0, -1), (0, 1)] + ([(-1, -1), (-1, 1), (1, -1), (1, 1)] if eight else [])
    h, w = m.shape
    pad = np.zeros((h + 2, w + 2), dtype=bool)
    pad[1:-1, 1:-1] = m

    def shifted(a, dy, dx):  # a[y + dy, x + dx] (a padded by one)
        return a[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]

    n = np.zeros(m.shape, dtype=np.uint8)
    for dy, dx in offsets:
        n += shifted(pad, dy, dx)
    free_edge = np.zeros(m.shape, dtype=bool) if edge is None else edge
    lone = m & (n == 0) & ~free_edge
    out |= lone
    groups = int(lone.sum())
    if sizes >= 2:
        one = m & (n == 1)
        pad1 = np.zeros((h + 2, w + 2), dtype=bool)
        pad1[1:-1, 1:-1] = one & ~free_edge
        mine = one & ~free_edge
        pairs = np.zeros(m.shape, dtype=bool)
        for dy, dx in offsets:
            pairs |= mine & shifted(pad1, dy, dx)
        out |= pairs
        groups += int(pairs.sum()) // 2
    return out, groups


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The indices start, start + 1, ... start + length - 1 of every range, concatenated."""
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    ends = np.cumsum(lengths)
    base = np.repeat(starts - (ends - lengths), lengths)
    return base + np.arange(total)


def _ring_areas(pts: np.ndarray, offs: np.ndarray) -> np.ndarray:
    """Signed shoelace areas of the closed rings ``pts[offs[k]:offs[k + 1]]`` (last point = first)."""
    x, y = pts[:, 0], pts[:, 1]
    cross = x[:-1] * y[1:] - x[1:] * y[:-1]
    cross = np.append(cross, 0.0)
    cross[offs[1:] - 1] = 0.0  # the step from a ring's closing point to the next ring's first
    return 0.5 * np.add.reduceat(cross, offs[:-1])


def _polygons(pts, offs, outer, which: np.ndarray):
    """The polygons ``which`` of a ragged (points, ring offsets, polygon offsets) array."""
    import shapely

    return np.array([shapely.Polygon(pts[offs[outer[i]]:offs[outer[i] + 1]],
                                     [pts[offs[k]:offs[k + 1]] for k in range(outer[i] + 1, outer[i + 1])])
                     for i in which], dtype=object)


def _errors(polys, simple, coords: np.ndarray, offs: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """The Hausdorff distances between outlines and their simplified forms, one per outline,
    all at once.

    The simplified rings keep a subsequence of the original vertices (in ring order), so the
    distance is exact and linear: the largest distance of an original vertex from the simplified
    edge that replaced it (an edge's points are no farther than its ends, and the replaced chain,
    which joins the edge's ends, projects onto the whole edge).  Marching squares puts at most one
    vertex on each grid edge, so a vertex's coordinates name it: the simplified vertices are found
    among the originals by one sort.  An outline whose simplified form is not such a subsequence
    (or not one polygon) is measured by GEOS's Hausdorff distance (:func:`_polygon_error`)."""
    import shapely

    n_polys = len(polys)
    errs = np.zeros(n_polys)
    fallback = np.zeros(n_polys, dtype=bool)
    ok_type = (shapely.get_type_id(simple) == shapely.GeometryType.POLYGON) & ~shapely.is_empty(simple)
    fallback |= ~ok_type
    # the originals without their closing points: ring k is open[ostart[k]:ostart[k] + olen[k]]
    n_rings = len(offs) - 1
    rlen = np.diff(offs) - 1
    open_idx = _ranges(offs[:-1], rlen)
    O = coords[open_idx]
    ring_of = np.repeat(np.arange(n_rings), rlen)
    ring_poly = np.repeat(np.arange(n_polys), np.diff(outer))
    poly_of = ring_poly[ring_of]
    ostart = np.concatenate([[0], np.cumsum(rlen)[:-1]])
    key = O[:, 0] + 1j * O[:, 1]
    order = np.argsort(key, kind="stable")
    skey = key[order]
    if len(skey) > 1 and np.any(skey[1:] == skey[:-1]):  # not one vertex per grid edge: measure each
        return np.array([_polygon_error(p, q) for p, q in zip(polys, simple)], dtype=float)
    good = np.flatnonzero(ok_type)
    kept = np.zeros(len(O), dtype=bool)
    if len(good):
        _, sc, (soffs, souter) = shapely.to_ragged_array(simple[good])
        soffs, souter = np.asarray(soffs, dtype=np.int64), np.asarray(souter, dtype=np.int64)
        s_rlen = np.diff(soffs) - 1
        s_open = sc[_ranges(soffs[:-1], s_rlen)]
        s_ring = np.repeat(np.arange(len(soffs) - 1), s_rlen)
        s_poly = good[np.repeat(np.arange(len(good)), np.diff(souter))][s_ring]
        skeys = s_open[:, 0] + 1j * s_open[:, 1]
        pos = np.searchsorted(skey, skeys).clip(0, len(skey) - 1)
        found = skey[pos] == skeys
        g = order[pos]  # the original (open) index of each simplified vertex
        bad_v = ~found | (poly_of[g] != s_poly)
        # a simplified ring's vertices: all of one original ring, in its cyclic order (either way)
        sr_start = np.concatenate([[0], np.cumsum(s_rlen)[:-1]])
        gr = ring_of[g]
        nxt = np.roll(np.arange(len(g)), -1)
        last = sr_start + s_rlen - 1
        nxt[last] = sr_start
        same_ring = gr[nxt] == gr
        desc = (g[nxt] < g).astype(np.int64)
        n_desc = np.add.reduceat(desc, sr_start) if len(sr_start) else np.zeros(0, dtype=np.int64)
        ring_bad = (np.add.reduceat((~same_ring | bad_v).astype(np.int64), sr_start) > 0) | (s_rlen < 3) | \
            ((n_desc != 1) & (n_desc != s_rlen - 1))
        fallback[s_poly[sr_start[ring_bad]]] = True
        kept[g[found]] = True
    # every original ring of a measured outline keeps at least 3 vertices
    n_kept = np.add.reduceat(kept.astype(np.int64), ostart)
    fallback[ring_poly[n_kept < 3]] = True
    # each original vertex's previous and next kept vertex in its ring, cyclically
    idx = np.arange(len(O))
    prev = np.maximum.accumulate(np.where(kept, idx, -1))
    nextk = np.minimum.accumulate(np.where(kept, idx, len(O))[::-1])[::-1]
    rs, re_ = ostart[ring_of], ostart[ring_of] + rlen[ring_of]
    last_kept = np.maximum.reduceat(np.where(kept, idx, -1), ostart)
    first_kept = np.minimum.reduceat(np.where(kept, idx, len(O)), ostart)
    prev = np.where(prev < rs, last_kept[ring_of], prev)
    nextk = np.where(nextk >= re_, first_kept[ring_of], nextk)
    ok = ~fallback[poly_of]
    prev, nextk = np.where(ok, prev, idx), np.where(ok, nextk, idx)
    a, b = O[prev], O[nextk]
    ab = b - a
    t = np.einsum("ij,ij->i", O - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    proj = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    d = np.hypot(*(O - proj).T)
    np.maximum.at(errs, poly_of, np.where(ok, d, 0.0))
    for i in np.flatnonzero(fallback):
        errs[i] = _polygon_error(polys[i], simple[i])
    return errs


def _polygon_error(p, q) -> float:
    import shapely

    if q.is_empty:
        return math.inf
    if p.geom_type != "Polygon" or q.geom_type != "Polygon" or len(p.interiors) != len(q.interiors):
        return float(shapely.hausdorff_distance(p.boundary, q.boundary, densify=0.1))
    worst = 0.0
    for r, t in zip([p.exterior, *p.interiors], [q.exterior, *q.interiors]):
        e = _ring_error(np.asarray(r.coords)[:-1], np.asarray(t.coords)[:-1])
        if e is None:
            e = float(shapely.hausdorff_distance(r, t, densify=0.1))
        worst = max(worst, e)
    return worst


def _ring_error(o: np.ndarray, s: np.ndarray) -> float | None:
    n, m = len(o), len(s)
    if m < 3 or n < 3:
        return None
    index: dict[tuple[float, float], int] = {}
    for i, (x, y) in enumerate(o.tolist()):
        index.setdefault((x, y), i)
    pos = [index.get((x, y)) for x, y in s.tolist()]
    if any(v is None for v in pos):
        return None
    pos = np.asarray(pos)
    start = pos[np.argmin(pos)]
    rel = np.sort((pos - start) % n)
    if np.any(np.diff(rel) <= 0) or len(np.unique((pos - start) % n)) != m:
        return None
    rot = np.concatenate([o[start:], o[:start]])
    j = np.searchsorted(rel, np.arange(n), side="right") - 1
    a = rot[rel[j]]
    b = rot[rel[(j + 1) % m]]
    ab = b - a
    t = np.einsum("ij,ij->i", rot - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    proj = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    return float(np.max(np.hypot(*(rot - proj).T)))


class Cancelled(Exception):
    """The caller cancelled the work (the studio's Cancel button)."""


def _check(cancelled) -> None:
    if cancelled is not None and cancelled():
        raise Cancelled()


def split_holes(poly) -> list:
    """A polygon with holes as simple polygons (no holes) whose union it is: cut across at the
    median hole, recursively (O(h log h) cuts for h holes, each cut opens at least one hole)."""
    import shapely

    todo = [poly]
    out = []
    while todo:
        p = todo.pop()
        if not p.interiors:
            out.append(p)
            continue
        xs = sorted(shapely.Polygon(r).representative_point().x for r in p.interiors)
        x = xs[len(xs) // 2]
        minx, miny, maxx, maxy = p.bounds
        pad = 1.0 + (maxx - minx) + (maxy - miny)
        for half in (shapely.box(minx - pad, miny - pad, x, maxy + pad), shapely.box(x, miny - pad, maxx + pad, maxy + pad)):
            piece = p.intersection(half)
            for g in shapely.get_parts(piece):
                if g.geom_type == "Polygon" and g.area > 0:
                    todo.append(g)
                elif g.geom_type in ("MultiPolygon", "GeometryCollection"):
                    todo.extend(q for q in shapely.get_parts(g) if q.geom_type == "Polygon" and q.area > 0)
    return out


def hausdorff(a, b) -> float:
    """The Hausdorff distance between two geometries (0 when both are empty)."""
    import shapely

    if a.is_empty and b.is_empty:
        return 0.0
    if a.is_empty or b.is_empty:
        return math.inf
    return float(shapely.hausdorff_distance(a, b, densify=0.25))
