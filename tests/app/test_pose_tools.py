"""Start and goal by mouse in the Build RRT pictures: drag a marker to place it, drag its arrow
to turn it; red while not free.  Real mouse events on the plot's viewport; expected poses come
from the scene points the events were sent at, so pixel rounding cannot make them flaky."""
from __future__ import annotations

import math
import shutil
from pathlib import Path as FsPath

import pytest
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication

from app.rrt_plot import NOT_FREE_COLOR
from core.session.engine import MobileRobotEngine

ROOT = FsPath(__file__).resolve().parents[2]
LEFT = Qt.MouseButton.LeftButton


@pytest.fixture
def window(open_build_rrt, tmp_path, monkeypatch):
    import pyqtgraph as pg

    # pyqtgraph drops mouse moves closer than 1/mouseRateLimit s apart: events sent at once
    # would be dropped or not depending on the machine's speed
    monkeypatch.setitem(pg.CONFIG_OPTIONS, "mouseRateLimit", 0)
    dst = tmp_path / "room.mrp"
    shutil.copyfile(ROOT / "projects" / "room.mrp", dst)
    e = MobileRobotEngine()
    e.open(dst)
    return open_build_rrt(e)


def _pixel(plot, x: float, y: float) -> QPoint:
    scene_pt = plot.getViewBox().mapViewToScene(QPointF(x, y))
    return plot.mapFromScene(scene_pt)


def _world(plot, px: QPoint) -> tuple[float, float]:
    q = plot.getViewBox().mapSceneToView(plot.mapToScene(px))
    return q.x(), q.y()


