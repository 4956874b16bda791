"""SHORTEN: an optional stage after RRPC that pulls an omnidirectional path taut (not in the
thesis; ``optimise(..., shorten=False)`` / ``mrs plan --no-shorten`` turn it off).

Rounds of, until nothing changes, the deadline passes or ``rounds`` are done:

1. *densify*: segments longer than ``spacing`` get evenly spaced inner configurations (kept only
   where every piece passes the exact check), so that there are vertices to wrap corners with;
2. *slide*: every inner configuration moves towards the midpoint of its neighbours, the largest
   of the fractions 1, 1/2, 1/4, 1/8 whose two motions are free -- odd and even vertices in
   turn, each half in one batched exact check.  Repeated, a path slides onto the obstacles'
   corners like a string pulled tight;
3. *shortcut*: from each kept configuration, the farthest later one (within ``reach``) that a
   free motion joins replaces everything between them (one batch per configuration).

After the first rounds, a *visibility search* (``visibility``; ``search=False`` skips it) finds
the shortest path over the path's configurations and the obstacles' corners near it, lazily
(shortest path, batched exact check of its unchecked motions, failing ones removed, again), and
the rounds run once more on it: sliding alone cannot move a path to the other side of a block.

Sliding and shortcutting never change a heading: a moved configuration keeps its theta, so no
rotation is added.  Then *unturn* (``turn=True``, the default) removes needless rotation: every
inner configuration's theta moves towards the value between its neighbours' (interpolated by
distance along the path), where that lowers the total turning and both motions stay free -- a
tree that turned in place to pass a door and drove on turned keeps the turn only where it is
needed.  Every accepted change passes the exact continuous check, so the path stays valid.

For a turn-limited (differential) robot, ``fewest_turns`` (FEWEST, part of the turn-aware RRPC,
``core.planning.rrpc.TURN_AWARE``) finds the fewest configurations by dynamic programming over
rotate-translate shortcuts between the path's (cut and sideways-moved) configurations.
"""
from __future__ import annotations

import math
import weakref

import numpy as np

from core.planning.disc import disc_space, inscribed_radius  # noqa: F401  (the disc's rules live there)
from core.planning.paths import path_length
from core.world.angles import wrap
from canopen import clock

FRACTIONS = (1.0, 0.5, 0.25, 0.125)
#: sliding ends when a sweep shortens the path by less than this share of its length
SLIDE_GAIN = 1e-3
#: the most configurations densifying may give a path (``shorten_path``'s spacing grows to keep it)
MAX_DENSE = 600


#: motions of the first exact-check batch between two looks at the deadline (``free_motions``);
#: later batches grow or shrink so that each takes about ``CHUNK_SECONDS``
CHUNK, CHUNK_SECONDS = 32, 0.01


#: ``free_motions`` asks the inscribed disc first about motions longer than this many footprint radii
FILTER_MIN_LENGTH = 1.0
#: ``free_motions`` checks batches of at most this many motions exactly, without the disc filter:
#: the filter's shapely calls cost a fixed ~0.3 ms a batch, the exact check ~0.05-0.09 ms a motion
#: (SHORTEN's sweeps make thousands of such small batches; the same answers either way)
FILTER_MIN_BATCH = 4
#: the disc filter's obstacles are taken this much (metres) smaller than exactly
FILTER_SLACK = 1e-7
#: ``DiscFilter.clear`` keeps this much (metres) more than the footprint's radius and the rotation tolerance
CLEAR_SLACK = 1e-6

_FILTERS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


