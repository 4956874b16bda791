"""Triangle meshes of the pseudo-3D scene, built from the 2D model (numpy + shapely, no Qt).

The world is planned in 2D and shown in 3D: every polygon is extruded to its height.  Caps of
non-convex polygons (and of the wall band, which has a hole) are triangulated with shapely's
constrained Delaunay triangulation, so an L-shaped block gets an L-shaped roof.

Shading is done here, per face, with a fixed "sun" (``LIGHT``), so that the scene reads as 3D
whatever shader draws it and the same face always has the same colour.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.polygon import orient

Points = Sequence[tuple[float, float]]

#: direction towards the light (world frame), normalised below
LIGHT = np.array([0.45, 0.3, 0.85])
LIGHT = LIGHT / np.linalg.norm(LIGHT)
AMBIENT = 0.45


@dataclass
class Mesh:
    """Triangles with one colour per face: ``vertices`` (N,3), ``faces`` (M,3) int, ``colors`` (M,4)."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray

    @property
    def face_count(self) -> int:
        return int(len(self.faces))

    def normals(self) -> np.ndarray:
        return face_normals(self.vertices, self.faces)


def parse_color(text: str | None, default=(0.63, 0.63, 0.63, 1.0)) -> tuple[float, float, float, float]:
    """``#rrggbb`` or ``#rrggbbaa`` as RGBA floats in 0..1 (``default`` when missing or bad)."""
    if not text or not text.startswith("#") or len(text) not in (7, 9):
        return tuple(default)  # type: ignore[return-value]
    try:
        v = [int(text[i:i + 2], 16) / 255.0 for i in range(1, len(text), 2)]
    except ValueError:
        return tuple(default)  # type: ignore[return-value]
    if len(v) == 3:
        v.append(1.0)
    return tuple(v)  # type: ignore[return-value]


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    if len(faces) == 0:
        return np.zeros((0, 3))
    v = vertices[faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    length[length == 0] = 1.0
    return n / length


def shade(vertices: np.ndarray, faces: np.ndarray, rgba: Sequence[float], *, ambient: float = AMBIENT) -> np.ndarray:
    """Per-face colours lit by ``LIGHT``: ambient + diffuse (faces seen from both sides)."""
    n = face_normals(vertices, faces)
    diffuse = np.abs(n @ LIGHT)
    k = ambient + (1.0 - ambient) * diffuse
    base = np.asarray(rgba, dtype=float)
    out = np.empty((len(faces), 4))
    out[:, :3] = np.clip(base[:3][None, :] * k[:, None], 0.0, 1.0)
    out[:, 3] = base[3]
    return out


# --------------------------------------------------------------------------- triangulation

def triangulate(poly: ShapelyPolygon) -> np.ndarray:
    """Triangles (K,3,2) covering ``poly`` (holes and non-convex outlines respected), CCW."""
    if poly.is_empty or poly.area <= 0:
        return np.zeros((0, 3, 2))
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    parts = [g for g in shapely.get_parts(poly) if isinstance(g, ShapelyPolygon) and g.area > 0]
    tris = []
    for part in parts:
        if shapely.get_num_coordinates(part) > LARGE_POLYGON:
            tris.append(_large_triangles(part))
            continue
        cdt = shapely.constrained_delaunay_triangles(part)
        t = shapely.get_parts(cdt)
        if len(t) == 0:
            continue
        coords = shapely.get_coordinates(t).reshape(len(t), 4, 2)[:, :3, :]
        tris.append(coords)
    if not tris:
        return np.zeros((0, 3, 2))
    tri = np.concatenate(tris)
    # make every triangle counter-clockwise (normal +z)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flip = cross < 0
    tri[flip] = tri[flip][:, ::-1]
    return tri[np.abs(cross) > 1e-15]


#: above this many vertices a polygon's triangulation is GEOS's plain Delaunay triangulation of its
#: vertices, the triangles whose centroid is inside kept (O(n log n); the constrained one grows
#: about quadratically: 150 000 vertices took minutes).  Edges shorter than the polygon's
#: features (a scanned wall's noise) make it match the polygon but for slivers at concave spots.
LARGE_POLYGON = 4000


def _large_triangles(part: ShapelyPolygon) -> np.ndarray:
    t = shapely.get_parts(shapely.delaunay_triangles(shapely.MultiPoint(shapely.get_coordinates(part))))
    if len(t) == 0:
        return np.zeros((0, 3, 2))
    coords = shapely.get_coordinates(t).reshape(len(t), 4, 2)[:, :3, :]
    c = coords.mean(axis=1)
    shapely.prepare(part)
    return coords[shapely.contains_xy(part, c[:, 0], c[:, 1])]


def _as_polygon(points_or_poly) -> ShapelyPolygon:
    if isinstance(points_or_poly, shapely.Geometry):
        return points_or_poly
    return ShapelyPolygon([(float(x), float(y)) for x, y in points_or_poly])


def flat(points_or_poly, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat polygon at height ``z`` (facing up): vertices, faces."""
    tri = triangulate(_as_polygon(points_or_poly))
    k = len(tri)
    verts = np.zeros((k * 3, 3))
    verts[:, :2] = tri.reshape(-1, 2)
    verts[:, 2] = z
    return verts, np.arange(k * 3).reshape(k, 3)


def prism(points_or_poly, height: float, z0: float = 0.0, *, bottom: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """A polygon (or a shapely polygon with holes / a multipolygon) extruded from ``z0`` to
    ``z0 + height``: roof, sides (outward normals) and, when ``bottom``, a floor."""
    geom = _as_polygon(points_or_poly)
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    verts: list[np.ndarray] = []
    z1 = z0 + height
    tri = triangulate(geom)
    if len(tri):
        top = np.concatenate([tri.reshape(-1, 2), np.full((len(tri) * 3, 1), z1)], axis=1)
        verts.append(top)
        if bottom:
            bot = np.concatenate([tri[:, ::-1].reshape(-1, 2), np.full((len(tri) * 3, 1), z0)], axis=1)
            verts.append(bot)
    for part in shapely.get_parts(geom):
        if not isinstance(part, ShapelyPolygon) or part.is_empty:
            continue
        part = orient(part, 1.0)  # exterior CCW, holes CW: edge normals point out of the solid
        for ring in [part.exterior, *part.interiors]:
            c = np.asarray(ring.coords)[:, :2]
            a, b = c[:-1], c[1:]
            n = len(a)
            if n == 0:
                continue
            q = np.empty((n, 6, 3))
            q[:, 0, :2], q[:, 0, 2] = a, z0
            q[:, 1, :2], q[:, 1, 2] = b, z0
            q[:, 2, :2], q[:, 2, 2] = b, z1
            q[:, 3, :2], q[:, 3, 2] = a, z0
            q[:, 4, :2], q[:, 4, 2] = b, z1
            q[:, 5, :2], q[:, 5, 2] = a, z1
            verts.append(q.reshape(-1, 3))
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=int)
    v = np.concatenate(verts)
    return v, np.arange(len(v)).reshape(-1, 3)


def solid(points_or_poly, height: float, rgba, z0: float = 0.0) -> Mesh:
    v, f = prism(points_or_poly, height, z0)
    return Mesh(v, f, shade(v, f, rgba))


def wall_band(points: Points, thickness: float) -> ShapelyPolygon:
    """The wall as a band of ``thickness`` just outside the wall polygon's boundary: the
    simulation area inside stays free, and the band's inner face is the boundary itself."""
    poly = _as_polygon(points)
    if not poly.is_valid:
        poly = shapely.make_valid(poly)
    outer = poly.buffer(thickness, join_style="mitre", mitre_limit=3.0)
    return outer.difference(poly)


def wall_thickness(points: Points) -> float:
    xs = [p[0] for p in points] or [0.0]
    ys = [p[1] for p in points] or [0.0]
    extent = max(max(xs) - min(xs), max(ys) - min(ys), 1e-6)
    return float(min(max(0.01 * extent, 0.05), 0.3))


def place(vertices: np.ndarray, x: float, y: float, theta: float, z: float = 0.0) -> np.ndarray:
    """Vertices rotated by ``theta`` about z and moved to (x, y, z)."""
    c, s = math.cos(theta), math.sin(theta)
    out = vertices.copy()
    out[:, 0] = c * vertices[:, 0] - s * vertices[:, 1] + x
    out[:, 1] = s * vertices[:, 0] + c * vertices[:, 1] + y
    out[:, 2] = vertices[:, 2] + z
    return out


def robot_mesh(shape: Points, height: float, rgba, front_rgba=(0.85, 0.15, 0.1, 1.0)) -> Mesh:
    """The robot's footprint extruded to ``height`` in the robot frame, with a flat arrow on
    its roof pointing along +x (the heading)."""
    body = solid(shape, height, rgba)
    xs = [p[0] for p in shape]
    ys = [p[1] for p in shape]
    r = max(1e-3, min(max(xs) - min(xs), max(ys) - min(ys)) * 0.35)
    cx = (max(xs) + min(xs)) / 2
    cy = (max(ys) + min(ys)) / 2
    arrow = [(cx + r * 1.2, cy), (cx - r * 0.6, cy + r * 0.7), (cx - r * 0.3, cy), (cx - r * 0.6, cy - r * 0.7)]
    av, af = flat(arrow, height + 0.003)
    return merge([body, Mesh(av, af, np.tile(np.asarray(front_rgba, float), (len(af), 1)))])


def marker(pose_xy_theta, size: float, rgba, z: float = 0.004) -> Mesh:
    """A flat arrow on the floor at a configuration (start / goal marker)."""
    x, y, theta = pose_xy_theta
    s = size
    arrow = [(s, 0.0), (-0.6 * s, 0.6 * s), (-0.25 * s, 0.0), (-0.6 * s, -0.6 * s)]
    v, f = flat(arrow, 0.0)
    v = place(v, x, y, theta, z)
    return Mesh(v, f, np.tile(np.asarray(rgba, float), (len(f), 1)))


def merge(meshes: Iterable[Mesh]) -> Mesh:
    meshes = [m for m in meshes if m.face_count]
    if not meshes:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), np.zeros((0, 4)))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + o for m, o in zip(meshes, offsets)]),
        np.concatenate([m.colors for m in meshes]),
    )


