"""The defects of issue 16, each pinned by a test that failed before its fix."""
from __future__ import annotations

import re
import sys
from pathlib import Path as FsPath

import pytest
from PySide6.QtCore import QRect, Qt
from PySide6.QtGui import QKeySequence
from PySide6.QtWidgets import QApplication, QTreeWidgetItemIterator

from core.session.engine import MobileRobotEngine
from studio_helpers import sample_engine
from core.world.model import Block

ROOT = FsPath(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:  # tests/canopen must not shadow our canopen package
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]
T = 60_000  # ms: every wait's time-out


@pytest.fixture
def engine(tmp_path) -> MobileRobotEngine:
    return sample_engine(tmp_path)      # a copy of the room sample, opened


@pytest.fixture
def build_rrt(open_build_rrt, engine):
    return open_build_rrt(engine)


# ---------------------------------------------------------------- 1. the status line's height
@pytest.mark.parametrize("planner", ["rrt", "rrt-star"])
def test_the_rrpc_message_gets_the_lines_it_needs(qtbot, build_rrt, planner):
    w = build_rrt
    w.resize(1366, 700)  # what a 1366 x 768 screen leaves: the left column is short of height
    w.planner_combo.setCurrentText(planner)
    w.seed_spin.setValue(7)
    w.iter_spin.setValue(20_000)
    with qtbot.waitSignal(w.planFinished, timeout=T) as plan:
        w.generate_button.click()
    assert plan.args[0] is not None and plan.args[0].found
    with qtbot.waitSignal(w.optimiseFinished, timeout=T) as opt:
        w.optimise_button.click()
    assert opt.args[0] is not None
    label = w.status_label
    assert label.text().startswith("RRPC:")
    qtbot.waitUntil(lambda: label.height() >= label.heightForWidth(label.width()), timeout=T)
    lines = label.heightForWidth(label.width()) / label.fontMetrics().lineSpacing()
    assert lines >= 1.9, "the message should need two lines at this width (else the test shows nothing)"
    # the same by the font's own measure: the text wrapped at the label's width fits its height
    fm, room = label.fontMetrics(), label.contentsRect()
    flags = int(Qt.TextFlag.TextWordWrap.value | Qt.AlignmentFlag.AlignLeft.value)
    needed = fm.boundingRect(QRect(0, 0, room.width(), 100_000), flags, label.text()).height()
    assert needed >= 2 * fm.lineSpacing()
    assert room.height() >= needed, f"{needed} px of text in a label {room.height()} px high"


# ---------------------------------------------------------------- 2. another project while planning
def _enclose_goal(engine):
    world = engine.world
    world.blocks.append(Block(name="ring-bottom", points=[(7.8, 5.8), (10.5, 5.8), (10.5, 6.0), (7.8, 6.0)]))
    world.blocks.append(Block(name="ring-left", points=[(7.8, 5.8), (8.0, 5.8), (8.0, 8.5), (7.8, 8.5)]))
    engine.world_changed()


def test_opening_another_project_while_planning_says_the_plan_stopped(qtbot, build_rrt, engine):
    w = build_rrt
    w.seed_spin.setValue(7)
    with qtbot.waitSignal(w.planFinished, timeout=T):
        w.generate_button.click()
    with qtbot.waitSignal(w.optimiseFinished, timeout=T):
        w.optimise_button.click()
    assert w.path_choice.currentIndex() == 1  # "Optimised (RRPC)"
    _enclose_goal(engine)                      # unsolvable: the planner runs until told
    w.iter_spin.setValue(10_000_000)
    w.time_spin.setValue(3600)
    assert w.generate()
    assert w.path_choice.currentIndex() == 0, "a new tree grows: there is no optimised path"
    w.path_choice.setCurrentIndex(1)
    engine.open(ROOT / "projects" / "maze.mrp")
    qtbot.waitUntil(lambda: not w.busy, timeout=T)  # the engine's events arrive through the bridge
    assert "Planning with" not in w.status_label.text()
    assert "another project" in w.status_label.text()
    assert w.path_choice.currentIndex() == 0


# ---------------------------------------------------------------- 3. the keys the tool tips name
def _key_in_tooltip(tip: str) -> QKeySequence:
    m = re.search(r"\(([^()]+)\)\s*$", tip)
    assert m, f"no key in the tool tip {tip!r}"
    return QKeySequence(m.group(1), QKeySequence.SequenceFormat.NativeText)