class DiscFilter:
    """Which motions cannot be free, cheaply: the inscribed disc (``inscribed_radius`` of the
    checked footprint, clearance included) is inside the footprint at every heading, so a motion
    whose reference point's segment leaves the wall shrunk by that radius or meets a block grown
    by it is not free.  shapely's arcs are chords (the grown blocks a little smaller, the shrunk
    wall a little larger than exactly) and the radius is taken ``FILTER_SLACK`` smaller: the
    filter only ever rejects motions the exact check rejects, so it changes no answer, only the
    cost (one STRtree query of prepared polygons per batch instead of exact checks of long
    motions across obstacles)."""

    def __init__(self, validator):
        import shapely

        from core.world import geometry as geo

        r = inscribed_radius(getattr(validator, "shape", validator.robot.shape)) * (1 - 1e-9) - FILTER_SLACK
        self.ok = r > 0
        if not self.ok:
            return
        world = validator.world
        self.wall = geo.to_shapely(world.wall.points).buffer(-r, quad_segs=2)
        shapely.prepare(self.wall)
        polys = _block_polygons(validator)
        grown = shapely.buffer(polys, r, quad_segs=1)  # one vectorised call (the same polygons)
        self.tree = shapely.STRtree(grown) if len(grown) else None
        # the other way round: a motion whose reference point's segment keeps ``margin`` from
        # every block and from the wall's boundary (inside it) sweeps only the capsule of the
        # footprint's radius about the segment, which the exact check -- conservative by at most
        # its rotation tolerance -- passes (``clear``)
        tol = float(getattr(getattr(validator, "_motion", None), "rotation_tolerance", np.inf))
        self.margin = float(validator.radius) + tol + CLEAR_SLACK
        self.wall_poly = geo.to_shapely(world.wall.points)
        self.wall_ring = self.wall_poly.boundary
        shapely.prepare(self.wall_poly)
        shapely.prepare(self.wall_ring)
        self.blocks = _block_tree(validator)

    def clear(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """True where the motion A[i] -> B[i] is certainly free (far from everything)."""
        import shapely

        if not np.isfinite(self.margin):
            return np.zeros(len(A), dtype=bool)
        moving = (A[:, 0] != B[:, 0]) | (A[:, 1] != B[:, 1])
        geoms = shapely.points(A[:, :2])
        if moving.any():
            geoms[moving] = shapely.linestrings(np.stack([A[moving, :2], B[moving, :2]], axis=1))
        ok = shapely.contains_properly(self.wall_poly, geoms) & ~shapely.dwithin(self.wall_ring, geoms, self.margin)
        if self.blocks is not None:
            k = np.flatnonzero(ok)
            long_ = k[np.hypot(B[k, 0] - A[k, 0], B[k, 1] - A[k, 1]) > PIECE]
            if len(long_):  # in pieces, as ``maybe_free`` asks (the same answers, fewer candidates)
                owner, pieces = _pieces(A[long_, :2], B[long_, :2], PIECE)
                hit = owner[self.blocks.query(pieces, predicate="dwithin", distance=self.margin)[0]]
                ok[long_[hit]] = False
                k = np.setdiff1d(k, long_, assume_unique=True)
            if len(k):
                ok[k[self.blocks.query(geoms[k], predicate="dwithin", distance=self.margin)[0]]] = False
        return ok

    def maybe_free(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """False where the motion A[i] -> B[i] is certainly not free."""
        import shapely

        lines = shapely.linestrings(np.stack([A[:, :2], B[:, :2]], axis=1))
        ok = shapely.covers(self.wall, lines)
        if self.tree is not None:
            k = np.flatnonzero(ok)
            long_ = k[np.hypot(B[k, 0] - A[k, 0], B[k, 1] - A[k, 1]) > PIECE]
            if len(long_):
                # long segments in pieces of at most ``PIECE`` metres: a segment meets a block iff
                # one of its pieces does, and a piece's box holds fewer blocks than a long
                # diagonal's (blocks1500: 0.4 ms a segment in one piece)
                owner, pieces = _pieces(A[long_, :2], B[long_, :2], PIECE)
                ok[long_[owner[self.tree.query(pieces, predicate="intersects")[0]]]] = False
                k = np.setdiff1d(k, long_, assume_unique=True)
            if len(k):
                ok[k[self.tree.query(lines[k], predicate="intersects")[0]]] = False
        return ok


#: ``DiscFilter`` asks the blocks' trees about segments in pieces of at most this many metres (a
#: long diagonal's box holds hundreds of blocks; random 50 m segments among 1 500 blocks: 2.3x
#: faster in pieces of 20 m; shorter pieces cost more than they save on SHORTEN's own batches)
PIECE = 20.0


def _pieces(A: np.ndarray, B: np.ndarray, piece: float):
    """The segments A[i] -> B[i] (points (k, 2)) cut into equal pieces of at most ``piece``:
    (the index of each piece's segment, the pieces as shapely lines).  Consecutive pieces share
    their end point exactly, so together they cover the segment."""
    import shapely

    L = np.hypot(*(B - A).T)
    m = np.maximum(1, np.ceil(L / piece)).astype(np.int64)
    owner = np.repeat(np.arange(len(A)), m)
    first = np.cumsum(m) - m
    t0 = (np.arange(len(owner)) - first[owner]) / m[owner]
    t1 = (np.arange(len(owner)) - first[owner] + 1) / m[owner]
    d = (B - A)[owner]
    P0 = A[owner] + t0[:, None] * d
    P1 = np.where((t1 >= 1.0)[:, None], B[owner], A[owner] + t1[:, None] * d)
    return owner, shapely.linestrings(np.stack([P0, P1], axis=1))


_MEMO: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _memo(validator) -> dict:
    """A dict for what SHORTEN derives from the validator's world alone (a fresh one for a
    validator that cannot be weakly referenced)."""
    try:
        return _MEMO.setdefault(validator, {})
    except TypeError:
        return {}


def _block_polygons(validator) -> np.ndarray:
    """The world's blocks as shapely polygons (an object array, ``world.blocks``' order), made
    once per validator for the disc filter and the visibility search."""
    memo = _memo(validator)
    if "polygons" not in memo:
        from core.world import geometry as geo

        memo["polygons"] = np.array([geo.to_shapely(b.points) for b in validator.world.blocks] + [None])[:-1]
    return memo["polygons"]


def _block_tree(validator):
    """An STRtree of ``_block_polygons`` (None without blocks), made once per validator."""
    import shapely

    memo = _memo(validator)
    if "blocks" not in memo:
        polys = _block_polygons(validator)
        memo["blocks"] = shapely.STRtree(polys) if len(polys) else None
    return memo["blocks"]


def disc_filter(validator) -> DiscFilter | None:
    """The validator's ``DiscFilter`` (made once per validator; None for a footprint without an
    inscribed disc or a validator of another kind)."""
    try:
        f = _FILTERS.get(validator)
        if f is None:
            f = _FILTERS[validator] = DiscFilter(validator)
    except (TypeError, AttributeError):  # not weak-referenceable, or no world/robot
        return None
    return f if f.ok else None


def free_motions(validator, A, B, stop=None) -> np.ndarray:
    """``validator.motions_free(A, B)`` in batches, looking at ``stop`` between them: once it is
    set, the motions not yet checked count as not free (every caller then keeps what it has), so
    a large batch never runs far past a deadline.  The batch size adapts to the cost of a check
    (``CHUNK_SECONDS`` each); which motions are free does not depend on it.  Motions longer than
    ``FILTER_MIN_LENGTH`` footprint radii go to the inscribed disc's ``DiscFilter`` first (the same
    answers: it only rejects what the exact check rejects)."""
    A, B = np.asarray(A, dtype=float).reshape(-1, 3), np.asarray(B, dtype=float).reshape(-1, 3)
    f = disc_filter(validator) if len(A) > FILTER_MIN_BATCH else None
    if f is None:
        return _exact(validator, A, B, stop)
    out = f.clear(A, B)  # certainly free
    L = np.hypot(B[:, 0] - A[:, 0], B[:, 1] - A[:, 1])
    ask = ~out
    long_ = np.flatnonzero(ask & (L > FILTER_MIN_LENGTH * float(validator.radius)))
    if len(long_):
        ask[long_] = f.maybe_free(A[long_], B[long_])  # certainly not free where False
    k = np.flatnonzero(ask)
    if len(k):
        out[k] = _exact(validator, A[k], B[k], stop)
    return out


def _exact(validator, A, B, stop) -> np.ndarray:
    if stop is None or len(A) <= CHUNK:
        return validator.motions_free(A, B) if len(A) else np.zeros(0, dtype=bool)
    out = np.zeros(len(A), dtype=bool)
    s, k = 0, CHUNK
    while s < len(A):
        if stop.is_set():
            break
        t0 = clock.perf_counter()
        out[s:s + k] = validator.motions_free(A[s:s + k], B[s:s + k])
        s += k
        dt = clock.perf_counter() - t0
        k = max(8, min(4096, int(k * 2 if dt < CHUNK_SECONDS / 2 else (k / 2 if dt > 2 * CHUNK_SECONDS else k))))
    return out


def densify(P: np.ndarray, spacing: float, validator, stop=None) -> np.ndarray:
    out = [P[0]]
    for a, b in zip(P[:-1], P[1:]):
        n = int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / spacing))
        if n > 1:
            t = np.arange(1, n)[:, None] / n
            d = np.array([b[0] - a[0], b[1] - a[1], wrap(b[2] - a[2])])
            inner = a + t * d
            inner[:, 2] = wrap(inner[:, 2])
            seq = np.vstack([a, inner, b])
            if free_motions(validator, seq[:-1], seq[1:], stop).all():
                out.extend(inner)
        out.append(b)
    return np.asarray(out)