def outline_segments(polygons: Iterable[tuple[Points, float]], z0: float = 0.0, *,
                     vertical: bool = True) -> np.ndarray:
    """Line segments (pairs of points, for GL 'lines' mode) of the top edges and (``vertical``) the
    vertical corner edges of extruded polygons: (2K, 3)."""
    segs = []
    for points, h in polygons:
        c = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(c) < 2:
            continue
        a, b = c, np.roll(c, -1, axis=0)
        for z in (z0 + h + 0.0015,):
            s = np.empty((len(c), 2, 3))
            s[:, 0, :2], s[:, 1, :2] = a, b
            s[:, :, 2] = z
            segs.append(s)
        if not vertical:
            continue
        v = np.empty((len(c), 2, 3))
        v[:, 0, :2] = v[:, 1, :2] = c
        v[:, 0, 2], v[:, 1, 2] = z0, z0 + h + 0.0015
        segs.append(v)
    if not segs:
        return np.zeros((0, 3))
    return np.concatenate(segs).reshape(-1, 3)


def mesh_from_trimesh(tm, rgba, scale: float = 1.0) -> Mesh:
    """A ``trimesh.Trimesh`` as a shaded :class:`Mesh` (scaled; its own colours are ignored)."""
    v = np.asarray(tm.vertices, dtype=float) * scale
    f = np.asarray(tm.faces, dtype=int)
    return Mesh(v, f, shade(v, f, rgba))


