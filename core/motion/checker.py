"""Exact continuous checks of robot *motions*, and of poses (the pose rule's users ask
``core.motion.collision.ConfigurationChecker``, which delegates here).

A *motion* moves the robot from pose a to pose b with x, y and theta changing together,
linearly (theta the shorter way round).  ``MotionChecker`` answers whether every pose along it
is free -- continuously, not at samples:

* The footprint and every obstacle are split into convex pieces (a non-convex polygon is
  triangulated and the triangles merged greedily while the union stays convex).
* Pure translation: the area swept by a convex piece is exactly the convex hull of the piece
  at both ends, so the check is exact.
* Rotation (alone or with translation): the motion is cut into S sub-motions of rotation
  dtheta each.  Along a sub-motion every vertex v deviates from the chord between its two end
  positions by at most |v| * dtheta**2 / 8 (interpolation error bound: f(0) = f(1) = 0 and
  |f''| = dtheta**2 |v|), so the convex piece stays inside its end hull grown by
  delta = r * dtheta**2 / 8 (r = the piece's largest vertex radius).  S is chosen so that
  delta <= ``rotation_tolerance``.  This is provably conservative.
* Convex hull vs convex obstacle: separating axis test (exact for two convex polygons) over
  the hull's candidate edge normals (every edge of both end pieces and every vertex-to-vertex
  bridge, a superset of the hull's edges) and the obstacle's edge normals, with the margin
  delta.  Touching a block is a collision (gap must exceed delta + EPS); touching the wall is
  allowed.
* Wall containment: a convex wall is a set of half-planes; a non-convex wall is checked
  through the convex pieces of (bounding box minus wall), where touching is allowed.

Everything is numpy-vectorised over sub-motions, footprint pieces and obstacle pieces, with an
axis-aligned bounding-box broad phase (an STRtree for many obstacle pieces).

"""
from __future__ import annotations

import hashlib
import math as _math
from collections import OrderedDict
from itertools import chain as _chain
from dataclasses import dataclass

import numpy as _np
import shapely

from core.world import angles as _angles, geometry as geo
from core.motion.pieces import (DEFAULT_ROTATION_TOLERANCE, MAX_PIECE_VERTICES, MOTION_EPS, SIMPLIFY_ABOVE, convex_pieces,
                                nonconvex_pieces_many, simplified, simplify_tolerance)
from core.world.model import Pose, Robot, World
from canopen import clock

#: more convex obstacle pieces than this: the broad phase queries an STRtree
BROAD_PHASE_MIN = 24
#: batches of at most this many motions go through the one-motion path (early exits)
FAST_BATCH = 8


#: the prepared tables of this many geometries are kept (``MotionChecker``'s ``cache``): the
#: studio, ``mrs plan`` (check, then plan) and the benchmarks build checkers for one world many times
PREPARED_KEEP = 4
_PREPARED: "OrderedDict[bytes, dict]" = OrderedDict()


def clear_prepared() -> None:
    """Forget every prepared geometry (``MotionChecker``'s cache)."""
    _PREPARED.clear()


def _geometry_key(world: World, robot: Robot, rotation_tolerance: float, fast_path: bool, blocks) -> bytes:
    """A digest of everything the prepared tables depend on: the wall's and every block's
    coordinates (in order; ``blocks`` is ``_flatten`` of the blocks' points), the robot's
    footprint, the tolerance and the path."""
    h = hashlib.blake2b(digest_size=20)
    h.update(repr((rotation_tolerance, bool(fast_path), len(world.blocks))).encode())
    for pts in (robot.shape, world.wall.points):
        a = _np.asarray(pts, dtype=float)
        h.update(len(a).to_bytes(8, "little"))
        h.update(a.tobytes())
    flat, counts = blocks
    h.update(counts.tobytes())
    h.update(flat.tobytes())
    return h.digest()


class SetupTimeout(Exception):
    """Preparing the checks took longer than the deadline given."""


def _pad(polys: list[list[tuple[float, float]]]) -> _np.ndarray:
    """Polygons as an (N, K, 2) array, shorter ones padded by repeating their last vertex (a
    repeated vertex changes no projection)."""
    flat, counts = _flatten(polys)
    return _pad_flat(flat, counts)


def _flatten(polys) -> tuple[_np.ndarray, _np.ndarray]:
    """Polygons as one (sum n, 2) array of their vertices and the (N,) vertex counts."""
    counts = _np.fromiter(map(len, polys), dtype=_np.int64, count=len(polys))
    flat = _np.array(list(_chain.from_iterable(polys)), dtype=float).reshape(-1, 2)
    return flat, counts


def _pad_flat(flat: _np.ndarray, counts: _np.ndarray) -> _np.ndarray:
    """``_pad`` of polygons given as their vertices one after another (``_flatten``): in bulk."""
    first = _np.cumsum(counts) - counts
    k = int(counts.max())
    j = _np.minimum(_np.arange(k)[None, :], (counts - 1)[:, None])  # (N, K): the last vertex repeats
    return flat[first[:, None] + j]


def _convex_rings(flat: _np.ndarray, counts: _np.ndarray) -> _np.ndarray:
    """``geometry.is_convex`` of each ring given as its vertices one after another (``_flatten``),
    in bulk and by the same arithmetic: every turn of more than ``EPS`` has one sign."""
    n = len(counts)
    if n == 0:
        return _np.zeros(0, dtype=bool)
    first = _np.cumsum(counts) - counts
    ring = _np.repeat(_np.arange(n), counts)
    i = _np.arange(len(flat)) - first[ring]
    c = counts[ring]
    p0 = flat
    p1 = flat[first[ring] + (i + 1) % c]
    p2 = flat[first[ring] + (i + 2) % c]
    cross = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p1[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p1[:, 0])
    pos = _np.bincount(ring, weights=cross > geo.EPS, minlength=n)
    neg = _np.bincount(ring, weights=cross < -geo.EPS, minlength=n)
    return (pos == 0) | (neg == 0)


