"""The blocks of a big world drawn as one shared-vertex mesh (``app.scene.FlatMesh``, issue 24 item 4):
the same triangles, windings and colours as the per-face mesh, side faces left out of a frame only
where they face away from the camera, and the same picture on screen (pytest-qt, OpenGL under Xvfb).
No clock anywhere: what is pinned is the geometry and the pixels."""
from __future__ import annotations

import math
import random

import numpy as np
import pytest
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


def test_faces_left_out_all_face_away_from_the_camera():
    """For cameras all around and above the world (and inside it), every face of a group that
    ``front_runs`` leaves out faces away from the camera; and something is left out from outside."""
    p = random_world(60, 11)
    pts, hs, cols = blocks_of(p)
    mesh = scene.by_facing(scene.flat_prisms(pts, hs, cols))
    v = mesh.vertices.astype(float)
    f = mesh.faces.astype(np.int64)
    n = scene.face_normals(v, f)
    rnd = random.Random(5)
    left_out_some = 0
    for _ in range(300):
        az, el = rnd.uniform(-math.pi, math.pi), rnd.uniform(-0.2, 1.55)
        d = rnd.choice([0.5, 5.0, 40.0, 400.0])
        eye = np.array([20 + d * math.cos(az) * math.cos(el), 20 + d * math.sin(az) * math.cos(el), d * math.sin(el)])
        drawn = np.zeros(len(f), dtype=bool)
        for first, count in scene.front_runs(mesh, eye):
            drawn[first:first + count] = True
        facing = np.einsum("ij,ij->i", eye[None, :] - v[f[:, 0]], n) > 1e-9
        assert not (facing & ~drawn).any(), "a face that faces the camera was left out"
        left_out_some += int((~drawn).any())
    assert left_out_some > 100
    assert sum(g.end - g.start for g in mesh.groups) == len(f)


def _picture(qtbot, item, eye_az):
    g = GLView()
    qtbot.addWidget(g)
    g.resize(400, 300)
    g.setBackgroundColor((38, 42, 50))
    g.opts["center"] = QVector3D(14, 14, 0)
    g.setCameraPosition(distance=34, elevation=35, azimuth=eye_az)
    g.addItem(item)
    g.show()
    qtbot.waitExposed(g)
    img = g.grabFramebuffer()
    from app.gl_view import image_to_array

    return image_to_array(img)[:, :, :3].astype(int)


@pytest.mark.parametrize("az", [15, 130, 250])
def test_flat_item_draws_the_same_picture_as_the_per_face_item(qtbot, az):
    p = random_world(36, 3)
    pts, hs, cols = blocks_of(p)
    cols = [(*c[:3], 1.0) for c in cols]
    old = mesh_item(scene.merge(scene.prisms(pts, hs, cols)), cull=True)
    new = FlatMeshItem(scene.by_facing(scene.flat_prisms(pts, hs, cols)), cull=True)
    a = _picture(qtbot, old, az)
    b = _picture(qtbot, new, az)
    assert not new.fell_back
    assert 0 < sum(c for _, c in new.last_runs) < new.flat.face_count  # some sides left out
    background = (np.abs(a - np.array([38, 42, 50])).max(axis=2) == 0)
    assert (~background).mean() > 0.05  # the blocks are in the picture
    diff = np.abs(a - b).max(axis=2)
    # the same pixels, colours within rounding (uint8 against float); at most a few edge pixels
    # where the two rasterise a shared edge differently
    assert (diff > 3).mean() < 0.002, f"{(diff > 3).sum()} pixels differ"
    if __import__("os").environ.get("MRS_SAVE_PICTURES"):
        from PIL import Image

        Image.fromarray(np.concatenate([a, b], axis=1).astype(np.uint8)).save(f"/tmp/hv/flat_{az}.png")
