"""The blocks of a big world drawn as one shared-vertex mesh (``app.scene.FlatMesh``, issue 24 item 4):
the same triangles, windings and colours as the per-face mesh, side faces left out of a frame only
where they face away from the camera, and the same picture on screen (pytest-qt, OpenGL under Xvfb).
No clock anywhere: what is pinned is the geometry and the pixels."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
import shapely
from PySide6.QtGui import QVector3D

from app import scene
from app.gl_view import FlatMeshItem, GLView, mesh_item

from test_view3d_draw import random_world

pytestmark = pytest.mark.gl


def canonical(vertices, faces, colors):
    """Each triangle as its corners (float32, rotated to start at the smallest: the winding kept) and
    its colour, sorted: equal lists = the same triangles, wound the same way, in the same colours."""
    tri = np.asarray(vertices, dtype=np.float32)[np.asarray(faces, dtype=np.int64)].astype(float)
    keys = []
    for t in tri:
        r = min(range(3), key=lambda i: tuple(t[i]))
        keys.append(tuple(np.roll(t, -r, axis=0).ravel()))
    order = sorted(range(len(keys)), key=lambda i: keys[i])
    return np.array([keys[i] for i in order]), np.asarray(colors, dtype=float)[order]


def blocks_of(p):
    bl = p.world.blocks
    rnd = random.Random(len(bl))
    cols = [(rnd.random(), rnd.random(), rnd.random(), 1.0 if i % 5 else 0.4) for i in range(len(bl))]
    return [b.points for b in bl], [b.height for b in bl], cols


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_flat_mesh_has_the_per_face_meshes_triangles_windings_and_colours(seed):
    p = random_world(40, seed)
    # a self-intersecting block (the repairing way) and a block with a hole's worth of concavity
    p.world.blocks[5].points = [(0, 0), (2, 2), (2, 0), (0, 2)]
    pts, hs, cols = blocks_of(p)
    old = scene.merge(scene.prisms(pts, hs, cols))
    flat = scene.flat_prisms(pts, hs, cols)
    assert len(flat.vertices) < 0.5 * len(old.vertices)  # shared: fewer than half the vertices
    a, ca = canonical(old.vertices, old.faces, old.colors)
    e = flat.expanded()
    b, cb = canonical(e.vertices, e.faces, e.colors)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(ca, cb, atol=0.5 / 255 + 1e-9)  # uint8 colours


def test_flat_mesh_colours_are_the_blocks_own():
    """Every face is drawn in its own block's colour, lit by the face's normal as ``shade`` does."""
    p = random_world(30, 9)
    pts, hs, cols = blocks_of(p)
    flat = scene.flat_prisms(pts, hs, cols)
    tri = flat.vertices[flat.faces.astype(np.int64)].astype(float)
    centres = np.array([np.asarray(q, float).mean(axis=0) for q in pts])
    # blocks sit on a 4 m grid and reach at most 1.5 m from their centre: the nearest centre owns a face
    c = tri.mean(axis=1)[:, :2]
    owner = np.argmin(((c[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2), axis=1)
    assert set(owner) == set(range(len(pts)))
    n = scene.face_normals(flat.vertices.astype(float), flat.faces.astype(np.int64))
    k = scene.AMBIENT + (1 - scene.AMBIENT) * np.abs(n @ scene.LIGHT)
    base = np.asarray(cols, float)[owner]
    expect = np.c_[np.clip(base[:, :3] * k[:, None], 0, 1), base[:, 3]]
    np.testing.assert_allclose(flat.face_colors(), expect, atol=0.5 / 255 + 1e-6)


def tiled(p, cols=None):
    pts, hs, c = blocks_of(p)
    cols = cols or c
    meshes, flat = scene.tiled_blocks(p.world.blocks, cols)
    return pts, hs, cols, meshes, flat


def test_the_full_tiles_are_the_blocks_once_and_the_per_block_meshes_are_kept():
    p = random_world(900, 12)  # 1 or more tiles of 600 blocks; octagons, stars, L shapes
    p.world.blocks[7].points = [(0, 0), (2, 2), (2, 0), (0, 2)]  # repaired the slow way
    pts, hs, cols, meshes, flat = tiled(p)
    assert len(flat.tiles) >= 1 and any(t.simple for t in flat.tiles)
    ref = scene.prisms(pts, hs, cols)
    for a_, b_ in zip(meshes, ref):
        np.testing.assert_array_equal(a_.vertices, b_.vertices)
    keep = np.zeros(flat.face_count, dtype=bool)
    for t in flat.tiles:
        assert not keep[t.full[0]:t.full[0] + t.full[1]].any()  # the tiles do not overlap
        keep[t.full[0]:t.full[0] + t.full[1]] = True
    old = scene.merge(ref)
    sub = scene.FlatMesh(flat.vertices, flat.faces[keep], flat.colors)
    e = sub.expanded()
    a, ca = canonical(old.vertices, old.faces, old.colors)
    b, cb = canonical(e.vertices, e.faces, e.colors)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(ca, cb, atol=0.5 / 255 + 1e-9)


def _camera(rnd, centre, size):
    """A random camera looking at the world (eye, mvp, f_px, cos2) as GLViewWidget makes it."""
    from PySide6.QtGui import QMatrix4x4

    az, el = rnd.uniform(0, 360), rnd.uniform(5, 89)
    dist = size * rnd.choice([0.05, 0.3, 1.0, 1.6, 3.0, 6.0, 10.0])
    fov, w, h = 60.0, 1100, 650
    c = QVector3D(centre[0] + rnd.uniform(-0.3, 0.3) * size, centre[1] + rnd.uniform(-0.3, 0.3) * size, 0)
    eye = c + QVector3D(dist * math.cos(math.radians(el)) * math.cos(math.radians(az)),
                        dist * math.cos(math.radians(el)) * math.sin(math.radians(az)), dist * math.sin(math.radians(el)))
    view = QMatrix4x4()
    view.lookAt(eye, c, QVector3D(0, 0, 1))
    proj = QMatrix4x4()
    near = dist * 0.001
    r = near * math.tan(math.radians(fov) / 2)
    proj.frustum(-r, r, -r * h / w, r * h / w, near, dist * 1000)
    mvp = np.array((proj * view).data(), dtype=float).reshape(4, 4).T
    tan = math.tan(math.radians(fov) / 2)
    return (np.array([eye.x(), eye.y(), eye.z()]), mvp, (w / 2) / tan, 1 / (1 + tan * tan * (1 + (h / w) ** 2)), (w, h))


def _pixels(mvp, pts3, size):
    q = np.c_[pts3, np.ones(len(pts3))] @ mvp.T
    return q[:, :2] / q[:, 3:4] * (np.array(size) / 2), q


def test_simplified_tiles_move_nothing_by_more_than_half_a_pixel_and_tiles_out_of_view_are_left_out(monkeypatch):
    """For cameras near and far: where a tile is drawn simplified, every corner of each simplified
    block lands within half a pixel of the simplified outline on the screen; a tile left out has no
    vertex in the view; and both happen (near cameras draw in full, far ones simplified)."""
    monkeypatch.setattr(scene, "TILE_BLOCKS", 100)  # 4 x 4 tiles
    p = random_world(1600, 13)
    pts, hs, cols, meshes, flat = tiled(p)
    assert len(flat.tiles) == 16
    tile, side, tol = scene.block_tiles(pts)
    simple = scene.simplified_outlines(pts, tol)  # the outlines the tiles were made of
    centres = np.array([np.mean(np.asarray(q, float), axis=0) for q in pts])
    size = float(np.ptp(np.asarray(p.world.wall.points, float), axis=0).max())
    rnd = random.Random(3)
    seen = {"simple": 0, "full": 0, "out": 0}
    for _ in range(60):
        eye, mvp, f_px, cos2, wh = _camera(rnd, centres.mean(axis=0), size)
        runs = scene.tile_runs(flat, eye, mvp, f_px, cos2)
        drawn = np.zeros(flat.face_count, dtype=bool)
        for first, count in runs:
            drawn[first:first + count] = True
        for t in flat.tiles:
            f0, n0 = t.full
            full = drawn[f0:f0 + n0].all()
            simp = t.simple is not None and drawn[t.simple[0]:t.simple[0] + t.simple[1]].all()
            if simp and not full:
                seen["simple"] += 1
                # the blocks of this tile: those whose faces lie in its box
                x0, y0, z0, x1, y1, z1 = t.box
                for i in np.nonzero((centres[:, 0] >= x0) & (centres[:, 0] <= x1) & (centres[:, 1] >= y0)
                                    & (centres[:, 1] <= y1))[0]:
                    if simple[i] is None:
                        continue
                    outline = shapely.LinearRing(simple[i][0])
                    for (x, y) in pts[i]:
                        near = outline.interpolate(outline.project(shapely.Point(x, y)))
                        for z in (0.0, hs[i]):
                            a, qa = _pixels(mvp, np.array([[x, y, z], [near.x, near.y, z]]), wh)
                            if (qa[:, 3] > 0).all():
                                assert np.linalg.norm(a[0] - a[1]) <= scene.LOD_PIXELS + 1e-6
            elif full:
                seen["full"] += 1
            else:
                seen["out"] += 1
                v = flat.vertices[flat.faces[f0:f0 + n0].astype(np.int64).ravel()].astype(float)
                _, q = _pixels(mvp, v, wh)
                w = q[:, 3]
                inside = (w > 0) & (np.abs(q[:, 0]) <= w) & (np.abs(q[:, 1]) <= w) & (np.abs(q[:, 2]) <= w)
                assert not inside.any(), "a tile in view was left out"
    assert min(seen.values()) > 0, seen


def dense_world(n: int, seed: int):
    """``n`` blocks packed 1 m apart (octagons, boxes, L shapes, triangles): the huge worlds' kind."""
    from core.world import geometry as geo
    from core.world.model import Block, new_project

    rnd = random.Random(seed)
    p = new_project(f"dense{seed}")
    side = int(math.ceil(math.sqrt(n)))
    p.world.wall.points = geo.rectangle(side + 1.0, side + 1.0, ((side + 1) / 2, (side + 1) / 2))
    blocks = []
    for i in range(n):
        cx, cy, s = 1.0 + i % side, 1.0 + i // side, 0.35
        k = i % 4
        if k == 0:
            pts = geo.regular_polygon(8, s, (cx, cy))
        elif k == 1:
            pts = geo.rectangle(1.6 * s, s, (cx, cy))
        elif k == 2:
            pts = [(cx - s, cy - s), (cx + s, cy - s), (cx + s, cy - s / 3), (cx - s / 3, cy - s / 3),
                   (cx - s / 3, cy + s), (cx - s, cy + s)]
        else:
            pts = geo.regular_polygon(3, s, (cx, cy), rnd.uniform(0, 6.28))
        blocks.append(Block(name=f"b{i}", points=pts, height=rnd.uniform(0.2, 1.0)))
    p.world.blocks = blocks
    return p