def _self_projections(flat: _np.ndarray, counts: _np.ndarray, m: int):
    """The padded pieces' axes (``_unit_normals`` of the edges of ``_pad_flat(flat, counts)``
    padded to ``m``, (B, m, 2)) and each piece's projection onto each of them, min and max ((B, m)
    each): in bulk over the pieces' own vertices and edges (sum of k * k products, not B * m * m).
    A padding row is a zero edge, the axis (1, 0): its projection is the piece's x; the last row
    is the closing edge."""
    b = len(counts)
    first = _np.cumsum(counts) - counts
    ring = _np.repeat(_np.arange(b), counts)  # (E,) the piece of each vertex / edge
    local = _np.arange(len(flat)) - first[ring]
    nxt = first[ring] + (local + 1) % counts[ring]
    axes = _unit_normals(flat[nxt] - flat)  # (E, 2): edge j of a piece, from vertex j to j + 1
    # every (edge, vertex) pair of one piece
    rep = counts[ring]
    e = _np.repeat(_np.arange(len(flat)), rep)
    pair_first = _np.cumsum(rep) - rep
    v = first[ring][e] + (_np.arange(len(e)) - pair_first[e])
    proj = axes[e, 0] * flat[v, 0] + axes[e, 1] * flat[v, 1]
    lo = _np.minimum.reduceat(proj, pair_first) if len(proj) else _np.zeros(0)
    hi = _np.maximum.reduceat(proj, pair_first) if len(proj) else _np.zeros(0)
    # the rows of the padded layout: edges 0..k-2 in place, the closing edge last, x between
    xmin = _np.minimum.reduceat(flat[:, 0], first) if b else _np.zeros(0)
    xmax = _np.maximum.reduceat(flat[:, 0], first) if b else _np.zeros(0)
    out_lo = _np.repeat(xmin[:, None], m, axis=1)
    out_hi = _np.repeat(xmax[:, None], m, axis=1)
    row = _np.where(local == counts[ring] - 1, m - 1, local)
    out_lo[ring, row] = lo
    out_hi[ring, row] = hi
    out_axes = _np.zeros((b, m, 2))
    out_axes[..., 0] = 1.0  # a zero edge's axis (``_unit_normals``)
    out_axes[ring, row] = axes
    return out_axes, out_lo, out_hi


def _unit_normals(edges: _np.ndarray) -> _np.ndarray:
    """Unit normals of edge vectors (..., 2); a zero edge gets the axis (1, 0) (any unit axis is a
    valid separating-axis candidate, so this never makes a check unsafe)."""
    n = _np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    norm = _np.sqrt(n[..., 0] ** 2 + n[..., 1] ** 2)
    bad = norm < 1e-300
    norm = _np.where(bad, 1.0, norm)
    n = n / norm[..., None]
    if bad.any():
        n[bad] = (1.0, 0.0)
    return n


@dataclass(frozen=True)
class PoseContacts:
    """What the exact check finds at one pose: is the footprint inside the wall, and which
    blocks (indices into ``world.blocks``) it touches or overlaps.  ``free`` is the pose rule."""
    inside_wall: bool
    blocks: tuple[int, ...]

    @property
    def free(self) -> bool:
        return self.inside_wall and not self.blocks