def load_model(data: bytes, name: str):
    """Load an OBJ/STL/PLY/OFF mesh from bytes with trimesh; raises ``ValueError`` with a
    readable message."""
    import io

    import trimesh

    ext = name.rsplit(".", 1)[-1].lower() if "." in name else ""
    if ext not in ("obj", "stl", "ply", "off", "glb", "gltf"):
        raise ValueError(f"{name}: unsupported model format {ext!r} (use OBJ or STL)")
    try:
        tm = trimesh.load(io.BytesIO(data), file_type=ext, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds
        raise ValueError(f"{name}: cannot read the model: {e}") from None
    if tm is None or not hasattr(tm, "faces") or len(tm.faces) == 0:
        raise ValueError(f"{name}: the model has no triangles")
    return tm


# --------------------------------------------------------------------------- the world's meshes

class BuildCancelled(Exception):
    """The scene's build was cancelled (the view's Cancel button, or a newer build)."""


@dataclass
class WorldMeshes:
    """Everything of a world's scene that takes time to compute, computed off the GUI thread:
    the floor (None when the floor is textured), the wall band, one mesh per block, the blocks
    merged (when ``merge``), the blocks' outline segments, and the problems met."""

    floor: Mesh | None
    wall: Mesh | None
    blocks: list[Mesh]
    merged: Mesh | None
    outline: np.ndarray
    problems: list[str]
    #: which block edges ``outline`` holds: "all", "top" (no vertical edges) or "none" (over the budget)
    outline_kind: str = "all"
    #: the merged blocks as one tiled, shared-vertex :class:`FlatMesh` (``merge`` and ``flat_blocks``; else None)
    flat: "FlatMesh | None" = None


#: at most this many line vertices of block outlines are drawn: llvmpipe draws lines slowly (about
#: 60 ms a frame for the 135 000 of a 2048-cell SLAM map, more than its 90 000 triangles).  Above it
#: the vertical edges go first, then the top edges: the per-face shading still shows every face.
OUTLINE_BUDGET = 40_000


def world_meshes(world, *, wall_rgba, block_rgbas: Sequence, floor_rgba=None, merge: bool = False,
                 progress=None, cancelled=None, outline_budget: int | None = OUTLINE_BUDGET,
                 flat_blocks: bool = False) -> WorldMeshes:
    """The meshes of ``world`` (plain numpy and shapely: safe in a worker thread).

    ``block_rgbas[i]`` is block i's colour; ``floor_rgba`` None leaves the floor out (it is
    textured); ``progress(done, total)`` is called now and then and ``cancelled()`` asked as
    often (True raises :class:`BuildCancelled`).  With ``merge`` and ``flat_blocks`` the merged blocks come as
    one tiled :class:`FlatMesh` (``flat``; ``merged`` is then None), else as one :class:`Mesh` (``merged``)."""
    problems: list[str] = []
    n = len(world.blocks)
    total = n + 3
    step = max(1, n // 100)

    def tick(done: int) -> None:
        if cancelled is not None and cancelled():
            raise BuildCancelled()
        if progress is not None:
            progress(done, total)

    tick(0)
    wall = world.wall
    floor_mesh = wall_mesh = None
    if len(wall.points) >= 3:
        if floor_rgba is not None:
            try:
                v, f = flat(_as_polygon(wall.points), 0.0)
                floor_mesh = Mesh(v, f, np.tile(np.asarray(floor_rgba, float), (len(f), 1)))
            except Exception as e:  # a broken polygon must not break the view
                problems.append(f'wall "{wall.name}": the floor cannot be drawn: {e}')
        tick(1)
        try:
            band = wall_band(wall.points, wall_thickness(wall.points))
            wall_mesh = solid(band, wall.height, wall_rgba)
        except Exception as e:
            problems.append(f'wall "{wall.name}": cannot be drawn: {e}')
    tick(2)
    meshes: list[Mesh] = []
    chunk = max(step, 500)
    flat_mesh = None
    if merge and flat_blocks:  # vectorised in chunks per tile: a check for Cancel between them
        meshes, flat_mesh = tiled_blocks(world.blocks, block_rgbas, problems=problems,
                                         tick=lambda done: tick(3 + done), chunk=chunk)
    else:
        for start in range(0, n, chunk):  # vectorised in chunks: a check for Cancel between them
            part = world.blocks[start:start + chunk]
            meshes.extend(prisms([b.points for b in part], [b.height for b in part], block_rgbas[start:start + chunk],
                                 names=[b.name for b in part], problems=problems))
            tick(3 + start + len(part))
    merged = merge_meshes(meshes) if merge and not flat_blocks else None
    edged = [(s.points, s.height) for s in world.blocks if len(s.points) >= 2]
    corners = sum(len(p) for p, _ in edged)
    if outline_budget is None or 4 * corners <= outline_budget:
        kind, segs = "all", outline_segments(edged)
    elif 2 * corners <= outline_budget:
        kind, segs = "top", outline_segments(edged, vertical=False)
    else:
        kind, segs = "none", np.zeros((0, 3))
    tick(total)
    return WorldMeshes(floor_mesh, wall_mesh, meshes, merged, segs, problems, kind, flat_mesh)


merge_meshes = merge


def prisms(polygons: Sequence[Points], heights: Sequence[float], rgbas: Sequence, *, names=None,
           problems: list[str] | None = None, flat_out: list | None = None) -> list[Mesh]:
    """Many polygons extruded at once, as :func:`solid` makes them one by one (roof, then the
    sides with outward normals, shaded): one vectorised pass of shapely's triangulation and numpy
    for all the valid polygons, :func:`solid` for the rest (self-intersecting ones, repaired).
    With ``flat_out`` (a list) the same prisms merged into one :class:`FlatMesh` are appended to it
    (see :func:`flat_prisms`), from the same triangulation."""
    n = len(polygons)
    out: list[Mesh | None] = [None] * n
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), np.zeros((0, 4)))
    lens = np.array([len(p) for p in polygons], dtype=int)
    use = np.nonzero(lens >= 3)[0]
    for i in np.nonzero(lens < 3)[0]:
        out[i] = empty
    if len(use):
        coords = np.concatenate([np.asarray(polygons[i], dtype=float).reshape(-1, 2) for i in use])
        finite = np.isfinite(coords).all(axis=1)
        owner = np.repeat(np.arange(len(use)), lens[use])
        bad_owner = np.zeros(len(use), dtype=bool)
        bad_owner[owner[~finite]] = True
        coords[~finite] = 0.0
        geoms = shapely.polygons(shapely.linearrings(coords, indices=owner))
        valid = shapely.is_valid(geoms) & ~bad_owner & (shapely.area(geoms) > 0)
        for k in np.nonzero(~valid)[0]:  # the slow, repairing way (or a message)
            i = use[k]
            try:
                out[i] = solid(polygons[i], heights[i], rgbas[i]) if not bad_owner[k] else empty
                if bad_owner[k] and problems is not None:
                    problems.append(f'block "{names[i] if names else i}": cannot be drawn: coordinates not finite')
            except Exception as e:
                if problems is not None:
                    problems.append(f'block "{names[i] if names else i}": cannot be drawn: {e}')
                out[i] = empty
        ok = np.nonzero(valid)[0]
        if len(ok):
            g = shapely.orient_polygons(geoms[ok], exterior_cw=False)  # holes clockwise: normals out
            h = np.asarray(heights, dtype=float)[use[ok]]
            # roofs: the constrained Delaunay triangulation of every polygon at once
            tris, tidx = shapely.get_parts(shapely.constrained_delaunay_triangles(g), return_index=True)
            tc = shapely.get_coordinates(tris).reshape(-1, 4, 2)[:, :3, :]
            a, b, c = tc[:, 0], tc[:, 1], tc[:, 2]
            cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
            flip = cross < 0
            tc[flip] = tc[flip][:, ::-1]
            keep = np.abs(cross) > 1e-15
            tc, tidx = tc[keep], tidx[keep]
            if flat_out is not None:
                base_ok = np.asarray([rgbas[i] for i in use[ok]], dtype=float).reshape(-1, 4)
                flat_out.append(_flat_valid_prisms(g, h, base_ok, roofs=(tc, tidx)))
            roof = np.concatenate([tc, h[tidx][:, None, None].repeat(3, axis=1)], axis=2)
            # sides: a quad (two triangles) per edge of every ring
            rings, ridx = shapely.get_rings(g, return_index=True)
            rc, cidx = shapely.get_coordinates(rings, return_index=True)
            same = cidx[:-1] == cidx[1:]
            p0, p1 = rc[:-1][same], rc[1:][same]
            sidx = ridx[cidx[:-1][same]]
            z1 = h[sidx]
            q = np.zeros((len(p0), 6, 3))
            q[:, 0, :2], q[:, 1, :2], q[:, 2, :2] = p0, p1, p1
            q[:, 3, :2], q[:, 4, :2], q[:, 5, :2] = p0, p1, p0
            q[:, 2, 2] = q[:, 4, 2] = q[:, 5, 2] = z1
            sides = q.reshape(-1, 3, 3)
            owner_faces = np.concatenate([tidx, np.repeat(sidx, 2)])
            faces = np.concatenate([roof, sides])
            order = np.argsort(owner_faces, kind="stable")  # per polygon: roof first, then sides
            faces, owner_faces = faces[order], owner_faces[order]
            v = faces.reshape(-1, 3)
            base = np.asarray([rgbas[i] for i in use[ok]], dtype=float)[owner_faces]
            nrm = face_normals(v, np.arange(len(v)).reshape(-1, 3))
            k = AMBIENT + (1.0 - AMBIENT) * np.abs(nrm @ LIGHT)
            col = np.empty((len(faces), 4))
            col[:, :3] = np.clip(base[:, :3] * k[:, None], 0.0, 1.0)
            col[:, 3] = base[:, 3]
            bounds = np.searchsorted(owner_faces, np.arange(len(ok) + 1))
            for j, i in enumerate(use[ok]):
                f0, f1 = bounds[j], bounds[j + 1]
                out[i] = Mesh(v[3 * f0:3 * f1], np.arange(3 * (f1 - f0)).reshape(-1, 3), col[f0:f1])
        if flat_out is not None:  # the repaired ones
            flat_out.extend(flat_from_mesh(out[use[k]]) for k in np.nonzero(~valid)[0] if out[use[k]] is not None)
    return [m if m is not None else empty for m in out]


