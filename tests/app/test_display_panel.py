"""The main window's Display panel: layer toggles, top view, saved camera; the last plan's tree
and raw path in 3D."""
from __future__ import annotations

from pathlib import Path as FsPath

import pytest

from app.view3d import LAYERS
from studio_helpers import main_window, sample_engine
from core.world.model import Path, Pose

ROOT = FsPath(__file__).resolve().parents[2]
T = 60_000
pytestmark = pytest.mark.gl


@pytest.fixture
def engine(tmp_path):
    e = sample_engine(tmp_path)
    r = e.robot
    e.set_path(Path([r.start, Pose(1.0, 6.5, 0.0), Pose(4.0, 6.5, 0.0)]))
    return e


def _main(qtbot, engine, settings):
    return main_window(qtbot, engine, settings, show=True)


def test_every_toggle_hides_and_shows_its_layer_and_survives_a_rebuild(qtbot, engine, settings):
    w = _main(qtbot, engine, settings)
    view, panel = w.view, w.display_panel
    view.set_odometry_path(Path([Pose(1, 1, 0), Pose(2, 1, 0), Pose(3, 2, 0)]))
    view.set_plan([[(1, 1), (2, 2)], [(2, 2), (3, 1)]], Path([Pose(1, 1, 0), Pose(2, 2, 0), Pose(3, 1, 0)]))
    for name in LAYERS:
        panel.boxes[name].setChecked(True)
        items = view.layer_items(name)
        assert items, f"no items for the layer {name}"
        assert all(i.visible() for i in items), name
        panel.boxes[name].setChecked(False)
        assert not any(i.visible() for i in view.layer_items(name)), name
    w.refresh_scene()                       # new items: still hidden
    for name in LAYERS:
        # the sensor scan is cast only while it is shown: hidden, it has no items at all
        assert (view.layer_items(name) or name == "scan") and not any(i.visible() for i in view.layer_items(name)), name
    # the choice is remembered
    w2 = _main(qtbot, engine, settings)
    assert not any(w2.display_panel.boxes[n].isChecked() for n in LAYERS)
    assert not any(i.visible() for i in w2.view.layer_items("grid"))


def test_labels_name_the_blocks(qtbot, engine, settings):
    w = _main(qtbot, engine, settings)
    # one LabelsItem holds every block's name (app.gl_view: one painter for all labels)
    assert sorted(t for i in w.view.layer_items("labels") for t in i.texts) == sorted(b.name for b in engine.world.blocks)


def test_top_view_and_the_saved_camera(qtbot, engine, settings):
    w = _main(qtbot, engine, settings)
    view, panel = w.view, w.display_panel
    assert not panel.restore_button.isEnabled()
    panel.top_button.click()
    cam = view.camera()
    assert cam["elevation"] == 90 and cam["fov"] <= 10  # nearly parallel rays
    assert cam["center"][:2] == pytest.approx((5.0, 4.0))
    # the whole room in the picture: its corners project inside the view
    from PySide6.QtGui import QVector4D

    vp = view.gl.getViewport()
    m = view.gl.projectionMatrix(vp, vp) * view.gl.viewMatrix()
    for x, y in engine.world.wall.points:
        p = m.map(QVector4D(x, y, 0.0, 1.0))
        assert abs(p.x() / p.w()) <= 1.0 and abs(p.y() / p.w()) <= 1.0
    view.reset_camera()
    view.zoom_in()
    view.gl.orbit(30, 10)
    saved = panel.save_camera()
    view.reset_camera()
    assert view.camera()["azimuth"] != pytest.approx(saved["azimuth"])
    # a new window restores it from the settings
    w2 = _main(qtbot, engine, settings)
    assert w2.display_panel.restore_button.isEnabled()
    assert w2.display_panel.restore_camera()
    got = w2.view.camera()
    for k in ("distance", "elevation", "azimuth", "fov"):
        assert got[k] == pytest.approx(saved[k]), k
    assert got["center"] == pytest.approx(saved["center"])


def test_a_broken_saved_camera_is_ignored(qtbot, engine, settings):
    settings.setValue("display/camera", "{not json")
    w = _main(qtbot, engine, settings)
    assert not w.display_panel.restore_camera() and not w.display_panel.restore_button.isEnabled()


def test_the_plan_of_build_rrt_shows_in_3d(qtbot, engine, settings):
    w = _main(qtbot, engine, settings)
    rrt = w.open_tool("build_rrt")
    qtbot.addWidget(rrt)
    try:
        w.display_panel.boxes["tree"].setChecked(True)
        w.display_panel.boxes["raw_path"].setChecked(True)
        rrt.seed_spin.setValue(3)
        with qtbot.waitSignal(rrt.planFinished, timeout=T) as blocker:
            rrt.generate()
        result = blocker.args[0]
        assert result is not None and result.found
        tree = w.view.tree_item
        assert tree is not None and tree.visible()
        assert len(tree.pos) == 2 * rrt.tree_plot.edge_count()
        raw = w.view.raw_path_item
        assert raw is not None and raw.visible() and len(raw.pos) == len(result.path)
    finally:
        rrt.shutdown(timeout=5.0)
