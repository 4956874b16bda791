"""How the 3D view draws (the frame-rate work): one painter for all labels, an outline budget, back
faces culled only where every face winds outward (pytest-qt, OpenGL under Xvfb)."""
import random

import numpy as np
import pytest
import pyqtgraph.opengl as gl
import shapely
from OpenGL import GL
from PySide6.QtGui import QVector3D

from app import scene
from app.gl_view import LabelsItem
from app.view3d import View3D
from core.session.engine import MobileRobotEngine
from core.world import geometry as geo
from core.world.model import Block, new_project

pytestmark = pytest.mark.gl


def random_world(n: int, seed: int):
    """``n`` blocks of random kinds (boxes, stars, regular polygons, L shapes) in a hall."""
    rnd = random.Random(seed)
    p = new_project(f"w{seed}")
    side = 4.0 * max(1, int(n ** 0.5) + 1)
    p.world.wall.points = geo.rectangle(side, side, (side / 2, side / 2))
    blocks = []
    for i in range(n):
        cx, cy = 2 + 4 * (i % int(side / 4)), 2 + 4 * (i // int(side / 4))
        k = rnd.randrange(4)
        if k == 0:
            pts = geo.rectangle(rnd.uniform(0.3, 1.5), rnd.uniform(0.3, 1.5), (cx, cy))
        elif k == 1:
            pts = geo.star(rnd.randint(4, 7), rnd.uniform(0.8, 1.4), rnd.uniform(0.3, 0.7), (cx, cy))
        elif k == 2:
            pts = geo.regular_polygon(rnd.randint(3, 9), rnd.uniform(0.4, 1.5), (cx, cy), rnd.uniform(0, 6))
        else:
            s = rnd.uniform(0.5, 1.5)
            pts = [(cx - s, cy - s), (cx + s, cy - s), (cx + s, cy - s / 3), (cx - s / 3, cy - s / 3),
                   (cx - s / 3, cy + s), (cx - s, cy + s)]
        if rnd.random() < 0.5:
            pts = pts[::-1]  # clockwise outlines too
        blocks.append(Block(name=f"b{i}", points=pts, height=rnd.uniform(0.2, 2.0)))
    p.world.blocks = blocks
    return p


def make_view(qtbot, project, **kw):
    v = View3D(MobileRobotEngine(project), auto_rotate=False, **kw)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    qtbot.waitUntil(lambda: not v.building(), timeout=120_000)
    return v


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_culled_face_winds_outward(seed):
    """Back-face culling is right only if each face of a block or of the wall band winds counter-
    clockwise seen from outside: its normal points away from the solid (a point just outside the
    face along the normal is outside the polygon, or above / below the prism)."""
    p = random_world(30, seed)
    m = scene.world_meshes(p.world, wall_rgba=(1, 1, 1, 1), block_rgbas=[(0.5, 0.5, 0.5, 1)] * 30, merge=True)
    solids = [(m.merged, None)] + [(m.wall, scene.wall_band(p.world.wall.points, scene.wall_thickness(p.world.wall.points)))]
    checked = 0
    for mesh, band in solids:
        tri = mesh.vertices[mesh.faces]
        n = scene.face_normals(mesh.vertices, mesh.faces)
        c = tri.mean(axis=1)
        side = np.abs(n[:, 2]) < 0.5
        probe = c[side] + 1e-4 * n[side]
        if band is None:
            polys = shapely.union_all([shapely.Polygon(b.points).buffer(0) for b in p.world.blocks])
        else:
            polys = band
        inside = shapely.contains_xy(polys, probe[:, 0], probe[:, 1])
        assert not inside.any(), f"{inside.sum()} side faces wind inward"
        roofs = n[~side]
        assert (roofs[:, 2] > 0).all(), "a roof faces down"
        checked += int(side.sum())
    assert checked > 100


def test_view_culls_closed_solids_but_not_translucent_or_floor(qtbot):
    p = random_world(60, 4)
    p.world.blocks[3].known = False
    v = make_view(qtbot, p)
    assert v.merged_blocks_item is not None
    assert v.merged_blocks_item.view() is v.gl
    opts = v.merged_blocks_item._GLGraphicsItem__glOpts
    assert opts.get(GL.GL_CULL_FACE) is True
    assert v.wall_item._GLGraphicsItem__glOpts.get(GL.GL_CULL_FACE) is True
    assert v.floor_item._GLGraphicsItem__glOpts.get(GL.GL_CULL_FACE) is not True
    small = random_world(5, 5)
    small.world.blocks[1].known = False
    w = make_view(qtbot, small)
    unknown = w.block_item("b1")
    assert unknown._GLGraphicsItem__glOpts.get(GL.GL_BLEND) is True
    assert unknown._GLGraphicsItem__glOpts.get(GL.GL_CULL_FACE) is not True
    legacy = make_view(qtbot, random_world(60, 4), legacy_draw=True)
    assert legacy.merged_blocks_item._GLGraphicsItem__glOpts.get(GL.GL_CULL_FACE) is not True


def test_one_labels_item_places_labels_where_glTextItem_would(qtbot):
    """All block labels are one item; each lands on the pixel pyqtgraph's own projection gives."""
    p = random_world(12, 7)
    v = make_view(qtbot, p)
    labels = [i for i in v.gl.items if isinstance(i, LabelsItem)]
    assert len(labels) == 1 and v.label_items == labels
    assert not [i for i in v.gl.items if isinstance(i, gl.GLTextItem)]
    item = labels[0]
    assert item.texts == [b.name for b in p.world.blocks]
    v.gl.orbit(33.0, 12.0)
    xy, front = item.screen_points()
    ref = gl.GLTextItem(pos=(0, 0, 0), text="x")
    v.gl.addItem(ref)
    for (x, y), ok, pt in zip(xy, front, item.points):
        ref.pos = pt
        q = ref.compute_projection().map(QVector3D(*pt))
        assert ok
        assert x == pytest.approx(q.x(), abs=1e-3) and y == pytest.approx(q.y(), abs=1e-3)  # pixels (Qt: float32)
    img = v.gl.grabFramebuffer()  # a frame with the labels drawn: no error
    assert img.width() > 0
    legacy = make_view(qtbot, random_world(12, 7), legacy_draw=True)
    assert len([i for i in legacy.gl.items if isinstance(i, gl.GLTextItem)]) == 12


@pytest.mark.parametrize("n, kind", [(20, "all"), (2500, "top"), (6000, "none")])
def test_outline_within_budget(n, kind):
    """Block edges are drawn while they fit the line budget: first the vertical ones go, then all."""
    p = random_world(n, n)
    corners = sum(len(b.points) for b in p.world.blocks)
    m = scene.world_meshes(p.world, wall_rgba=(1, 1, 1, 1), block_rgbas=[(0.5, 0.5, 0.5, 1)] * n, merge=True)
    assert len(m.outline) <= max(scene.OUTLINE_BUDGET, 0) or m.outline_kind == "all"
    expect = "all" if 4 * corners <= scene.OUTLINE_BUDGET else "top" if 2 * corners <= scene.OUTLINE_BUDGET else "none"
    assert m.outline_kind == expect == kind
    assert len(m.outline) == {"all": 4, "top": 2, "none": 0}[kind] * corners
    full = scene.world_meshes(p.world, wall_rgba=(1, 1, 1, 1), block_rgbas=[(0.5, 0.5, 0.5, 1)] * n,
                              merge=True, outline_budget=None)
    assert full.outline_kind == "all" and len(full.outline) == 4 * corners
