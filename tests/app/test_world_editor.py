"""The World editor driven like a user: simulated mouse and keyboard on the real window.

Each test works on a temporary copy of a sample project.  Expected polygons are computed from
the scene points the simulated mouse actually hit (``mapToScene`` of the pixel pressed), so
pixel rounding never makes a test flaky.
"""
from __future__ import annotations

import math
import shutil

import pytest
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtTest import QTest

from app.world_editor import WorldEditor
from app.world_editor.document import GOAL, ROBOT, START
from core.world import geometry as geo
from core.session.editor_document import drop_invalid_path
from core.session.engine import MobileRobotEngine
from core.world.project import read_project

LEFT = Qt.MouseButton.LeftButton
NOMOD = Qt.KeyboardModifier.NoModifier


@pytest.fixture
def project_file(tmp_path, request):
    name = getattr(request, "param", "differential")
    dst = tmp_path / f"{name}.mrp"
    shutil.copy(f"projects/{name}.mrp", dst)
    return dst


@pytest.fixture
def editor(qtbot, project_file, open_world_editor):
    engine = MobileRobotEngine()
    engine.open(project_file)
    ed = open_world_editor(engine)
    qtbot.waitUntil(lambda: ed.is_fitted() and ed.view.ppm() > 20, timeout=30_000)
    return ed


# ------------------------------------------------------------------ helpers

def px(ed, x, y) -> QPoint:
    return ed.view.mapFromScene(QPointF(x, y))


def scene(ed, p: QPoint) -> tuple[float, float]:
    s = ed.view.mapToScene(p)
    return s.x(), s.y()


def hover(ed, p: QPoint) -> None:
    """Move the mouse (no button) to ``p``.  Qt now and then drops a synthetic move (the first one
    after showing a window, or one merged with a pointer event), so repeat until it arrived."""
    vp = ed.view.viewport()
    target = ed.view.mapToScene(p)
    for _ in range(10):
        QTest.mouseMove(vp, p + QPoint(1, 1))
        QTest.mouseMove(vp, p)
        c = ed.view.cross
        if c is not None and abs(c.x() - target.x()) < 1e-9 and abs(c.y() - target.y()) < 1e-9:
            return
    raise AssertionError(f"the mouse move to {p} never arrived")


def drag(ed, a: QPoint, b: QPoint, steps: int = 5, mods=NOMOD) -> None:
    vp = ed.view.viewport()
    QTest.mousePress(vp, LEFT, mods, a)
    for i in range(1, steps + 1):
        t = i / steps
        QTest.mouseMove(vp, QPoint(round(a.x() + t * (b.x() - a.x())), round(a.y() + t * (b.y() - a.y()))))
    QTest.mouseRelease(vp, LEFT, mods, b)


def handle(ed, role0, *rest):
    for it in ed.overlay.items:
        role = getattr(it, "role", None)
        if role and role[0] == role0 and tuple(role[1:]) == tuple(rest):
            return it
    raise AssertionError(f"no handle {role0}{rest}")


def close_points(a, b, tol=1e-6) -> bool:
    return len(a) == len(b) and all(math.hypot(p[0] - q[0], p[1] - q[1]) <= tol for p, q in zip(a, b))


def block(ed, name):
    return ed.doc.world.block(name)


# ------------------------------------------------------------------ object level

def test_opens_the_project_and_shows_every_object(editor):
    ed = editor
    assert ed.block_item_count() == len(ed.engine.world.blocks) == 5
    assert ed.objects.count() == 4 + 5
    assert ed.view.transform().m22() < 0 < ed.view.transform().m11()  # y up
    # the world coordinates of a block corner land where the view shows them
    p = px(ed, 2.0, 5.0)
    assert scene(ed, p) == pytest.approx((2.0, 5.0), abs=1.0 / ed.view.ppm())


