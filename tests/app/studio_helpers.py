"""Helpers shared by issue 16's GUI tests: a copy of a sample project, a settings file, a main window."""
from __future__ import annotations

import shutil
from pathlib import Path as FsPath

ROOT = FsPath(__file__).resolve().parents[2]


def sample_engine(tmp_path, name: str = "room"):
    from core.session.engine import MobileRobotEngine

    dst = tmp_path / f"{name}.mrp"
    shutil.copyfile(ROOT / "projects" / f"{name}.mrp", dst)
    e = MobileRobotEngine()
    e.open(dst)
    return e


def settings_file(tmp_path):
    from PySide6.QtCore import QSettings

    return QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat)


def main_window(qtbot, engine, settings, *, show: bool = False):
    """A MainWindow that never asks about unsaved changes (pytest-qt closes it at the end)."""
    from app.main_window import MainWindow

    w = MainWindow(engine, settings, auto_rotate=False)
    w.ask_discard = lambda: "discard"
    qtbot.addWidget(w)
    if show:
        w.show()
        qtbot.waitExposed(w)
    return w