def _sweep(P: np.ndarray, validator, sweeps: int, stop, propose, gain: float = 0.0) -> np.ndarray:
    """Odd and even inner configurations in turn, until nothing moves: ``propose(P, idx)`` gives
    candidates Q (F, k, 3) for configurations ``idx`` (the largest change first) and which are
    allowed (F, k); each configuration takes the first allowed candidate whose motions from its
    predecessor and to its successor are free (batched exact checks per half: first every
    configuration's first candidate, then the next candidate of those that failed, ...; the motion
    to the successor only where the one from the predecessor is free).  A configuration that
    took no candidate is not tried again until it or a neighbour moves (its candidates and their
    motions would be the same)."""
    P = P.copy()
    n = len(P)
    if n < 3:
        return P
    fresh = np.ones(n, dtype=bool)
    before = path_length(P)
    for _ in range(sweeps):
        moved = 0.0
        for parity in (1, 2):
            if stop.is_set():
                return P
            idx = np.arange(parity, n - 1, 2)
            idx = idx[fresh[idx]]
            if len(idx) == 0:
                continue
            Q, allowed = propose(P, idx)
            f, k = Q.shape[:2]
            choice = np.full(k, -1)
            pending = np.ones(k, dtype=bool)
            for c in range(f):
                t = np.flatnonzero(pending & allowed[c])
                if len(t) == 0:
                    continue
                q = Q[c, t]
                ok = free_motions(validator, P[idx[t] - 1], q, stop)
                j = np.flatnonzero(ok)
                if len(j):
                    ok[j] = free_motions(validator, q[j], P[idx[t[j]] + 1], stop)
                choice[t[ok]] = c
                pending[t[ok]] = False
                if not pending.any():
                    break
            got = np.flatnonzero(choice >= 0)
            new = Q[choice[got], got]
            d = new - P[idx[got]]
            step = np.abs(d[:, :2]).sum(axis=1) + np.abs(wrap(d[:, 2]))
            moved += float(step.sum())
            P[idx[got]] = new
            fresh[idx] = False
            mv = idx[got[step > 0]]
            fresh[mv] = fresh[mv - 1] = fresh[np.minimum(mv + 1, n - 1)] = True
        if moved < 1e-6:
            break
        if gain > 0.0:  # the sweep shortened the path by less than ``gain`` of its length: done
            now = path_length(P)
            if before - now < gain * now:
                break
            before = now
    return P


def slide(P: np.ndarray, validator, sweeps: int, stop) -> np.ndarray:
    F = np.asarray(FRACTIONS)

    def propose(P, idx):
        step = (P[idx - 1, :2] + P[idx + 1, :2]) / 2 - P[idx, :2]
        Q = np.repeat(P[idx][None], len(F), 0)  # (F, k, 3)
        Q[:, :, :2] = P[idx, :2][None] + F[:, None, None] * step[None]
        return Q, np.ones(Q.shape[:2], dtype=bool)

    return _sweep(P, validator, sweeps, stop, propose, SLIDE_GAIN)


