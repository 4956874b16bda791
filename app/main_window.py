"""The studio's main window (the thesis's figures 22, 23 and 25).

The central widget is the 3D view (:class:`app.view3d.View3D`); the *SimulationControl* is a
dock.  The window listens to the model only through ``app.bridge.bridge_for(engine).changed``
and rebuilds the scene on ``"project"``, ``"world"`` and ``"path"``.

Dialogs that would block (error messages, the unsaved-changes question, file choosers) go
through small methods (:meth:`MainWindow.show_error`, :meth:`MainWindow.ask_discard`,
:meth:`MainWindow.choose_open_file` ...) so that tests can replace them.
"""
from __future__ import annotations

import importlib
import math
import os
from pathlib import Path as FsPath

from PySide6.QtCore import QSettings, Qt, QTimer, Slot
from PySide6.QtGui import QCloseEvent, QDragEnterEvent, QDropEvent, QIcon
from PySide6.QtWidgets import QDockWidget, QFileDialog, QMainWindow, QMessageBox, QWidget

from core.session.engine import MobileRobotEngine
from core.world.model import Pose
from core.world.project import ProjectError
from core.world.text import clean
from core.drive.simulation import Simulation

from . import main_actions, messages
from .main_actions import ICON_DIR
from .bridge import bridge_for
from .simulation_control import SimulationControl
from .view3d import View3D
from .window_state import APPLICATION, ORGANIZATION, default_settings, fit_to_screen, restore_state, save_state

MAX_RECENT = 8
MAX_ERROR_LINES = 25

#: the windows the main window opens lazily: key -> (module, class, title)
TOOLS = {
    "build_rrt": ("app.build_rrt", "BuildRRTWindow", "Build RRT"),
    "world_editor": ("app.world_editor", "WorldEditor", "World editor"),
    "command_editor": ("app.command_editor", "CommandEditor", "Command editor"),
    "drive_sensing": ("app.drive_sensing", "DriveSensingWindow", "Drive with sensing"),
    "benchmark": ("app.benchmark_dialog", "BenchmarkWindow", "Benchmark"),
}


def is_project_location(path: str) -> bool:
    """A ``.mrp`` file or a folder holding ``project.xml`` (an unpacked project)."""
    p = FsPath(path)
    if p.is_dir():
        return (p / "project.xml").is_file()
    return p.suffix.lower() == ".mrp"