class MotionChecker:
    """Exact (translation) / provably conservative (rotation) continuous collision checks of
    robot motions, vectorised with numpy.

    ``motion_free(a, b)`` for one omnidirectional motion between poses (tuples or ``Pose``),
    ``motions_free(A, B)`` for many at once ((N, 3) arrays); ``pose_free(q)`` (a motion that
    does not move) and ``pose_contacts(q)`` (why a pose is not free) for poses.
    """

    def __init__(self, world: World, robot: Robot, *, rotation_tolerance: float = DEFAULT_ROTATION_TOLERANCE,
                 fast_path: bool = True, deadline: float | None = None, cache: bool = True):
        """``cache`` (default): the tables are shared with the last checkers made for the same
        geometry in this process (``_PREPARED``, keyed on the wall's, the blocks' and the robot's
        coordinates themselves, so an edited world is never answered from the cache)."""
        blocks = _flatten([b.points for b in world.blocks])  # every block's vertices in one array
        key = _geometry_key(world, robot, float(rotation_tolerance), fast_path, blocks) if cache else None
        done = _PREPARED.get(key) if key is not None else None
        if done is not None:
            _PREPARED.move_to_end(key)
            self.__dict__.update(done)
            self.world, self.robot, self.checks = world, robot, 0
            return
        self._prepare(world, robot, rotation_tolerance, fast_path, deadline, blocks)
        if key is not None:
            _PREPARED[key] = {k: v for k, v in self.__dict__.items() if k not in ("world", "robot", "checks")}
            while len(_PREPARED) > PREPARED_KEEP:
                _PREPARED.popitem(last=False)

    def _prepare(self, world, robot, rotation_tolerance, fast_path, deadline, blocks):
        def in_time():  # set-up (the convex decomposition) is bounded by the caller's deadline too
            if deadline is not None and clock.perf_counter() >= deadline:
                raise SetupTimeout("the time limit ran out while preparing the world")

        self.world = world
        self.robot = robot
        self.rotation_tolerance = float(rotation_tolerance)
        # --- the robot's convex pieces (robot frame)
        pieces = convex_pieces(robot.shape)
        self.robot_pieces = _pad(pieces)  # (R, K, 2)
        self.piece_radius = _np.sqrt((self.robot_pieces ** 2).sum(-1)).max(-1)  # (R,)
        self.radius = float(self.piece_radius.max())
        # largest rotation per sub-motion so that r * dtheta^2 / 8 <= tolerance
        self.max_dtheta = min(_math.pi / 4, _math.sqrt(8.0 * self.rotation_tolerance / max(self.radius, 1e-12)))
        # --- obstacles: blocks (strict) and, for a non-convex wall, the pieces outside it (touching allowed)
        # in bulk: every block's vertices in one array, the convex ones (most of a traced map's)
        # are their own piece with no per-vertex Python; the others are decomposed (``convex_pieces``)
        obs: list[list[tuple[float, float]]] = []  # the pieces outside a non-convex wall
        tol = simplify_tolerance(robot.shape)  # huge polygons are simplified, on the safe side
        in_time()
        bflat, bcounts = blocks
        bfirst = (_np.cumsum(bcounts) - bcounts).tolist()
        convex = _convex_rings(bflat, bcounts)
        as_is = convex & (bcounts <= MAX_PIECE_VERTICES) & (bcounts >= 3)
        whole = _np.flatnonzero(as_is)  # blocks that are one convex piece as they are
        parts, part_counts, part_owner = [bflat[_np.repeat(as_is, bcounts)]], [bcounts[whole]], whole.tolist()
        plain, plain_rings = [], []  # the non-convex blocks decomposed as they are: in bulk
        for i in _np.flatnonzero(~as_is).tolist():
            in_time()
            ring = bflat[bfirst[i]:bfirst[i] + int(bcounts[i])]
            big = simplified(ring, tol, grow=True) if len(ring) > SIMPLIFY_ABOVE else None
            if big is None and not convex[i]:
                plain.append(i)
                plain_rings.append(ring)
                continue
            # a convex block of many vertices (a fan), or a huge one simplified
            f, c = _flatten(convex_pieces(ring.tolist() if big is None else list(big.exterior.coords)[:-1]))
            parts.append(f)
            part_counts.append(c)
            part_owner.extend([i] * len(c))
        for i, (f, c) in zip(plain, nonconvex_pieces_many(plain_rings, in_time)):
            parts.append(f)
            part_counts.append(c)
            part_owner.extend([i] * len(c))
        in_time()
        wall_pts = [(float(x), float(y)) for x, y in world.wall.points]
        big = simplified(wall_pts, tol, grow=False)
        if big is not None:
            wall_pts = [(float(x), float(y)) for x, y in list(big.exterior.coords)[:-1]]
        in_time()
        wa = _np.asarray(wall_pts)
        self.wall_box = (wa[:, 0].min(), wa[:, 1].min(), wa[:, 0].max(), wa[:, 1].max())
        self.wall_convex = geo.is_convex(wall_pts)
        if self.wall_convex:
            ring = wa if geo.signed_area(wall_pts) > 0 else wa[::-1]
            e = _np.roll(ring, -1, axis=0) - ring
            # outward normals of a counter-clockwise ring: (ey, -ex)
            n = _np.stack([e[:, 1], -e[:, 0]], axis=1)
            keep = _np.hypot(n[:, 0], n[:, 1]) > 1e-15
            n, ring = n[keep], ring[keep]
            n = n / _np.hypot(n[:, 0], n[:, 1])[:, None]
            self.wall_normals = n  # (E, 2): inside means n . p <= c
            self.wall_offsets = (n * ring).sum(1)  # (E,)
        else:
            margin = 2.0 * self.radius + 1.0
            x0, y0, x1, y1 = self.wall_box
            outside = shapely.box(x0 - margin, y0 - margin, x1 + margin, y1 + margin).difference(
                geo.to_shapely(wall_pts))
            for part in shapely.get_parts(outside):
                obs.extend(geo.convex_decomposition(part, MAX_PIECE_VERTICES))
        # the pieces: the blocks' (``strict``: touching is a collision), then those outside the wall
        oflat, ocounts = _flatten(obs)
        flat = _np.concatenate([*parts, oflat])
        counts = _np.concatenate([*part_counts, ocounts])
        owner = part_owner + [-1] * len(ocounts)
        owner_a = _np.asarray(owner, dtype=_np.int64)
        strict = owner_a >= 0
        self.n_obstacles = len(counts)
        self.obs_owner = owner  # the block of each piece (-1: outside a non-convex wall)
        self.obs_counts = counts  # (B,): the vertices of each piece (``obs`` pads them)
        self.obs_tree = None
        if len(counts):
            self.obs = _pad_flat(flat, counts)  # (B, M, 2)
            # (B, M, 2) and (B, M): the same as _unit_normals(roll(obs, -1, axis=1) - obs) and its einsum
            self.obs_axes, self.obs_self_min, self.obs_self_max = _self_projections(flat, counts, self.obs.shape[1])
            self.obs_strict = _np.asarray(strict, dtype=bool)
            self.obs_box = _np.stack([self.obs[..., 0].min(1), self.obs[..., 1].min(1),
                                      self.obs[..., 0].max(1), self.obs[..., 1].max(1)], axis=1)
            # the broad phase of both paths: an STRtree over the pieces' boxes, queried with the box a
            # motion (or a batch of sub-motion hulls) sweeps, so a check's cost does not grow with
            # the world (a few pieces: a plain loop is cheaper than a query)
            self.obs_tree = shapely.STRtree(shapely.box(*self.obs_box.T)) if self.n_obstacles > BROAD_PHASE_MIN else None
        else:
            self.obs_tree = None
        self.checks = 0  # motions checked (statistics)
        # one motion at a time: plain Python with early exits over the few pieces near the motion
        # is faster than numpy; ``fast_path=False`` forces the numpy path (the tests compare both)
        self._fast = _FastPath(self) if fast_path else None

    # ------------------------------------------------------------------ configurations
    def poses_free(self, poses) -> _np.ndarray:
        """Vectorised ``is_free`` over an (N, 3) array of (x, y, theta)."""
        p = _np.asarray(poses, dtype=float).reshape(-1, 3)
        return self.motions_free(p, p)

    def pose_free(self, pose) -> bool:
        """Is the robot at ``pose`` free: the pose rule (``docs/spec/project-format.md``)."""
        q = _as3(pose)
        return bool(self.motions_free(q[None], q[None])[0])

    def pose_contacts(self, pose) -> PoseContacts:
        """Why ``pose`` is or is not free, by the same arithmetic as ``pose_free`` (its
        ``free`` is ``pose_free(pose)``): inside the wall?  which blocks are hit?"""
        fast = self._fast
        if fast is None:  # fast_path=False: the same plain-Python checks, made once for this
            fast = self.__dict__.get("_contacts_path") or self.__dict__.setdefault("_contacts_path", _FastPath(self))
        x, y, th = (float(v) for v in _as3(pose))
        return fast.pose_contacts(x, y, th)

    # ------------------------------------------------------------------ motions
    def motion_free(self, a, b) -> bool:
        """Is the omnidirectional motion from pose ``a`` to pose ``b`` free (continuously)?"""
        if self._fast is not None:
            self.checks += 1
            if isinstance(a, Pose):
                a = (a.x, a.y, a.theta)
            if isinstance(b, Pose):
                b = (b.x, b.y, b.theta)
            return self._fast.motion_free(float(a[0]), float(a[1]), float(a[2]), float(b[0]), float(b[1]), float(b[2]))
        return bool(self._motions_free(_as3(a)[None], _as3(b)[None])[0])

    def rotation_free(self, x: float, y: float, theta0: float, theta1: float) -> bool:
        """Turning in place at (x, y) from ``theta0`` to ``theta1`` the shorter way round."""
        return self.motion_free((x, y, theta0), (x, y, theta1))

    def all_free(self, A, B) -> bool:
        """Are all motions A[i] -> B[i] free?  (Stops at the first that is not, for a few motions.)"""
        A = _np.asarray(A, dtype=float).reshape(-1, 3)
        B = _np.asarray(B, dtype=float).reshape(-1, 3)
        if self._fast is not None and len(A) <= FAST_BATCH:
            f = self._fast.motion_free
            self.checks += len(A)
            return all(f(*a, *b) for a, b in zip(A.tolist(), B.tolist()))
        return bool(self._motions_free(A, B).all())

    def motions_free(self, A, B) -> _np.ndarray:
        """For (N, 3) arrays of start and end poses: which motions are free (bool (N,))."""
        A = _np.asarray(A, dtype=float).reshape(-1, 3)
        B = _np.asarray(B, dtype=float).reshape(-1, 3)
        if self._fast is not None and 0 < len(A) <= FAST_BATCH:
            f = self._fast.motion_free
            self.checks += len(A)
            return _np.array([f(*a, *b) for a, b in zip(A.tolist(), B.tolist())], dtype=bool)
        return self._motions_free(A, B)

    def _motions_free(self, A: _np.ndarray, B: _np.ndarray) -> _np.ndarray:
        n = len(A)
        self.checks += n
        if n == 0:
            return _np.zeros(0, dtype=bool)
        dth = _angles.diff(A[:, 2], B[:, 2])
        S = _np.maximum(1, _np.ceil(_np.abs(dth) / self.max_dtheta - 1e-12)).astype(int)
        # sub-motions: motion index, t0, t1
        if S.max() == 1:
            mi = _np.arange(n)
            P0, P1, sub_dth = A, _np.column_stack([B[:, :2], A[:, 2] + dth]), dth
        else:
            mi = _np.repeat(_np.arange(n), S)
            first = _np.cumsum(S) - S
            k = _np.arange(len(mi)) - first[mi]
            t0 = k / S[mi]
            t1 = (k + 1) / S[mi]
            D = _np.column_stack([B[:, :2] - A[:, :2], dth])[mi]
            P0 = A[mi] + D * t0[:, None]
            P1 = A[mi] + D * t1[:, None]
            sub_dth = D[:, 2] / S[mi]
        return ~_np.bincount(mi, weights=self._sub_collides(P0, P1, sub_dth), minlength=n).astype(bool)

    # ------------------------------------------------------------------ the core
    def _place(self, P: _np.ndarray) -> _np.ndarray:
        """Robot pieces at poses P (T, 3) -> (T, R, K, 2)."""
        c, s = _np.cos(P[:, 2]), _np.sin(P[:, 2])
        px, py = self.robot_pieces[None, :, :, 0], self.robot_pieces[None, :, :, 1]
        x = P[:, 0, None, None] + c[:, None, None] * px - s[:, None, None] * py
        y = P[:, 1, None, None] + s[:, None, None] * px + c[:, None, None] * py
        return _np.stack([x, y], axis=-1)

    def _sub_collides(self, P0: _np.ndarray, P1: _np.ndarray, sub_dth: _np.ndarray) -> _np.ndarray:
        """Per sub-motion: 1.0 when it may collide, else 0.0."""
        T = len(P0)
        V0 = self._place(P0)  # (T, R, K, 2)
        V1 = self._place(P1)
        R, K = V0.shape[1], V0.shape[2]
        H = _np.concatenate([V0, V1], axis=2)  # (T, R, 2K, 2): the hull's points
        delta = (self.piece_radius[None, :] * (sub_dth[:, None] ** 2) / 8.0)  # (T, R)
        out = _np.zeros(T)
        # --- wall
        hx, hy = H[..., 0], H[..., 1]
        x0, y0, x1, y1 = self.wall_box
        d = delta[..., None] - MOTION_EPS
        outside = ((hx - x0 < d) | (x1 - hx < d) | (hy - y0 < d) | (y1 - hy < d)).any(axis=(1, 2))
        if self.wall_convex:
            # every hull point at least delta inside every wall half-plane
            slack = self.wall_offsets[None, None, None, :] - _np.einsum("trvj,ej->trve", H, self.wall_normals)
            outside |= (slack < d[..., None]).any(axis=(1, 2, 3))
        out[outside] = 1.0
        if self.n_obstacles == 0:
            return out
        # --- broad phase: hull boxes (grown by delta) against obstacle boxes
        hb = _np.stack([hx.min(-1) - delta, hy.min(-1) - delta, hx.max(-1) + delta, hy.max(-1) + delta], axis=-1)
        hb = hb.reshape(T * R, 4)
        if self.obs_tree is not None:
            hi, bi = self.obs_tree.query(shapely.box(*hb.T), predicate="intersects")
        else:
            ob = self.obs_box
            hit = ((hb[:, None, 0] <= ob[None, :, 2]) & (ob[None, :, 0] <= hb[:, None, 2])
                   & (hb[:, None, 1] <= ob[None, :, 3]) & (ob[None, :, 1] <= hb[:, None, 3]))
            hi, bi = _np.nonzero(hit)
        if len(hi) == 0:
            return out
        keep = out[hi // R] == 0
        hi, bi = hi[keep], bi[keep]
        if len(hi) == 0:
            return out
        # --- narrow phase: separating axes on the candidate pairs
        ti = hi // R
        Hf = H.reshape(T * R, 2 * K, 2)
        V0f, V1f = V0.reshape(T * R, K, 2), V1.reshape(T * R, K, 2)
        uniq, inv = _np.unique(hi, return_inverse=True)
        # candidate axes of each hull: end-piece edges; for moving hulls also every bridge
        e0 = _np.roll(V0f[uniq], -1, axis=1) - V0f[uniq]
        # (the bridges V1[j] - V0[i] include every hull edge that joins the two ends; for a pure
        # translation they include the motion direction itself, so the test is exact)
        bridges = (V1f[uniq][:, None, :, :] - V0f[uniq][:, :, None, :]).reshape(len(uniq), K * K, 2)
        e1 = _np.roll(V1f[uniq], -1, axis=1) - V1f[uniq]
        edges = _np.concatenate([e0, e1, bridges], axis=1)
        axes = _unit_normals(edges)  # (U, A, 2)
        hp = _np.einsum("uaj,uvj->uav", axes, Hf[uniq])
        h_min, h_max = hp.min(-1), hp.max(-1)  # (U, A)
        ax = axes[inv]  # (P, A, 2)
        op = _np.einsum("paj,pmj->pam", ax, self.obs[bi])
        gap1 = _np.maximum(op.min(-1) - h_max[inv], h_min[inv] - op.max(-1)).max(-1)  # (P,)
        hp2 = _np.einsum("pmj,pvj->pmv", self.obs_axes[bi], Hf[hi])
        gap2 = _np.maximum(self.obs_self_min[bi] - hp2.max(-1), hp2.min(-1) - self.obs_self_max[bi]).max(-1)
        gap = _np.maximum(gap1, gap2)
        dl = delta.reshape(T * R)[hi]
        strict = self.obs_strict[bi]
        bad = _np.where(strict, gap <= dl + MOTION_EPS, gap < dl - MOTION_EPS)
        if bad.any():
            out[_np.unique(ti[bad])] = 1.0
        return out


_box = shapely.box


def _as3(p) -> _np.ndarray:
    if isinstance(p, Pose):
        return _np.array([p.x, p.y, p.theta], dtype=float)
    return _np.asarray(p, dtype=float).reshape(3)


class ShapelyPoseReference:
    """A slow, independent cross-check of the pose rule with shapely's exact predicates (used by
    the tests): inside when the wall covers the footprint, a block hit when it intersects it."""

    def __init__(self, world: World, robot: Robot):
        self.world, self.robot = world, robot
        self.wall = geo.to_shapely(world.wall.points)
        shapely.prepare(self.wall)
        self.blocks = [geo.to_shapely(b.points) for b in world.blocks]
        for b in self.blocks:
            shapely.prepare(b)
        self.tree = shapely.STRtree(self.blocks) if self.blocks else None

    def footprint(self, pose: Pose):
        return geo.to_shapely(self.robot.footprint_at(pose))

    def inside_wall(self, pose: Pose) -> bool:
        return bool(self.wall.covers(self.footprint(pose)))

    def colliding_blocks(self, pose: Pose) -> list[int]:
        if self.tree is None:
            return []
        return sorted(int(i) for i in self.tree.query(self.footprint(pose), predicate="intersects"))

    def is_free(self, pose: Pose) -> bool:
        return self.inside_wall(pose) and not self.colliding_blocks(pose)


def motion_free_reference(world: World, robot: Robot, a, b, *, samples_per_radian: float = 200.0) -> bool:
    """A slow, independent cross-check with shapely (used by the tests): translations by the
    exact swept hull of each convex piece; rotations by hulls of many small sub-motions grown by
    the arc bound."""
    a, b = _as3(a), _as3(b)
    wall = geo.to_shapely(world.wall.points)
    blocks = [geo.to_shapely(x.points) for x in world.blocks]
    dth = _angles.diff(a[2], b[2])
    n = max(1, int(_math.ceil(abs(dth) * samples_per_radian)))
    pieces = convex_pieces(robot.shape)
    for k in range(n):
        p0 = a + (_np.array([*(b[:2] - a[:2]), dth])) * (k / n)
        p1 = a + (_np.array([*(b[:2] - a[:2]), dth])) * ((k + 1) / n)
        for piece in pieces:
            r = max(_math.hypot(x, y) for x, y in piece)
            delta = r * (dth / n) ** 2 / 8.0
            pts = geo.place(piece, *p0) + geo.place(piece, *p1)
            hull = shapely.MultiPoint(pts).convex_hull
            if delta > 0:
                hull = hull.buffer(delta * 1.01, join_style="mitre", mitre_limit=10.0)
            if not wall.covers(hull):
                return False
            if any(hull.intersects(blk) for blk in blocks):
                return False
    return True


def _distinct_axes(axes: list) -> list:
    """The axes (ux, uy, ...) without those parallel to an earlier one: an axis and its opposite
    separate alike (the gap is symmetric), and leaving an axis out can only make the separating
    test fail more often (safe), so a rectangle's four edge normals are two tests."""
    out = []
    for a in axes:
        ux, uy = a[0], a[1]
        if all(abs(ux * b[1] - uy * b[0]) > 1e-12 for b in out):
            out.append(a)
    return out


def _hull_axes(points: list) -> list:
    """Unit normals of the edges of the convex hull of ``points`` (Andrew's monotone chain; two
    or more points).  Parallel edges give one axis (``_distinct_axes``)."""
    pts = sorted(set(points))
    if len(pts) < 2:
        return [(1.0, 0.0)]

    def half(seq):
        h = []
        for p in seq:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (p[1] - h[-2][1])
                                   - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])) <= 0.0:
                h.pop()
            h.append(p)
        return h
    ring = half(pts)[:-1] + half(reversed(pts))[:-1]
    out = []
    for i in range(len(ring)):
        (x0, y0), (x1, y1) = ring[i], ring[(i + 1) % len(ring)]
        ex, ey = x1 - x0, y1 - y0
        n = _math.hypot(ex, ey)
        if n > 1e-15:
            ux, uy = -ey / n, ex / n
            if all(abs(ux * b[1] - uy * b[0]) > 1e-12 for b in out):
                out.append((ux, uy))
    return out or [(1.0, 0.0)]


