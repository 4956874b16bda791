"""Windows fit the screen, remember their size, splitters and docks, and the camera refits
after Apply and Refresh."""
from __future__ import annotations

from pathlib import Path as FsPath

import pytest
from PySide6.QtWidgets import QApplication, QSplitter

from studio_helpers import main_window, sample_engine

ROOT = FsPath(__file__).resolve().parents[2]
T = 20_000


@pytest.fixture
def engine(tmp_path):
    e = sample_engine(tmp_path)
    return e


def _main(qtbot, engine, settings):
    return main_window(qtbot, engine, settings, show=False)


def _tool(qtbot, main, key):
    w = main.open_tool(key)
    assert w is not None
    if hasattr(w, "ask_unsaved"):
        w.ask_unsaved = lambda: "discard"
    qtbot.addWidget(w)
    return w


@pytest.mark.parametrize("key", [None, "build_rrt", "world_editor", "command_editor"])
def test_every_window_fits_the_screen(qtbot, engine, settings, key):
    main = _main(qtbot, engine, settings)
    main.show()
    w = main if key is None else _tool(qtbot, main, key)
    avail = w.screen().availableGeometry()
    qtbot.waitExposed(w)
    # it can be made to fit a 1366 x 768 screen (title bar and task bar included) ...
    least = w.minimumSizeHint().expandedTo(w.minimumSize())
    assert least.width() <= 1366 - 16 and least.height() <= 768 - 48
    # ... and it opens no larger than this screen (or than it can be)
    assert w.width() <= max(avail.width(), least.width()) and w.height() <= max(avail.height(), least.height())
    assert avail.contains(w.geometry().topLeft())
    if key == "build_rrt":
        w.shutdown(timeout=5.0)


def test_build_rrt_remembers_its_size_and_splitters(qtbot, engine, settings):
    from app.build_rrt import BuildRRTWindow

    main = _main(qtbot, engine, settings)
    a = BuildRRTWindow(engine, parent=main)
    qtbot.addWidget(a)
    a.show()
    qtbot.waitExposed(a)
    a.resize(a.width() - 40, a.height() - 30)
    columns = a.findChild(QSplitter, "columns")
    columns.setSizes([330, a.width() - 340])
    size = (a.width(), a.height())
    sizes = columns.sizes()
    a.close()
    b = BuildRRTWindow(engine, parent=main)
    qtbot.addWidget(b)
    b.show()
    qtbot.waitExposed(b)
    try:
        assert (b.width(), b.height()) == size
        assert b.findChild(QSplitter, "columns").sizes() == sizes
    finally:
        b.shutdown(timeout=5.0)


def test_main_window_remembers_its_docks(qtbot, engine, settings):
    a = _main(qtbot, engine, settings)
    a.show()
    qtbot.waitExposed(a)
    a.sim_dock.hide()
    a.resize(a.width() - 50, a.height() - 40)
    size = (a.width(), a.height())
    a.close()
    b = _main(qtbot, engine, settings)
    b.show()
    qtbot.waitExposed(b)
    assert b.sim_dock.isHidden() and (b.width(), b.height()) == size


def test_a_restored_size_larger_than_the_screen_is_clamped(qtbot, engine, settings):
    avail = QApplication.primaryScreen().availableGeometry()
    a = _main(qtbot, engine, settings)
    a.show()
    a.close()
    from app.window_state import save_state

    a.resize(avail.width() + 600, avail.height() + 400)  # as if saved on a bigger monitor
    save_state(a, "window", settings)
    b = _main(qtbot, engine, settings)
    assert b.width() <= avail.width() and b.height() <= avail.height()


@pytest.mark.gl
def test_the_camera_refits_after_apply_and_refresh(qtbot, engine, settings):
    main = _main(qtbot, engine, settings)
    main.show()
    qtbot.waitExposed(main)
    view = main.view
    assert view.camera()["center"][0] == pytest.approx(5.0)  # room: 0 ... 10
    # what the World editor's Apply does: the wall now reaches x = 20
    p = engine.project.copy()
    p.world.wall.points = [(0, 0), (20, 0), (20, 8), (0, 8)]
    before = view.build_count
    engine.set_project(p, dirty=True)
    qtbot.waitUntil(lambda: view.build_count > before, timeout=T)
    assert view.camera()["center"][0] == pytest.approx(10.0)
    far = view.camera()["distance"]
    # a block edit that keeps the wall keeps the camera (the user's zoom stays)
    view.zoom_in()
    zoomed = view.camera()["distance"]
    p = engine.project.copy()
    p.world.blocks.pop()
    before = view.build_count
    engine.set_project(p, dirty=True)
    qtbot.waitUntil(lambda: view.build_count > before, timeout=T)
    assert view.camera()["distance"] == pytest.approx(zoomed)
    # Refresh fits again
    main.act_refresh.trigger()
    assert view.camera()["distance"] == pytest.approx(far)