def shortcut(P: np.ndarray, validator, reach: int, stop) -> np.ndarray:
    keep = [0]
    i = 0
    n = len(P)
    while i < n - 1:
        if stop.is_set():
            keep.extend(range(i + 1, n))
            break
        js = np.arange(i + 2, min(n, i + reach + 1))
        j = i + 1
        if len(js):
            free = free_motions(validator, np.repeat(P[i][None], len(js), 0), P[js], stop)
            if free.any():
                j = int(js[np.flatnonzero(free)[-1]])
        keep.append(j)
        i = j
    return P[keep]


def turning(P: np.ndarray) -> float:
    """Total rotation of a path (radians, each motion the shorter way round)."""
    P = np.asarray(P, dtype=float)
    return float(np.abs(wrap(np.diff(P[:, 2]))).sum()) if len(P) > 1 else 0.0


def unturn(P: np.ndarray, validator, sweeps: int, stop) -> np.ndarray:
    """Headings of the inner configurations moved towards the interpolation of their neighbours'
    (fractions 1, 1/2, 1/4, 1/8 of the way, the largest whose two motions are free and which
    lowers the turning at that configuration); positions never move."""
    F = np.asarray(FRACTIONS)

    def propose(P, idx):
        prev, cur, nxt = P[idx - 1], P[idx], P[idx + 1]
        dp = np.hypot(*(cur[:, :2] - prev[:, :2]).T)
        dn = np.hypot(*(nxt[:, :2] - cur[:, :2]).T)
        tot = dp + dn
        f = np.where(tot > 1e-12, dp / np.where(tot > 1e-12, tot, 1.0), 0.5)
        target = prev[:, 2] + f * wrap(nxt[:, 2] - prev[:, 2])
        now = np.abs(wrap(cur[:, 2] - prev[:, 2])) + np.abs(wrap(nxt[:, 2] - cur[:, 2]))
        theta = wrap(cur[:, 2][None] + F[:, None] * wrap(target - cur[:, 2])[None])  # (F, k)
        after = np.abs(wrap(theta - prev[:, 2][None])) + np.abs(wrap(nxt[:, 2][None] - theta))
        Q = np.repeat(cur[None], len(F), 0)
        Q[:, :, 2] = theta
        return Q, after < now[None] - 1e-9

    return _sweep(P, validator, sweeps, stop, propose)


def unturn_spans(P: np.ndarray, validator, reach: int, stop) -> np.ndarray:
    """From each configuration i, the farthest later j (within ``reach``) such that the headings
    of i..j interpolated by distance along the path (positions kept) turn less than now and every
    motion between them is free: those headings replace theirs (one batch per i)."""
    P = P.copy()
    n = len(P)
    i = 0
    while i < n - 2:
        if stop.is_set():
            break
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P[i:min(n, i + reach + 1), :2], axis=0).T))])
        # the candidate spans i..j, farthest first (those that could turn less than now)
        spans = []
        for j in range(min(n - 1, i + reach), i + 1, -1):
            seg = P[i:j + 1]
            if turning(seg) <= abs(wrap(P[j, 2] - P[i, 2])) + 1e-9:
                continue  # already as little turning as i..j allows
            L = cum[j - i]
            f = cum[: j - i + 1] / L if L > 1e-12 else np.linspace(0.0, 1.0, j - i + 1)
            Q = seg.copy()
            Q[:, 2] = wrap(P[i, 2] + f * wrap(P[j, 2] - P[i, 2]))
            Q[-1, 2] = P[j, 2]
            spans.append((j, Q))
        # the farthest span whose motions are all free: checked in groups of 1, 2, 4, ... spans,
        # each group in one batch (the same answer as one span at a time, in fewer calls)
        best, s, g = None, 0, 1
        while best is None and s < len(spans) and not stop.is_set():
            group = spans[s:s + g]
            ok = free_motions(validator, np.concatenate([Q[:-1] for _, Q in group]),
                              np.concatenate([Q[1:] for _, Q in group]), stop)
            ends = np.cumsum([len(Q) - 1 for _, Q in group])
            for (j, Q), e in zip(group, ends):
                if ok[e - (len(Q) - 1):e].all():
                    best = (j, Q)
                    break
            s, g = s + g, 2 * g
        if best is None:
            i += 1
            continue
        j, Q = best
        P[i + 1:j, 2] = Q[1:-1, 2]
        i = j
    return P


#: the visibility search's corner nodes: at most this many (the nearest to the path), within
#: ``VIS_WIDTH`` metres of it, ``VIS_OFFSET`` x the footprint's radius outside the corner
VIS_CORNERS, VIS_WIDTH, VIS_OFFSET = 300, 2.0, 1.02
#: the lazy search's rounds (one shortest path and one batched exact check of its unchecked motions each)
VIS_ROUNDS = 100
#: the lazy search gives up once its shortest path (which only grows as failing motions go) is
#: not this share shorter than the path it started from
VIS_GAIN = 2e-3
#: visibility searches (each followed by rounds of densify, slide, shortcut)
SEARCHES = 1