class _Rows(dict):
    """The fast path's table of obstacle pieces, piece index -> (x0, y0, x1, y1, vertices, axes,
    strict), each row made from the numpy tables on first use (a dict: looking a made row up
    costs what a list's index does).  Only indexing is meant (the STRtree gives the indices).

    A row holds the piece's own vertices (not ``obs``'s padding: a repeated vertex changes no
    projection) and its own edges' axes (``lo``, ``hi``: the piece's projection), the padding's
    zero edges -- each the axis (1, 0) -- once, and of parallel axes the first (``_distinct_axes``);
    an axis-aligned piece has no axes (its SAT test is the box test)."""

    __slots__ = ("_obs", "_axes", "_lo", "_hi", "_box", "_strict", "_counts", "_aligned", "_k")

    def __init__(self, mc: "MotionChecker"):
        super().__init__()
        self._obs, self._box, self._strict, self._counts = mc.obs, mc.obs_box, mc.obs_strict, mc.obs_counts
        self._axes, self._lo, self._hi = mc.obs_axes, mc.obs_self_min, mc.obs_self_max
        # an axis-aligned obstacle's own axes are x and y: its SAT test is the box test
        self._aligned = (_np.abs(mc.obs_axes[..., 0] * mc.obs_axes[..., 1]) < 1e-15).all(-1)
        self._k = mc.obs.shape[1]

    def __missing__(self, b: int):
        k, m = int(self._counts[b]), self._k
        if self._aligned[b]:
            axes = []
        else:  # ax, ay, lo, hi: the real edges, one zero edge of the padding, the closing edge
            axes = [(ax, ay, lo, hi) for (ax, ay), lo, hi in zip(self._axes[b].tolist(), self._lo[b].tolist(),
                                                                  self._hi[b].tolist())]
            if k < m:
                axes = axes[:k] + axes[m - 1:]
            axes = _distinct_axes(axes)  # an axis parallel to an earlier one of its piece: left out
        row = (*self._box[b].tolist(), self._obs[b, :k].tolist(), axes, bool(self._strict[b]))
        self[b] = row
        return row