# --------------------------------------------------------------------------- shared-vertex (flat) meshes

@dataclass
class FlatMesh:
    """Triangles that share their vertices, drawn with flat colours: each face takes the colour of
    its LAST vertex (OpenGL's default provoking-vertex convention, a ``flat`` varying in the
    shader).  ``vertices`` (N,3) float32, ``faces`` (M,3) uint32, ``colors`` (N,4) uint8 per vertex.

    A prism of an n-gon needs 2n vertices this way (its bottom ring carries the sides' colours,
    its top ring the roof's) against 9n - 6 for one colour per face (three vertices per triangle):
    a quarter of the vertices to shade (llvmpipe does it in the GUI thread), upload and keep
    (``docs/studio.md``, *The 45 000-block world*)."""

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    #: the blocks in tiles, each drawn in full or simplified (:func:`tiled_blocks`, :func:`tile_runs`);
    #: None: all faces drawn always
    tiles: "list[Tile] | None" = None

    @property
    def face_count(self) -> int:
        return int(len(self.faces))

    def face_colors(self) -> np.ndarray:
        """The colour each face is drawn in, (M,4) floats in 0..1."""
        if not len(self.faces):
            return np.zeros((0, 4))
        return self.colors[self.faces[:, 2]].astype(float) / 255.0

    def expanded(self) -> Mesh:
        """The same triangles as a :class:`Mesh` with one colour per face (three vertices each)."""
        v = self.vertices.astype(float)[self.faces].reshape(-1, 3)
        return Mesh(v, np.arange(len(v)).reshape(-1, 3), self.face_colors())