def corners(world, offset: float, blocks=None) -> np.ndarray:
    """Points ``offset`` outside every convex corner of every block (or of the blocks indexed by
    ``blocks``) and inside every reflex corner of the wall (along the corner's bisector): where a
    taut path bends."""
    out = []
    chosen = world.blocks if blocks is None else [world.blocks[i] for i in blocks]
    for pts, sign in [(b.points, 1.0) for b in chosen] + [(world.wall.points, -1.0)]:
        V = np.asarray(pts, dtype=float)
        if len(V) > 1 and np.allclose(V[0], V[-1]):
            V = V[:-1]
        if len(V) < 3:
            continue
        ccw = 1.0 if np.sum(V[:, 0] * np.roll(V[:, 1], -1) - np.roll(V[:, 0], -1) * V[:, 1]) > 0 else -1.0
        e1, e2 = V - np.roll(V, 1, 0), np.roll(V, -1, 0) - V
        cross = (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) * ccw

        def outward(e):
            n = np.stack([e[:, 1], -e[:, 0]], 1) * ccw
            return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)

        u = outward(e1) + outward(e2)
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        keep = cross * sign > 1e-12
        out.append(V[keep] + sign * offset * u[keep])
    return np.concatenate(out) if out else np.zeros((0, 2))


class _Graph:
    """The lazy search's graph: the finite entries of a symmetric dense weight matrix ``W`` (inf:
    no edge) as one sparse matrix, made once; ``remove`` takes edges out in place (a weight of
    ``REMOVED``, which no path under any limit can use), and
    ``shortest`` is scipy's compiled Dijkstra.  The lazy search runs up to ``VIS_ROUNDS`` shortest
    paths, and the numpy A* it replaced (one vectorised pass over a row per settled node) cost a
    third of the search on blocks1500 (the same lengths: ``tests/core/test_shorten.py``)."""

    #: a removed edge's weight (a path through one counts as none; finite, so the sparse matrix's
    #: structure and ``pos`` stay)
    REMOVED = 1e250

    def __init__(self, W: np.ndarray):
        from scipy.sparse import csr_matrix

        n = len(W)
        i, j = np.nonzero(np.triu(np.isfinite(W), 1))
        self.g = csr_matrix((np.maximum(W[i, j], 1e-300), (i, j)), shape=(n, n))
        self.g.sort_indices()
        rows = np.repeat(np.arange(n), np.diff(self.g.indptr))
        self.pos = np.full((n, n), -1, dtype=np.int64)
        self.pos[rows, self.g.indices] = np.arange(self.g.nnz)

    def remove(self, a: np.ndarray, b: np.ndarray) -> None:
        p = self.pos[np.minimum(a, b), np.maximum(a, b)]
        self.g.data[p[p >= 0]] = self.REMOVED

    def shortest(self, s: int, t: int, limit: float = np.inf):
        """The shortest path s -> t (node indices), or None -- also when it is longer than
        ``limit`` (nodes beyond it are never settled)."""
        from scipy.sparse.csgraph import dijkstra

        limit = min(limit, self.REMOVED)
        dist, prev = dijkstra(self.g, directed=False, indices=s, return_predecessors=True, limit=limit)
        if not dist[t] < limit:
            return None
        path = [t]
        while path[-1] != s:
            path.append(int(prev[path[-1]]))
        return path[::-1]


def _shortest(W: np.ndarray, s: int, t: int, limit: float = np.inf):
    """``_Graph(W).shortest(s, t, limit)``."""
    return _Graph(W).shortest(s, t, limit)


def _sees(free, A: np.ndarray, B: np.ndarray, corridor=None, filt=None) -> np.ndarray:
    """The visibility search's prefilter: True where the segment A[i] -> B[i] stays in the
    interior of the (prepared) disc free space ``free``.  ``contains_properly``, not ``covers``:
    GEOS's prepared ``covers`` falls back to a full relate of the whole polygon for many
    segments, ``contains_properly`` never (4-5x less on blocks1500).  The two differ only for a
    segment that touches ``free``'s boundary without leaving it (grazing a grown block or the
    shrunk wall exactly), which the exact check rejects too (the blocks' chords are within the
    disc's radius of the block: a disc there overlaps it) or which happens on a set of measure
    zero; ``tests/core/test_shorten.py`` pins it against ``covers`` and the exact check.  With the
    ``corridor`` whose blocks ``free`` holds and the validator's ``DiscFilter`` ``filt``, a segment
    leaving the corridor is also asked about every block (it only ever rejects more, and never a
    free motion)."""
    import shapely

    lines = shapely.linestrings(np.stack([A, B], axis=1))
    ok = shapely.contains_properly(free, lines)
    if corridor is not None and filt is not None:
        # ``free`` knows only the blocks near the path (inside ``corridor``): a segment that leaves
        # the corridor is asked about every block (``DiscFilter.maybe_free``), else it passed blocks
        # ``free`` never saw -- on blocks1500 the lazy search spent its 100 rounds failing such
        # long chords under the exact check and found nothing
        k = np.flatnonzero(ok)
        if len(k):
            out = k[~shapely.contains_properly(corridor, lines[k])]
            if len(out):
                ok[out] = filt.maybe_free(np.column_stack([A[out], np.zeros(len(out))]),
                                          np.column_stack([B[out], np.zeros(len(out))]))
    return ok