def _picture(qtbot, item, eye_az, distance, centre):
    g = GLView()
    qtbot.addWidget(g)
    g.resize(400, 300)
    g.setBackgroundColor((38, 42, 50))
    g.opts["center"] = QVector3D(centre, centre, 0)
    g.setCameraPosition(distance=distance, elevation=35, azimuth=eye_az)
    g.addItem(item)
    g.show()
    qtbot.waitExposed(g)
    img = g.grabFramebuffer()
    from app.gl_view import image_to_array

    return image_to_array(img)[:, :, :3].astype(int)


@pytest.mark.parametrize("az,distance,lod", [(15, 34, False), (130, 34, False), (250, 34, False), (40, 150, True)])
def test_flat_item_draws_the_same_picture_as_the_per_face_item(qtbot, az, distance, lod):
    """Near, in full: the same pixels; far (the blocks a few pixels wide), partly simplified: all
    but a few edge pixels the same."""
    p = random_world(36, 3) if not lod else dense_world(2500, 3)
    pts, hs, cols = blocks_of(p)
    cols = [(*c[:3], 1.0) for c in cols]
    old = mesh_item(scene.merge(scene.prisms(pts, hs, cols)), cull=True)
    new = FlatMeshItem(scene.tiled_blocks(p.world.blocks, cols)[1], cull=True)
    centre = 14 if not lod else 25
    a = _picture(qtbot, old, az, distance, centre)
    b = _picture(qtbot, new, az, distance, centre)
    assert not new.fell_back
    full = sum(t.full[1] for t in new.flat.tiles)
    drawn = sum(c for _, c in new.last_runs)
    assert (drawn < full) == lod  # simplified only far away
    background = (np.abs(a - np.array([38, 42, 50])).max(axis=2) == 0)
    assert (~background).mean() > 0.04  # the blocks are in the picture
    diff = np.abs(a - b).max(axis=2)
    # the same pixels, colours within rounding (uint8 against float); near: at most a few edge pixels
    # where the two rasterise a shared edge differently; far: the simplified outlines' edge pixels
    assert (diff > 3).mean() < (0.002 if not lod else 0.03), f"{(diff > 3).sum()} pixels differ"
    if __import__("os").environ.get("MRS_SAVE_PICTURES"):
        from PIL import Image

        Image.fromarray(np.concatenate([a, b], axis=1).astype(np.uint8)).save(f"/tmp/hv/flat_{az}_{distance}.png")


def test_without_the_flat_shader_the_item_draws_the_same_triangles_the_old_way(qtbot):
    """Where GLSL 1.30 does not compile, ``FlatMeshItem`` falls back to a colour per face (pyqtgraph's
    own shader): the picture is still the per-face item's."""
    p = random_world(36, 5)
    pts, hs, cols = blocks_of(p)
    cols = [(*c[:3], 1.0) for c in cols]
    old = mesh_item(scene.merge(scene.prisms(pts, hs, cols)), cull=True)
    new = FlatMeshItem(scene.tiled_blocks(p.world.blocks, cols)[1], cull=True)
    new.fall_back()
    assert new.fell_back and new.opts["shader"] is None
    full = sum(t.full[1] for t in new.flat.tiles)
    assert full < new.flat.face_count  # there are simplified copies, and they are not drawn
    assert len(new.opts["meshdata"].faces()) == full
    a = _picture(qtbot, old, 60, 34, 14)
    b = _picture(qtbot, new, 60, 34, 14)
    diff = np.abs(a - b).max(axis=2)
    assert (np.abs(a - np.array([38, 42, 50])).max(axis=2) > 0).mean() > 0.04
    assert (diff > 3).mean() < 0.002, f"{(diff > 3).sum()} pixels differ"
