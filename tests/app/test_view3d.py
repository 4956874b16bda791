"""The 3D view builds its scene from the model (pytest-qt, OpenGL under Xvfb)."""
import glob
import math
import os

import numpy as np
import pytest

import pyqtgraph.opengl as gl
from PySide6.QtCore import QBuffer, QByteArray, QIODevice, Qt
from PySide6.QtGui import QColor, QImage, QVector3D

from app import scene
from app.view3d import View3D
from core.session.engine import MobileRobotEngine
from core.world.model import Mapping, Model, Path, Pose, Texture
from core.world.project import read_project, save_project

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SAMPLES = sorted(glob.glob(os.path.join(ROOT, "projects", "*.mrp")))

pytestmark = pytest.mark.gl


def make_view(qtbot, engine):
    v = View3D(engine, auto_rotate=False)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    return v


def mesh_vertices(item: gl.GLMeshItem) -> np.ndarray:
    return item.opts["meshdata"].vertexes()


def test_samples_exist():
    assert {os.path.basename(s) for s in SAMPLES} >= {"room.mrp", "maze.mrp", "narrow.mrp", "differential.mrp"}


@pytest.mark.parametrize("sample", SAMPLES, ids=os.path.basename)
def test_scene_built_from_model(qtbot, sample):
    e = MobileRobotEngine()
    e.open(sample)
    v = make_view(qtbot, e)
    w = e.world
    assert v.problems == []
    # one mesh per block, each in the view, as high as the block and covering its polygon
    assert len(v.block_items) == len(w.blocks)
    for item, block in zip(v.block_items, w.blocks):
        assert isinstance(item, gl.GLMeshItem) and item in v.gl.items and item.visible()
        assert v.block_item(block.name) is item
        vert = mesh_vertices(item)
        assert vert[:, 2].min() == pytest.approx(0.0)
        assert vert[:, 2].max() == pytest.approx(block.height)
        xs, ys = [p[0] for p in block.points], [p[1] for p in block.points]
        assert vert[:, 0].min() == pytest.approx(min(xs)) and vert[:, 0].max() == pytest.approx(max(xs))
        assert vert[:, 1].min() == pytest.approx(min(ys)) and vert[:, 1].max() == pytest.approx(max(ys))
        # the roof's triangles cover exactly the block's area (non-convex ones too)
        top = vert[item.opts["meshdata"].faces()]
        roof = top[np.all(np.isclose(top[:, :, 2], block.height), axis=1)]
        a = roof[:, 1, :2] - roof[:, 0, :2]
        b = roof[:, 2, :2] - roof[:, 0, :2]
        assert 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum() == pytest.approx(block.area, rel=1e-6)
    # the wall: a band along the boundary (not a slab over the floor), wall height
    wv = mesh_vertices(v.wall_item)
    assert wv[:, 2].max() == pytest.approx(w.wall.height)
    roof = wv[mesh_faces_top(v.wall_item, w.wall.height)]
    assert roof.size and band_area(roof) < 0.2 * w.wall.area
    assert v.robot_item is not None and v.start_item is not None and v.goal_item is not None
    # the sample's planned path (the samples ship one; the corridors do not) is drawn
    assert (v.path_item is None) == (e.path is None)
    if e.path is not None:
        assert len(v.path_item.pos) >= len(e.path.configurations)
    # the robot stands at its start
    assert v.robot_pose().as_tuple() == pytest.approx(e.robot.start.as_tuple())
    assert "Project: " + e.project.name in v.overlay.text()


def mesh_faces_top(item, h):
    md = item.opts["meshdata"]
    f = md.faces()
    z = md.vertexes()[f][:, :, 2]
    return f[np.all(np.isclose(z, h), axis=1)]


def band_area(tri):
    a = tri[:, 1, :2] - tri[:, 0, :2]
    b = tri[:, 2, :2] - tri[:, 0, :2]
    return 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()


def test_path_curve_and_robot_pose(qtbot):
    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "room.mrp"))
    v = make_view(qtbot, e)
    r = e.robot
    path = Path([r.start, Pose(4.0, 6.5, 0.3), r.goal])
    e.set_path(path)
    v.update_path()
    assert isinstance(v.path_item, gl.GLLinePlotItem) and v.path_item in v.gl.items
    assert np.allclose(v.path_item.pos[:, :2], path.as_array()[:, :2])
    assert tuple(v.path_item.color) == (1.0, 0.0, 0.0, 1.0)
    v.set_frame(3, 10, 33.3, Pose(2.0, 3.0, math.pi / 2))
    m = v.robot_item.transform()
    p = m.map(QVector3D(1.0, 0.0, 0.0))
    assert (p.x(), p.y()) == pytest.approx((2.0, 4.0), abs=1e-6)  # +x of the robot points along +y
    assert "3/9" in v.overlay.text() and "33.3 %" in v.overlay.text() and "90.00" in v.overlay.text()
    e.set_path(None)
    v.update_path()
    assert v.path_item is None