def visibility(P: np.ndarray, validator, stop, *, rounds: int | None = None, width: float | None = None,
               max_corners: int | None = None, offset: float | None = None) -> np.ndarray:
    """A local visibility search: the shortest path over the path's configurations and the
    obstacles' corners near it (each with the heading of the nearest path configuration), by
    lazy shortest paths -- a shortest path, one batched exact check of its unchecked motions,
    the failing ones removed, again -- until one passes or ``rounds`` are done (then ``P``).
    Motions whose reference point leaves the inscribed disc's free space are never candidates
    (they cannot be free; the free space is made of the blocks within 2 ``width`` + the
    footprint's radius of ``P``, and a motion leaving that corridor is asked about every block by
    the ``DiscFilter``).  The path's own motions count as free (``P``'s motions must be), so
    the result is never longer than ``P``."""
    import shapely

    rounds = VIS_ROUNDS if rounds is None else rounds
    width = VIS_WIDTH if width is None else width
    max_corners = VIS_CORNERS if max_corners is None else max_corners
    offset = VIS_OFFSET if offset is None else offset
    P = np.asarray(P, dtype=float)
    m = len(P)
    if m < 3 or stop.is_set():
        return P
    world = validator.world
    memo = _memo(validator)
    # the corners of the blocks within ``width`` (+ the offset) of the path only: the others are
    # dropped below anyway, and making them cost more than the search on forests
    near = None
    if world.blocks:
        near = np.sort(_block_tree(validator).query(shapely.LineString(P[:, :2]), predicate="dwithin",
                                                    distance=width + offset * validator.radius + 1e-9))
    C = corners(world, offset * validator.radius, near)
    if len(C):
        dist = shapely.distance(shapely.LineString(P[:, :2]), shapely.points(C))
        order = np.argsort(dist, kind="stable")
        order = order[dist[order] <= width][:max_corners]
        C = C[np.sort(order)]
    if len(C):
        k = np.argmin(((C[:, None, :] - P[None, :, :2]) ** 2).sum(-1), axis=1)
        Cq = np.column_stack([C, P[k, 2]])
        Cq = Cq[validator.poses_valid(Cq)]
    else:
        return P
    N = np.vstack([P, Cq])
    n = len(N)
    # the inscribed disc's free space, as far as the blocks near the path go (the prefilter stays
    # cheap in a large world; the exact check sees every block).  One prepared polygon's
    # ``covers`` costs less per long segment than ``DiscFilter``'s STRtree query among many blocks
    corridor = shapely.LineString(P[:, :2]).buffer(2 * width + validator.radius, quad_segs=2)
    if "disc_space" not in memo:
        memo["disc_space"] = disc_space(world, inscribed_radius(getattr(validator, "shape", validator.robot.shape)))
    wall, grown = memo["disc_space"]
    grown = [g for g in grown if g.intersects(corridor)]
    free = wall
    if grown:
        free = free.difference(shapely.union_all(grown))
    shapely.prepare(free)
    shapely.prepare(corridor)
    filt = disc_filter(validator)
    ii, jj = np.triu_indices(n, 1)
    d = np.hypot(*(N[ii, :2] - N[jj, :2]).T)
    # only an edge on some path shorter than the search's limit can matter: the start's and the
    # goal's straight distances bound every path through it from below (the ellipse of the limit)
    length = path_length(P)
    limit = (1.0 - VIS_GAIN) * length
    ds, dt = np.hypot(*(N[:, :2] - P[0, :2]).T), np.hypot(*(N[:, :2] - P[-1, :2]).T)
    reach = np.flatnonzero(d + np.minimum(ds[ii] + dt[jj], ds[jj] + dt[ii]) < limit)
    ii, jj, d = ii[reach], jj[reach], d[reach]
    ok = np.zeros(len(ii), dtype=bool)
    for s in range(0, len(ii), 5000):  # chunks of ~50 ms at most, so that the deadline is polled
        if stop.is_set():
            return P
        sl = slice(s, s + 5000)
        ok[sl] = _sees(free, N[ii[sl], :2], N[jj[sl], :2], corridor, filt)
    W = np.full((n, n), np.inf)
    W[ii[ok], jj[ok]] = W[jj[ok], ii[ok]] = d[ok]
    known = np.zeros((n, n), dtype=bool)
    a = np.arange(m - 1)
    W[a, a + 1] = W[a + 1, a] = np.hypot(*(P[1:, :2] - P[:-1, :2]).T)
    known[a, a + 1] = known[a + 1, a] = True
    graph = _Graph(W) if rounds > 0 else None
    for _ in range(rounds):
        if stop.is_set():
            break
        # the lazy shortest path only gets longer: once none is VIS_GAIN shorter, nothing can gain
        path = graph.shortest(0, m - 1, limit)
        if path is None or path_length(N[path]) >= limit:
            break
        e = np.array(list(zip(path[:-1], path[1:])))
        unk = e[~known[e[:, 0], e[:, 1]]]
        if len(unk) == 0:
            return N[path]
        free_ = free_motions(validator, N[unk[:, 0]], N[unk[:, 1]], stop)
        if stop.is_set():
            break
        known[unk[:, 0], unk[:, 1]] = known[unk[:, 1], unk[:, 0]] = True
        bad = unk[~free_]
        graph.remove(bad[:, 0], bad[:, 1])
    return P


#: the rounds end when one shortens the path by less than this share of its length
ROUND_GAIN = 1e-3


def _rounds(best, validator, stop, rounds, sweeps, reach, spacing):
    """densify, slide, shortcut until the length stops falling (or ``rounds`` are done)."""
    for _ in range(rounds):
        if stop.is_set():
            break
        Q = shortcut(slide(densify(best, spacing, validator, stop), validator, sweeps, stop), validator, reach, stop)
        if path_length(Q) >= path_length(best) - 1e-9:
            if path_length(Q) <= path_length(best) and len(Q) < len(best):
                best = Q
            break
        gained = path_length(best) - path_length(Q)
        best = Q
        if gained < ROUND_GAIN * path_length(Q):
            break  # another round would gain less still
    return best