class _FastPath:
    """The same checks as ``MotionChecker._sub_collides`` for one motion at a time, in plain
    Python with early exits (faster than numpy for one motion against a few obstacles)."""

    def __init__(self, mc: "MotionChecker"):
        self.max_dtheta = mc.max_dtheta
        # the capsule radius: the robot radius plus the largest rotation margin
        self.radius = float(mc.radius) + mc.rotation_tolerance + 1e-6
        self.pieces = []
        for piece, r in zip(convex_pieces(mc.robot.shape), mc.piece_radius):
            pts = [(float(x), float(y)) for x, y in piece]
            normals = []
            for i in range(len(pts)):
                ex, ey = pts[(i + 1) % len(pts)][0] - pts[i][0], pts[(i + 1) % len(pts)][1] - pts[i][1]
                n = _math.hypot(ex, ey)
                if n > 1e-15:
                    normals.append((-ey / n, ex / n))
            self.pieces.append((pts, _distinct_axes(normals), float(r)))
        self.wall_convex = mc.wall_convex
        self.wall_box = tuple(float(v) for v in mc.wall_box)
        self.halfplanes = ([(float(n[0]), float(n[1]), float(c)) for n, c in zip(mc.wall_normals, mc.wall_offsets)]
                           if mc.wall_convex else [])
        self.obstacles = []
        self.owner = list(mc.obs_owner)
        self.tree = mc.obs_tree
        self.circles = []  # per piece: (centre x, centre y, radius) of a circle around it
        if mc.n_obstacles:
            # the tables in bulk: numpy over all pieces; a piece's row of Python numbers (what the
            # checks loop over) is made when a check first meets the piece (``_Rows``): set-up is
            # part of every plan's time, and a search meets few of a big map's pieces
            box = mc.obs_box
            cc = _np.stack([(box[:, 0] + box[:, 2]) / 2, (box[:, 1] + box[:, 3]) / 2], axis=1)  # (B, 2)
            # padding repeats a vertex: it changes no maximum
            rad = _np.sqrt(((mc.obs - cc[:, None, :]) ** 2).sum(-1)).max(-1) + 1e-9
            self.circles = _np.column_stack([cc, rad]).tolist()
            rows = _Rows(mc)
            # without the STRtree the checks go through every piece (a few): all rows now, a list
            self.obstacles = rows if self.tree is not None else [rows[b] for b in range(mc.n_obstacles)]

    def pose_contacts(self, x: float, y: float, th: float) -> PoseContacts:
        """``motion_free(x, y, th, x, y, th)`` taken apart: the wall (and the pieces outside a
        non-convex wall) at once, then each block's pieces on their own.  The broad phase only
        leaves out pieces whose box misses the footprint's, which ``_sub_free`` skips too."""
        R = self.radius
        if self.tree is None:
            near = [i for i, o in enumerate(self.obstacles)
                    if not (x + R < o[0] or o[2] < x - R or y + R < o[1] or o[3] < y - R)]
        else:
            near = sorted(self.tree.query(_box(x - R, y - R, x + R, y + R)).tolist())
        obstacles, owner = self.obstacles, self.owner
        outside = [obstacles[i] for i in near if owner[i] < 0]
        inside = self._sub_free(x, y, th, x, y, th, 0.0, 0.0, 0.0, outside, True)
        hit = sorted({owner[i] for i in near if owner[i] >= 0
                      and not self._sub_free(x, y, th, x, y, th, 0.0, 0.0, 0.0, [obstacles[i]], False)})
        return PoseContacts(bool(inside), tuple(hit))

    def motion_free(self, ax: float, ay: float, at: float, bx: float, by: float, bt: float) -> bool:
        dth = _angles.diff(at, bt)
        S = max(1, int(_math.ceil(abs(dth) / self.max_dtheta - 1e-12)))
        dx, dy = bx - ax, by - ay
        eps = MOTION_EPS
        # the whole motion stays within the robot radius R of the reference point's segment (a
        # capsule): obstacles whose box misses the capsule's box are out of the question, and a
        # capsule inside the convex wall needs no wall test
        R = self.radius
        cx0, cx1 = min(ax, bx) - R, max(ax, bx) + R
        cy0, cy1 = min(ay, by) - R, max(ay, by) + R
        obstacles = self.obstacles
        if self.tree is None:
            hits = [i for i, o in enumerate(obstacles) if not (cx1 < o[0] or o[2] < cx0 or cy1 < o[1] or o[3] < cy0)]
        else:
            hits = self.tree.query(_box(cx0, cy0, cx1, cy1)).tolist()
        L2 = dx * dx + dy * dy
        if L2 > 4.0 * R * R and len(hits) > 2:
            # a long motion: keep the pieces whose bounding circle comes within R of the
            # reference point's segment (the capsule; its box is much larger when diagonal)
            circles = self.circles
            near = []
            for i in hits:
                ox, oy, orad = circles[i]
                t = ((ox - ax) * dx + (oy - ay) * dy) / L2
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                ex, ey = ax + t * dx - ox, ay + t * dy - oy
                lim = R + orad
                d2 = ex * ex + ey * ey
                if d2 <= lim * lim:
                    near.append((d2 - orad * orad, i))
            # the pieces nearest the segment first: a colliding motion exits sooner
            near.sort()
            relevant = [obstacles[i] for _, i in near]
        else:
            relevant = [obstacles[i] for i in hits]
        wx0, wy0, wx1, wy1 = self.wall_box
        check_wall = True
        if self.wall_convex:
            lim_ok = True
            for nx, ny, c in self.halfplanes:
                lim = c - R - eps
                if nx * ax + ny * ay > lim or nx * bx + ny * by > lim:
                    lim_ok = False
                    break
            check_wall = not lim_ok
        elif cx0 > wx0 and cy0 > wy0 and cx1 < wx1 and cy1 < wy1:
            check_wall = False  # the pieces outside a non-convex wall are in ``relevant``
        if not relevant and not check_wall:
            return True
        sub = dth / S
        if S > 1 and not self._sub_free(bx, by, bt, bx, by, bt, 0.0, 0.0, 0.0, relevant, check_wall):
            return False  # the end pose first: a cheap, frequent reason to fail
        for k in range(S):
            t0, t1 = k / S, (k + 1) / S
            if not self._sub_free(ax + dx * t0, ay + dy * t0, at + dth * t0, ax + dx * t1, ay + dy * t1,
                                  at + dth * t1, sub, dx / S, dy / S, relevant, check_wall):
                return False
        return True

    def _sub_free(self, x0, y0, th0, x1, y1, th1, sub, ddx, ddy, relevant, check_wall) -> bool:
        """One sub-motion (rotation ``sub``, translation (ddx, ddy)) against the relevant obstacles."""
        if sub == 0.0 and not check_wall:
            return self._translation_free(x0, y0, th0, ddx, ddy, relevant)
        cos, sin, hypot = _math.cos, _math.sin, _math.hypot
        eps = MOTION_EPS
        wx0, wy0, wx1, wy1 = self.wall_box
        c0, s0 = cos(th0), sin(th0)
        c1, s1 = (cos(th1), sin(th1)) if sub != 0.0 else (c0, s0)
        for pts, normals, r in self.pieces:
            delta = r * sub * sub / 8.0
            V0 = [(x0 + c0 * px - s0 * py, y0 + s0 * px + c0 * py) for px, py in pts]
            if sub == 0.0:
                V1 = [(x + ddx, y + ddy) for x, y in V0] if (ddx or ddy) else []
            else:
                V1 = [(x1 + c1 * px - s1 * py, y1 + s1 * px + c1 * py) for px, py in pts]
            H = V0 + V1
            xs = [p[0] for p in H]
            ys = [p[1] for p in H]
            hx0, hx1, hy0, hy1 = min(xs) - delta, max(xs) + delta, min(ys) - delta, max(ys) + delta
            if check_wall:
                if hx0 < wx0 - eps or hy0 < wy0 - eps or hx1 > wx1 + eps or hy1 > wy1 + eps:
                    return False
                for nx, ny, c in self.halfplanes:
                    lim = c - delta + eps
                    for x, y in H:
                        if nx * x + ny * y > lim:
                            return False
            hull_axes = None
            for ox0, oy0, ox1, oy1, verts, oaxes, strict in relevant:
                if hx1 < ox0 or ox1 < hx0 or hy1 < oy0 or oy1 < hy0:
                    continue
                need = delta + eps if strict else delta - eps
                if not oaxes:  # axis-aligned: hx0.. already include delta
                    if strict:
                        if ox0 - hx1 > eps or hx0 - ox1 > eps or oy0 - hy1 > eps or hy0 - oy1 > eps:
                            continue
                    elif ox0 - hx1 >= -eps or hx0 - ox1 >= -eps or oy0 - hy1 >= -eps or hy0 - oy1 >= -eps:
                        continue
                separated = False
                # the obstacle's own axes first (they often separate at once)
                for ux, uy, lo, hi in oaxes:
                    pmin = pmax = ux * H[0][0] + uy * H[0][1]
                    for x, y in H:
                        v = ux * x + uy * y
                        if v < pmin:
                            pmin = v
                        elif v > pmax:
                            pmax = v
                    g = max(lo - pmax, pmin - hi)
                    if (g > need) if strict else (g >= need):
                        separated = True
                        break
                if separated:
                    continue
                if hull_axes is None:
                    if sub != 0.0:
                        # a turning sub-motion: the edge normals of the hull of both end pieces
                        # (the exact set; the end pieces' edges and every bridge hold them all)
                        hull_axes = _hull_axes(H)
                    else:
                        hull_axes = [(c0 * nx - s0 * ny, s0 * nx + c0 * ny) for nx, ny in normals]
                        n = hypot(ddx, ddy)
                        if n > 1e-15:
                            hull_axes.append((-ddy / n, ddx / n))
                for ux, uy in hull_axes:
                    hmin = hmax = ux * H[0][0] + uy * H[0][1]
                    for x, y in H:
                        v = ux * x + uy * y
                        if v < hmin:
                            hmin = v
                        elif v > hmax:
                            hmax = v
                    omin = omax = ux * verts[0][0] + uy * verts[0][1]
                    for x, y in verts:
                        v = ux * x + uy * y
                        if v < omin:
                            omin = v
                        elif v > omax:
                            omax = v
                    g = max(omin - hmax, hmin - omax)
                    if (g > need) if strict else (g >= need):
                        separated = True
                        break
                if not separated:
                    return False
        return True

    def _translation_free(self, x0, y0, th0, ddx, ddy, relevant) -> bool:
        """``_sub_free`` of a translation by (ddx, ddy) at heading th0 (or a pose: (0, 0)), the wall
        not in question: the swept hull of a convex piece is the piece's Minkowski sum with the
        segment, so its projection on an axis u is the piece's, stretched by u . d on one side,
        and its axes are the piece's normals and the segment's normal.  The same tests as
        ``_sub_free``, on half the points."""
        eps = MOTION_EPS
        c0, s0 = _math.cos(th0), _math.sin(th0)
        dlen = _math.hypot(ddx, ddy)
        bx, by = (-ddy / dlen, ddx / dlen) if dlen > 1e-15 else (0.0, 0.0)
        for pts, normals, r in self.pieces:
            V = [(x0 + c0 * px - s0 * py, y0 + s0 * px + c0 * py) for px, py in pts]
            xs = [p[0] for p in V]
            ys = [p[1] for p in V]
            hx0, hx1, hy0, hy1 = min(xs), max(xs), min(ys), max(ys)
            if ddx < 0.0:
                hx0 += ddx
            else:
                hx1 += ddx
            if ddy < 0.0:
                hy0 += ddy
            else:
                hy1 += ddy
            hull_axes = None
            for ox0, oy0, ox1, oy1, verts, oaxes, strict in relevant:
                if hx1 < ox0 or ox1 < hx0 or hy1 < oy0 or oy1 < hy0:
                    continue
                need = eps if strict else -eps
                if not oaxes:  # axis-aligned: the box test
                    if strict:
                        if ox0 - hx1 > eps or hx0 - ox1 > eps or oy0 - hy1 > eps or hy0 - oy1 > eps:
                            continue
                    elif ox0 - hx1 >= -eps or hx0 - ox1 >= -eps or oy0 - hy1 >= -eps or hy0 - oy1 >= -eps:
                        continue
                separated = False
                for ux, uy, lo, hi in oaxes:
                    pmin = pmax = ux * V[0][0] + uy * V[0][1]
                    for x, y in V:
                        v = ux * x + uy * y
                        if v < pmin:
                            pmin = v
                        elif v > pmax:
                            pmax = v
                    sd = ux * ddx + uy * ddy
                    if sd < 0.0:
                        pmin += sd
                    else:
                        pmax += sd
                    g = max(lo - pmax, pmin - hi)
                    if (g > need) if strict else (g >= need):
                        separated = True
                        break
                if separated:
                    continue
                if hull_axes is None:
                    hull_axes = [(c0 * nx - s0 * ny, s0 * nx + c0 * ny) for nx, ny in normals]
                    if dlen > 1e-15:
                        hull_axes.append((bx, by))
                for ux, uy in hull_axes:
                    hmin = hmax = ux * V[0][0] + uy * V[0][1]
                    for x, y in V:
                        v = ux * x + uy * y
                        if v < hmin:
                            hmin = v
                        elif v > hmax:
                            hmax = v
                    sd = ux * ddx + uy * ddy
                    if sd < 0.0:
                        hmin += sd
                    else:
                        hmax += sd
                    omin = omax = ux * verts[0][0] + uy * verts[0][1]
                    for x, y in verts:
                        v = ux * x + uy * y
                        if v < omin:
                            omin = v
                        elif v > omax:
                            omax = v
                    g = max(omin - hmax, hmin - omax)
                    if (g > need) if strict else (g >= need):
                        separated = True
                        break
                if not separated:
                    return False
        return True