def test_wireframe_auto_rotate_zoom(qtbot):
    e = MobileRobotEngine()
    v = make_view(qtbot, e)
    v.set_wireframe(True)
    assert all(i.opts["drawEdges"] and not i.opts["drawFaces"] for i in v.mesh_items())
    img = v.gl.grabFramebuffer()
    assert not img.isNull()
    v.set_wireframe(False)
    assert all(i.opts["drawFaces"] for i in v.mesh_items())
    d = v.camera()["distance"]
    v.zoom_in()
    assert v.camera()["distance"] < d
    v.zoom_out()
    v.zoom_out()
    assert v.camera()["distance"] > d
    v.set_auto_rotate(True)
    az = v.camera()["azimuth"]
    qtbot.waitUntil(lambda: v.camera()["azimuth"] != az, timeout=30_000)
    with qtbot.waitSignal(v.autoRotateChanged, timeout=30_000):
        qtbot.mouseClick(v.gl, Qt.MouseButton.LeftButton)
    assert not v.auto_rotate()


def test_renders_pixels_of_the_materials(qtbot):
    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "room.mrp"))
    v = make_view(qtbot, e)
    img = v.gl.grabFramebuffer()
    colors = {img.pixelColor(x, y).name() for x in range(0, img.width(), 7) for y in range(0, img.height(), 7)}
    assert len(colors) > 10  # shaded faces, not one flat colour
    # the block material (#4f7fbf) appears, lit or shaded: blue dominates somewhere
    assert any(QColor(c).blue() > QColor(c).red() + 40 for c in colors)


def test_gl_info(qtbot):
    v = make_view(qtbot, MobileRobotEngine())
    info = v.gl_info()
    assert info["OpenGL version"] and info["OpenGL renderer"] and info["OpenGL vendor"]


