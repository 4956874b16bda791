"""An occupancy grid traced into simplified polygons with holes.

Tracing is contourpy's marching squares (``filled`` between 0.5 and 1.5 on the 0/1 grid of
blocked cells): it returns every outline with its holes in one pass over the grid, in compiled
code, and its edges lie on the cell boundaries (a convex corner is cut by at most 0.35 of a
cell).  The outlines are then simplified by shapely (Douglas-Peucker, topology preserved) within a
tolerance of half a cell by default.  Specks (outlines, and holes, smaller than a given area)
are dropped (holes filled) or kept, as the caller chooses.

``bench/bench_maps.py`` compares this with the other well-kept way, a shapely union of one box
per blocked cell: the same outlines, far slower on SLAM maps (docs/maps.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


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


def trace(blocked: np.ndarray, resolution: float, *, simplify: float = 0.5, speck_area: float = 1.0,
          keep_specks: bool = False, cancelled=None) -> Trace:
    """Polygons covering the ``True`` cells of ``blocked`` (rows bottom to top: row 0 at y = 0).

    ``simplify`` is the tolerance in cells (0: none), ``speck_area`` the area in cells^2 below
    which an outline is a speck (dropped unless ``keep_specks``) and a hole is filled.
    ``cancelled`` (a callable) is asked between steps; it returning True raises
    :class:`Cancelled`."""
    import contourpy
    import shapely

    blocked = np.asarray(blocked, dtype=bool)
    h, w = blocked.shape
    out = Trace(cell_area=float(blocked.sum()) * resolution * resolution)
    if not blocked.any():
        return out
    # a blocked frame of one cell around the grid: what touches the map's edge joins the frame,
    # whose outline is then simplified freely and cut back to the map's extent exactly (the wall)
    z = np.ones((h + 2, w + 2), dtype=np.float64)
    z[1:-1, 1:-1] = blocked
    xs = (np.arange(w + 2) - 0.5) * resolution  # cell centres, the padding at -0.5 and w + 0.5
    ys = (np.arange(h + 2) - 0.5) * resolution
    gen = contourpy.contour_generator(xs, ys, z, name="serial", fill_type=contourpy.FillType.OuterOffset)
    points, offsets = gen.filled(0.5, 1.5)
    _check(cancelled)
    polys = []
    for pts, offs in zip(points, offsets):
        rings = [pts[offs[i]:offs[i + 1]] for i in range(len(offs) - 1)]
        polys.append(shapely.Polygon(rings[0], rings[1:]))
    extent = shapely.box(0.0, 0.0, w * resolution, h * resolution)
    out.traced_area = float(shapely.area(shapely.intersection(np.array(polys, dtype=object), extent)).sum())
    _check(cancelled)
    speck = speck_area * resolution * resolution
    kept = []
    for p in polys:
        inside = p.intersection(extent).area
        frame = p.bounds[0] < 0.0
        if frame and inside < max(speck, 0.5 * resolution * resolution):
            continue  # the frame alone (its corners cut by the tracing): nothing touches the map's edge
        if inside < speck and not keep_specks and not frame:
            out.specks_dropped += 1
            continue
        if speck > 0 and p.interiors:
            holes = [r for r in p.interiors if shapely.Polygon(r).area >= speck]
            out.holes_filled += len(p.interiors) - len(holes)
            if len(holes) != len(p.interiors):
                p = shapely.Polygon(p.exterior, holes)
        kept.append(p)
    _check(cancelled)
    if simplify > 0 and kept:
        arr = np.array(kept, dtype=object)
        limit = simplify * resolution
        tol = np.full(len(arr), limit)
        simple = shapely.simplify(arr, tol, preserve_topology=True)
        # the error is measured, not assumed: the Hausdorff distance outline by outline; an
        # outline simplified beyond the limit is simplified again with half the tolerance
        errs = _error(arr, simple)
        for _ in range(12):
            over = errs > limit * (1 + 1e-9)
            if not over.any():
                break
            tol[over] *= 0.5
            simple[over] = shapely.simplify(arr[over], tol[over], preserve_topology=True)
            errs[over] = _error(arr[over], simple[over])
        over = errs > limit * (1 + 1e-9)
        simple[over], errs[over] = arr[over], 0.0  # never simplified beyond the limit
        out.simplification_error = float(np.max(errs)) if len(errs) else 0.0
        kept = [g for g in simple.tolist() if not g.is_empty]
    _check(cancelled)
    kept = [g for g in shapely.intersection(np.array(kept, dtype=object), extent).tolist() if not g.is_empty] if kept else []
    valid = []
    for p in kept:
        if not p.is_valid:
            p = shapely.make_valid(p)
        valid.extend(g for g in shapely.get_parts(p) if g.geom_type == "Polygon" and g.area > 0)
    out.polygons = valid
    out.kept_area = float(sum(p.area for p in valid))
    return out


def _error(a, b):
    """The Hausdorff distances between outlines and their simplified forms, one per outline.

    The simplified rings keep a subsequence of the original vertices, so the distance is exact
    and linear: the largest distance of an original vertex from the simplified edge that
    replaced it (an edge's points are no farther than its ends, and the replaced chain, which
    joins the edge's ends, projects onto the whole edge).  A ring that does not keep such a
    subsequence is measured by GEOS's Hausdorff distance."""
    return np.array([_polygon_error(p, q) for p, q in zip(a, b)], dtype=float)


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