def _rgba8(rgba: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(np.asarray(rgba, dtype=float) * 255.0), 0, 255).astype(np.uint8)


def flat_from_mesh(mesh: Mesh) -> FlatMesh:
    """A :class:`Mesh` as a :class:`FlatMesh` (its vertices kept, each face's colour on its three)."""
    if not mesh.face_count:
        return FlatMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32), np.zeros((0, 4), np.uint8))
    f = np.asarray(mesh.faces, dtype=np.int64)
    col = np.zeros((len(mesh.vertices), 4), dtype=np.uint8)
    c8 = _rgba8(mesh.colors)
    # a vertex shared by faces of different colours (not made here, but a mesh may) is split
    verts, faces, cols = [np.asarray(mesh.vertices, dtype=np.float32)], f.copy(), col
    owner = np.full(len(mesh.vertices), -1, dtype=np.int64)
    last = f[:, 2]
    owner[last] = np.arange(len(f))  # the last face to claim a vertex keeps it ...
    clash = (owner[last] != np.arange(len(f))) & np.any(c8[owner[last]] != c8, axis=1)
    ok = ~clash
    cols[last[ok]] = c8[ok]
    if clash.any():  # ... the others get a copy of their last vertex in their own colour
        k = np.nonzero(clash)[0]
        extra = np.asarray(mesh.vertices, dtype=np.float32)[last[k]]
        faces[k, 2] = len(mesh.vertices) + np.arange(len(k))
        verts.append(extra)
        cols = np.concatenate([cols, c8[k]])
    return FlatMesh(np.concatenate(verts), faces.astype(np.uint32), cols)