def test_large_world_merged_keeps_block_items(qtbot):
    from core.world import geometry as geo
    from core.world.model import Block, new_project

    p = new_project()
    p.world.blocks = [Block(name=f"b{i}", points=geo.square(0.2, (0.5 + (i % 20) * 0.45, 0.5 + (i // 20) * 0.7)),
                            height=0.3) for i in range(220)]
    v = make_view(qtbot, MobileRobotEngine(p))
    assert len(v.block_items) == 220
    assert v.merged_blocks_item is not None and v.merged_blocks_item.visible()
    assert not any(i.visible() for i in v.block_items)
    assert len(v.merged_blocks_item.opts["meshdata"].faces()) == sum(
        len(i.opts["meshdata"].faces()) for i in v.block_items)


def png_bytes(w=32, h=16):
    img = QImage(w, h, QImage.Format.Format_RGB32)
    img.fill(QColor("#806040"))
    ba = QByteArray()
    buf = QBuffer(ba)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    img.save(buf, "PNG")
    return bytes(ba.data())


def stl_bytes():
    import trimesh

    return trimesh.creation.box(extents=(0.5, 0.3, 0.25)).export(file_type="stl")


def project_with(tmp_path, *, texture=None, model=None, name="p.mrp"):
    p = read_project(os.path.join(ROOT, "projects", "room.mrp"))
    res = p.resources
    if texture is not None:
        res.textures.append(Texture(name="tiles", href="textures/tiles.png"))
        res.mappings = [m for m in res.mappings if m.object != "floor"]
        res.mappings.append(Mapping(object="floor", texture="tiles"))
        if texture:
            p.files["textures/tiles.png"] = texture
    if model is not None:
        res.models.append(Model(name="body", href="models/body.stl", scale=1.0))
        res.mappings = [m for m in res.mappings if m.object != "robot"]
        res.mappings.append(Mapping(object="robot", material="robot", model="body"))
        if model:
            p.files["models/body.stl"] = model
    out = tmp_path / name
    save_project(p, out)
    return out


def test_floor_texture_and_robot_model(qtbot, tmp_path):
    e = MobileRobotEngine()
    e.open(project_with(tmp_path, texture=png_bytes(), model=stl_bytes()))
    v = make_view(qtbot, e)
    assert v.problems == []
    assert isinstance(v.floor_item, gl.GLImageItem)
    assert v.robot_uses_model
    vert = mesh_vertices(v.robot_item)
    assert vert[:, 0].max() - vert[:, 0].min() == pytest.approx(0.5)


def test_missing_texture_and_model_reported_view_keeps_going(qtbot, tmp_path):
    e = MobileRobotEngine()
    e.open(project_with(tmp_path, texture=b"", model=b""))
    v = make_view(qtbot, e)
    text = "\n".join(v.problems)
    assert "textures/tiles.png" in text and "models/body.stl" in text
    assert isinstance(v.floor_item, gl.GLMeshItem)  # the floor material colour instead
    assert v.robot_item is not None and not v.robot_uses_model  # the footprint instead
    assert len(v.block_items) == len(e.world.blocks)


def test_broken_model_file_reported(qtbot, tmp_path):
    e = MobileRobotEngine()
    e.open(project_with(tmp_path, model=b"solid nothing\nthis is not stl"))
    v = make_view(qtbot, e)
    assert any("models/body.stl" in p for p in v.problems)
    assert not v.robot_uses_model and v.robot_item is not None


def test_scene_meshes_non_convex_and_holes():
    L = [(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]
    v, f = scene.prism(L, 0.5)
    m = scene.Mesh(v, f, scene.shade(v, f, (1, 0, 0, 1)))
    top = v[f][np.all(np.isclose(v[f][:, :, 2], 0.5), axis=1)]
    assert band_area(top) == pytest.approx(3.0)
    # side normals point outwards: the centroid of every side face plus its normal leaves the solid
    import shapely

    poly = shapely.Polygon(L)
    n = m.normals()
    side = np.abs(n[:, 2]) < 1e-9
    c = v[f][side].mean(axis=1)[:, :2] + 0.01 * n[side][:, :2]
    assert not shapely.contains_xy(poly, c[:, 0], c[:, 1]).any()
    band = scene.wall_band([(0, 0), (10, 0), (10, 8), (0, 8)], 0.1)
    assert band.area == pytest.approx((10.2 * 8.2) - 80, rel=1e-6)
    assert scene.parse_color("#ff000080") == pytest.approx((1.0, 0.0, 0.0, 128 / 255))
    assert scene.parse_color("bad", (0, 0, 0, 1)) == (0, 0, 0, 1)


def test_many_frames_leave_none_safe(qtbot, none_refs):
    """Some PySide6 releases leak a reference to None per void call (app/qt_workarounds.py):
    without the guard a few thousand frames end in 'Fatal Python error: none_dealloc'.  On any
    release, many rotated and repainted frames leave None's count safe."""
    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "maze.mrp"))
    v = make_view(qtbot, e)
    start = v.camera()["azimuth"]
    with none_refs():
        for _ in range(200):
            v.gl.orbit(1.0, 0)
            v.gl.repaint()
    assert v.camera()["azimuth"] == pytest.approx(start + 200.0)  # the frames really moved


def test_unknown_blocks_are_drawn_see_through(qtbot):
    """A block with known="false" (in the real world, not on the planner's map) is drawn
    translucent in its colour; known blocks stay opaque."""
    from app.view3d import UNKNOWN_BLOCK_ALPHA

    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "corridor-detour.mrp"))
    unknown = [b.name for b in e.world.blocks if not b.known]
    assert unknown and any(b.known for b in e.world.blocks)
    v = make_view(qtbot, e)
    for item in v.block_items:
        colors = item.opts["meshdata"].faceColors()
        if item.block_name in unknown:
            assert not item.block_known and np.allclose(colors[:, 3], UNKNOWN_BLOCK_ALPHA)
        else:
            assert item.block_known and np.allclose(colors[:, 3], 1.0)


def test_the_scan_layer_shows_what_the_sensor_sees_from_the_robot(qtbot):
    """Off by default; shown, it casts the simulated sensor from the robot's pose against the
    real world (the unknown crate included) and follows the robot."""
    from core.drive.sensing import SegmentWorld

    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "corridor-detour.mrp"))
    v = make_view(qtbot, e)
    assert not v.layer_visible("scan") and v.layer_items("scan") == []
    v.set_robot_pose(Pose(9.0, 1.2, 0.0))  # the crate (x 11-11.8) is 2 m ahead
    assert v.last_scan is None  # nothing is cast while the layer is hidden
    v.set_layer_visible("scan", True)
    scan = v.last_scan
    ahead = int(np.argmin(np.abs(scan.angles)))
    assert scan.ranges[ahead] == pytest.approx(2.0)
    expect = SegmentWorld.from_world(e.world).cast(9.0, 1.2, scan.directions(), v.sensor.range_max)
    assert np.array_equal(np.isinf(expect), ~scan.hit)
    rays, hits = v.layer_items("scan")
    assert rays.visible() and len(rays.pos) == 2 * len(scan.angles)
    assert len(hits.pos) == int(scan.hit.sum())
    v.set_robot_pose(Pose(5.0, 1.2, 0.0))  # it follows the robot
    assert v.last_scan.ranges[ahead] == pytest.approx(6.0)
    v.set_layer_visible("scan", False)
    assert not rays.visible()
