"""Untrusted text (file names, block and project names, error texts) shows literally.

Qt renders a label's or a message box's text as HTML when it looks like HTML (Qt.AutoText);
``app.messages`` sets Qt.PlainText.  Each test puts ``<b>x</b>`` where the user controls the text
and checks both the format and what is laid out: a label that rendered the tags would be as
wide as "x", a literal one is at least as wide as "<b>x</b>".
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from PySide6.QtCore import QSettings, Qt
from PySide6.QtWidgets import QLabel, QMessageBox

from app.main_window import MainWindow
from core.session.engine import MobileRobotEngine
from core.world.model import Block
from test_main_window import broken_copy

ROOT = Path(__file__).resolve().parents[2]
ROOM = ROOT / "projects" / "room.mrp"
TAGGED = "<b>x</b>"

pytestmark = pytest.mark.gl


def _tagged_location(tmp_path: Path) -> Path:
    """``…/<b>x</b>.mrp``: a folder "<b>x<" holding "b>.mrp" (a file name cannot hold the "/")."""
    folder = tmp_path / "<b>x<"
    folder.mkdir()
    return folder / "b>.mrp"


def _shows_literally(label: QLabel, text: str) -> None:
    assert label.textFormat() == Qt.TextFormat.PlainText
    assert text in label.text()
    probe = QLabel(text)  # laid out as the label lays it out, without its word wrap
    probe.setTextFormat(label.textFormat())
    probe.setFont(label.font())
    assert probe.sizeHint().width() >= probe.fontMetrics().horizontalAdvance(text)


@pytest.fixture
def main_window(qtbot, tmp_path, monkeypatch):
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    w = MainWindow(MobileRobotEngine(), QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat),
                   auto_rotate=False)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    return w


def test_an_error_box_shows_a_tagged_file_name_literally(main_window, tmp_path, monkeypatch):
    target = _tagged_location(tmp_path)
    broken_copy(target.parent, target.name)  # world.xml: a point's x is not a number
    boxes = []

    def capture(box):
        boxes.append((box.textFormat(), box.text(), box.findChild(QLabel, "qt_msgbox_label")))
        _shows_literally(boxes[-1][2], f"{TAGGED}.mrp")
        return 0

    monkeypatch.setattr(QMessageBox, "exec", capture)
    assert not main_window.open_project(target)
    assert len(boxes) == 1
    fmt, text, _ = boxes[0]
    assert fmt == Qt.TextFormat.PlainText and f"{TAGGED}.mrp" in text and "world.xml:" in text


def test_the_status_bar_shows_a_tagged_location_literally(qtbot, main_window, tmp_path):
    target = _tagged_location(tmp_path)
    shutil.copyfile(ROOM, target)
    assert main_window.open_project(target)
    qtbot.waitUntil(lambda: TAGGED in main_window.location_label.text(), timeout=30_000)
    _shows_literally(main_window.location_label, f"{TAGGED}.mrp")


def test_a_tagged_block_name_shows_literally_in_the_world_editor_and_build_rrt(open_world_editor, open_build_rrt):
    engine = MobileRobotEngine()
    engine.open(ROOM)
    s = engine.robot.start
    engine.world.blocks.append(Block(name=TAGGED, points=[(s.x - 0.2, s.y - 0.2), (s.x + 0.2, s.y - 0.2),
                                                          (s.x + 0.2, s.y + 0.2), (s.x - 0.2, s.y + 0.2)]))
    engine.world_changed()
    ed = open_world_editor(engine)
    _shows_literally(ed.panel.pose_state, f'collides with "{TAGGED}"')
    w = open_build_rrt(engine)
    assert not w.start_editor.valid
    _shows_literally(w.start_editor.message, f"'{TAGGED}'")