def merge_flat(meshes: Iterable[FlatMesh]) -> FlatMesh:
    meshes = [m for m in meshes if m.face_count]
    if not meshes:
        return FlatMesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32), np.zeros((0, 4), np.uint8))
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return FlatMesh(np.concatenate([m.vertices for m in meshes]),
                    np.concatenate([m.faces.astype(np.int64) + o for m, o in zip(meshes, offsets)]).astype(np.uint32),
                    np.concatenate([m.colors for m in meshes]))


def _shade_k(normals: np.ndarray) -> np.ndarray:
    return AMBIENT + (1.0 - AMBIENT) * np.abs(normals @ LIGHT)


def flat_prisms(polygons: Sequence[Points], heights: Sequence[float], rgbas: Sequence, *, names=None,
                problems: list[str] | None = None) -> FlatMesh:
    """The prisms :func:`prisms` makes (the same triangles, windings and colours), merged into one
    :class:`FlatMesh` whose faces share their vertices: per ring, the bottom vertices B and the top
    vertices T; side i is the triangles (B[i+1], T[i+1], B[i]) and (T[i+1], T[i], B[i]) (both end
    in B[i], which carries the side's colour) and every roof triangle ends in a T vertex (which
    carries the roof's).  Polygons the vectorised way cannot take (invalid, repaired by
    :func:`solid`) come as :func:`flat_from_mesh` of their prism."""
    out: list[FlatMesh] = []
    prisms(polygons, heights, rgbas, names=names, problems=problems, flat_out=out)
    return merge_flat(out)


def _flat_valid_prisms(g: np.ndarray, h: np.ndarray, base: np.ndarray, *, roofs) -> FlatMesh:
    """:func:`flat_prisms` of valid, oriented shapely polygons ``g`` of heights ``h`` and colours ``base``;
    ``roofs`` = (triangles (K,3,2) counter-clockwise, the polygon of each) as :func:`prisms` made them."""
    rings, ridx = shapely.get_rings(g, return_index=True)
    rc, cidx = shapely.get_coordinates(rings, return_index=True)
    closing = np.r_[cidx[1:] != cidx[:-1], True]  # each ring's last coordinate repeats its first
    rv, rid = rc[~closing], cidx[~closing]
    nv = len(rv)
    ring_len = np.bincount(rid, minlength=len(rings))
    ring_start = np.r_[0, np.cumsum(ring_len)[:-1]]
    k = np.arange(nv)
    pos = k - ring_start[rid]
    nxt = ring_start[rid] + (pos + 1) % ring_len[rid]
    poly = ridx[rid]  # each ring vertex's polygon
    z = h[poly]
    verts = np.empty((2 * nv, 3))
    verts[:nv, :2], verts[:nv, 2] = rv, 0.0      # B
    verts[nv:, :2], verts[nv:, 2] = rv, z        # T
    B, T = k, nv + k
    sides = np.empty((2 * nv, 3), dtype=np.int64)
    sides[0::2] = np.c_[B[nxt], T[nxt], B]
    sides[1::2] = np.c_[T[nxt], T, B]
    cols = np.empty((2 * nv, 4))
    # side i's colour (on B[i]) from the normal of its face, as shade() gives it
    tri = verts[sides[0::2]]
    cols[:nv, :3] = np.clip(base[poly, :3] * _shade_k(face_normals(tri.reshape(-1, 3), np.arange(3 * nv).reshape(-1, 3)))[:, None], 0.0, 1.0)
    cols[:nv, 3] = base[poly, 3]
    roof_k = AMBIENT + (1.0 - AMBIENT) * abs(LIGHT[2])
    cols[nv:, :3] = np.clip(base[poly, :3] * roof_k, 0.0, 1.0)
    cols[nv:, 3] = base[poly, 3]
    # the roofs' corners found among the polygon's ring vertices (the triangulation adds no points)
    tc, tidx = roofs
    corners = tc.reshape(-1, 2)
    corner_poly = np.repeat(tidx, 3)
    keys = np.concatenate([np.c_[poly.astype(float), rv], np.c_[corner_poly.astype(float), corners]])
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    where = np.full(inv.max() + 1 if len(inv) else 0, -1, dtype=np.int64)
    where[inv[:nv]] = k
    roof_v = where[inv[nv:]]
    missing = roof_v < 0
    if missing.any():  # not expected; drawn right anyway: extra roof-coloured vertices
        m = np.nonzero(missing)[0]
        extra = np.c_[corners[m], h[corner_poly[m]]]
        extra_cols = np.c_[np.clip(base[corner_poly[m], :3] * roof_k, 0.0, 1.0), base[corner_poly[m], 3]]
        roof_v[m] = 2 * nv + np.arange(len(m))
        verts = np.concatenate([verts, extra])
        cols = np.concatenate([cols, extra_cols])
        roof_v[~missing] += nv
    else:
        roof_v = roof_v + nv
    roof = roof_v.reshape(-1, 3)
    faces = np.concatenate([roof, sides])
    return FlatMesh(verts.astype(np.float32), faces.astype(np.uint32), _rgba8(cols))