def test_every_key_a_simulation_tool_tip_names_works(qtbot, build_rrt):
    from core.world.model import Path, Pose
    from core.drive.simulation import Simulation

    w = build_rrt
    sc = w.sim_control
    sim = Simulation(Path([Pose(1, 1, 0), Pose(3, 1, 0), Pose(3, 2, 1.0)]))
    sc.set_simulation(sim)
    w.activateWindow()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is w, timeout=T)
    n = len(sim)

    def press(button):
        seq = _key_in_tooltip(button.toolTip())
        combo = seq[0]
        qtbot.keyClick(w, combo.key(), combo.keyboardModifiers())

    press(sc.last_button)
    assert sc.current_frame() == n - 1
    press(sc.previous_button)
    assert sc.current_frame() == n - 2
    press(sc.first_button)
    assert sc.current_frame() == 0
    press(sc.next_button)
    assert sc.current_frame() == 1
    sc.set_speed(1000)  # frame stepping, slow: nothing moves between the key presses
    press(sc.run_button)
    assert sc.is_running()
    press(sc.pause_button)
    assert not sc.is_running()
    press(sc.stop_button)
    assert sc.current_frame() == 0


# ---------------------------------------------------------------- 4. no diagonal on the floor
@pytest.mark.gl
def test_the_untextured_floor_draws_no_triangle_edges_in_wireframe(qtbot, engine):
    import pyqtgraph.opengl as gl

    from app.view3d import View3D

    v = View3D(engine, auto_rotate=False)
    qtbot.addWidget(v)
    v.show()
    assert isinstance(v.floor_item, gl.GLMeshItem)  # room.mrp's floor has a colour, no texture
    v.set_wireframe(True)
    floor = v.floor_item
    assert not (floor.visible() and floor.opts["drawEdges"]), "the floor's triangulation would show"
    assert any(i.opts["drawEdges"] for i in v.mesh_items() if i is not floor)  # the rest is wireframe
    v.set_wireframe(False)
    assert floor.visible() and floor.opts["drawFaces"]


# ---------------------------------------------------------------- 5. project info shows whole names
def test_project_info_shows_the_script_entry_in_full(qtbot, engine):
    from app.info_dialogs import ProjectInfoDialog

    d = ProjectInfoDialog(engine.project, engine.location)
    qtbot.addWidget(d)
    d.show()
    qtbot.waitExposed(d)
    d.tree.expandAll()
    fm = d.tree.fontMetrics()
    it = QTreeWidgetItemIterator(d.tree)
    found = False
    while it.value():
        item = it.value()
        if "scripts/drives.cos" in (item.text(0), item.text(1)):
            found = True
            col = 0 if item.text(0) == "scripts/drives.cos" else 1
            rect = d.tree.visualItemRect(item)
            x0 = d.tree.header().sectionViewportPosition(col)
            width = d.tree.header().sectionSize(col) - (rect.left() - x0 if col == 0 and rect.left() > x0 else 0)
            qtbot.waitUntil(lambda: d.tree.header().sectionSize(col) >= fm.horizontalAdvance("scripts/drives.cos"),
                            timeout=T)
            assert width >= fm.horizontalAdvance("scripts/drives.cos")
        it += 1
    assert found
    qtbot.waitUntil(lambda: d.tree.columnWidth(0) >= d.tree.sizeHintForColumn(0), timeout=T)


# ---------------------------------------------------------------- 6. the World editor's panel
@pytest.fixture
def world_editor(open_world_editor, engine):
    return open_world_editor(engine)


def test_the_panel_shows_no_stale_block_numbers(world_editor):
    from app.world_editor.document import START

    ed = world_editor
    block = ed.doc.world.blocks[1]  # block2: centroid (5.25, 5.5), 0.5 x 5 m
    ed.select(block)
    p = ed.panel
    assert p.cx.value() == pytest.approx(5.25) and "5.25" in p.cx.text()
    for target in (None, START):
        ed.select(target)
        for spin in (p.height, p.cx, p.cy, p.w, p.h):
            assert not spin.isEnabled()
            assert not re.search(r"\d", spin.text()), f"{spin.text()!r} is the last block's number"
        assert p.material.count() == 0
    ed.select(block)
    assert "5.25" in p.cx.text() and "5.000" in p.h.text()


