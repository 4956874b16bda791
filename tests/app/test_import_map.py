"""World -> Import map... (issue 27): the dialog previews the import off the GUI thread as its
controls move, and Import replaces the editor's world as one undoable step."""
from __future__ import annotations

from pathlib import Path

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialogButtonBox

from app.world_editor.import_dialog import ImportMapDialog, apply_import
from core.session.engine import MobileRobotEngine
from core.world.maps.build import ImportOptions, import_map
from core.world.model import Robot

MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"
TB3 = str(MAPS / "turtlebot3_world" / "map.yaml")
SANDBOX = str(MAPS / "tb3_sandbox" / "tb3_sandbox.yaml")
DXF = str(MAPS / "dxf" / "wipeout_door.dxf")
T = 60_000  # generous: the machine may be loaded


def make_dialog(qtbot, path=None):
    dlg = ImportMapDialog(robot=Robot(), path=path)
    qtbot.addWidget(dlg)
    dlg.show()
    qtbot.waitExposed(dlg)
    return dlg


def settle(qtbot, dlg):
    qtbot.waitUntil(lambda: not dlg.busy(), timeout=T)


def test_a_ros_map_is_previewed_with_the_cli_s_result(qtbot):
    dlg = make_dialog(qtbot, TB3)
    settle(qtbot, dlg)
    imp = dlg.result_import
    assert imp is not None and dlg.preview.imp is imp
    assert not dlg.dxf_box.isVisible() and dlg.ros_box.isVisible()
    # the thresholds came from the YAML; the same options give the same world as mrs import
    opt = dlg.options()
    assert opt.occupied_thresh == pytest.approx(0.65) and opt.free_thresh == pytest.approx(0.196)
    same = import_map(TB3, opt)
    assert [b.points for b in same.world.blocks] == [b.points for b in imp.world.blocks]
    assert "blocks" in dlg.stats.text() and str(imp.stats["vertices"]) in dlg.stats.text()
    assert dlg.buttons.button(QDialogButtonBox.StandardButton.Ok).isEnabled()


def test_the_sliders_import_again_and_only_the_last_result_counts(qtbot):
    dlg = make_dialog(qtbot, SANDBOX)
    settle(qtbot, dlg)
    blocked = dlg.result_import
    dlg.simplify_slider.setValue(0)
    dlg.speck_slider.setValue(10)
    dlg.unknown.setCurrentIndex(1)  # unknown cells free
    settle(qtbot, dlg)
    free = dlg.result_import
    assert free is not blocked
    assert free.stats["unknown"] == "free" and free.stats["simplification_error_m"] == 0.0
    assert free.stats["blocked_area_m2"] < blocked.stats["blocked_area_m2"]
    expect = import_map(SANDBOX, ImportOptions(unknown="free", simplify=0.0, speck_area=10.0,
                                               occupied_thresh=0.65, free_thresh=0.196))
    assert free.stats["blocks"] == expect.stats["blocks"] and free.stats["vertices"] == expect.stats["vertices"]


def test_a_dxf_plan_lists_its_layers_and_imports_the_checked_ones(qtbot):
    dlg = make_dialog(qtbot, DXF)
    settle(qtbot, dlg)
    assert dlg.dxf_box.isVisible() and not dlg.ros_box.isVisible()
    names = [dlg.layers.item(i).text() for i in range(dlg.layers.count())]
    assert "A.Wall_Internal" in names
    before = dlg.result_import.stats["blocks"]
    for i in range(dlg.layers.count()):
        if dlg.layers.item(i).text() != "A.Wall_Internal":
            dlg.layers.item(i).setCheckState(Qt.CheckState.Unchecked)
    settle(qtbot, dlg)
    assert dlg.result_import.stats["layers_used"] == ["A.Wall_Internal"]
    assert dlg.result_import.stats["blocks"] < before


def test_bad_input_is_shown_not_raised(qtbot, tmp_path):
    bad = tmp_path / "m.yaml"
    bad.write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    dlg = make_dialog(qtbot, str(bad))
    settle(qtbot, dlg)
    assert dlg.result_import is None
    assert "gone.pgm" in dlg.stats.text() and "does not exist" in dlg.stats.text()
    assert not dlg.buttons.button(QDialogButtonBox.StandardButton.Ok).isEnabled()


def test_import_replaces_the_editor_world_in_one_undo_step(qtbot, open_world_editor):
    engine = MobileRobotEngine()
    engine.open("projects/room.mrp")
    ed = open_world_editor(engine)
    old_wall = list(ed.doc.world.wall.points)
    old_blocks = [b.name for b in ed.doc.world.blocks]
    imp = import_map(TB3)
    from core.world.maps.build import pick_start_goal

    poses = pick_start_goal(imp.world, ed.doc.robot)
    apply_import(ed, imp, poses)
    assert [b.points for b in ed.doc.world.blocks] == [b.points for b in imp.world.blocks]
    assert ed.doc.world.wall.points == imp.world.wall.points
    assert ed.doc.pose("start").x == pytest.approx(poses[0].x)
    assert ed.block_item_count() == len(imp.world.blocks)
    assert ed.modified
    ed.stack.undo()
    assert ed.doc.world.wall.points == old_wall and [b.name for b in ed.doc.world.blocks] == old_blocks
    ed.stack.redo()
    assert len(ed.doc.world.blocks) == len(imp.world.blocks)
    # Apply hands the imported world to the studio
    ed.apply()
    assert len(engine.world.blocks) == len(imp.world.blocks)


def test_the_world_menu_has_import_map(qtbot, open_world_editor, monkeypatch):
    engine = MobileRobotEngine()
    engine.open("projects/room.mrp")
    ed = open_world_editor(engine)
    texts = [a.text() for m in ed.menuBar().actions() for a in m.menu().actions()]
    assert "Import map\u2026" in texts
    opened = []
    monkeypatch.setattr("app.world_editor.import_dialog.open_import_dialog", lambda editor, path=None: opened.append(editor) or False)
    ed.act_import.trigger()
    assert opened == [ed]