# --------------------------------------------------------------------------- tiles and their level of detail

@dataclass
class Tile:
    """A square of the world's blocks in a tiled :class:`FlatMesh`: ``box`` (x0, y0, z0, x1, y1, z1)
    holds all their vertices; ``full`` = (first face, count) draws them as they are, ``simple`` (or
    None when none of them simplifies) draws them with the small ones' outlines simplified, no
    vertex moved by more than ``tolerance`` (world units)."""

    box: tuple[float, float, float, float, float, float]
    full: tuple[int, int]
    simple: tuple[int, int] | None
    tolerance: float


#: a tile is drawn simplified only where no simplified outline moves by more than this many pixels
LOD_PIXELS = 0.5
#: a block's outline is simplified (Douglas-Peucker) within this fraction of its equivalent radius
#: sqrt(area / pi): an octagon becomes a square, an L keeps its notch
LOD_TOLERANCE = 0.35
#: about this many blocks a tile (at most 8 x 8 tiles)
TILE_BLOCKS = 600


def outline_tolerances(polygons: Sequence[Points]) -> np.ndarray:
    """``LOD_TOLERANCE`` times each polygon's equivalent radius sqrt(area / pi) (0 for a broken one)."""
    if not len(polygons):
        return np.zeros(0)
    lens = np.array([len(p) for p in polygons])
    out = np.zeros(len(polygons))
    use = np.nonzero(lens >= 3)[0]
    if len(use):
        coords = np.concatenate([np.asarray(polygons[i], dtype=float).reshape(-1, 2) for i in use])
        if np.isfinite(coords).all():
            area = np.abs(shapely.area(shapely.polygons(shapely.linearrings(coords, indices=np.repeat(np.arange(len(use)), lens[use])))))
            out[use] = LOD_TOLERANCE * np.sqrt(area / math.pi)
    return out


def simplified_outlines(polygons: Sequence[Points], tolerances=None) -> list[tuple[list[tuple[float, float]], float] | None]:
    """Per polygon: (its outline simplified within its tolerance, the tolerance), or None when that
    removes no vertex or gives no valid polygon.  ``tolerances`` default to :func:`outline_tolerances`."""
    out: list = [None] * len(polygons)
    idx = [i for i, p in enumerate(polygons) if len(p) > 4]
    if not idx:
        return out
    all_tol = outline_tolerances(polygons) if tolerances is None else np.asarray(tolerances, dtype=float)
    geoms = np.array([ShapelyPolygon(polygons[i]) if len(polygons[i]) >= 3 else ShapelyPolygon() for i in idx])
    ok = shapely.is_valid(geoms) & (shapely.area(geoms) > 0)
    tol = np.where(ok, all_tol[idx], 0.0)
    simple = shapely.simplify(geoms, tol, preserve_topology=True)
    for k, i in enumerate(idx):
        g = simple[k]
        if not ok[k] or tol[k] <= 0 or not isinstance(g, ShapelyPolygon) or g.is_empty or g.area <= 0 or not g.is_valid or g.interiors:
            continue
        c = [(float(x), float(y)) for x, y in np.asarray(g.exterior.coords)[:-1]]
        if 3 <= len(c) < len(polygons[i]):
            out[i] = (c, float(tol[k]))
    return out


def tile_of(centres: np.ndarray, n_tiles: int) -> tuple[np.ndarray, int]:
    """The tile index of each (x, y) centre on a square grid over their extent (side tiles)."""
    side = max(1, min(8, int(round(math.sqrt(max(1, n_tiles))))))
    if not len(centres):
        return np.zeros(0, dtype=np.int64), side
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    span = np.maximum(hi - lo, 1e-9)
    ij = np.clip(((centres - lo) / span * side).astype(np.int64), 0, side - 1)
    return ij[:, 1] * side + ij[:, 0], side