def test_moving_or_scaling_a_block_out_of_the_wall_warns(qtbot, world_editor):
    from core.world import geometry as geo

    ed = world_editor
    block = ed.doc.world.blocks[0]
    ed.select(block)
    p = ed.panel
    p.cx.setValue(9.9)            # block1 is 0.5 m wide: half of it beyond x = 10
    p.cx.editingFinished.emit()
    assert geo.bounds(block.points)[2] > 10
    assert "outside the wall" in ed.last_warning and "block1" in ed.last_warning
    assert "outside the wall" in ed.statusBar().currentMessage()
    ed.stack.undo()
    ed.select(block)
    assert ed.commit_points(block, geo.translate(block.points, 0.5, 0.5), "move") and not ed.last_warning
    assert ed.commit_points(block, geo.scale(block.points, 1.0, 3.0), "scale")  # 15 m tall in an 8 m room
    assert "outside the wall" in ed.last_warning


# ---------------------------------------------------------------- 7. one command on the simulated robot
def test_one_command_on_the_simulated_robot_opens_its_bus(qtbot, engine, monkeypatch):
    from PySide6.QtWidgets import QMessageBox

    from app import messages
    from app.command_editor import CommandEditor

    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    w = CommandEditor(engine)
    qtbot.addWidget(w)
    w.show()
    try:
        w.set_target("simulated")
        w.command_line.setText("SdoRead 1 0x1000 0 u32")
        with qtbot.waitSignal(w.runFinished, timeout=T) as blocker:
            qtbot.keyClick(w.command_line, Qt.Key.Key_Return)
        outcome = blocker.args[0]
        assert outcome.single and outcome.status == "completed", outcome.message
        assert "not open" not in " ".join(w.log_lines)
        assert "0x00020192" in w.log_lines[-1]
        # the next command finds the bus open: no second Open
        n_open = sum("Open virtual:robot" in line for line in w.log_lines)
        with qtbot.waitSignal(w.runFinished, timeout=T) as blocker:
            assert w.do_command("SdoRead 2 0x1000 0 u32")
        assert blocker.args[0].status == "completed"
        assert sum("Open virtual:robot" in line for line in w.log_lines) == n_open
    finally:
        w.shutdown()


# ---------------------------------------------------------------- issue 21: the 3D layers follow every Generate
def _layers_show(view, rrt):
    """The 3D view's tree and raw-path layers hold exactly the plan Build RRT draws."""
    import numpy as np

    edges = rrt.tree_edges()
    if len(edges):
        assert view.tree_item is not None
        drawn = np.asarray(view.tree_item.pos)[:, :2].reshape(-1, 2, 2)
        assert drawn.shape == edges.shape and np.allclose(drawn, edges)
    else:
        assert view.tree_item is None
    raw = rrt.raw_path if rrt.plan_result is not None and rrt.plan_result.found else None
    if raw is None:
        assert view.raw_path_item is None
    else:
        assert view.raw_path_item is not None
        assert np.allclose(np.asarray(view.raw_path_item.pos)[:, :2], raw.as_array()[:, :2])


def test_every_generate_replaces_the_plan_in_the_3d_layers(qtbot, engine, settings):
    from app.main_window import MainWindow

    main = MainWindow(engine, settings, auto_rotate=False)
    qtbot.addWidget(main)
    main.show()
    rrt = main.open_tool("build_rrt")
    qtbot.addWidget(rrt)
    view = main.view
    try:
        for name in ("tree", "raw_path"):
            main.display_panel.boxes[name].setChecked(True)
        counts = []
        for seed in (7, 11, 3):      # three plans of different sizes, one after the other
            rrt.seed_spin.setValue(seed)
            rrt.iter_spin.setValue(20_000)
            rrt.generate_button.click()
            # a new tree grows: the layers no longer show the last plan
            assert view.tree_item is None and view.raw_path_item is None
            with qtbot.waitSignal(rrt.planFinished, timeout=T) as done:
                pass
            assert done.args[0] is not None and done.args[0].found
            _layers_show(view, rrt)
            counts.append(len(rrt.tree_edges()))
        assert len(set(counts)) == 3, f"the seeds should grow trees of different sizes: {counts}"
        # a run that finds no path (the goal enclosed, iteration-bounded): its whole tree, no raw path
        _enclose_goal(engine)
        rrt.iter_spin.setValue(3_000)
        rrt.time_spin.setValue(3600)
        with qtbot.waitSignal(rrt.planFinished, timeout=T) as done:
            rrt.generate_button.click()
        assert done.args[0] is not None and not done.args[0].found
        assert len(rrt.tree_edges()) > max(counts)
        _layers_show(view, rrt)
    finally:
        assert rrt.shutdown(timeout=60.0)
