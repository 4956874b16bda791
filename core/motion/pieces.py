"""The convex pieces every exact check works on, and the checks' tolerances.

A footprint, a block or the outside of a non-convex wall is split into convex polygons
(``convex_pieces``) whose union it is; the motion checks (``core.motion.checker``) and through
them the pose rule (``core.motion.collision``) test piece against piece.  numpy, shapely and
mapbox-earcut are imported only when a polygon is not convex.
"""
from __future__ import annotations

from core.world import geometry as geo

#: numeric tolerance (metres) of the motion checks: a gap smaller than this counts as touching
MOTION_EPS = 1e-9
#: default bound (metres) of the conservative margin used for rotations
DEFAULT_ROTATION_TOLERANCE = 0.005
#: the most vertices of one convex piece: the checks pad every piece to the largest one and
#: compare every axis with every vertex, so one 1000-vertex piece would cost a 1000 x 1000
#: array per obstacle piece (gigabytes for a 2000-vertex star); a fan of small pieces covers
#: the same area
MAX_PIECE_VERTICES = 16

#: a block or a non-convex wall of more vertices than this is simplified before it is decomposed
#: (``simplified``): decomposing 150 000 vertices took half a minute and gigabytes
SIMPLIFY_ABOVE = 5000
#: the simplification's tolerance: this share of the robot's smaller bounding-box side, at most
#: ``SIMPLIFY_MAX`` metres (far below anything the robot could pass through)
SIMPLIFY_SHARE, SIMPLIFY_MAX = 0.01, 0.002

#: decompositions by shape: the vertices relative to the first one (bytes) -> the pieces relative
#: to it, as one array of their vertices one after another and the vertex count of each
_PIECES_CACHE: dict[bytes, tuple] = {}


def convex_pieces(points) -> list[list[tuple[float, float]]]:
    """A simple polygon as a list of convex polygons whose union it is (the polygon itself when
    convex; otherwise its triangles -- ``triangles`` -- merged a la Hertel-Mehlhorn,
    ``geometry.merge_triangles``); no piece has more than ``MAX_PIECE_VERTICES`` vertices (a
    larger one is split into a fan).  The decomposition of a shape is cached by its vertices
    relative to the first one, so many copies of one shape (a world of identical blocks) are
    decomposed once; the decomposition itself is always made on the polygon as given (relative
    coordinates are rounded: a valid ring that passes within 1e-15 m of itself could become
    invalid, and GEOS then fails with "Unable to find a convex corner"); a copy elsewhere gets
    the pieces moved, exact to the rounding (~1e-13 m, far below ``MOTION_EPS``)."""
    pts = [(float(x), float(y)) for x, y in points]
    if geo.is_convex(pts):
        return geo.split_convex(pts, MAX_PIECE_VERTICES)
    flat, counts = nonconvex_pieces(pts)
    out, i = [], 0
    xy = [tuple(v) for v in flat.tolist()]
    for k in counts.tolist():
        out.append(xy[i:i + k])
        i += k
    return out


def nonconvex_pieces(points):
    """``convex_pieces`` of a polygon known not to be convex, as numpy: the pieces' vertices one
    after another ((n, 2) float array) and each piece's vertex count ((P,) int array)."""
    return nonconvex_pieces_many([points])[0]


