"""The main window: opening projects (samples, broken ones, drag and drop, recent files),
saving, the dirty confirmation, scene refresh on model events, tools and information dialogs.

No test ever blocks on a modal dialog: the error and question dialogs are replaced."""
import glob
import os
import shutil
import sys
import types
import zipfile

import pytest
from PySide6.QtCore import QMimeData, QSettings, Qt, QUrl
from PySide6.QtWidgets import QApplication, QMessageBox

import app.main_window as mw
from app import messages
from app.main_window import MainWindow, is_project_location
from core.session.engine import MobileRobotEngine
from core.world.model import Path

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SAMPLES = sorted(glob.glob(os.path.join(ROOT, "projects", "*.mrp")))
ROOM = os.path.join(ROOT, "projects", "room.mrp")

pytestmark = pytest.mark.gl


@pytest.fixture(autouse=True)
def isolated(tmp_path, monkeypatch):
    """Settings in tmp (never in ~), no modal dialog can block."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))
    for fmt in (QSettings.Format.IniFormat, QSettings.Format.NativeFormat):
        QSettings.setPath(fmt, QSettings.Scope.UserScope, str(tmp_path / "config"))
    shown = []

    def fake(kind):
        def f(parent, title, text, *a, **k):
            shown.append((kind, title, text))
            return QMessageBox.StandardButton.Ok
        return f

    monkeypatch.setattr(messages, "critical", fake("critical"))
    monkeypatch.setattr(messages, "information", fake("information"))
    monkeypatch.setattr(messages, "warning", fake("warning"))

    def no_question(*a, **k):
        raise AssertionError("a test reached the unsaved-changes question")

    monkeypatch.setattr(messages, "question", no_question)
    return shown


@pytest.fixture
def window(qtbot, tmp_path, monkeypatch):
    def make(engine=None, **kw):
        w = MainWindow(engine or MobileRobotEngine(), QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat),
                       auto_rotate=False, **kw)
        qtbot.addWidget(w)
        w.show()
        qtbot.waitExposed(w)
        return w

    # closing at teardown must not ask anything
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    return make


def wait_built(qtbot, w, before):
    qtbot.waitUntil(lambda: w.view.build_count > before, timeout=30_000)


@pytest.mark.parametrize("sample", SAMPLES, ids=os.path.basename)
def test_open_each_sample(qtbot, window, sample):
    w = window()
    before = w.view.build_count
    assert w.open_project(sample)
    wait_built(qtbot, w, before)
    e = w.engine
    assert w.errors == []
    assert len(w.view.block_items) == len(e.world.blocks) > 0
    assert all(i in w.view.gl.items for i in w.view.block_items)
    assert w.view.wall_item is not None and w.view.robot_item is not None
    assert e.project.name in w.windowTitle()
    assert os.path.abspath(sample) == w.recent_files()[0]
    assert w.sim_control.simulation() is None
    assert f"Project: {e.project.name}" in w.view.overlay.text()
    # a path arrives through the bridge: red curve and a simulation
    r = e.robot
    e.set_path(Path([r.start, r.goal]))
    qtbot.waitUntil(lambda: w.view.path_item is not None, timeout=30_000)
    assert len(w.view.path_item.pos) == 2
    assert w.sim_control.simulation() is not None and len(w.sim_control.simulation()) > 2
    assert w.isWindowModified()


def broken_copy(tmp_path, name="broken.mrp"):
    out = tmp_path / name
    with zipfile.ZipFile(ROOM) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "world.xml":
                data = data.replace(b'<point x="2.5" y="0" />', b'<point x="oops" y="0" />', 1)
            dst.writestr(info, data)
    return out


def test_broken_project_shows_error_and_keeps_running(qtbot, window, tmp_path, isolated):
    w = window()
    assert w.open_project(ROOM)
    name = w.engine.project.name
    assert not w.open_project(broken_copy(tmp_path))
    assert len(w.errors) == 1
    title, msg = w.errors[0]
    assert "world.xml:" in msg and "broken.mrp" in msg
    assert isolated and isolated[-1][0] == "critical"
    assert w.engine.project.name == name and w.engine.location == ROOM  # the old project stays
    assert not w.open_project(tmp_path / "nothing-here.mrp")
    assert len(w.errors) == 2
    # the studio still works
    before = w.view.build_count
    w.refresh_scene()
    assert w.view.build_count == before + 1


def test_studio_run_with_broken_project(qtbot, tmp_path, monkeypatch, isolated):
    from app import studio

    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    app, win = studio.create([str(broken_copy(tmp_path)), "--no-rotate"])
    splash = studio.intro()
    assert splash.isVisible()
    splash.finish(win)
    qtbot.addWidget(win)
    assert app is QApplication.instance()
    assert win.isVisible() and win.errors and "world.xml:" in win.errors[0][1]
    assert win.engine.project.name == "Untitled"  # a new project instead
    monkeypatch.setattr(QApplication, "exec", lambda self=None: 0)
    assert studio.run([ROOM, "--no-rotate"]) == 0
    assert studio.run(["--help"]) == 0


def test_dirty_confirmation(qtbot, window, tmp_path, monkeypatch):
    w = window()
    target = tmp_path / "room.mrp"
    shutil.copy(ROOM, target)
    assert w.open_project(target)
    assert w.confirm_discard()  # clean: nothing to ask
    w.engine.world.blocks[0].height = 0.9
    w.engine.world_changed()
    assert w.engine.dirty
    answers = []
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: answers.pop(0))
    answers.append("cancel")
    assert not w.open_project(SAMPLES[0])
    assert w.engine.location == str(target) and w.engine.dirty
    answers.append("cancel")
    assert not w.new_project()
    answers.append("save")
    assert w.confirm_discard()
    assert not w.engine.dirty
    from core.world.project import read_project

    assert read_project(target).world.blocks[0].height == pytest.approx(0.9)
    w.engine.world_changed()
    answers.append("discard")
    assert w.open_project(ROOM)
    assert answers == []


def test_close_asks_and_can_be_cancelled(qtbot, window, monkeypatch):
    w = window()
    w.engine.world_changed()
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "cancel")
    assert not w.close()
    assert w.isVisible()
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    assert w.close()


def test_save_as_and_save(qtbot, window, tmp_path):
    w = window()
    assert w.open_project(ROOM)
    out = tmp_path / "copy"
    assert w.save_as(str(out))  # .mrp is added
    assert (tmp_path / "copy.mrp").is_file()
    assert w.engine.location == str(tmp_path / "copy.mrp")
    assert w.recent_files()[0] == str(tmp_path / "copy.mrp")
    w.engine.world_changed()
    assert w.save() and not w.engine.dirty
    # an unwritable target is an error dialog, not a crash
    bad = tmp_path / "file"
    bad.write_text("x")
    assert not w.save_as(str(bad / "x.mrp"))
    assert w.errors and w.errors[-1][0] == "Cannot save the project"


def test_save_without_location_asks_for_a_file(qtbot, window, tmp_path, monkeypatch):
    w = window()
    monkeypatch.setattr(MainWindow, "choose_save_file", lambda self: str(tmp_path / "new.mrp"))
    assert w.save()
    assert (tmp_path / "new.mrp").is_file()
    monkeypatch.setattr(MainWindow, "choose_save_file", lambda self: None)
    w.engine.location = None
    assert not w.save()


def test_open_dialogs_and_folder(qtbot, window, tmp_path, monkeypatch):
    from core.world.project import read_project, save_project

    folder = tmp_path / "unpacked"
    save_project(read_project(ROOM), folder, folder=True)
    assert is_project_location(str(folder)) and is_project_location(ROOM)
    assert not is_project_location(str(tmp_path))
    w = window()
    monkeypatch.setattr(MainWindow, "choose_open_folder", lambda self: str(folder))
    assert w.open_folder_dialog()
    assert w.engine.location == str(folder)
    monkeypatch.setattr(MainWindow, "choose_open_file", lambda self: SAMPLES[0])
    assert w.open_dialog()
    monkeypatch.setattr(MainWindow, "choose_open_file", lambda self: None)
    assert not w.open_dialog()


def test_recent_menu_and_settings(qtbot, window, tmp_path):
    w = window()
    for s in SAMPLES:
        w.open_project(s)
    assert w.recent_files()[:len(SAMPLES)] == [os.path.abspath(s) for s in reversed(SAMPLES)]
    w.fill_recent_menu()
    acts = [a for a in w.recent_menu.actions() if a.data()]
    assert [a.data() for a in acts] == w.recent_files()
    want = acts[-1].data()
    acts[-1].trigger()
    assert w.engine.location == want
    w.save_settings()
    s = QSettings(str(tmp_path / "studio.ini"), QSettings.Format.IniFormat)
    assert s.value("window/geometry") is not None and s.value("window/state") is not None


def test_drop_a_project(qtbot, window):
    w = window()
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(ROOM)])
    assert w.dropped_location(mime) == ROOM
    other = QMimeData()
    other.setUrls([QUrl.fromLocalFile(os.path.join(ROOT, "README.md"))])
    assert w.dropped_location(other) is None
    from PySide6.QtCore import QPointF
    from PySide6.QtGui import QDropEvent

    ev = QDropEvent(QPointF(10, 10), Qt.DropAction.CopyAction, mime, Qt.MouseButton.LeftButton,
                    Qt.KeyboardModifier.NoModifier)
    w.dropEvent(ev)
    assert w.engine.location == ROOM


def test_world_event_rebuilds_keeping_camera(qtbot, window):
    w = window()
    w.open_project(ROOM)
    qtbot.waitUntil(lambda: len(w.view.block_items) == len(w.engine.world.blocks), timeout=30_000)
    w.view.zoom_in()
    cam = w.view.camera()
    before = w.view.build_count
    w.engine.world.blocks.pop()
    w.engine.world_changed()
    wait_built(qtbot, w, before)
    assert len(w.view.block_items) == len(w.engine.world.blocks)
    assert w.view.camera()["distance"] == pytest.approx(cam["distance"])


def test_actions(qtbot, window):
    w = window()
    w.act_wireframe.trigger()
    assert w.view.wireframe()
    w.act_wireframe.trigger()
    assert not w.view.wireframe()
    w.act_auto_rotate.setChecked(True)
    assert w.view.auto_rotate()
    qtbot.mouseClick(w.view.gl, Qt.MouseButton.LeftButton)  # manual camera
    assert not w.view.auto_rotate() and not w.act_auto_rotate.isChecked()
    d = w.view.camera()["distance"]
    w.act_zoom_in.trigger()
    assert w.view.camera()["distance"] < d
    w.act_zoom_out.trigger()
    w.act_zoom_out.trigger()
    assert w.view.camera()["distance"] > d
    w.act_sim_control.trigger()
    assert not w.sim_dock.isVisible()
    w.act_sim_control.trigger()
    assert w.sim_dock.isVisible()
    shortcuts = {a.shortcut().toString() for a in w.actions() if not a.shortcut().isEmpty()}
    assert {"Ctrl+O", "Ctrl+S", "F5", "Ctrl+B", "Ctrl+E", "Ctrl+K", "F9"} <= shortcuts


def test_auto_rotation_on_opening(qtbot, tmp_path, monkeypatch):
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")
    w = MainWindow(MobileRobotEngine(), QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat))
    qtbot.addWidget(w)
    w.show()
    w.view.set_auto_rotate(False)
    w.open_project(ROOM)
    qtbot.waitUntil(lambda: w.view.auto_rotate(), timeout=30_000)
    assert w.act_auto_rotate.isChecked()
    az = w.view.camera()["azimuth"]
    qtbot.waitUntil(lambda: w.view.camera()["azimuth"] != az, timeout=30_000)


def test_tools_open_lazily(qtbot, window, monkeypatch, isolated):
    from PySide6.QtWidgets import QWidget

    w = window()
    monkeypatch.setitem(mw.TOOLS, "build_rrt", ("app.no_such_module_xyz", "BuildRRTWindow", "Build RRT"))
    with pytest.raises(ModuleNotFoundError, match="app.no_such_module_xyz"):
        w.open_tool("build_rrt")          # an import error is a bug to see, not a message to hide

    calls = []

    class Fake(QWidget):
        def __init__(self, *args):
            super().__init__(args[-1])
            calls.append(args)

    mod = types.ModuleType("fake_tools_mod")
    mod.WorldEditor = Fake
    mod.BuildRRTWindow = Fake
    monkeypatch.setitem(sys.modules, "fake_tools_mod", mod)
    monkeypatch.setitem(mw.TOOLS, "world_editor", ("fake_tools_mod", "WorldEditor", "World editor"))
    monkeypatch.setitem(mw.TOOLS, "build_rrt", ("fake_tools_mod", "BuildRRTWindow", "Build RRT"))
    ed = w.open_tool("world_editor")
    assert isinstance(ed, Fake) and ed.isWindow() and ed.isVisible()
    assert calls[-1] == (w.engine, w)
    assert w.open_tool("world_editor") is ed and len(calls) == 1  # raised, not made again
    rrt = w.open_tool("build_rrt")
    assert calls[-1] == (w.engine, w.sim_control, w) and rrt is not ed

    class Broken:
        def __init__(self, *a):
            raise RuntimeError("boom")

    mod.CommandEditor = Broken
    monkeypatch.setitem(mw.TOOLS, "command_editor", ("fake_tools_mod", "CommandEditor", "Command editor"))
    assert w.open_tool("command_editor") is None
    assert "boom" in w.errors[-1][1]


def test_project_information_tree(qtbot, window):
    w = window()
    w.open_project(os.path.join(ROOT, "projects", "differential.mrp"))
    d = w.show_project_info()
    qtbot.addWidget(d)
    labels = d.top_labels()
    for want in ("Scene", "Resources", "Mappings", "Wall", "Blocks", "File", "Robot"):
        assert want in labels
    tree = {n.label: n for n in d.nodes}
    assert len(tree["Blocks"].children) == len(w.engine.world.blocks)
    first = tree["Blocks"].children[0]
    assert first.find("Polygon") and len(first.find("Polygon").children) == len(w.engine.world.blocks[0].points)
    robot = tree["Robot"]
    for want in ("Mapping", "Polygon", "Start", "Goal", "Model", "Kinematics"):
        assert robot.find(want) is not None
    assert "max turn 30" in robot.find("Kinematics").value
    assert tree["File"].value.endswith("differential.mrp")
    assert tree["Mappings"].find("wall").value == "material wall"


def test_hardware_information(qtbot, window):
    w = window()
    d = w.show_hardware_info()
    qtbot.addWidget(d)
    for key in ("OpenGL vendor", "OpenGL renderer", "OpenGL version", "Qt", "PySide6", "pyqtgraph", "PyOpenGL",
                "shapely", "numpy", "python-can"):
        assert d.value(key), key
    assert w.renderer_label.text() == d.value("OpenGL renderer")


def test_missing_texture_reported_on_open(qtbot, window, tmp_path, isolated):
    from core.world.model import Mapping, Texture
    from core.world.project import read_project, save_project

    p = read_project(ROOM)
    p.resources.textures.append(Texture(name="t", href="textures/gone.png"))
    p.resources.mappings = [m for m in p.resources.mappings if m.object != "floor"]
    p.resources.mappings.append(Mapping(object="floor", material="floor", texture="t"))
    out = tmp_path / "t.mrp"
    save_project(p, out)
    w = window()
    assert w.open_project(out)
    qtbot.waitUntil(lambda: len(w.errors) == 1, timeout=30_000)
    assert "textures/gone.png" in w.errors[0][1]
    assert len(w.view.block_items) == len(w.engine.world.blocks)  # the scene is there anyway


def test_editor_replacing_the_project_keeps_the_camera(qtbot, window):
    w = window()
    w.open_project(ROOM)
    qtbot.waitUntil(lambda: w.view.build_count >= 2, timeout=30_000)
    w.view.zoom_in()
    d = w.view.camera()["distance"]
    p = w.engine.project.copy()
    p.world.blocks.pop()
    before = w.view.build_count
    w.engine.set_project(p)  # what an editor does (dirty)
    wait_built(qtbot, w, before)
    assert len(w.view.block_items) == len(p.world.blocks)
    assert w.view.camera()["distance"] == pytest.approx(d) and not w.view.auto_rotate()


def test_stale_recent_entry_is_forgotten(qtbot, window, tmp_path):
    w = window()
    gone = tmp_path / "gone.mrp"
    shutil.copy(ROOM, gone)
    assert w.open_project(gone)
    gone.unlink()
    assert not w.open_project(gone)
    assert str(gone) not in w.recent_files() and w.errors


def test_keys_move_the_camera(qtbot, window):
    w = window()
    v = w.view
    v.gl.setFocus()
    cam = v.camera()
    qtbot.keyClick(v.gl, Qt.Key.Key_Plus)
    assert v.camera()["distance"] < cam["distance"]
    qtbot.keyClick(v.gl, Qt.Key.Key_Minus)
    qtbot.keyClick(v.gl, Qt.Key.Key_Minus)
    assert v.camera()["distance"] > cam["distance"]
    qtbot.keyClick(v.gl, Qt.Key.Key_D)
    assert v.camera()["center"] != cam["center"]
    qtbot.keyClick(v.gl, Qt.Key.Key_Home)
    assert v.camera()["center"] == pytest.approx(cam["center"])
    home = v.camera()
    v.reset_camera()
    assert v.camera()["distance"] == pytest.approx(home["distance"])
    az = v.camera()["azimuth"]
    qtbot.keyPress(v.gl, Qt.Key.Key_Left)
    qtbot.keyRelease(v.gl, Qt.Key.Key_Left)
    assert v.camera()["azimuth"] != az
    assert w.check_gl() and w.renderer_label.text()


def test_long_error_lists_are_cut_in_the_dialog(qtbot, window, isolated):
    w = window()
    w.show_error("Many", "\n".join(f"world.xml:{i}: problem" for i in range(1, 101)))
    shown = isolated[-1][2]
    assert shown.count("\n") == mw.MAX_ERROR_LINES and "75 more lines" in shown
    assert w.errors[-1][1].count("\n") == 99  # the whole message is kept


def test_every_tool_opens_from_the_main_window_for_real(qtbot, window):
    """Build RRT, the World editor and the Command editor open on the studio's engine, and the
    pose the Command editor recovers from the drives is drawn in the 3D view beside the plan."""
    from core.world.model import Path as RobotPath, Pose

    w = window()
    before = w.view.build_count
    assert w.open_project(ROOM)
    wait_built(qtbot, w, before)
    for key, cls_name in (("build_rrt", "BuildRRTWindow"), ("world_editor", "WorldEditor"),
                          ("command_editor", "CommandEditor")):
        tool = w.open_tool(key)
        assert tool is not None and type(tool).__name__ == cls_name, w.errors
        qtbot.waitUntil(tool.isVisible, timeout=30_000)
        assert tool.engine is w.engine
    odo = RobotPath([Pose(1, 1, 0), Pose(2, 1.5, 0), Pose(3, 2, 0)])
    w.windows["command_editor"].odometryReady.emit(odo)
    assert w.view.odometry_item is not None
    assert w.view.odometry_item.pos[:, :2].tolist() == [[1, 1], [2, 1.5], [3, 2]]
    for tool in list(w.windows.values()):
        tool.close()
