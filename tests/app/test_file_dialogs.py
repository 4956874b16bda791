"""Every kind of studio file dialog against a bad pick: the QFileDialog static returns a FIFO, a
folder, a device or a too-big file.  Inputs go through the one input rule (regular files only,
never blocking, bounded size), outputs through ``check_output`` + an atomic write: the studio shows
a message naming the file and stays responsive, and the special file is left as it was."""
from __future__ import annotations

import os
import stat
import threading

import pytest
from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QFileDialog

from app import messages
from core.session.engine import MobileRobotEngine


@pytest.fixture
def fifo(tmp_path):
    """A FIFO with a non-blocking reader held open: a writer's open() would not block, so a missing
    check shows up as a wrong success, not as a hung test; an open for reading still would block
    without O_NONBLOCK (the readers must check first)."""
    path = tmp_path / "pipe.mrp"
    os.mkfifo(path)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    yield path
    os.close(fd)


def special(kind, tmp_path, fifo, suffix):
    if kind == "fifo":
        target = tmp_path / f"out-pipe{suffix}"
        os.mkfifo(target)
        return target
    if kind == "folder":
        target = tmp_path / f"folder{suffix}"
        target.mkdir()
        return target
    if kind == "device":
        return "/dev/null"
    raise ValueError(kind)


def still_special(kind, target) -> bool:
    st = os.stat(target)
    return {"fifo": stat.S_ISFIFO, "folder": stat.S_ISDIR, "device": stat.S_ISCHR}[kind](st.st_mode)


def pick_open(monkeypatch, path):
    monkeypatch.setattr(QFileDialog, "getOpenFileName", staticmethod(lambda *a, **k: (str(path), "")))


def pick_save(monkeypatch, path):
    monkeypatch.setattr(QFileDialog, "getSaveFileName", staticmethod(lambda *a, **k: (str(path), "")))


def in_thread(fn, timeout=60.0):
    """Run ``fn`` and fail (instead of hanging the suite) when it does not return: a blocking open."""
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", fn()), daemon=True)
    t.start()
    t.join(timeout)
    assert not t.is_alive(), "the studio blocked on the file"
    return out.get("r")


@pytest.fixture
def main_window(qtbot, tmp_path, monkeypatch):
    from app.main_window import MainWindow

    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    w = MainWindow(MobileRobotEngine(), QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat),
                   auto_rotate=False)
    qtbot.addWidget(w)
    w.errors = []
    monkeypatch.setattr(w, "show_error", lambda title, msg: w.errors.append((title, msg)))
    return w


# ------------------------------------------------------------------ inputs

@pytest.mark.parametrize("kind", ["fifo", "device", "too-big", "control-chars"])
def test_open_project_dialog_refuses(main_window, monkeypatch, tmp_path, kind):
    if kind == "fifo":
        target = tmp_path / "p.mrp"
        os.mkfifo(target)
    elif kind == "device":
        target = "/dev/zero"
    elif kind == "too-big":
        target = tmp_path / "big.mrp"
        with open(target, "wb") as f:
            f.truncate(3 << 30)  # sparse: bigger than any project the reader accepts
    else:
        target = tmp_path / "bad\x1b[31mname.mrp"
        target.write_bytes(b"not a zip")
    pick_open(monkeypatch, target)
    name = main_window.engine.project.name
    assert main_window.open_dialog() is False
    assert main_window.engine.project.name == name
    (title, msg), = main_window.errors
    assert "\x1b" not in msg
    assert os.path.basename(str(target)).replace("\x1b", "\\x1b") in msg or "\\x1b" in msg


@pytest.mark.parametrize("kind", ["fifo", "device", "too-big"])
def test_open_script_dialog_refuses(qtbot, monkeypatch, tmp_path, kind):
    from app.command_editor import CommandEditor

    monkeypatch.setattr(messages, "question", lambda *a, **k: None)
    w = CommandEditor(MobileRobotEngine())
    qtbot.addWidget(w)
    failed = []
    monkeypatch.setattr(w, "fail", lambda m: failed.append(m) or False)
    monkeypatch.setattr(w, "confirm_discard", lambda: True)
    if kind == "fifo":
        target = tmp_path / "s.cos"
        os.mkfifo(target)
    elif kind == "device":
        target = "/dev/zero"
    else:
        target = tmp_path / "s.cos"
        with open(target, "wb") as f:
            f.truncate(1 << 30)
    pick_open(monkeypatch, target)
    from app.command_editor import files

    files.open_dialog(w) if hasattr(files, "open_dialog") else w.open_dialog()
    assert failed and os.path.basename(str(target)) in failed[0]
    assert w.file_path != str(target)
    w.shutdown()
    w.editor.document().setModified(False)


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_import_map_browse_refuses(qtbot, monkeypatch, tmp_path, kind):
    from app.world_editor.import_dialog import ImportMapDialog

    if kind == "fifo":
        target = tmp_path / "m.yaml"
        os.mkfifo(target)
    elif kind == "device":
        target = "/dev/zero"
    else:
        target = tmp_path / "m.yaml"
        target.mkdir()
    d = ImportMapDialog()
    qtbot.addWidget(d)
    pick_open(monkeypatch, target)
    d.browse()
    qtbot.waitUntil(lambda: d.stats.text().strip() not in ("", "Importing\u2026"), timeout=60_000)
    assert d.result_import is None
    assert os.path.basename(str(target)) in d.stats.text()