def nonconvex_pieces_many(rings, tick=None):
    """``nonconvex_pieces`` of many polygons at once: the ones not in the cache are triangulated
    (``triangles_many``) and merged (``geometry.merge_triangles_flat``) in bulk, so the cost per
    polygon is the ear cutting's own; ``tick`` (if given) is called between polygons (a deadline)."""
    import numpy as np

    arrs = [np.asarray(r, dtype=float).reshape(-1, 2) for r in rings]
    out: list = [None] * len(arrs)
    keys = []
    todo = []  # the first polygon of each shape not in the cache
    again = []  # copies of those shapes later in this call
    seen: set = set()
    for i, a in enumerate(arrs):
        key = (a - a[0]).tobytes()
        keys.append(key)
        hit = _PIECES_CACHE.get(key)
        if hit is not None:
            out[i] = (hit[0] + a[0], hit[1])
        elif key in seen:
            again.append(i)
        else:
            seen.add(key)
            todo.append(i)
    if todo:
        made = _decompose_many([arrs[i] for i in todo], tick)
        if len(_PIECES_CACHE) + len(todo) > 4096:
            _PIECES_CACHE.clear()
        shapes = {}
        for i, (flat, counts) in zip(todo, made):
            a = arrs[i]
            out[i] = (flat, counts)
            shapes[keys[i]] = (flat - a[0], counts)
        _PIECES_CACHE.update(shapes)
        for i in again:
            rel, counts = shapes[keys[i]]
            out[i] = (rel + arrs[i][0], counts)
    return out


def _decompose_many(arrs, tick=None):
    """Each polygon's convex pieces (flat vertices, counts): ear cutting and the merge in bulk;
    a polygon whose ear cutting did not prove itself goes through GEOS's constrained Delaunay."""
    import numpy as np

    tris = triangles_many(arrs, tick)
    out: list = [None] * len(arrs)
    good = [i for i, t in enumerate(tris) if t is not None]
    if good:
        sizes = np.array([len(tris[i][0]) for i in good], dtype=np.int64)
        base = np.cumsum(sizes) - sizes
        xy = np.concatenate([tris[i][0] for i in good])
        tt = np.concatenate([tris[i][1] + b for i, b in zip(good, base.tolist())])
        idx, counts = geo.merge_triangles_flat(xy, tt)
        vfirst = np.cumsum(counts) - counts
        owner = np.searchsorted(base, idx[vfirst], side="right") - 1  # each piece's polygon
        order = np.argsort(owner, kind="stable")  # the pieces polygon by polygon, in their order
        oc = counts[order]
        ofirst = np.cumsum(oc) - oc
        perm = np.repeat(vfirst[order] - ofirst, oc) + np.arange(int(oc.sum()))
        allxy = xy[idx[perm]]
        per = np.bincount(owner, minlength=len(good))  # pieces per polygon
        pfirst = (np.cumsum(per) - per).tolist()
        vper = np.bincount(owner, weights=counts, minlength=len(good)).astype(np.int64)  # vertices per polygon
        vstart = (np.cumsum(vper) - vper).tolist()
        for g, i in enumerate(good):
            c = oc[pfirst[g]:pfirst[g] + int(per[g])]
            flat = allxy[vstart[g]:vstart[g] + int(vper[g])]
            if (c > MAX_PIECE_VERTICES).any():  # a big convex piece: a fan of small ones
                first = (np.cumsum(c) - c).tolist()
                pieces = [q for f, k in zip(first, c.tolist())
                          for q in geo.split_convex([tuple(p) for p in flat[f:f + k].tolist()], MAX_PIECE_VERTICES)]
                flat = np.array([p for q in pieces for p in q], dtype=float).reshape(-1, 2)
                c = np.array([len(q) for q in pieces], dtype=np.int64)
            out[i] = (flat, c.astype(np.int64))
    for i, t in enumerate(tris):
        if t is None:  # the ear cutting's answer did not prove itself: GEOS's constrained Delaunay
            if tick is not None:
                tick()
            pieces = geo.convex_decomposition(geo.to_shapely([(float(x), float(y)) for x, y in arrs[i].tolist()]),
                                              MAX_PIECE_VERTICES)
            out[i] = (np.array([p for q in pieces for p in q], dtype=float).reshape(-1, 2),
                      np.array([len(q) for q in pieces], dtype=np.int64))
    return out


def triangles(pts):
    """A simple polygon's triangulation by ear cutting (mapbox-earcut, C++: ten times faster than
    GEOS's constrained Delaunay triangulation on traced map blocks), as (vertices, counter-clockwise
    index triples), or None when the answer does not prove to be a triangulation of the polygon
    (``triangles_many``, which makes it)."""
    t = triangles_many([pts])[0]
    return None if t is None else (t[0].tolist(), t[1].tolist())