def shorten_path(P, validator, stop, *, rounds: int = 6, sweeps: int = 40, reach: int = 24,
                 spacing: float | None = None, turn: bool = True, search: bool = True,
                 searches: int | None = None) -> np.ndarray:
    """The shortened copy of the (N, 3) omnidirectional path ``P`` (never longer; with ``turn``
    never turning more)."""
    P = np.asarray(P, dtype=float)
    if len(P) < 2:
        return P
    # at most ``MAX_DENSE`` configurations after densifying (a tiny robot on a long path would
    # otherwise get millions)
    spacing = max(spacing or max(2.0 * validator.radius, 1e-3), path_length(P) / MAX_DENSE)
    best = P
    if turn:  # first, while the path still has room to turn in: sliding then pulls it taut
        T = unturn(unturn_spans(densify(P, spacing, validator, stop), validator, reach, stop), validator, sweeps, stop)
        if turning(T) < turning(P) - 1e-9:
            best = T
    searches = (SEARCHES if searches is None else searches) if search else 0
    for k in range(searches + 1):
        if k and not stop.is_set():  # the search, then the rounds pull its path taut
            V = visibility(densify(best, spacing, validator, stop), validator, stop)
            if turn and turning(V) > turning(best) + 1e-9:
                V = unturn(V, validator, sweeps, stop)
            if not (path_length(V) < path_length(best) - 1e-9 and (not turn or turning(V) <= turning(best) + 1e-9)):
                break
            best = V
        best = _rounds(best, validator, stop, rounds, sweeps, reach, spacing)
    if turn and not stop.is_set():
        T = unturn(best, validator, sweeps, stop)
        if turning(T) < turning(best):
            best = T
    return best


# --------------------------------------------------------------------------- turn-limited robots

#: segments shorter than this (metres) a differential drive cannot execute meaningfully;
#: ``fewest_turns`` keeps one only where no path without it exists among its candidates
MIN_SEGMENT = 0.01


def _subdivide(P: np.ndarray, pieces: int) -> np.ndarray:
    """Every segment of the differential path ``P`` cut into ``pieces`` equal parts, none shorter
    than ``MIN_SEGMENT`` (a part of a straight drive is a straight drive: the path stays the same
    set of motions); inner configurations repeating the previous position are dropped first."""
    keep = [P[0]]
    for q in P[1:-1]:
        if math.hypot(q[0] - keep[-1][0], q[1] - keep[-1][1]) > 1e-12:
            keep.append(q)
    keep.append(P[-1])
    out = [keep[0]]
    for a, b in zip(keep[:-1], keep[1:]):
        m = max(1, min(pieces, int(math.hypot(b[0] - a[0], b[1] - a[1]) / MIN_SEGMENT)))
        for k in range(1, m):
            t = k / m
            out.append((a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, 0.0))
        out.append(b)
    return np.asarray(out, dtype=float)


def _with_offsets(Q: np.ndarray, offsets) -> tuple[np.ndarray, np.ndarray]:
    """The candidates: ``Q``'s configurations and, for each inner one, copies moved sideways by
    each of ``offsets`` (metres, both sides, across the bisector of its two segments); ``order``
    is the index in ``Q`` each comes from (a path visits candidates in increasing order)."""
    pts, order = [Q[0]], [0]
    for k in range(1, len(Q) - 1):
        pts.append(Q[k])
        order.append(k)
        d = Q[k + 1, :2] - Q[k - 1, :2]
        nd = math.hypot(d[0], d[1])
        if nd <= 1e-12:
            continue
        nrm = np.array([-d[1], d[0]]) / nd
        for o in offsets:
            for sgn in (1.0, -1.0):
                pts.append(np.array([Q[k, 0] + sgn * o * nrm[0], Q[k, 1] + sgn * o * nrm[1], 0.0]))
                order.append(k)
    pts.append(Q[-1])
    order.append(len(Q) - 1)
    return np.asarray(pts, dtype=float), np.asarray(order)