# ------------------------------------------------------------------ outputs

@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_save_project_as_refuses(main_window, monkeypatch, tmp_path, fifo, kind):
    target = special(kind, tmp_path, fifo, ".mrp")
    pick_save(monkeypatch, target)
    if kind == "folder":  # a folder is a project location; one holding others' files is refused
        (target / "thesis.txt").write_text("mine")
    assert in_thread(lambda: main_window._save_to(str(target))) is False
    assert main_window.errors and os.path.basename(str(target)) in main_window.errors[0][1]
    assert still_special(kind, target)
    if kind == "folder":
        assert (target / "thesis.txt").read_text() == "mine"


@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_record_trace_refuses(qtbot, monkeypatch, tmp_path, fifo, kind):
    from app.command_editor.monitor import BusMonitor

    m = BusMonitor()
    qtbot.addWidget(m)
    target = special(kind, tmp_path, fifo, ".asc")
    if kind == "fifo":
        reader = os.open(target, os.O_RDONLY | os.O_NONBLOCK)  # without the check the open would not block
    pick_save(monkeypatch, target)
    m._toggle_record(True)  # the Record button pressed: the dialog, then the recording
    assert m._recorder is None and not m.btn_record.isChecked()
    assert os.path.basename(str(target)) in m.count_label.text()
    assert still_special(kind, target)
    if kind == "fifo":
        os.close(reader)


@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_telemetry_export_refuses(qtbot, monkeypatch, tmp_path, fifo, kind):
    from app.telemetry_plot import TelemetryPlot

    plot = TelemetryPlot()
    qtbot.addWidget(plot)
    target = special(kind, tmp_path, fifo, ".csv")
    if kind == "fifo":
        reader = os.open(target, os.O_RDONLY | os.O_NONBLOCK)
    pick_save(monkeypatch, target)
    in_thread(plot.export_dialog) if False else plot.export_dialog()
    assert os.path.basename(str(target)) in plot.summary.text()
    assert "samples written to" not in plot.summary.text()
    assert still_special(kind, target)
    if kind == "fifo":
        assert os.read(reader, 10) == b""  # nothing was written into the pipe
        os.close(reader)


def test_telemetry_export_is_atomic_and_follows_symlinks(qtbot, monkeypatch, tmp_path):
    from app.telemetry_plot import TelemetryPlot

    plot = TelemetryPlot()
    qtbot.addWidget(plot)
    real = tmp_path / "real.csv"
    real.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    pick_save(monkeypatch, link)
    plot.export_dialog()
    assert link.is_symlink() and real.read_text() == plot.telemetry.csv_text()


@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_benchmark_and_path_exports_refuse(qtbot, monkeypatch, tmp_path, fifo, kind, open_build_rrt):
    from app.benchmark_dialog import BenchmarkWindow

    target = special(kind, tmp_path, fifo, ".csv")
    b = BenchmarkWindow(MobileRobotEngine())
    qtbot.addWidget(b)
    pick_save(monkeypatch, target)
    in_thread(lambda: b._export_dialog("csv"))
    assert "Could not write" in b.status.text() and os.path.basename(str(target)) in b.status.text()
    assert still_special(kind, target)


@pytest.mark.parametrize("kind", ["fifo", "folder", "device"])
def test_screenshots_go_through_the_output_rule(qtbot, tmp_path, fifo, kind):
    """``app.image_file.save_image`` (the World editor's screenshot tool): QImage.save would block
    on a FIFO and write into a device; the rule refuses them and follows symlinks."""
    from PySide6.QtGui import QImage

    from app.image_file import save_image
    from core.world.storage import PathRefused

    img = QImage(8, 6, QImage.Format.Format_RGB32)
    img.fill(0x336699)
    target = special(kind, tmp_path, fifo, ".png")
    if kind == "fifo":
        reader = os.open(target, os.O_RDONLY | os.O_NONBLOCK)
    with pytest.raises(PathRefused):
        save_image(img, target)
    assert still_special(kind, target)
    if kind == "fifo":
        assert os.read(reader, 10) == b""
        os.close(reader)
    real = tmp_path / "shot.png"
    real.write_bytes(b"old")
    link = tmp_path / "link.png"
    link.symlink_to(real)
    assert save_image(img, link) == str(real)
    assert link.is_symlink() and QImage(str(real)).size() == img.size()