def test_move_a_block_by_dragging_then_undo_redo(editor):
    ed = editor
    b = block(ed, "block1")
    before = list(b.points)
    a, c = px(ed, 2.25, 2.5), px(ed, 3.4, 1.7)
    drag(ed, a, c)
    assert ed.selected is b
    (x0, y0), (x1, y1) = scene(ed, a), scene(ed, c)
    expected = geo.translate(before, x1 - x0, y1 - y0)
    assert close_points(b.points, expected)
    assert ed.stack.count() == 1 and ed.modified
    # the scene item follows the model (and is not left with a drag transform)
    item = ed.item_for(b)
    assert item.transform().isIdentity()
    assert close_points([(item.polygon()[i].x(), item.polygon()[i].y()) for i in range(4)], expected)
    ed.view.setFocus()
    QTest.keyClick(ed.view, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert b.points == before
    QTest.keyClick(ed.view, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier)
    assert close_points(b.points, expected)


def test_rotate_a_block_with_the_rotate_handle(editor):
    ed = editor
    b = block(ed, "L")
    ed.select(b)
    before = list(b.points)
    x0, y0, x1, y1 = geo.bounds(before)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    h = handle(ed, "rotate")
    a = ed.view.mapFromScene(h.pos())
    c = px(ed, cx + 1.5, cy)  # a quarter turn clockwise, roughly
    drag(ed, a, c)
    (ax, ay), (bx, by) = scene(ed, a), scene(ed, c)
    angle = math.atan2(by - cy, bx - cx) - math.atan2(ay - cy, ax - cx)
    assert angle == pytest.approx(-math.pi / 2, abs=0.05)
    expected = geo.rotate(before, angle, (cx, cy))
    assert close_points(b.points, expected)
    assert geo.area(b.points) == pytest.approx(geo.area(before))
    ed.stack.undo()
    assert b.points == before
    ed.stack.redo()
    assert close_points(b.points, expected)


def test_scale_a_block_with_a_corner_handle_and_an_edge_handle(editor):
    ed = editor
    b = block(ed, "block4")  # the triangle
    ed.select(b)
    before = list(b.points)
    x0, y0, x1, y1 = geo.bounds(before)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    h = handle(ed, "scale", 1, 1)
    a = ed.view.mapFromScene(h.pos())
    c = a + QPoint(40, -30)
    drag(ed, a, c)
    (ax, ay), (bx, by) = scene(ed, a), scene(ed, c)
    f = math.hypot(bx - cx, by - cy) / math.hypot(ax - cx, ay - cy)
    assert f > 1.2
    expected = geo.scale(before, f, f, (cx, cy))
    assert close_points(b.points, expected)
    assert geo.area(b.points) == pytest.approx(geo.area(before) * f * f)
    # an edge handle scales along one axis only
    mid = list(b.points)
    x0, y0, x1, y1 = geo.bounds(mid)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    h = handle(ed, "scale", 1, 0)
    a = ed.view.mapFromScene(h.pos())
    c = a + QPoint(-20, 0)
    drag(ed, a, c)
    (ax, _), (bx, _) = scene(ed, a), scene(ed, c)
    sx = (bx - cx) / (ax - cx)
    assert close_points(b.points, geo.scale(mid, sx, 1.0, (cx, cy)))
    ed.stack.undo()
    assert close_points(b.points, mid)
    ed.stack.undo()
    assert b.points == before
    ed.stack.redo()
    ed.stack.redo()
    assert close_points(b.points, geo.scale(mid, sx, 1.0, (cx, cy)))


def test_exact_numbers_in_the_object_panel(editor, qtbot):
    ed = editor
    b = block(ed, "L")
    ed.select(b)
    panel = ed.panel
    before = list(b.points)
    cx, cy = geo.centroid(before)
    panel.cx.setValue(cx + 1.0)
    panel.cx.editingFinished.emit()
    assert geo.centroid(b.points) == pytest.approx((cx + 1.0, cy))
    panel.rot.setValue(90)
    panel.findChild  # the Rotate button
    panel.rotate()
    x0, y0, x1, y1 = geo.bounds(b.points)
    assert (x1 - x0, y1 - y0) == pytest.approx((1.6, 1.2))
    panel.w.setValue(3.2)
    panel.w.editingFinished.emit()
    x0, y0, x1, y1 = geo.bounds(b.points)
    assert x1 - x0 == pytest.approx(3.2)
    panel.height.setValue(1.25)
    panel.height.editingFinished.emit()
    assert b.height == 1.25
    panel.name.setText("ell")
    panel.name.editingFinished.emit()
    assert b.name == "ell" and ed.objects.item(ed.row_of(b)).text() == "ell"
    panel.name.setText("block1")  # taken: refused
    panel.name.editingFinished.emit()
    assert b.name == "ell" and ed.messages
    # a typed vertex
    x = b.points[0][0] - 0.05
    pts = list(b.points)
    pts[0] = (x, pts[0][1])
    assert geo.polygon_problem(pts) is None
    panel.points.item(0, 0).setText(f"{x:.4f}")
    assert b.points[0][0] == pytest.approx(x, abs=1e-4)
    for _ in range(6):
        ed.stack.undo()
    assert b.points == before and b.name == "L" and b.height == 0.5


def test_delete_and_duplicate_with_undo(editor):
    ed = editor
    b = block(ed, "block2")
    QTest.mouseClick(ed.view.viewport(), LEFT, NOMOD, px(ed, 5.25, 5.0))
    assert ed.selected is b
    QTest.keyClick(ed.view, Qt.Key.Key_D, Qt.KeyboardModifier.ControlModifier)
    names = [x.name for x in ed.doc.world.blocks]
    assert len(names) == 6 and "block5" in names
    dup = block(ed, "block5")
    assert geo.area(dup.points) == pytest.approx(geo.area(b.points)) and dup.points != b.points
    ed.select(b)
    QTest.keyClick(ed.view, Qt.Key.Key_Delete)
    assert all(x is not b for x in ed.doc.world.blocks) and ed.selected is None
    assert ed.block_item(b) is None and ed.block_item_count() == 5
    ed.stack.undo()
    assert ed.doc.world.blocks[1] is b and ed.block_item(b) is not None
    ed.stack.undo()
    assert len(ed.doc.world.blocks) == 5
    # the wall cannot be deleted
    ed.select(ed.doc.world.wall)
    ed.delete_pressed()
    assert ed.messages and "cannot be deleted" in ed.messages[-1]


def test_select_the_wall_on_its_edge_and_move_it(editor):
    ed = editor
    wall = ed.doc.world.wall
    before = list(wall.points)
    a, c = px(ed, 10.0, 4.0), px(ed, 10.0, 4.0) + QPoint(25, 0)
    drag(ed, a, c)
    assert ed.selected is wall
    (x0, y0), (x1, y1) = scene(ed, a), scene(ed, c)
    assert close_points(wall.points, geo.translate(before, x1 - x0, y1 - y0))
    # clicking empty floor (inside the wall, away from its edge) selects nothing
    QTest.mouseClick(ed.view.viewport(), LEFT, NOMOD, px(ed, 4.0, 3.0))
    assert ed.selected is None


# ------------------------------------------------------------------ vertex level

def test_vertex_move_add_remove_on_a_non_convex_block(editor):
    ed = editor
    b = block(ed, "L")
    before = list(b.points)
    assert not geo.is_convex(before)
    QTest.mouseDClick(ed.view.viewport(), LEFT, NOMOD, px(ed, 6.4, 6.6))
    assert ed.selected is b and ed.vertex_mode
    assert len(ed.overlay.vertex_handles) == 6
    # move the inner corner (vertex 4, at 6.6 6.0)
    h = handle(ed, "vertex", 3)
    a = ed.view.mapFromScene(h.pos())
    c = px(ed, 6.9, 6.3)
    drag(ed, a, c)
    moved = list(before)
    moved[3] = scene(ed, c)
    assert close_points(b.points, moved)
    # add a point on the bottom edge (6.2,5.6)-(7.4,5.6) by double-clicking it
    QTest.mouseDClick(ed.view.viewport(), LEFT, NOMOD, px(ed, 6.8, 5.6))
    assert len(b.points) == 7
    assert b.points[1] == pytest.approx((scene(ed, px(ed, 6.8, 5.6))[0], 5.6), abs=1e-9)
    assert geo.polygon_problem(b.points) is None
    # select the new point and remove it with Delete
    h = handle(ed, "vertex", 1)
    QTest.mouseClick(ed.view.viewport(), LEFT, NOMOD, ed.view.mapFromScene(h.pos()))
    assert ed.selected_vertex == 1
    QTest.keyClick(ed.view, Qt.Key.Key_Delete)
    assert close_points(b.points, moved)
    # and remove a point through the context menu
    h = handle(ed, "vertex", 2)
    menu = ed.build_context_menu(ed.view.mapFromScene(h.pos()))
    acts = [a for a in menu.actions() if a.text().startswith("Remove point")]
    assert acts and acts[0].text() == "Remove point 3"
    acts[0].trigger()
    assert len(b.points) == 5
    # undo each step, then redo them
    states = []
    for _ in range(4):
        states.append(list(b.points))
        ed.stack.undo()
    assert b.points == before
    for s in reversed(states):
        ed.stack.redo()
        assert close_points(b.points, s)


def test_insert_point_from_the_edge_context_menu(editor):
    ed = editor
    b = block(ed, "block1")
    ed.select(b)
    ed.set_vertex_mode(True)
    menu = ed.build_context_menu(px(ed, 2.5, 2.0))
    act = next(a for a in menu.actions() if a.text() == "Insert point here")
    act.trigger()
    assert len(b.points) == 5 and b.points[2][0] == pytest.approx(2.5)


def test_a_self_intersecting_edit_is_refused_and_never_saved(editor):
    ed = editor
    b = block(ed, "block1")  # (2,0) (2.5,0) (2.5,5) (2,5)
    before = list(b.points)
    ed.select(b)
    ed.set_vertex_mode(True)
    h = handle(ed, "vertex", 0)
    a = ed.view.mapFromScene(h.pos())
    c = px(ed, 2.25, 6.0)  # crosses the top edge: a bow tie
    pts = list(before)
    pts[0] = scene(ed, c)
    assert geo.polygon_problem(pts)
    drag(ed, a, c)
    assert b.points == before
    assert ed.stack.count() == 0
    assert ed.messages and "refused" in ed.messages[-1] and "intersects itself" in ed.messages[-1]
    assert "refused" in ed.last_message
    assert close_points([(p.x(), p.y()) for p in ed.item_for(b).polygon()], before)
    # fewer than three points: refused too
    tri = block(ed, "block4")
    ed.select(tri)
    ed.set_vertex_mode(True)
    ed.set_selected_vertex(0)
    QTest.keyClick(ed.view, Qt.Key.Key_Delete)
    assert len(tri.points) == 3 and "at least 3 points" in ed.messages[-1]
    assert ed.save()
    saved = read_project(ed.engine.location)
    assert saved.world.block("block1").points == before


# ------------------------------------------------------------------ shapes

SHAPE_CASES = [
    ("triangle", {"size": 1.0}, 3),
    ("square", {"size": 0.6}, 4),
    ("ngon", {"sides": 7, "radius": 0.5}, 7),
    ("circle", {"radius": 0.4, "segments": 24}, 24),
    ("star", {"tips": 5, "outer": 0.6, "inner": 0.25}, 10),
]


@pytest.mark.parametrize("kind,sizes,count", SHAPE_CASES)
def test_insert_each_shape(editor, kind, sizes, count):
    ed = editor
    n = len(ed.doc.world.blocks)
    b = ed.insert_shape(kind, (8.7, 6.8), **sizes)
    assert b is not None and len(ed.doc.world.blocks) == n + 1 and ed.selected is b
    assert len(b.points) == count and geo.polygon_problem(b.points) is None
    x0, y0, x1, y1 = geo.bounds(b.points)
    assert ((x0 + x1) / 2) == pytest.approx(8.7, abs=0.06) and geo.point_polygon((8.7, 6.8), b.points)
    assert ed.block_item(b) is not None
    ed.stack.undo()
    assert len(ed.doc.world.blocks) == n and ed.block_item(b) is None
    ed.stack.redo()
    assert ed.doc.world.blocks[-1] is b


def test_insert_from_the_toolbar_goes_where_the_user_clicks(editor, monkeypatch):
    ed = editor
    monkeypatch.setattr(ed, "ask_shape",
                        lambda kind: ({"tips": 6, "outer": 0.5, "inner": 0.2} if kind == "star" else {}, 0.7))
    n = len(ed.doc.world.blocks)
    ed.insert_actions["star"].trigger()
    assert ed.placing is not None and ed.ghost is not None and len(ed.doc.world.blocks) == n
    p = px(ed, 3.5, 3.0)
    hover(ed, p)
    cx, cy = scene(ed, p)
    assert (ed.ghost.pos().x(), ed.ghost.pos().y()) == pytest.approx((cx, cy))  # the outline follows
    QTest.mouseClick(ed.view.viewport(), LEFT, NOMOD, p)
    assert ed.placing is None and ed.ghost is None
    b = ed.doc.world.blocks[-1]
    assert len(ed.doc.world.blocks) == n + 1 and ed.selected is b
    assert len(b.points) == 12 and b.height == 0.7
    assert geo.centroid(b.points) == pytest.approx((cx, cy), abs=1e-9)
    # Esc cancels a pending insertion
    ed.insert_actions["square"].trigger()
    assert ed.placing is not None
    QTest.keyClick(ed.view, Qt.Key.Key_Escape)
    assert ed.placing is None and ed.ghost is None
    # the context menu's "Insert here" puts it at the right-clicked point
    q = px(ed, 8.6, 6.6)
    menu = ed.build_context_menu(q)
    sub = next(a.menu() for a in menu.actions() if a.menu() is not None)
    next(a for a in sub.actions() if a.text().startswith("Star")).trigger()
    assert geo.centroid(ed.doc.world.blocks[-1].points) == pytest.approx(scene(ed, q), abs=1e-9)
    # bad sizes are refused with a message, nothing inserted
    n = len(ed.doc.world.blocks)
    assert ed.insert_shape("star", (1, 1), tips=5, outer=0.2, inner=0.5) is None
    assert len(ed.doc.world.blocks) == n and "inner" in ed.messages[-1]


# ------------------------------------------------------------------ robot

def test_move_start_and_rotate_goal_by_dragging(editor):
    ed = editor
    start0 = ed.doc.pose(START)
    a, c = px(ed, start0.x, start0.y), px(ed, 1.6, 2.2)
    drag(ed, a, c)
    (x0, y0), (x1, y1) = scene(ed, a), scene(ed, c)
    s = ed.doc.pose(START)
    assert (s.x, s.y, s.theta) == pytest.approx((start0.x + x1 - x0, start0.y + y1 - y0, start0.theta))
    assert ed.markers[START].pos().x() == pytest.approx(s.x)
    assert ed.markers[START].ok
    # rotate the goal with its knob to point along -x
    g0 = ed.doc.pose(GOAL)
    k = ed.knobs[GOAL]
    a = ed.view.mapFromScene(k.pos())
    c = px(ed, g0.x - 1.0, g0.y)
    drag(ed, a, c)
    gx, gy = scene(ed, c)
    g = ed.doc.pose(GOAL)
    assert (g.x, g.y) == (g0.x, g0.y)
    assert g.theta == pytest.approx(geo.wrap_angle(math.atan2(gy - g0.y, gx - g0.x)))
    assert abs(abs(g.theta) - math.pi) < 0.05
    assert ed.markers[GOAL].rotation() == pytest.approx(math.degrees(g.theta))
    ed.stack.undo()
    assert ed.doc.pose(GOAL).theta == pytest.approx(g0.theta)
    ed.stack.undo()
    assert (ed.doc.pose(START).x, ed.doc.pose(START).y) == (start0.x, start0.y)
    ed.stack.redo()
    ed.stack.redo()
    assert ed.doc.pose(GOAL).theta == pytest.approx(g.theta)


def test_start_in_a_block_or_outside_the_wall_is_red(editor):
    ed = editor
    start = ed.doc.pose(START)
    # into block1 (x 2..2.5)
    drag(ed, px(ed, start.x, start.y), px(ed, 2.25, 1.0))
    assert not ed.markers[START].ok
    assert "collides" in ed.panel.pose_state.text()
    # outside the wall
    ed.place_pose(GOAL, 10.5, 4.0)
    assert not ed.markers[GOAL].ok and "not inside the wall" in ed.markers[GOAL].toolTip()
    ed.stack.undo()
    ed.stack.undo()
    assert ed.markers[START].ok and ed.markers[GOAL].ok


def test_edit_the_robot_footprint(editor):
    ed = editor
    ed.act_robot.trigger()
    assert ed.selected == ROBOT and ed.vertex_mode
    shape0 = list(ed.doc.robot.shape)
    s = ed.doc.pose(START)
    h = handle(ed, "vertex", 1)  # (0.3, -0.2) in the robot frame
    a = ed.view.mapFromScene(h.pos())
    c = a + QPoint(15, 10)
    drag(ed, a, c)
    wx, wy = scene(ed, c)
    local = (wx - s.x, wy - s.y)  # start theta is 0
    new = list(shape0)
    new[1] = local
    assert close_points(ed.doc.robot.shape, new)
    # both markers show the new footprint
    for m in ed.markers.values():
        assert m.poly[1].x() == pytest.approx(local[0])
    ed.stack.undo()
    assert ed.doc.robot.shape == shape0


# ------------------------------------------------------------------ view

def test_zoom_pan_crosshair_rulers_and_status(editor):
    ed = editor
    view = ed.view
    p = px(ed, 5.0, 4.0)
    hover(ed, p)
    x, y = scene(ed, p)
    assert view.cross is not None and (view.cross.x(), view.cross.y()) == pytest.approx((x, y))
    assert f"{x:.3f}" in ed.cursor_label.text() and f"{y:.3f}" in ed.cursor_label.text()
    assert ed.hruler.cursor_value == pytest.approx(x) and ed.vruler.cursor_value == pytest.approx(y)
    # the ruler's pixel for a world x is where the view draws it
    gx = view.viewport().mapToGlobal(px(ed, 4.0, 0.0)).x()
    assert ed.hruler.to_px(4.0) == pytest.approx(ed.hruler.mapFromGlobal(QPoint(gx, 0)).x(), abs=1.0)
    ppm = view.ppm()
    QTest.keyClick(view, Qt.Key.Key_Plus)
    assert view.ppm() == pytest.approx(ppm * 1.25)
    QTest.keyClick(view, Qt.Key.Key_Minus)
    assert view.ppm() == pytest.approx(ppm)
    view.zoom(2.0, p)  # as a wheel step does: the point under the cursor stays
    assert scene(ed, p) == pytest.approx((x, y), abs=2.0 / view.ppm())
    assert view.transform().m22() < 0
    # pan by dragging empty space
    before = view.mapToScene(view.viewport().rect().center())
    drag(ed, px(ed, 9.5, 0.4), px(ed, 9.5, 0.4) + QPoint(-40, 0))
    after = view.mapToScene(view.viewport().rect().center())
    assert after.x() > before.x()
    # the selected object's dimensions in the status bar
    ed.select(block(ed, "L"))
    assert "1.200 × 1.600 m" in ed.dims_label.text() and "non-convex" in ed.dims_label.text()


def test_snap_to_grid(editor):
    ed = editor
    ed.act_snap.setChecked(True)
    ed.grid_input.setValue(0.25)
    b = block(ed, "block2")
    a, c = px(ed, 5.25, 5.0), px(ed, 6.02, 4.11)
    drag(ed, a, c)
    for x, y in b.points:
        assert x / 0.25 == pytest.approx(round(x / 0.25), abs=1e-9)
        assert y / 0.25 == pytest.approx(round(y / 0.25), abs=1e-9)
    assert ed.stack.count() == 1


# ------------------------------------------------------------------ save, reload, close

def test_save_reload_and_find_the_same_world(editor, qtbot):
    ed = editor
    events = []
    ed.engine.subscribe(events.append)
    drag(ed, px(ed, 2.25, 2.5), px(ed, 3.0, 2.5))
    ed.insert_shape("circle", (8.5, 6.5), radius=0.3)
    drag(ed, px(ed, 1.0, 1.0), px(ed, 1.0, 1.8))
    world, robot = ed.doc.world, ed.doc.robot
    assert ed.save()
    assert not ed.modified and not ed.engine.dirty
    assert "project" in events and "saved" in events
    assert ed.engine.world.block("block1").points == world.block("block1").points
    again = read_project(ed.engine.location)
    assert [(b.name, b.points, b.height) for b in again.world.blocks] == \
        [(b.name, b.points, b.height) for b in world.blocks]
    assert again.world.wall.points == world.wall.points
    assert (again.robot.start.x, again.robot.start.y) == pytest.approx((robot.start.x, robot.start.y))
    assert again.robot.shape == robot.shape
    # the editor keeps working on its own copy: a later edit does not touch the engine
    saved_y = robot.start.y
    ed.stack.undo()
    assert ed.doc.robot.start.y == pytest.approx(1.0)
    assert ed.engine.robot.start.y == pytest.approx(saved_y) and saved_y > 1.5
    assert ed.modified


def test_closing_with_unsaved_edits_asks(editor, monkeypatch):
    ed = editor
    ed.insert_shape("square", (8.5, 6.5), size=0.4)
    answers = ["cancel"]
    monkeypatch.setattr(ed, "ask_unsaved", lambda: answers[0])
    ed.close()
    assert ed.isVisible()
    answers[0] = "discard"
    ed.close()
    assert not ed.isVisible()
    assert len(ed.engine.world.blocks) == 5  # discarded: the engine never saw it


def test_save_with_a_bad_start_asks_first(editor, monkeypatch):
    ed = editor
    ed.place_pose(START, 2.25, 1.0)  # inside block1
    asked = []
    monkeypatch.setattr(ed, "confirm", lambda title, text: asked.append(text) or False)
    assert not ed.save()
    assert asked and "start" in asked[0]
    assert ed.modified


def test_a_project_opened_in_the_studio_reloads_a_clean_editor(editor, qtbot, tmp_path):
    ed = editor
    other = tmp_path / "room.mrp"
    shutil.copy("projects/room.mrp", other)
    ed.engine.open(other)
    qtbot.waitUntil(lambda: len(ed.doc.world.blocks) == 4, timeout=30_000)
    assert ed.block_item_count() == 4


def test_wheel_zooms_about_the_cursor_and_keys_nudge(editor):
    from PySide6.QtCore import QPoint as P
    from PySide6.QtGui import QWheelEvent
    from PySide6.QtWidgets import QApplication

    ed = editor
    view = ed.view
    p = px(ed, 5.0, 4.0)
    x, y = scene(ed, p)
    ppm = view.ppm()
    ev = QWheelEvent(QPointF(p), QPointF(view.viewport().mapToGlobal(p)), P(0, 0), P(0, 120),
                     Qt.MouseButton.NoButton, Qt.KeyboardModifier.NoModifier, Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(view.viewport(), ev)
    assert view.ppm() == pytest.approx(ppm * 1.2)
    assert scene(ed, p) == pytest.approx((x, y), abs=2.0 / view.ppm())
    # arrow keys move the selection by one grid step (Shift: ten)
    b = block(ed, "block3")
    ed.select(b)
    before = list(b.points)
    view.setFocus()
    QTest.keyClick(view, Qt.Key.Key_Left)
    QTest.keyClick(view, Qt.Key.Key_Up, Qt.KeyboardModifier.ShiftModifier)
    assert close_points(b.points, geo.translate(before, -0.1, 1.0))
    QTest.keyClick(view, Qt.Key.Key_BracketLeft)  # rotate 15 degrees
    assert geo.area(b.points) == pytest.approx(geo.area(before))
    assert ed.stack.count() == 3
    QTest.keyClick(view, Qt.Key.Key_Escape)
    assert ed.selected is None


def test_apply_reaches_other_windows_through_the_bridge(editor, qtbot):
    from app.bridge import bridge_for

    ed = editor
    seen = []
    bridge_for(ed.engine).changed.connect(seen.append)
    ed.insert_shape("triangle", (8.5, 6.5), size=0.5)
    with qtbot.waitSignal(bridge_for(ed.engine).changed, timeout=30_000):
        ed.apply()
    qtbot.waitUntil(lambda: "project" in seen, timeout=30_000)
    assert len(ed.engine.world.blocks) == 6 and ed.engine.dirty
    assert ed.engine.world.blocks[-1] is not ed.doc.world.blocks[-1]  # a copy
    assert len(ed.doc.world.blocks) == 6 and ed.block_item_count() == 6  # the editor did not reload itself


def test_robot_footprint_vertex_in_the_robot_frame_when_the_start_is_turned(editor):
    ed = editor
    ed.commit_pose(START, type(ed.doc.pose(START))(3.5, 2.0, math.pi / 2), "turn")
    ed.select(ROBOT)
    ed.set_vertex_mode(True)
    shape0 = list(ed.doc.robot.shape)
    h = handle(ed, "vertex", 2)  # (0.3, 0.2) in the robot frame -> world (3.3, 2.3)
    assert (h.pos().x(), h.pos().y()) == pytest.approx((3.3, 2.3))
    a = ed.view.mapFromScene(h.pos())
    c = a + QPoint(-12, -6)
    drag(ed, a, c)
    wx, wy = scene(ed, c)
    # world -> robot frame: rotate by -90 degrees about the start
    local = ((wy - 2.0), -(wx - 3.5))
    assert ed.doc.robot.shape[2] == pytest.approx(local, abs=1e-9)
    assert ed.doc.robot.shape[:2] == shape0[:2]
    # a footprint vertex dragged across the shape is refused like any polygon
    h = handle(ed, "vertex", 0)
    c = px(ed, 3.5, 2.6)  # local (0.6, 0): beyond the opposite edge
    wx, wy = scene(ed, c)
    bad = list(ed.doc.robot.shape)
    bad[0] = ((wy - 2.0), -(wx - 3.5))
    assert geo.polygon_problem(bad)
    drag(ed, ed.view.mapFromScene(h.pos()), c)
    assert ed.doc.robot.shape[2] == pytest.approx(local, abs=1e-9) and "refused" in ed.messages[-1]


def test_a_clean_editor_follows_in_place_world_edits(editor, qtbot):
    ed = editor
    ed.engine.world.blocks.pop()
    ed.engine.world_changed()
    qtbot.waitUntil(lambda: len(ed.doc.world.blocks) == 4, timeout=30_000)
    assert ed.block_item_count() == 4


def test_scale_the_robot_footprint_with_a_handle(editor):
    ed = editor
    ed.select(ROBOT)
    assert not ed.vertex_mode
    shape0 = list(ed.doc.robot.shape)  # start at (1, 1, 0): robot frame = world - (1, 1)
    h = handle(ed, "scale", 1, 1)
    a = ed.view.mapFromScene(h.pos())
    c = a + QPoint(12, -8)
    drag(ed, a, c)
    (ax, ay), (bx, by) = scene(ed, a), scene(ed, c)
    cx, cy = 1.0, 1.0  # the box centre of the footprint
    f = math.hypot(bx - cx, by - cy) / math.hypot(ax - cx, ay - cy)
    assert close_points(ed.doc.robot.shape, geo.scale(shape0, f, f, (0.0, 0.0)), 1e-6)
    assert ed.doc.pose(START).x == 1.0  # the pose did not move
    ed.stack.undo()
    assert ed.doc.robot.shape == shape0


def test_rotate_the_wall_from_the_panel_and_pan_with_the_middle_button(editor):
    ed = editor
    wall = ed.doc.world.wall
    ed.select(wall)
    ed.panel.rot.setValue(90)
    ed.panel.rotate()
    x0, y0, x1, y1 = geo.bounds(wall.points)
    assert (x1 - x0, y1 - y0) == pytest.approx((8.0, 10.0))
    assert geo.centroid(wall.points) == pytest.approx((5.0, 4.0))
    ed.stack.undo()
    vp = ed.view.viewport()
    before = ed.view.mapToScene(vp.rect().center())
    a = px(ed, 4.0, 3.0)
    QTest.mousePress(vp, Qt.MouseButton.MiddleButton, NOMOD, a)
    QTest.mouseMove(vp, a + QPoint(0, 30))
    QTest.mouseRelease(vp, Qt.MouseButton.MiddleButton, NOMOD, a + QPoint(0, 30))
    after = ed.view.mapToScene(vp.rect().center())
    assert after.y() > before.y() + 0.1  # dragged the world down: we now look higher up
    assert ed.stack.count() == 1  # panning is not an edit


def test_save_a_new_project_asks_where(qtbot, tmp_path, monkeypatch):
    engine = MobileRobotEngine()  # new, never saved
    ed = WorldEditor(engine)
    qtbot.addWidget(ed)
    monkeypatch.setattr(ed, "ask_unsaved", lambda: "discard")
    target = tmp_path / "new.mrp"
    monkeypatch.setattr(ed, "ask_save_location", lambda: str(target))
    ed.insert_shape("ngon", (7.0, 2.0), sides=5, radius=0.4)
    assert ed.save()
    assert engine.location == str(target)
    assert [len(b.points) for b in read_project(target).world.blocks] == [4, 5]


def test_discarding_on_close_starts_fresh_when_shown_again(editor, monkeypatch):
    ed = editor
    ed.insert_shape("square", (8.5, 6.5), size=0.4)
    ed.close()  # the fixture answers "discard"
    assert not ed.isVisible()
    ed.show()
    assert len(ed.doc.world.blocks) == 5 and not ed.modified and ed.stack.count() == 0


def test_block_names_on_the_canvas_follow_renames_and_drags(editor):
    ed = editor
    b = block(ed, "block1")
    item = ed.item_for(b)
    assert ed.show_names and item.label is not None and item.label.text() == "block1"
    assert geo.point_polygon((item.label.pos().x(), item.label.pos().y()), b.points)
    drag(ed, px(ed, 2.25, 2.5), px(ed, 3.25, 2.5))
    item = ed.item_for(b)
    assert geo.point_polygon((item.label.pos().x(), item.label.pos().y()), b.points)
    ed.select(b)
    ed.panel.name.setText("shelf")
    ed.panel.name.editingFinished.emit()
    assert item.label.text() == "shelf"
    ed.act_names.setChecked(False)
    assert all(ed.item_for(x).label is None for x in ed.doc.world.blocks)


def test_random_point_drags_never_store_an_invalid_polygon(editor):
    import random

    ed = editor
    rnd = random.Random(8)
    b = block(ed, "L")
    ed.select(b)
    QTest.keyClick(ed.view, Qt.Key.Key_V)
    assert ed.vertex_mode
    refused = accepted = 0
    for _ in range(25):
        i = rnd.randrange(len(b.points))
        a = ed.view.mapFromScene(handle(ed, "vertex", i).pos())
        c = px(ed, rnd.uniform(5.8, 7.8), rnd.uniform(5.2, 7.6))
        candidate = list(b.points)
        candidate[i] = scene(ed, c)
        n_msgs = len(ed.messages)
        drag(ed, a, c)
        assert geo.polygon_problem(b.points) is None
        if geo.polygon_problem(candidate):
            refused += 1
            assert len(ed.messages) == n_msgs + 1
        else:
            accepted += 1
            assert close_points(b.points, candidate)
    assert refused and accepted  # both paths were exercised
    while ed.stack.canUndo():
        ed.stack.undo()
    assert b.points == [(6.2, 5.6), (7.4, 5.6), (7.4, 6.0), (6.6, 6.0), (6.6, 7.2), (6.2, 7.2)]


def test_the_shape_dialog_gives_sizes_and_height(qtbot):
    from app.world_editor.shapes import SHAPES, ShapeDialog

    dlg = ShapeDialog("star")
    qtbot.addWidget(dlg)
    dlg.inputs["tips"].setValue(7)
    dlg.inputs["outer"].setValue(1.5)
    dlg.inputs["inner"].setValue(0.5)
    dlg.height_input.setValue(0.9)
    sizes, height = dlg.values()
    assert sizes == {"tips": 7, "outer": 1.5, "inner": 0.5} and height == 0.9
    pts = SHAPES["star"].build((1.0, 2.0), **sizes)
    assert len(pts) == 14 and geo.polygon_problem(pts) is None
    with pytest.raises(ValueError, match="sides must be between"):
        SHAPES["ngon"].build((0, 0), sides=2, radius=1)
    with pytest.raises(ValueError, match="unknown size"):
        SHAPES["square"].build((0, 0), radius=1)


def test_closing_and_choosing_save_writes_the_file(editor, monkeypatch):
    ed = editor
    ed.insert_shape("triangle", (8.6, 2.0), size=0.5)
    monkeypatch.setattr(ed, "ask_unsaved", lambda: "save")
    ed.close()
    assert not ed.isVisible()
    assert len(read_project(ed.engine.location).world.blocks) == 6


def test_a_stray_pointer_move_during_a_drag_is_ignored(editor):
    from PySide6.QtCore import QEvent
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    ed = editor
    b = block(ed, "block3")
    before = list(b.points)
    vp = ed.view.viewport()
    a, c = px(ed, 7.75, 2.5), px(ed, 8.5, 3.0)
    QTest.mousePress(vp, LEFT, NOMOD, a)
    QTest.mouseMove(vp, a + QPoint(10, 0))
    far = px(ed, 1.0, 7.0)  # a move with no button down (the real pointer of the X server, say)
    ev = QMouseEvent(QEvent.Type.MouseMove, QPointF(far), QPointF(vp.mapToGlobal(far)), Qt.MouseButton.NoButton,
                     Qt.MouseButton.NoButton, NOMOD)
    QApplication.sendEvent(vp, ev)
    QTest.mouseRelease(vp, LEFT, NOMOD, c)  # the release point decides
    (x0, y0), (x1, y1) = scene(ed, a), scene(ed, c)
    assert close_points(b.points, geo.translate(before, x1 - x0, y1 - y0))


def test_apply_removes_a_planned_path_that_the_edited_world_blocks(qtbot, tmp_path, monkeypatch):
    from core.planning import PlanningProblem, plan

    engine = MobileRobotEngine()
    shutil.copy("projects/room.mrp", tmp_path / "room.mrp")
    engine.open(tmp_path / "room.mrp")
    path = plan(PlanningProblem.from_project(engine.project, seed=7, step=0.5, timeout=1e9), "rrt-connect").path
    engine.set_path(path)
    ed = WorldEditor(engine)
    monkeypatch.setattr(ed, "notify", lambda *_: None)
    monkeypatch.setattr(ed, "ask_unsaved", lambda: "discard")
    qtbot.addWidget(ed)
    assert drop_invalid_path(ed.edited_project()) is False  # nothing blocks it yet
    assert ed.apply() and engine.path is not None
    a, b = path.configurations[0], path.configurations[1]
    ed.insert_shape("square", ((a.x + b.x) / 2, (a.y + b.y) / 2), size=0.3)  # onto the first motion
    assert ed.apply()
    assert engine.path is None
    assert "no longer fits" in ed.statusBar().currentMessage()


def test_a_block_can_be_made_unknown_to_the_planner_with_undo(editor, tmp_path):
    """The panel's "Known to the planner" box sets known="false" (undoable); the block is then
    drawn see-through, and the saved project keeps the attribute."""
    from app.world_editor.window import UNKNOWN_BLOCK_ALPHA

    ed = editor
    b = ed.doc.world.blocks[0]
    ed.select(b)
    assert ed.panel.known.isEnabled() and ed.panel.known.isChecked()
    ed.panel.known.setChecked(False)
    assert b.known is False
    assert ed.item_for(b).fill.alpha() == UNKNOWN_BLOCK_ALPHA
    ed.stack.undo()
    assert b.known is True and ed.item_for(b).fill.alpha() == 255 and ed.panel.known.isChecked()
    ed.stack.redo()
    assert b.known is False
    ed.select(ed.doc.world.wall)
    assert not ed.panel.known.isEnabled()  # the wall is always known
    out = tmp_path / "unknown.mrp"
    from core.world.project import save_project

    save_project(ed.doc.project, out)
    again = read_project(out)
    assert [x.known for x in again.world.blocks] == [x.known for x in ed.doc.world.blocks]
    assert again.world.blocks[0].known is False