def tile_runs(mesh: FlatMesh, eye, mvp: np.ndarray, f_px: float, cos2: float, *, lod: bool = True) -> list[tuple[int, int]]:
    """The (first face, count) runs of a tiled ``mesh`` to draw for a camera at ``eye`` with the
    model-view-projection ``mvp`` (4x4, row-major, column vectors), ``f_px`` pixels per unit of
    x / depth and ``cos2`` the smallest cos^2 of a ray's angle to the view axis (in view): tiles
    outside the view are left out; a tile is drawn simplified when its tolerance, at the tile's least
    depth, is at most ``LOD_PIXELS`` on the screen."""
    if not mesh.tiles:
        return [(0, mesh.face_count)] if mesh.face_count else []
    runs: list[list[int]] = []
    for t in mesh.tiles:
        x0, y0, z0, x1, y1, z1 = t.box
        corners = np.array([[x, y, z, 1.0] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
        c = corners @ mvp.T
        w = c[:, 3]
        if (np.all(c[:, 0] > w) or np.all(c[:, 0] < -w) or np.all(c[:, 1] > w) or np.all(c[:, 1] < -w)
                or np.all(c[:, 2] > w) or np.all(w <= 0)):
            continue  # wholly outside one plane of the view
        run = t.full
        # a displacement L at depth z, at an angle theta off the view axis, moves on the screen by at
        # most f_px L / (z cos theta); the depth over the tile is least at a corner (``w``) and a point
        # in view is at most as far off the axis as the view's corner (cos^2 theta >= ``cos2``)
        depth = float(w.min())
        if lod and t.simple is not None and depth > 0 and t.tolerance * f_px / (depth * math.sqrt(cos2)) <= LOD_PIXELS:
            run = t.simple
        first, count = run
        if count <= 0:
            continue
        if runs and runs[-1][1] == first:
            runs[-1][1] = first + count
        else:
            runs.append([first, first + count])
    return [(a, b - a) for a, b in runs]


def block_tiles(polygons: Sequence[Points]) -> tuple[np.ndarray, int, np.ndarray]:
    """The tile of each polygon (by its centre, about ``TILE_BLOCKS`` a tile), the grid's side, and
    each polygon's simplification tolerance: :func:`outline_tolerances`, but a tile's big blocks are
    simplified no further than its median one (the tile's tolerance, which decides when it is drawn
    simplified, is then that of its typical block, not of its biggest)."""
    centres = np.array([np.mean(np.asarray(p, dtype=float).reshape(-1, 2), axis=0) if len(p) else (0.0, 0.0)
                        for p in polygons]).reshape(-1, 2)
    centres[~np.isfinite(centres).all(axis=1)] = 0.0
    tile, side = tile_of(centres, max(1, len(polygons) // TILE_BLOCKS))
    tol = outline_tolerances(polygons)
    for t in np.unique(tile):
        mine = tile == t
        tol[mine] = np.minimum(tol[mine], float(np.median(tol[mine])))
    return tile, side, tol


def tiled_blocks(blocks, rgbas: Sequence, *, problems: list[str] | None = None, tick=None,
                 chunk: int = 500) -> tuple[list[Mesh], FlatMesh]:
    """The per-block meshes (as :func:`prisms`) and one tiled :class:`FlatMesh` of ``blocks``: per tile
    the blocks that simplify (C), the others (N) and the simplified ones (S), laid out C N S so that
    the full tile is the run C+N and the simplified one N+S, each on its own vertices.
    ``tick(done)`` is called after each chunk (it may raise :class:`BuildCancelled`)."""
    n = len(blocks)
    meshes: list[Mesh | None] = [None] * n
    tile, side, tol = block_tiles([b.points for b in blocks])
    simple = simplified_outlines([b.points for b in blocks], tol)
    parts: list[FlatMesh] = []
    tiles: list[Tile] = []
    face0 = 0
    done = 0

    def run(ids: list[int], outlines=None) -> FlatMesh:
        nonlocal done
        flats: list[FlatMesh] = []
        for s in range(0, len(ids), chunk):
            part = ids[s:s + chunk]
            pts = [blocks[i].points for i in part] if outlines is None else [outlines[i] for i in part]
            got = prisms(pts, [blocks[i].height for i in part], [rgbas[i] for i in part],
                         names=[blocks[i].name for i in part], problems=problems if outlines is None else None,
                         flat_out=flats)
            if outlines is None:
                for i, m in zip(part, got):
                    meshes[i] = m
                done += len(part)
            if tick is not None:
                tick(done)
        return merge_flat(flats)

    for t in range(side * side):
        ids = np.nonzero(tile == t)[0].tolist()
        if not ids:
            continue
        c_ids = [i for i in ids if simple[i] is not None]
        n_ids = [i for i in ids if simple[i] is None]
        C, N = run(c_ids), run(n_ids)
        S = run(c_ids, {i: simple[i][0] for i in c_ids}) if c_ids else None
        pieces = [C, N] + ([S] if S is not None else [])
        allv = np.concatenate([m.vertices for m in pieces if len(m.vertices)] or [np.zeros((0, 3), np.float32)])
        if not len(allv):
            continue
        lo, hi = allv.min(axis=0), allv.max(axis=0)
        nc, nn, ns = C.face_count, N.face_count, (S.face_count if S is not None else 0)
        tiles.append(Tile((float(lo[0]), float(lo[1]), float(min(lo[2], 0.0)), float(hi[0]), float(hi[1]), float(hi[2])),
                          (face0, nc + nn), (face0 + nc, nn + ns) if S is not None else None,
                          max((simple[i][1] for i in c_ids), default=0.0)))
        parts.extend(pieces)
        face0 += nc + nn + ns
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), np.zeros((0, 4)))
    flat = merge_flat(parts)
    flat.tiles = tiles
    return [m if m is not None else empty for m in meshes], flat