def _send(widget, kind, pos: QPoint, buttons) -> None:
    button = LEFT if kind != QEvent.Type.MouseMove else Qt.MouseButton.NoButton
    ev = QMouseEvent(kind, QPointF(pos), QPointF(widget.mapToGlobal(pos)), button, buttons,
                     Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(widget, ev)


def drag(plot, a: QPoint, b: QPoint, steps: int = 8) -> None:
    vp = plot.viewport()
    _send(vp, QEvent.Type.MouseMove, a, Qt.MouseButton.NoButton)  # a real mouse hovers there first
    _send(vp, QEvent.Type.MouseButtonPress, a, LEFT)
    for k in range(1, steps + 1):
        p = QPoint(a.x() + (b.x() - a.x()) * k // steps, a.y() + (b.y() - a.y()) * k // steps)
        _send(vp, QEvent.Type.MouseMove, p, LEFT)
    _send(vp, QEvent.Type.MouseButtonRelease, b, Qt.MouseButton.NoButton)


def test_dragging_the_start_marker_places_the_start(qtbot, window):
    plot = window.tree_plot
    start = window.start_editor.pose()
    a = _pixel(plot, start.x, start.y)
    b = _pixel(plot, 3.5, 1.5)
    gx, gy = _world(plot, a)           # where the press really hit
    hx, hy = _world(plot, b)
    view_range = plot.getViewBox().viewRange()
    drag(plot, a, b)
    p = window.start_editor.pose()
    assert (p.x, p.y) == pytest.approx((start.x + hx - gx, start.y + hy - gy), abs=1e-3)
    assert p.theta == pytest.approx(start.theta)
    assert plot.getViewBox().viewRange() == view_range  # the drag moved the marker, not the view
    assert window.start_editor.valid and window.generate_button.isEnabled()
    # the other picture shows it too
    xs, _ = window.opt_plot.start_item.getData()
    assert min(xs) < p.x < max(xs)


def test_dragging_the_arrow_turns_the_goal(qtbot, window):
    plot = window.tree_plot
    goal = window.goal_editor.pose()
    tip = plot.arrow_tip("goal")
    a = _pixel(plot, *tip)
    b = _pixel(plot, goal.x - 1.0, goal.y - 1.0)   # down-left of the goal: heading about -135 deg
    hx, hy = _world(plot, b)
    drag(plot, a, b)
    p = window.goal_editor.pose()
    assert (p.x, p.y) == pytest.approx((goal.x, goal.y))
    assert p.theta == pytest.approx(math.atan2(hy - goal.y, hx - goal.x), abs=1e-3)
    assert window.goal_editor.theta.value() == pytest.approx(math.degrees(p.theta), abs=0.1)


def test_a_start_dragged_into_a_block_turns_red_and_blocks_generate(qtbot, window):
    plot = window.tree_plot
    start = window.start_editor.pose()
    assert plot.endpoint_color("start") != NOT_FREE_COLOR
    block = window.engine.world.blocks[0]                  # room: block1 at x 2 ... 2.5
    bx = sum(p[0] for p in block.points) / len(block.points)
    by = sum(p[1] for p in block.points) / len(block.points)
    drag(plot, _pixel(plot, start.x, start.y), _pixel(plot, bx, by))
    assert not window.start_editor.valid
    assert block.name in window.start_editor.message.text()
    assert plot.endpoint_color("start") == NOT_FREE_COLOR
    assert window.opt_plot.endpoint_color("start") == NOT_FREE_COLOR
    assert not window.generate_button.isEnabled()
    here = window.start_editor.pose()
    drag(plot, _pixel(plot, here.x, here.y), _pixel(plot, start.x, start.y))   # and back: free again
    assert window.start_editor.valid, window.start_editor.message.text()
    assert plot.endpoint_color("start") != NOT_FREE_COLOR


def test_a_drag_on_empty_floor_still_pans(qtbot, window):
    plot = window.tree_plot
    before = window.start_editor.pose(), window.goal_editor.pose()
    x0 = plot.getViewBox().viewRange()[0][0]
    drag(plot, _pixel(plot, 4.0, 1.0), _pixel(plot, 4.8, 1.0))
    assert (window.start_editor.pose(), window.goal_editor.pose()) == before
    assert plot.getViewBox().viewRange()[0][0] < x0        # the view moved right-to-left


def test_no_dragging_while_the_planner_runs(qtbot, window):
    plot = window.tree_plot
    window.iter_spin.setValue(10_000_000)
    from core.world.model import Block

    world = window.engine.world
    world.blocks.append(Block(name="ring-bottom", points=[(7.8, 5.8), (10.5, 5.8), (10.5, 6.0), (7.8, 6.0)]))
    world.blocks.append(Block(name="ring-left", points=[(7.8, 5.8), (8.0, 5.8), (8.0, 8.5), (7.8, 8.5)]))
    window.time_spin.setValue(3600)
    start = window.start_editor.pose()
    assert window.generate()
    drag(plot, _pixel(plot, start.x, start.y), _pixel(plot, 3.5, 1.5))
    assert window.start_editor.pose() == start
    window.abort()
    qtbot.waitUntil(lambda: not window.busy, timeout=30_000)


# ---------------------------------------------------------------- the 3D pose tool
def _gl_pixel(view, x: float, y: float) -> QPoint:
    from PySide6.QtGui import QVector4D

    g = view.gl
    vp = g.getViewport()
    p = (g.projectionMatrix(vp, vp) * g.viewMatrix()).map(QVector4D(x, y, 0.0, 1.0))
    return QPoint(round((p.x() / p.w() + 1) / 2 * g.width()), round((1 - p.y() / p.w()) / 2 * g.height()))


@pytest.mark.gl
@pytest.mark.parametrize("which", ["start", "goal"])
def test_the_3d_pose_tool_places_a_pose_by_press_and_drag(qtbot, tmp_path, which):
    from studio_helpers import main_window, sample_engine, settings_file

    engine = sample_engine(tmp_path)
    w = main_window(qtbot, engine, settings_file(tmp_path), show=True)
    w.view.set_auto_rotate(False)
    w.view.gl.setCameraPosition(elevation=50, azimuth=-70)
    (w.act_set_start if which == "start" else w.act_set_goal).trigger()
    assert w.view.gl.pose_tool == which
    camera = w.view.camera()
    a, b = _gl_pixel(w.view, 3.5, 1.5), _gl_pixel(w.view, 3.5, 3.0)    # heading about +90 deg
    ax, ay = w.view.gl.floor_point(a.x(), a.y())
    bx, by = w.view.gl.floor_point(b.x(), b.y())
    assert (ax, ay) == pytest.approx((3.5, 1.5), abs=0.05)              # the ray cast hits the floor there
    gl_widget = w.view.gl
    _send(gl_widget, QEvent.Type.MouseButtonPress, a, LEFT)
    for k in range(1, 6):
        _send(gl_widget, QEvent.Type.MouseMove, QPoint(a.x() + (b.x() - a.x()) * k // 5,
                                                       a.y() + (b.y() - a.y()) * k // 5), LEFT)
    _send(gl_widget, QEvent.Type.MouseButtonRelease, b, Qt.MouseButton.NoButton)
    pose = getattr(engine.robot, which)
    assert (pose.x, pose.y) == pytest.approx((ax, ay), abs=1e-6)
    assert pose.theta == pytest.approx(math.atan2(by - ay, bx - ax), abs=1e-6)
    assert w.view.camera() == camera                  # the drag placed a pose, it did not orbit
    assert w.view.gl.pose_tool is None and not w.act_set_start.isChecked() and not w.act_set_goal.isChecked()
    assert engine.dirty and w.last_pose_free
    # the scene shows it: the marker moved there

    def marker_at_pose():
        item = w.view.start_item if which == "start" else w.view.goal_item
        v = item.opts["meshdata"].vertexes()
        return math.hypot(v[:, 0].mean() - pose.x, v[:, 1].mean() - pose.y) < 0.3

    qtbot.waitUntil(marker_at_pose, timeout=20_000)