def triangles_many(rings, tick=None):
    """``triangles`` of many polygons, each as (vertices (n, 2) array, counter-clockwise index
    triples (n - 2, 3) array) or None.  A vertex exactly on its neighbours' line is dropped (the
    region is the same without it), the ring turned counter-clockwise, ear cut (one call per
    polygon), and the answer checked in bulk over all polygons: n - 2 triangles, all of one
    orientation and of positive area (slivers kept), every ring edge used once in its direction
    and every other edge once in each direction, and the areas summing to the polygon's (to the
    rounding).  Together these make the triangles tile the polygon."""
    import numpy as np
    import mapbox_earcut

    arrs = [np.asarray(r, dtype=float).reshape(-1, 2) for r in rings]
    out: list = [None] * len(arrs)
    cnt0 = np.array([len(a) for a in arrs], dtype=np.int64)
    ok = np.array([len(a) >= 3 and bool(np.isfinite(a).all()) for a in arrs], dtype=bool)
    if not ok.any():
        return out
    sel = np.flatnonzero(ok)
    a = np.concatenate([arrs[i] for i in sel.tolist()])
    c0 = cnt0[sel]
    r0 = np.repeat(np.arange(len(sel)), c0)
    f0 = np.cumsum(c0) - c0
    loc = np.arange(len(a)) - f0[r0]
    e = a[f0[r0] + (loc + 1) % c0[r0]] - a
    en = e[f0[r0] + (loc + 1) % c0[r0]]
    turn = e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0]  # at vertex loc + 1
    keep = (turn != 0.0)[f0[r0] + (loc - 1) % c0[r0]]
    a, r = a[keep], r0[keep]
    n = np.bincount(r, minlength=len(sel))
    first = np.cumsum(n) - n
    live = n >= 3
    # the shoelace about each ring's centre: no cancellation far from the origin
    nn = np.maximum(n, 1)
    centre = np.stack([np.bincount(r, weights=a[:, 0], minlength=len(sel)) / nn,
                       np.bincount(r, weights=a[:, 1], minlength=len(sel)) / nn], axis=1)
    cc = a - centre[r]
    local = np.arange(len(a)) - first[r]
    nx = first[r] + (local + 1) % np.maximum(n[r], 1)
    area2 = (np.bincount(r, weights=cc[:, 0] * cc[nx, 1], minlength=len(sel))
             - np.bincount(r, weights=cc[nx, 0] * cc[:, 1], minlength=len(sel)))
    ext = np.zeros(len(sel))
    if len(a):
        np.maximum.at(ext, r, np.abs(cc).max(1))
    slack = 1e-9 * np.abs(area2) + 64.0 * n * 2.2e-16 * ext ** 2
    live &= np.abs(area2) > 0
    cw = area2 < 0
    area2 = np.abs(area2)
    rings_ok, tri_list = [], []
    for j in np.flatnonzero(live).tolist():
        if tick is not None:
            tick()
        ring = a[first[j]:first[j] + n[j]]
        if cw[j]:
            ring = ring[::-1].copy()
        k = int(n[j])
        try:
            t = np.asarray(mapbox_earcut.triangulate_float64(ring, np.array([k], dtype=np.uint32)), dtype=np.int64)
        except Exception:  # noqa: BLE001 -- any failure of the library: the GEOS path decides
            continue
        if len(t) != 3 * (k - 2):
            continue
        rings_ok.append((j, ring))
        tri_list.append(t.reshape(-1, 3))
    if not rings_ok:
        return out
    # the proof, in bulk over the polygons that were ear cut
    m = len(rings_ok)
    ks = np.array([len(rg) for _, rg in rings_ok], dtype=np.int64)
    base = np.cumsum(ks) - ks
    xy = np.concatenate([rg for _, rg in rings_ok])
    tcount = ks - 2
    tr = np.repeat(np.arange(m), tcount)  # the polygon of each triangle
    T = np.concatenate(tri_list)
    G = T + base[tr][:, None]  # global vertex indices
    p = xy[G]
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    flip = np.bincount(tr, weights=cross, minlength=m) < 0  # one orientation for all
    ft = flip[tr]
    T[ft] = T[ft][:, ::-1]
    G[ft] = G[ft][:, ::-1]
    cross = np.where(ft, -cross, cross)
    sel_j = np.array([j for j, _ in rings_ok], dtype=np.int64)
    good = np.bincount(tr, weights=~(cross > 0), minlength=m) == 0
    good &= np.abs(np.bincount(tr, weights=cross, minlength=m) - area2[sel_j]) <= slack[sel_j]
    nv = len(xy)
    u = G.reshape(-1)
    v = np.roll(G, -1, axis=1).reshape(-1)
    hr = np.repeat(tr, 3)
    key = u * nv + v
    srt = np.sort(key)
    dup = srt[1:] == srt[:-1]
    if dup.any():  # a half-edge twice
        good[np.unique(hr[np.isin(key, srt[1:][dup])])] = False
    kk = ks[hr]
    on_ring = (v - base[hr]) == (u - base[hr] + 1) % kk
    good &= np.bincount(hr, weights=on_ring, minlength=m) == ks  # with no half-edge twice: every ring edge once
    inner = key[~on_ring]
    back = v[~on_ring] * nv + u[~on_ring]
    si = np.sort(inner)
    pos = np.minimum(np.searchsorted(si, back), max(len(si) - 1, 0))
    has = si[pos] == back if len(si) else np.zeros(0, dtype=bool)
    good &= np.bincount(hr[~on_ring], weights=~has, minlength=m) == 0  # each diagonal both ways
    tfirst = (np.cumsum(tcount) - tcount).tolist()
    for g in np.flatnonzero(good).tolist():
        j, ring = rings_ok[g]
        out[int(sel[j])] = (ring, T[tfirst[g]:tfirst[g] + int(tcount[g])])
    return out


