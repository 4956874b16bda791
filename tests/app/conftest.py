"""A safety net for every Qt test: no modal dialog can ever block the run.

Tests that expect a dialog monkeypatch it and check the answer; anything else that would open a
modal dialog (for example a window closed by pytest-qt at teardown, after the test's own patches
are undone) gets an immediate, harmless answer instead of waiting for a click that never comes.
"""
from __future__ import annotations

import pytest


def _no_modal_dialogs():
    from PySide6.QtWidgets import QDialog, QFileDialog, QInputDialog, QMessageBox

    from app import messages

    SB = QMessageBox.StandardButton

    def question(*args, **kwargs):
        buttons = next((a for a in args if isinstance(a, SB)), None) or kwargs.get("buttons")
        for choice in (SB.Discard, SB.No, SB.Cancel):
            if buttons is None or (buttons & choice) == choice:
                return choice if buttons is not None else SB.No
        return SB.No

    def ok(*_args, **_kwargs):
        return SB.Ok

    patches = [
        (QMessageBox, "question", staticmethod(question)),
        (QMessageBox, "warning", staticmethod(ok)),
        (QMessageBox, "critical", staticmethod(ok)),
        (QMessageBox, "information", staticmethod(ok)),
        (QMessageBox, "about", staticmethod(lambda *a, **k: None)),
        (QFileDialog, "getOpenFileName", staticmethod(lambda *a, **k: ("", ""))),
        (QFileDialog, "getSaveFileName", staticmethod(lambda *a, **k: ("", ""))),
        (QFileDialog, "getExistingDirectory", staticmethod(lambda *a, **k: "")),
        (QInputDialog, "getText", staticmethod(lambda *a, **k: ("", False))),
        (QInputDialog, "getInt", staticmethod(lambda *a, **k: (0, False))),
        (QInputDialog, "getDouble", staticmethod(lambda *a, **k: (0.0, False))),
        (QInputDialog, "getItem", staticmethod(lambda *a, **k: ("", False))),
        (QDialog, "exec", lambda self: 0),
        (QMessageBox, "exec", lambda self: int(SB.Cancel.value) if hasattr(SB.Cancel, "value") else 0),
        # the studio's questions (app/messages.py; its other boxes end at the exec above)
        (messages, "question", question),
    ]
    saved = [(cls, name, cls.__dict__.get(name)) for cls, name, _ in patches]
    for cls, name, value in patches:
        setattr(cls, name, value)
    return saved


@pytest.fixture(scope="session", autouse=True)
def no_modal_dialogs():
    saved = _no_modal_dialogs()
    yield
    for cls, name, value in saved:
        if value is not None:
            setattr(cls, name, value)


@pytest.fixture(autouse=True)
def gc_in_main_thread(qapp):
    """As in the studio (``app.qt_workarounds.MainThreadGC``): cyclic garbage is collected in the
    GUI thread only, never in a worker thread that would destroy a closed window's widgets
    there (a deadlock seen in the suite).  Per test, so that the headless tests of core and
    canopen keep the interpreter's own collection."""
    from app.qt_workarounds import MainThreadGC

    guard = MainThreadGC()
    yield guard
    guard.stop()


@pytest.fixture(autouse=True)
def own_settings(tmp_path_factory):
    """Every test gets empty user settings: a window left at some size, or with its docks moved,
    by one test (or by the user of this machine) never reaches the next."""
    from PySide6.QtCore import QSettings

    where = str(tmp_path_factory.mktemp("settings"))
    for fmt in (QSettings.Format.NativeFormat, QSettings.Format.IniFormat):
        QSettings.setPath(fmt, QSettings.Scope.UserScope, where)
    yield where


class NoneRefs:
    """Around a block of Qt calls: did the block bring ``None`` nearer to being freed?

    Some PySide6 releases (6.12.0 on Python 3.11) drop a reference to ``None`` on every void
    call; app/qt_workarounds.py then makes ``None`` immortal.  Whatever the release, the block
    is safe when ``None`` could survive the same block ten more times: it lost no references
    (no leak), or its count is far above what the block took (the guard).
    """

    def __init__(self, repeats: int = 10):
        self.repeats = repeats
        self.before = self.after = self.lost = 0

    def __enter__(self) -> "NoneRefs":
        import gc
        import sys

        # free what earlier tests left to the collector first: freeing it inside the block gives
        # back references to None that it held (16 000 of them after a long compiled script), which
        # would look like a leak
        gc.collect()
        self.before = sys.getrefcount(None)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        import sys

        self.after = sys.getrefcount(None)
        self.lost = self.before - self.after
        if exc_type is None:
            assert self.after > self.repeats * max(self.lost, 0), (
                f"None lost {self.lost} references in the block and has {self.after} left")


@pytest.fixture
def settings(tmp_path):
    """The studio's settings in a file of the test's own (QSettings, INI format)."""
    from studio_helpers import settings_file

    return settings_file(tmp_path)


@pytest.fixture
def none_refs():
    """``with none_refs() as refs:`` -- see :class:`NoneRefs`."""
    return NoneRefs


@pytest.fixture
def open_build_rrt(qtbot):
    """``open_build_rrt(engine)``: a shown Build RRT window on ``engine``.  At teardown every window
    it made is shut down, its worker joined within a generous bound (a loaded machine must never
    trip it)."""
    from app.build_rrt import BuildRRTWindow

    windows = []

    def make(engine):
        w = BuildRRTWindow(engine)
        qtbot.addWidget(w)
        w.show()
        qtbot.waitExposed(w)
        windows.append(w)
        return w

    yield make
    for w in windows:
        assert w.shutdown(timeout=60.0)


@pytest.fixture
def open_world_editor(qtbot, monkeypatch):
    """``open_world_editor(engine)``: a shown World editor whose status messages are collected in
    ``.messages`` and which never asks about unsaved changes (pytest-qt closes windows after the
    test's monkeypatches are undone)."""
    from app.world_editor import WorldEditor

    def make(engine):
        ed = WorldEditor(engine)
        ed.messages = []
        monkeypatch.setattr(ed, "notify", ed.messages.append)
        monkeypatch.setattr(ed, "ask_unsaved", lambda: "discard")
        qtbot.addWidget(ed)
        ed.show()
        qtbot.waitExposed(ed)
        return ed

    return make