def fewest_turns(P, validator, max_turn: float, stop, *, pieces: int = 3, offsets=(), reach: int | None = None,
                 max_nodes: int = 100, max_repairs: int = 200):
    """FEWEST, for a turn-limited (differential) robot: the path with the fewest configurations
    (then the shortest) among the candidates' paths -- the configurations of ``P`` with each
    segment cut into ``pieces`` (none under ``MIN_SEGMENT``), and with ``offsets`` also copies of
    each inner one moved sideways by those distances -- visited in ``P``'s order.  Each motion of a
    differential robot is rotate - translate (- rotate at the goal).

    Dynamic programming over the segments (i, j) of the candidates: a shortcut i -> j (over at
    most ``reach`` of the input's segments, if given) is allowed when its straight drive is free
    (exact check, all candidate drives in one batch) and not shorter than ``MIN_SEGMENT`` (except
    the segments the input already has, each of which counts as one and a half configurations
    more, so that it stays only where nothing else is found); a turn at j from (i, j) to (j, k)
    when it is within ``max_turn``; the start's turn is limited too, the goal's final turn is
    exempt but must be free.  The turns in place of the best path are checked afterwards (lazily,
    as LazyPRM checks edges); a colliding one is forbidden and the search runs again, at most
    ``max_repairs`` times.  Returns the new (N, 3) path (inner thetas the arrival headings), or
    None when no path was found, the stop came, or there would be more than ``max_nodes``
    candidates before the copies (``pieces`` is lowered first).  The caller compares the result
    with what it has (it may have more configurations when the input had short segments)."""
    P = np.asarray(P, dtype=float)
    if len(P) < 3 or stop.is_set():
        return None
    while pieces > 1 and (len(P) - 1) * pieces + 1 > max_nodes:
        pieces -= 1
    Q = _subdivide(P, pieces)
    if len(Q) > max_nodes:
        return None
    Q, order = _with_offsets(Q, offsets)
    n = len(Q)
    xy = Q[:, :2]
    D = xy[None, :, :] - xy[:, None, :]  # D[i, j] = q_j - q_i
    L = np.hypot(D[..., 0], D[..., 1])
    H = np.arctan2(D[..., 1], D[..., 0])  # H[i, j]: the heading driving i -> j
    iu, ju = np.triu_indices(n, 1)
    base = np.flatnonzero(np.r_[True, order[1:] != order[:-1]])  # the input's own (first of each order)
    orig = np.zeros((n, n), dtype=bool)  # segments of the (subdivided) input path
    orig[base[:-1], base[1:]] = True
    cand = (order[iu] < order[ju]) & (L[iu, ju] > 1e-12) & ((L[iu, ju] >= MIN_SEGMENT) | orig[iu, ju])
    if reach is not None:  # shortcuts over at most ``reach`` of the input's segments
        cand &= order[ju] - order[iu] <= reach * pieces
    iu, ju = iu[cand], ju[cand]
    h = H[iu, ju]
    A = np.stack([xy[iu, 0], xy[iu, 1], h], 1)
    B = np.stack([xy[ju, 0], xy[ju, 1], h], 1)
    E = np.zeros((n, n), dtype=bool)
    E[iu, ju] = free_motions(validator, A, B, stop)
    if stop.is_set():
        return None
    lim = max_turn + 1e-9
    th0, thg = float(Q[0, 2]), float(Q[-1, 2])
    # the start's turn (limited, free) and the goal's final turn (exempt, free), checked at once
    ks = np.flatnonzero(E[0])
    t_start = np.asarray(wrap(H[0, ks] - th0))
    ks = ks[np.abs(t_start) <= lim]
    t_start = np.asarray(wrap(H[0, ks] - th0))
    is_ = np.flatnonzero(E[:, n - 1])
    t_goal = np.asarray(wrap(thg - H[is_, n - 1]))
    A = np.concatenate([np.stack([np.full(len(ks), Q[0, 0]), np.full(len(ks), Q[0, 1]), np.full(len(ks), th0)], 1),
                        np.stack([np.full(len(is_), Q[-1, 0]), np.full(len(is_), Q[-1, 1]), H[is_, n - 1]], 1)])
    B = A.copy()
    B[:len(ks), 2] += t_start
    B[len(ks):, 2] += t_goal
    free = free_motions(validator, A, B, stop)
    start_ok = np.zeros(n, dtype=bool)
    start_ok[ks[free[:len(ks)]]] = True
    goal_ok = np.zeros(n, dtype=bool)
    goal_ok[is_[free[len(ks):]]] = True
    big = 1.0 + 2.0 * float(L[E].sum())  # one more configuration outweighs any length
    W = big + L + np.where(L < MIN_SEGMENT, 1.5 * big, 0.0)  # the cost of a segment
    bad: set[tuple[int, int, int]] = set()
    for _ in range(max_repairs):
        if stop.is_set():
            return None
        C = np.full((n, n), np.inf)
        par = np.full((n, n), -1, dtype=np.int64)
        C[0, start_ok] = big + W[0, start_ok]
        for j in range(1, n - 1):
            ins = np.flatnonzero(np.isfinite(C[:, j]))
            outs = np.flatnonzero(E[j])
            if len(ins) == 0 or len(outs) == 0:
                continue
            T = np.abs(wrap(H[j, outs][None, :] - H[ins, j][:, None])) <= lim
            for (i, jj, k) in bad:
                if jj == j:
                    T[ins == i, outs == k] = False
            cost = np.where(T, C[ins, j][:, None] + W[j, outs][None, :], np.inf)
            best = np.argmin(cost, axis=0)
            val = cost[best, np.arange(len(outs))]
            better = val < C[j, outs]
            C[j, outs[better]] = val[better]
            par[j, outs[better]] = ins[best[better]]
        last = np.where(goal_ok, C[:, n - 1], np.inf)
        i = int(np.argmin(last))
        if not np.isfinite(last[i]):
            return None
        seq = [n - 1, i]
        while seq[-1] != 0:
            j = seq[-1]
            seq.append(int(par[j, seq[-2]]))
        seq.reverse()
        # the turns in place at the inner configurations: free?
        tri = [(seq[m - 1], seq[m], seq[m + 1]) for m in range(1, len(seq) - 1)]
        if tri:
            A = np.array([(xy[j, 0], xy[j, 1], H[i, j]) for i, j, k in tri])
            B = np.array([(xy[j, 0], xy[j, 1], H[i, j] + float(wrap(H[j, k] - H[i, j]))) for i, j, k in tri])
            ok = free_motions(validator, A, B, stop)
            if stop.is_set():
                return None
        else:
            ok = np.ones(0, dtype=bool)
        if ok.all():
            out = Q[seq].copy()
            for m in range(1, len(seq) - 1):
                out[m, 2] = H[seq[m - 1], seq[m]]
            return out
        bad.update(t for t, f in zip(tri, ok) if not f)
    return None