def simplify_tolerance(robot_shape) -> float:
    """The tolerance (metres) huge polygons are simplified within, for a robot of this shape."""
    xs = [float(x) for x, _ in robot_shape]
    ys = [float(y) for _, y in robot_shape]
    side = min(max(xs) - min(xs), max(ys) - min(ys))
    return max(1e-6, min(SIMPLIFY_MAX, SIMPLIFY_SHARE * side))


def simplified(points, tolerance: float, *, grow: bool):
    """A huge simple polygon (more than ``SIMPLIFY_ABOVE`` vertices) replaced by one of few
    vertices that is on the safe side: ``grow`` (a block) -- it covers the original; else (the
    wall) -- the original covers it.  Douglas-Peucker within ``tolerance`` (GEOS, topology kept),
    then offset by ``tolerance`` outwards or inwards (mitred corners: few new vertices), and the
    containment is checked (GEOS) rather than trusted.  The polygon (shapely) when that worked;
    None to keep the original (small enough, or the check failed)."""
    import numpy as np
    import shapely

    if len(points) <= SIMPLIFY_ABOVE:
        return None
    poly = shapely.polygons(np.asarray(points, dtype=float).reshape(-1, 2))  # vectorised: no per-vertex Python
    if not poly.is_valid:
        return None
    s = shapely.simplify(poly, tolerance, preserve_topology=True)
    g = s.buffer(tolerance if grow else -tolerance, join_style="mitre", mitre_limit=2.0)
    if g.is_empty or g.geom_type != "Polygon":
        return None
    if grow:
        g = shapely.Polygon(g.exterior)  # a hole would only be part of the block again
    if shapely.get_num_coordinates(g) >= len(points) or not (g.covers(poly) if grow else poly.covers(g)):
        return None
    return g