class MainWindow(QMainWindow):
    def __init__(self, engine: MobileRobotEngine | None = None, settings: QSettings | None = None,
                 parent: QWidget | None = None, *, auto_rotate: bool = True):
        super().__init__(parent)
        self.engine = engine or MobileRobotEngine()
        self.settings = settings if settings is not None else default_settings()
        self.setObjectName("MainWindow")
        self.setAcceptDrops(True)
        self.errors: list[tuple[str, str]] = []  # every error shown, (title, message)
        self.windows: dict[str, QWidget] = {}
        self._gl_checked = False

        self.view = View3D(self.engine, self, auto_rotate=auto_rotate)
        self._fitted_bounds = self._world_bounds()
        self.setCentralWidget(self.view)
        self.sim_control = SimulationControl(self)
        self.sim_dock = QDockWidget("SimulationControl", self)
        self.sim_dock.setObjectName("SimulationControlDock")
        self.sim_dock.setWidget(self.sim_control)
        self.addDockWidget(Qt.DockWidgetArea.BottomDockWidgetArea, self.sim_dock)
        self.sim_control.poseChanged.connect(self._on_pose)
        from .display_panel import DisplayPanel

        self.display_panel = DisplayPanel(self.view, self.settings, self)
        self.display_dock = QDockWidget("Display", self)
        self.display_dock.setObjectName("DisplayDock")
        self.display_dock.setWidget(self.display_panel)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, self.display_dock)

        main_actions.make_actions(self)
        main_actions.make_menus(self)
        main_actions.make_toolbar(self)
        main_actions.make_status_bar(self)
        from .robot_link import install as install_robot_link  # Send to robot..., E-stop (docs/robot.md)

        self.robot_link = install_robot_link(self)
        self.view.autoRotateChanged.connect(self._sync_auto_rotate)
        self._sync_auto_rotate(self.view.auto_rotate())
        self.auto_rotate_on_open = auto_rotate

        self.bridge = bridge_for(self.engine)
        self.bridge.changed.connect(self._on_engine_event)

        fit_to_screen(self, 1280, 860)
        self._restore_settings()
        self._update_simulation()
        self._update_title()

    # ------------------------------------------------------------------ building the window
    # ------------------------------------------------------------------ settings
    def _restore_settings(self) -> None:
        restore_state(self, "window", self.settings)

    def save_settings(self) -> None:
        save_state(self, "window", self.settings)

    def recent_files(self) -> list[str]:
        v = self.settings.value("recent/files", [])
        if v is None:
            return []
        if isinstance(v, str):
            v = [v]
        return [str(x) for x in v if x]

    def add_recent(self, location: str) -> None:
        loc = os.path.abspath(location)
        files = [f for f in self.recent_files() if os.path.abspath(f) != loc]
        files.insert(0, loc)
        self.settings.setValue("recent/files", files[:MAX_RECENT])
        self.settings.sync()  # the menu is refilled when it is about to show

    def _forget_recent(self, location: str) -> None:
        loc = os.path.abspath(location)
        files = self.recent_files()
        if any(os.path.abspath(f) == loc for f in files):
            self.settings.setValue("recent/files", [f for f in files if os.path.abspath(f) != loc])

    def fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        files = self.recent_files()
        for i, f in enumerate(files):
            a = self.recent_menu.addAction(f"&{i + 1} {f}")
            a.setData(f)
            a.triggered.connect(lambda _=False, f=f: self.open_project(f))
        if not files:
            a = self.recent_menu.addAction("(no recent projects)")
            a.setEnabled(False)
        else:
            self.recent_menu.addSeparator()
            self.recent_menu.addAction("Clear the list", self._clear_recent)

    def _clear_recent(self) -> None:
        self.settings.setValue("recent/files", [])
        self.fill_recent_menu()

    # ------------------------------------------------------------------ dialogs (replaceable in tests)
    def show_error(self, title: str, message: str) -> None:
        """Show an error in a dialog; the studio keeps running."""
        self.errors.append((title, message))
        self.statusBar().showMessage(f"{title}: {message.splitlines()[0] if message else ''}", 8000)
        lines = message.splitlines()
        if len(lines) > MAX_ERROR_LINES:  # a dialog taller than the screen helps nobody
            message = "\n".join(lines[:MAX_ERROR_LINES] + [f"\u2026 and {len(lines) - MAX_ERROR_LINES} more lines"])
        messages.critical(self, title, message)

    def show_message(self, title: str, message: str) -> None:
        messages.information(self, title, message)

    def ask_discard(self) -> str:
        """Ask what to do with unsaved changes: ``"save"``, ``"discard"`` or ``"cancel"``."""
        B = QMessageBox.StandardButton
        ans = messages.question(
            self, "Unsaved changes",
            f"The project \u201c{self.engine.project.name}\u201d has unsaved changes. Save them first?",
            B.Save | B.Discard | B.Cancel, B.Save)
        return {B.Save: "save", B.Discard: "discard"}.get(ans, "cancel")

    def choose_open_file(self) -> str | None:
        f, _ = QFileDialog.getOpenFileName(self, "Open project", self._start_dir(),
                                           "Mobile robot projects (*.mrp);;All files (*)")
        return f or None

    def choose_open_folder(self) -> str | None:
        f = QFileDialog.getExistingDirectory(self, "Open an unpacked project folder", self._start_dir())
        return f or None

    def choose_save_file(self) -> str | None:
        f, _ = QFileDialog.getSaveFileName(self, "Save project as", self.engine.location or self._start_dir(),
                                           "Mobile robot projects (*.mrp)")
        return f or None

    def _start_dir(self) -> str:
        files = self.recent_files()
        return os.path.dirname(files[0]) if files else os.getcwd()

    # ------------------------------------------------------------------ project operations
    def confirm_discard(self) -> bool:
        """True when the open project may be replaced (no unsaved changes, or the user saved
        or discarded them)."""
        if not self.engine.dirty:
            return True
        choice = self.ask_discard()
        if choice == "save":
            return self.save()
        return choice == "discard"

    @Slot()
    def new_project(self) -> bool:
        if not self.confirm_discard():
            return False
        self.engine.new()
        self.statusBar().showMessage("New project", 3000)
        return True

    def open_project(self, location: str | os.PathLike, *, confirm: bool = True) -> bool:
        """Open a .mrp file or an unpacked folder; on an error show it and keep the old project."""
        location = str(location)
        if confirm and not self.confirm_discard():
            return False
        try:
            self.engine.open(location)
        except ProjectError as e:
            self.show_error("Cannot open the project", f"{clean(location)}\n\n{e}")
            return False
        except OSError as e:
            self.show_error("Cannot open the project", f"{clean(location)}: {clean(e.strerror or e)}")
            return False
        finally:
            if not os.path.exists(location):  # a stale recent entry
                self._forget_recent(location)
        self.add_recent(location)
        self.statusBar().showMessage(f"Opened {location}", 5000)
        return True

    @Slot()
    def open_dialog(self) -> bool:
        f = self.choose_open_file()
        return self.open_project(f) if f else False

    @Slot()
    def open_folder_dialog(self) -> bool:
        f = self.choose_open_folder()
        return self.open_project(f) if f else False

    @Slot()
    def save(self) -> bool:
        if not self.engine.location or not is_project_location(self.engine.location):
            return self.save_as()
        return self._save_to(self.engine.location)

    @Slot()
    def save_as(self, location: str | None = None) -> bool:
        target = location or self.choose_save_file()
        if not target:
            return False
        if not os.path.isdir(target) and not target.lower().endswith(".mrp"):
            target += ".mrp"
        return self._save_to(target)

    def _save_to(self, target: str) -> bool:
        try:
            self.engine.save(target)
        except (ProjectError, OSError, ValueError) as e:
            self.show_error("Cannot save the project", f"{clean(target)}\n\n{e}")
            return False
        self.add_recent(target)
        self.statusBar().showMessage(f"Saved {target}", 5000)
        self._update_title()
        return True

    # ------------------------------------------------------------------ the model's events
    @Slot(str)
    def _on_engine_event(self, event: str) -> None:
        if event == "project":
            # opened or new (clean): look at the whole world and rotate, as in the thesis;
            # replaced by an editor (set_project, dirty): keep the camera
            fresh = not self.engine.dirty
            self.sim_control.set_simulation(None)
            if fresh:
                self.view.set_odometry_path(None)  # drives' poses belong to the old project
            problems = self.view.rebuild(reset_camera=fresh or self._world_moved())
            self._fitted_bounds = self._world_bounds()
            self._update_simulation()
            if problems:
                self.show_error("Problems in the project's resources", "\n".join(problems))
            if fresh and self.auto_rotate_on_open:
                self.view.set_auto_rotate(True)
        elif event == "world":
            self.view.rebuild(reset_camera=self._world_moved())
            self._fitted_bounds = self._world_bounds()
            self._update_simulation()
        elif event == "path":
            self.view.update_path()
            self._update_simulation()
        self._update_title()

    def _update_simulation(self) -> None:
        path = self.engine.path
        sim = None
        if path is not None and path.configurations:
            try:
                sim = Simulation(path, self.engine.robot.kinematics.type)
            except ValueError as e:
                self.show_error("Cannot simulate the path", str(e))
        self.sim_control.set_simulation(sim, self.engine.robot)
        if sim is None:
            self.view.set_frame(None, pose=self.engine.robot.start)

    @Slot(object)
    def _on_pose(self, pose) -> None:
        sc = self.sim_control
        sim = sc.simulation()
        if sim is None or pose is None:
            return
        i = sc.current_frame()
        self.view.set_frame(i, len(sim), sim.progress(i), pose)

    def _update_title(self) -> None:
        p = self.engine.project
        self.setWindowTitle(f"{p.name}[*] \u2014 {APPLICATION}")
        self.setWindowModified(self.engine.dirty)
        self.location_label.setText(self.engine.location or "(not saved)")

    @Slot(bool)
    def _sync_auto_rotate(self, on: bool) -> None:
        if self.act_auto_rotate.isChecked() != on:
            self.act_auto_rotate.blockSignals(True)
            self.act_auto_rotate.setChecked(on)
            self.act_auto_rotate.blockSignals(False)

    def _world_bounds(self) -> tuple | None:
        pts = self.engine.world.wall.points
        if not pts:
            return None
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        return (min(xs), min(ys), max(xs), max(ys))

    def _world_moved(self) -> bool:
        """Has the wall's extent changed since the camera was fitted (e.g. Apply in the World
        editor moved the wall to x = 20)?  Then the camera fits the world again."""
        return self._world_bounds() != getattr(self, "_fitted_bounds", None)

    @Slot()
    def refresh_scene(self) -> None:
        """Rebuild the scene from the project and fit the camera to the world."""
        problems = self.view.rebuild(reset_camera=True)
        self._fitted_bounds = self._world_bounds()
        self.statusBar().showMessage("Scene rebuilt", 3000)
        if problems:
            self.show_error("Problems in the project's resources", "\n".join(problems))

    # ------------------------------------------------------------------ other windows
    def open_tool(self, key: str) -> QWidget | None:
        """Open (or raise) Build RRT, the World editor or the Command editor."""
        module_name, class_name, title = TOOLS[key]
        w = self.windows.get(key)
        if w is not None:
            try:
                w.show()
                w.raise_()
                w.activateWindow()
                return w
            except RuntimeError:  # the C++ object was deleted
                self.windows.pop(key, None)
        # imported on first use (start-up stays quick); an import error is a bug to see, not hide
        cls = getattr(importlib.import_module(module_name), class_name)
        try:
            if key == "build_rrt":
                w = cls(self.engine, self.sim_control, self)
            else:
                w = cls(self.engine, self)
        except Exception as e:  # a broken tool must not take the studio down
            self.show_error(title, f"{title} could not be opened: {type(e).__name__}: {e}")
            return None
        if not w.isWindow():
            w.setWindowFlag(Qt.WindowType.Window, True)
        if hasattr(w, "odometryReady"):  # the Command editor: the pose recovered from the drives
            w.odometryReady.connect(self.view.set_odometry_path)
        if hasattr(w, "livePose"):  # ... and live, while its script runs
            w.liveStarted.connect(self._live_started)
            w.livePose.connect(self.view.add_live_pose)
        if key == "build_rrt" and hasattr(w, "planShown"):  # its tree and raw path, for the layers
            w.planShown.connect(self.view.set_plan)
        w.destroyed.connect(lambda *_, k=key: self.windows.pop(k, None))
        self.windows[key] = w
        w.show()
        w.raise_()
        return w

    def set_pose_tool(self, which: str | None) -> None:
        """The 3D pose tool: "start", "goal" or None (the normal camera)."""
        self.view.gl.pose_tool = which
        for act, name in ((self.act_set_start, "start"), (self.act_set_goal, "goal")):
            if act.isChecked() != (which == name):
                act.blockSignals(True)
                act.setChecked(which == name)
                act.blockSignals(False)
        if which:
            self.view.set_auto_rotate(False)
            self.statusBar().showMessage(f"Press on the floor where the {which} is, drag for its heading", 8000)

    def _pose_preview(self, which: str, pose) -> None:
        self.view.preview_marker(which, pose)
        self.statusBar().showMessage(f"{which}: x = {pose.x:.3f} m, y = {pose.y:.3f} m, "
                                     f"\u03b8 = {math.degrees(pose.theta):.1f}\u00b0", 4000)

    def _pose_set(self, which: str, pose) -> None:
        """The pose tool placed the start or goal: into the project (a stored path that no
        longer starts or ends there is kept but no longer matches; Build RRT plans a new one)."""
        from core.motion.collision import ConfigurationChecker

        robot = self.engine.robot
        setattr(robot, which, Pose(pose.x, pose.y, pose.theta))
        self.set_pose_tool(None)
        self.engine.world_changed()
        try:
            free = ConfigurationChecker(self.engine.world, robot).is_free(pose)
        except Exception:
            free = False
        self.statusBar().showMessage(f"The {which} is now x = {pose.x:.3f} m, y = {pose.y:.3f} m, "
                                     f"\u03b8 = {math.degrees(pose.theta):.1f}\u00b0"
                                     + ("" if free else " \u2014 not free: the robot does not fit there"), 10000)
        self.last_pose_free = free

    def _live_started(self) -> None:
        self.sim_control.pause()  # the robot is the drives' now, not the playback's
        self.view.clear_live()
        self.view.set_odometry_path(None)

    @Slot()
    def show_project_info(self):
        from .info_dialogs import ProjectInfoDialog

        d = ProjectInfoDialog(self.engine.project, self.engine.location, self)
        d.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        d.show()
        return d

    @Slot()
    def show_hardware_info(self):
        from .info_dialogs import HardwareInfoDialog

        d = HardwareInfoDialog(self.view, self)
        d.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        d.show()
        return d

    @Slot()
    def show_about(self) -> None:
        self.show_message("About Mobile Robot Studio",
                          "Mobile Robot Studio: plan a mobile robot's path with RRT and RRPC in a pseudo-3D "
                          "world, simulate it and drive the robot's CANopen drives.")

    # ------------------------------------------------------------------ Qt events
    def showEvent(self, ev) -> None:
        super().showEvent(ev)
        if not self._gl_checked:
            self._gl_checked = True
            self.check_gl()
            if not self.renderer_label.text():  # not initialised yet: look again when idle
                QTimer.singleShot(200, lambda: self.check_gl(report=True))

    def check_gl(self, report: bool = False) -> bool:
        """Is the 3D device there (the thesis checks it on start)?  Shows the renderer in the
        status bar; with ``report``, an error dialog when there is no OpenGL context."""
        info = self.view.gl_info()
        ok = "OpenGL renderer" in info
        if ok:
            self.renderer_label.setText(info["OpenGL renderer"])
        elif report:
            self.show_error("No OpenGL", "The 3D view has no OpenGL context, so the scene cannot be shown. "
                            "Check the graphics driver (View \u25b8 Hardware information).")
        return ok

    def closeEvent(self, ev: QCloseEvent) -> None:
        if not self.confirm_discard():
            ev.ignore()
            return
        self.save_settings()
        self.sim_control.pause()
        self.view.set_auto_rotate(False)
        for w in list(self.windows.values()):
            try:
                w.close()
            except RuntimeError:
                pass
        ev.accept()

    @staticmethod
    def dropped_location(mime) -> str | None:
        if not mime.hasUrls():
            return None
        for url in mime.urls():
            if url.isLocalFile() and is_project_location(url.toLocalFile()):
                return url.toLocalFile()
        return None

    def dragEnterEvent(self, ev: QDragEnterEvent) -> None:
        if self.dropped_location(ev.mimeData()):
            ev.acceptProposedAction()
        else:
            ev.ignore()

    def dragMoveEvent(self, ev) -> None:
        if self.dropped_location(ev.mimeData()):
            ev.acceptProposedAction()

    def dropEvent(self, ev: QDropEvent) -> None:
        loc = self.dropped_location(ev.mimeData())
        if loc:
            ev.acceptProposedAction()
            self.open_project(loc)


def application_icon() -> QIcon:
    f = ICON_DIR / "build-rrt.svg"
    return QIcon(str(f)) if f.is_file() else QIcon()


__all__ = ["MainWindow", "ORGANIZATION", "APPLICATION", "default_settings", "is_project_location",
           "application_icon"]
