"""``CommandEditor``: the thesis's *Command editor* (its figures 30 and 31).

Edit a CANopen script with highlighting, line numbers, find/replace and completion of command
names; *Compile* marks every error in the gutter and lists it (``line 21: ...``) in a panel;
*Run* executes the script off the GUI thread on a chosen bus or on a simulated robot (CiA 402
drives on a virtual bus), highlighting the running line; *Stop* cancels; a failing step stops
the run and is marked.  A bus monitor shows the traffic decoded as CANopen and records it.
*Generate from path* turns the engine's planned path into a script (``core.drive.drives``).
"""
from __future__ import annotations

import datetime as _dt
import itertools
import math
import os
import pathlib
import re

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtGui import QAction, QIcon, QKeySequence
from PySide6.QtWidgets import (QComboBox, QDockWidget, QFileDialog, QInputDialog, QLabel, QLineEdit,
                               QListWidget, QListWidgetItem, QMainWindow, QMessageBox, QPlainTextEdit,
                               QStyle, QToolBar, QVBoxLayout, QWidget)

import can

from canopen.script import BITRATES, CommandParser, ScriptError, compile_line, format_bitrate
from core.session.engine import MobileRobotEngine

from .. import messages
from ..bridge import bridge_for
from ..window_state import fit_to_screen, restore_state, save_state, settings_for
from .code_editor import CodeEditor
from .drives_panel import DrivesPanel
from .find_replace import FindReplaceBar
from .monitor import BusMonitor
from .runner import RunOutcome, ScriptRunner
from ..telemetry_plot import TelemetryPlot

LIVE_POSE_MS = 25   # the live pose is sampled 40 times a second (the issue asks for at least 20)
TARGET_SIMULATED = "simulated"
TARGET_BUS = "bus"
TARGET_SCRIPT = "script"
_TARGET_LABELS = {TARGET_SIMULATED: "Simulated robot", TARGET_BUS: "Bus", TARGET_SCRIPT: "As the script's Open says"}
_channels = itertools.count(1)
_HREF_RE = re.compile(r"^[A-Za-z0-9_\-./ ]+\.cos$")
ICON_DIR = pathlib.Path(__file__).resolve().parents[2] / "resources" / "icons"

NEW_SCRIPT = """# CANopen script: one command per line, '#' or '//' start a comment
Open virtual:robot
Init 500k
StartRemoteNode 1
SdoRead 1 0x1000 0 u32            // device type
"""


class CommandEditor(QMainWindow):
    """The Command editor window.  Public for tests and the studio:

    ``editor`` (CodeEditor), ``set_text(t)``, ``text()``, ``compile() -> [(line, msg)]``,
    ``run(target=None) -> bool``, ``stop()``, ``is_running()``, ``log_lines``,
    ``errors_list`` (QListWidget), ``monitor`` (BusMonitor), ``simulated_robot`` (after a
    simulated run), ``open_file(path)``, ``save_file(path)``, ``open_project_script(href)``,
    ``save_to_project(href)``, ``generate_from_path()``, signal ``runFinished(RunOutcome)``.
    """

    runFinished = Signal(object)
    #: during a run on the simulated robot: the robot's pose from the drives' positions now and
    #: its distance from the planned path [m] (at least 20 times a second while it moves)
    livePose = Signal(object, float)
    #: a run that reports live poses starts (the view clears its live track)
    liveStarted = Signal()
    #: a core.world.model.Path: the robot's poses from the drives' actual positions after a generated
    #: script ran (for the studio to show beside the planned path)
    odometryReady = Signal(object)

    def __init__(self, engine: MobileRobotEngine | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        self.engine = engine or MobileRobotEngine()
        self.setObjectName("CommandEditor")
        self.settings = settings_for(parent)
        fit_to_screen(self, 1400, 820)
        self.file_path: str | None = None
        self.project_href: str | None = None
        self.log_lines: list[str] = []
        self.last_outcome: RunOutcome | None = None
        self.failed_line: int | None = None
        self.odometry = None            # the robot's pose from the drives after a generated script ran
        self.server = None              # canopen.CanOpenServer, created on the first run
        self.simulated_robot = None     # canopen.devices.SimulatedRobot while "simulated robot" is used
        self._sim_channel: str | None = None
        self._sim_nodes: tuple[int, ...] = ()
        self.runner = ScriptRunner(self)
        self.runner.step.connect(self._on_step)
        self.runner.finished.connect(self._on_finished)

        self.editor = CodeEditor()
        self.editor.document().modificationChanged.connect(self.setWindowModified)
        self.editor.textChanged.connect(self._on_text_changed)
        self.find_bar = FindReplaceBar(self.editor)
        self.command_line = QLineEdit(placeholderText="Command: type one command and press Enter "
                                                      "(e.g. SdoRead 1 0x6041 0 u16)")
        self.command_line.returnPressed.connect(self.do_command)
        central = QWidget()
        lay = QVBoxLayout(central)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(0)
        lay.addWidget(self.find_bar)
        lay.addWidget(self.editor, 1)
        lay.addWidget(self.command_line)
        self.setCentralWidget(central)

        self.errors_list = QListWidget()
        self.errors_list.itemActivated.connect(self._jump_to_item)
        self.errors_list.itemClicked.connect(self._jump_to_item)
        self.errors_dock = self._dock("Compile errors", "ErrorsDock", self.errors_list,
                                      Qt.DockWidgetArea.BottomDockWidgetArea)
        self.log_view = QPlainTextEdit()
        self.log_view.setReadOnly(True)
        self.log_view.setMaximumBlockCount(20000)
        self.log_view.setFont(self.editor.font())
        self.log_dock = self._dock("Log", "LogDock", self.log_view, Qt.DockWidgetArea.BottomDockWidgetArea)
        self.monitor = BusMonitor()
        self.monitor_dock = self._dock("Bus monitor", "BusMonitorDock", self.monitor,
                                       Qt.DockWidgetArea.RightDockWidgetArea)
        self.drives_panel = DrivesPanel(lambda: self.simulated_robot)
        self.drives_dock = self._dock("Simulated drives", "DrivesDock", self.drives_panel,
                                      Qt.DockWidgetArea.BottomDockWidgetArea)
        self.tabifyDockWidget(self.errors_dock, self.log_dock)
        self.tabifyDockWidget(self.log_dock, self.drives_dock)
        self.telemetry_plot = TelemetryPlot()       # per drive: demanded/actual position, velocity, following error
        self.telemetry_plot.trace_source = lambda: self.monitor.last_trace
        self.telemetry_dock = self._dock("Telemetry", "TelemetryDock", self.telemetry_plot,
                                         Qt.DockWidgetArea.BottomDockWidgetArea)
        self.tabifyDockWidget(self.drives_dock, self.telemetry_dock)
        self.errors_dock.raise_()

        self._make_actions()
        self._make_toolbars()
        self._make_menus()
        self.status_label = messages.plain_label()  # script errors quote the script
        self.pose_label = QLabel()
        self.pose_label.setToolTip("The robot's pose from the drives' positions (forward kinematics), live during a run")
        self.statusBar().addPermanentWidget(self.pose_label)
        self.statusBar().addPermanentWidget(self.status_label)
        self.live_track: list = []      # poses from the simulated drives while a generated script runs
        self.live_deviation = float("nan")  # the last live pose's distance from the planned path [m]
        self.live_deviation_max = 0.0
        self.final_error: float | None = None  # the drives' pose at the end vs the goal [m]
        self._live_counts: list | None = None
        self._sampler = None            # core.drive.live_pose.PositionSampler while a run reports live poses
        self._live_nodes: list[int] = []  # the drives it samples, in the robot's order
        self._pose_timer = QTimer(self)
        self._pose_timer.setInterval(LIVE_POSE_MS)
        self._pose_timer.timeout.connect(self._sample_pose)
        self._update_actions()
        self._bridge = bridge_for(self.engine)
        self._bridge.changed.connect(self._on_engine_event)
        self.set_text(NEW_SCRIPT)
        self._open_first_project_script()
        self._update_title()
        self._restored = restore_state(self, "command_editor", self.settings)

    def _open_first_project_script(self) -> None:
        scripts = [h for h in self.engine.project.scripts if h in self.engine.project.files]
        if scripts:
            self.open_project_script(scripts[0])

    # ------------------------------------------------------------------ construction
    def _dock(self, title, name, widget, area) -> QDockWidget:
        d = QDockWidget(title, self)
        d.setObjectName(name)
        d.setWidget(widget)
        self.addDockWidget(area, d)
        return d

    def _action(self, text, slot, shortcut=None, tip=None) -> QAction:
        a = QAction(text, self)
        if shortcut is not None:
            a.setShortcut(QKeySequence(shortcut))
        if tip:
            a.setToolTip(tip)
            a.setStatusTip(tip)
        a.triggered.connect(lambda checked=False: slot())
        return a

    def _make_actions(self) -> None:
        S = QKeySequence.StandardKey
        self.act_new = self._action("&New", self.new_script, S.New, "A new script")
        self.act_open = self._action("&Open…", self.open_dialog, S.Open, "Open a .cos file")
        self.act_save = self._action("&Save", self.save, S.Save, "Save the script")
        self.act_save_as = self._action("Save &as…", self.save_as_dialog, S.SaveAs, "Save the script as a file")
        self.act_save_project = self._action("Save into &project…", self.save_to_project_dialog, None,
                                             "Store the script in the open project (scripts/NAME.cos)")
        self.act_close = self._action("&Close", self.close, S.Close)
        e = self.editor
        self.act_undo = self._action("&Undo", e.undo, S.Undo)
        self.act_redo = self._action("&Redo", e.redo, S.Redo)
        self.act_cut = self._action("Cu&t", e.cut, S.Cut)
        self.act_copy = self._action("&Copy", e.copy, S.Copy)
        self.act_paste = self._action("&Paste", e.paste, S.Paste)
        self.act_select_all = self._action("Select &all", e.selectAll, S.SelectAll)
        self.act_find = self._action("&Find…", lambda: self.find_bar.open(False), S.Find)
        self.act_replace = self._action("&Replace…", lambda: self.find_bar.open(True), "Ctrl+H")
        self.act_find_next = self._action("Find &next", self.find_bar.find_next, S.FindNext)
        self.act_find_prev = self._action("Find pre&vious", self.find_bar.find_previous, S.FindPrevious)
        self.act_goto = self._action("&Go to line…", self.go_to_line_dialog, "Ctrl+G")
        self.act_complete = self._action("Complete command", lambda: e.complete(force=True), "Ctrl+Space")
        e.undoAvailable.connect(self.act_undo.setEnabled)
        e.redoAvailable.connect(self.act_redo.setEnabled)
        e.copyAvailable.connect(self.act_cut.setEnabled)
        e.copyAvailable.connect(self.act_copy.setEnabled)
        self.act_undo.setEnabled(False)
        self.act_redo.setEnabled(False)
        self.act_cut.setEnabled(False)
        self.act_copy.setEnabled(False)
        self.act_compile = self._action("&Compile", self.compile, "F7", "Check every line; nothing is sent")
        self.act_run = self._action("&Run", self.run, "F5", "Compile and run the script")
        self.act_stop = self._action("&Stop", self.stop, "Shift+F5", "Stop the running script")
        self.act_stop_drives = self._action(
            "Quick-stop &drives on Stop or error", lambda: None, None,
            "When a run is stopped or a step fails, send a CiA 402 quick stop to every drive the run set moving")
        self.act_stop_drives.setCheckable(True)
        self.act_stop_drives.setChecked(True)      # the safe default; unchecked leaves them running
        self.act_generate = self._action("&Generate from path", self.generate_from_path, None,
                                         "A script that drives the robot's wheels along the planned path")

    def _set_icons(self) -> None:
        st = self.style()
        P = QStyle.StandardPixmap
        for action, pixmap in ((self.act_new, P.SP_FileIcon), (self.act_open, P.SP_DialogOpenButton),
                               (self.act_save, P.SP_DialogSaveButton), (self.act_undo, P.SP_ArrowBack),
                               (self.act_redo, P.SP_ArrowForward), (self.act_find, P.SP_FileDialogContentsView),
                               (self.act_compile, P.SP_DialogApplyButton), (self.act_run, P.SP_MediaPlay),
                               (self.act_stop, P.SP_MediaStop), (self.act_generate, P.SP_ArrowRight)):
            action.setIcon(st.standardIcon(pixmap))
        icon = ICON_DIR / "command-editor.svg"
        if icon.is_file():
            self.setWindowIcon(QIcon(str(icon)))

    def _make_toolbars(self) -> None:
        self._set_icons()
        tb = QToolBar("Edit", self)
        tb.setObjectName("EditToolBar")
        tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
        tb.addActions([self.act_new, self.act_open, self.act_save])
        tb.addSeparator()
        tb.addActions([self.act_undo, self.act_redo, self.act_cut, self.act_copy, self.act_paste, self.act_find])
        self.addToolBar(tb)
        self.addToolBarBreak()
        rb = QToolBar("Run", self)
        rb.setObjectName("RunToolBar")
        rb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextBesideIcon)
        rb.addActions([self.act_compile, self.act_run, self.act_stop])
        rb.addSeparator()
        rb.addWidget(QLabel(" Run on: "))
        self.target_combo = QComboBox()
        for key in (TARGET_SIMULATED, TARGET_BUS, TARGET_SCRIPT):
            self.target_combo.addItem(_TARGET_LABELS[key], key)
        self.target_combo.setToolTip("Simulated robot: CiA 402 drives on a virtual bus (every Open goes there).\n"
                                     "Bus: the python-can interface and channel below (every Open goes there).\n"
                                     "As the script's Open says: the bus named in the script.")
        rb.addWidget(self.target_combo)
        self.interface_combo = QComboBox()
        self.interface_combo.addItems(sorted(can.interfaces.VALID_INTERFACES))
        self.interface_combo.setCurrentText("socketcan")
        self.interface_combo.setToolTip("python-can interface")
        self.channel_edit = QLineEdit("can0")
        self.channel_edit.setToolTip("channel, e.g. can0, PCAN_USBBUS1, /dev/ttyUSB0, robot")
        self.channel_edit.setMaximumWidth(140)
        self.bitrate_combo = QComboBox()
        for b in BITRATES:
            self.bitrate_combo.addItem(format_bitrate(b), b)
        self.bitrate_combo.setCurrentText("500k")
        for w in (self.interface_combo, self.channel_edit, self.bitrate_combo):
            rb.addWidget(w)
        self.act_connection = self._action("Co&nnection…", self.connection_dialog, None,
                                           "choose the CAN adapter and see which drives answer on it")
        rb.addAction(self.act_connection)
        self.target_combo.currentIndexChanged.connect(self._update_actions)
        rb.addSeparator()
        rb.addAction(self.act_generate)
        self.addToolBar(rb)

    def _make_menus(self) -> None:
        mb = self.menuBar()
        m = mb.addMenu("&File")
        m.addActions([self.act_new, self.act_open])
        self.project_menu = m.addMenu("Open from p&roject")
        self.project_menu.aboutToShow.connect(self._fill_project_menu)
        m.addSeparator()
        m.addActions([self.act_save, self.act_save_as, self.act_save_project])
        m.addSeparator()
        m.addAction(self.act_close)
        m = mb.addMenu("&Edit")
        m.addActions([self.act_undo, self.act_redo])
        m.addSeparator()
        m.addActions([self.act_cut, self.act_copy, self.act_paste, self.act_select_all])
        m.addSeparator()
        m.addActions([self.act_find, self.act_replace, self.act_find_next, self.act_find_prev, self.act_goto,
                      self.act_complete])
        m = mb.addMenu("&Script")
        m.addActions([self.act_compile, self.act_run, self.act_stop, self.act_stop_drives])
        m.addSeparator()
        m.addAction(self.act_generate)
        m = mb.addMenu("&View")
        for d in (self.errors_dock, self.log_dock, self.drives_dock, self.telemetry_dock, self.monitor_dock):
            m.addAction(d.toggleViewAction())

    # ------------------------------------------------------------------ document
    def text(self) -> str:
        return self.editor.toPlainText()

    def set_text(self, text: str, *, modified: bool = False) -> None:
        self._loading = True
        try:
            self.editor.setPlainText(text)
        finally:
            self._loading = False
        self.editor.document().setModified(modified)
        self.setWindowModified(modified)
        self._clear_marks()

    def _clear_marks(self) -> None:
        self._cancel_recompile()
        self.editor.set_errors({})
        self.editor.set_running_line(None)
        self.errors_list.clear()
        self.failed_line = None

    def _on_text_changed(self) -> None:
        # an edited script: the old compile errors may no longer apply to their lines
        if getattr(self, "_loading", False):
            return
        if self.editor.error_lines() and not self.runner.is_running():
            self._compile_later()

    def _cancel_recompile(self) -> None:
        if hasattr(self, "_recompile_timer"):
            self._recompile_timer.stop()

    def _compile_later(self) -> None:
        if not hasattr(self, "_recompile_timer"):
            self._recompile_timer = QTimer(self)
            self._recompile_timer.setSingleShot(True)
            self._recompile_timer.setInterval(400)
            self._recompile_timer.timeout.connect(lambda: self.compile(quiet=True))
        self._recompile_timer.start()

    def _update_title(self) -> None:
        if self.file_path:
            name = os.path.basename(self.file_path)
        elif self.project_href:
            name = f"{self.project_href} (project)"
        else:
            name = "untitled.cos"
        self.setWindowTitle(f"Command editor — {name}[*]")

    def _confirm_discard(self) -> bool:
        """True if the current text may be replaced (not modified, or the user agrees)."""
        if not self.editor.document().isModified():
            return True
        answer = messages.question(self, "Command editor", "The script has unsaved changes. Discard them?",
                                   QMessageBox.StandardButton.Discard | QMessageBox.StandardButton.Cancel,
                                   QMessageBox.StandardButton.Cancel)
        return answer == QMessageBox.StandardButton.Discard

    def new_script(self) -> None:
        if not self._confirm_discard():
            return
        self.file_path = self.project_href = None
        self.set_text(NEW_SCRIPT)
        self._update_title()

    def open_dialog(self) -> None:
        if not self._confirm_discard():
            return
        name, _ = QFileDialog.getOpenFileName(self, "Open CANopen script", self._dir(),
                                              "CANopen scripts (*.cos);;All files (*)")
        if name:
            self.open_file(name)

    def _dir(self) -> str:
        if self.file_path:
            return os.path.dirname(self.file_path)
        if self.engine.location:
            return os.path.dirname(os.path.abspath(self.engine.location))
        return os.getcwd()

    def open_file(self, path: str) -> bool:
        try:
            with open(path, "rb") as f:
                data = f.read()
            text = data.decode("utf-8-sig")
        except OSError as e:
            return self._fail(f"Cannot open {path}: {e.strerror or e}")
        except UnicodeDecodeError as e:
            line = data[:e.start].count(b"\n") + 1
            return self._fail(f"{path}:{line}: not UTF-8 text")
        self.file_path, self.project_href = str(path), None
        self.set_text(text)
        self._update_title()
        self._status(f"Opened {path}")
        return True

    def save(self) -> bool:
        if self.file_path:
            return self.save_file(self.file_path)
        if self.project_href:
            return self.save_to_project(self.project_href)
        return self.save_as_dialog()

    def save_as_dialog(self) -> bool:
        name, _ = QFileDialog.getSaveFileName(self, "Save CANopen script", os.path.join(self._dir(), "script.cos"),
                                              "CANopen scripts (*.cos);;All files (*)")
        return self.save_file(name) if name else False

    def save_file(self, path: str) -> bool:
        from core.world.project import atomic_write

        try:
            atomic_write(path, self.text().encode("utf-8"))
        except OSError as e:
            return self._fail(f"Cannot save {path}: {e.strerror or e}")
        self.file_path, self.project_href = str(path), None
        self.editor.document().setModified(False)
        self._update_title()
        self._status(f"Saved {path}")
        return True

    # -- scripts inside the project
    def project_scripts(self) -> list[str]:
        return list(self.engine.project.scripts)

    def _fill_project_menu(self) -> None:
        self.project_menu.clear()
        scripts = self.project_scripts()
        if not scripts:
            a = self.project_menu.addAction("(the project has no scripts)")
            a.setEnabled(False)
        for href in scripts:
            self.project_menu.addAction(href, lambda h=href: self._confirm_discard() and self.open_project_script(h))

    def open_project_script(self, href: str) -> bool:
        project = self.engine.project
        if href not in project.files:
            return self._fail(f"The project has no entry {href}")
        try:
            text = project.script_text(href)
        except UnicodeDecodeError:
            return self._fail(f"{href}: not UTF-8 text")
        self.project_href, self.file_path = href, None
        self.set_text(text)
        self._update_title()
        self._status(f"Opened {href} from the project")
        return True

    def save_to_project_dialog(self) -> bool:
        default = self.project_href or "scripts/script.cos"
        href, ok = QInputDialog.getText(self, "Save into project", "Entry name in the project:", text=default)
        return self.save_to_project(href.strip()) if ok and href.strip() else False

    def save_to_project(self, href: str) -> bool:
        """Store the script as ``href`` (e.g. ``scripts/path.cos``) in the engine's project; the
        project becomes unsaved (File > Save in the studio writes it)."""
        href = href.replace("\\", "/").strip()
        parts = href.split("/")
        if not _HREF_RE.match(href) or href.startswith("/") or ".." in parts or "" in parts:
            return self._fail(f"{href!r} is not a script entry name: use e.g. scripts/drives.cos")
        project = self.engine.project
        project.files[href] = self.text().encode("utf-8")
        if href not in project.scripts:
            project.scripts.append(href)
        self.engine.mark_dirty()
        self.project_href, self.file_path = href, None
        self.editor.document().setModified(False)
        self._update_title()
        self._status(f"Stored {href} in the project (save the project to keep it)")
        return True

    def go_to_line_dialog(self) -> None:
        n, ok = QInputDialog.getInt(self, "Go to line", "Line:", self.editor.current_line(), 1,
                                    max(1, self.editor.blockCount()))
        if ok:
            self.editor.go_to_line(n)

    # ------------------------------------------------------------------ compile
    def compile(self, quiet: bool = False) -> list[tuple[int, str]]:
        """Check every line; mark the errors in the gutter and list them.  Nothing is sent."""
        parser = CommandParser(None)
        parser.set_source(self.text())
        errors = parser.compile()
        self._compiled = (parser.source, parser.commands)   # run() takes these: no second compile
        self.editor.set_errors(errors)
        self.errors_list.clear()
        for line, message in errors:
            item = QListWidgetItem(f"line {line}: {message}")
            item.setData(Qt.ItemDataRole.UserRole, line)
            item.setForeground(Qt.GlobalColor.darkRed)
            self.errors_list.addItem(item)
        self.failed_line = None
        if errors:
            self.errors_dock.show()
            self.errors_dock.raise_()
            self._status(f"Compile: {len(errors)} error{'s' if len(errors) != 1 else ''}", error=True)
        elif not quiet:
            self._status(f"Compile: {len(parser.commands)} commands, no errors")
        self.errors_dock.setWindowTitle(f"Compile errors ({len(errors)})" if errors else "Compile errors")
        return errors

    def _jump_to_item(self, item: QListWidgetItem) -> None:
        line = item.data(Qt.ItemDataRole.UserRole)
        if line:
            self.editor.go_to_line(int(line))

    # ------------------------------------------------------------------ run
    def target(self) -> str:
        return self.target_combo.currentData()

    def set_target(self, target: str, interface: str | None = None, channel: str | None = None,
                   bitrate: int | None = None) -> None:
        self.target_combo.setCurrentIndex(self.target_combo.findData(target))
        if interface:
            self.interface_combo.setCurrentText(interface)
        if channel is not None:
            self.channel_edit.setText(channel)
        if bitrate:
            self.bitrate_combo.setCurrentIndex(self.bitrate_combo.findData(bitrate))

    def is_running(self) -> bool:
        return self.runner.is_running()

    def connection_dialog(self) -> bool:
        """The connection dialog (interface, channel, bit rate, Test); OK runs on that bus."""
        from PySide6.QtWidgets import QDialog

        from .connection import ConnectionDialog

        dlg = ConnectionDialog(self.settings, self, interface=self.interface_combo.currentText(),
                               channel=self.channel_edit.text(), bitrate=self.bitrate_combo.currentData())
        if dlg.exec() != QDialog.DialogCode.Accepted:
            return False
        interface, channel, bitrate = dlg.values()
        self.set_target(TARGET_BUS, interface, channel or "", bitrate)
        return True

    def _server(self):
        if self.server is None:
            from canopen import CanOpenServer

            self.server = CanOpenServer()
            self.monitor.attach(self.server)
        return self.server

    def sim_nodes(self) -> tuple[int, ...]:
        nodes = tuple(d.node for d in self.engine.robot.drives)
        return nodes if nodes else (1, 2, 3)

    def _ensure_simulated_robot(self) -> str:
        nodes = self.sim_nodes()
        if self.simulated_robot is not None and self._sim_nodes != nodes:
            self._stop_simulated_robot()
        if self.simulated_robot is None:
            from canopen.devices import SimulatedRobot

            self._sim_channel = f"command-editor-{os.getpid()}-{next(_channels)}"
            self.simulated_robot = SimulatedRobot(nodes, interface="virtual", channel=self._sim_channel).start()
            self._sim_nodes = nodes
        return self._sim_channel

    def _stop_simulated_robot(self) -> None:
        if self.simulated_robot is not None:
            self.simulated_robot.stop()
            self.simulated_robot = None

    def _parser(self, target: str) -> CommandParser | None:
        server = self._server()
        stop = self.act_stop_drives.isChecked()
        if target == TARGET_SIMULATED:
            channel = self._ensure_simulated_robot()
            return CommandParser(server, redirect_open=("virtual", channel), stop_drives=stop)
        self._stop_simulated_robot()
        if target == TARGET_BUS:
            iface, channel = self.interface_combo.currentText(), self.channel_edit.text().strip() or None
            return CommandParser(server, redirect_open=(iface, channel), bitrate=self.bitrate_combo.currentData(),
                                 stop_drives=stop)
        return CommandParser(server, stop_drives=stop)

    def _describe_target(self, target: str) -> str:
        if target == TARGET_SIMULATED:
            return f"simulated robot (drives {', '.join(map(str, self.sim_nodes()))} on a virtual bus)"
        if target == TARGET_BUS:
            return (f"{self.interface_combo.currentText()}:{self.channel_edit.text().strip()} at "
                    f"{self.bitrate_combo.currentText()}")
        return "the bus the script's Open names"

    def run(self, target: str | None = None) -> bool:
        """Compile and start the script in a worker thread; False if it did not start."""
        if self.is_running():
            return False
        if target is not None:
            self.set_target(target)
        errors = self.compile(quiet=True)
        if errors:
            self._log(f"not run: {len(errors)} compile error{'s' if len(errors) != 1 else ''}")
            return False
        target = self.target()
        try:
            parser = self._parser(target)
        except Exception as e:
            return self._fail(f"Cannot start: {e}")
        parser.set_compiled(*self._compiled)
        if not parser.commands:
            self._status("Nothing to run: the script has no commands")
            return False
        self._cancel_recompile()
        self.editor.setReadOnly(True)
        self.odometry = None
        self.log_dock.show()
        self.log_dock.raise_()
        self._log(f"— run on {self._describe_target(target)}, {_dt.datetime.now():%H:%M:%S}, "
                  f"{len(parser.commands)} commands")
        self._start_live_pose(target, parser.commands)
        self.runner.start(parser)
        self._update_actions()
        self._status("Running…")
        return True

    # -- the robot's pose from the drives' positions, live (simulated robot or a bus)
    def _drive_nodes_simulated(self) -> list[int] | None:
        nodes = [d.node for d in self.engine.robot.drives]
        if not nodes or self.simulated_robot is None or not set(nodes) <= set(self._sim_nodes):
            return None
        return nodes

    def _start_live_pose(self, target: str, commands) -> None:
        """Sample the drives' positions during a run that moves them (a compiled command that
        sets a drive moving, ``Command.moves_axis``): the simulated robot's drives directly, on a
        bus their TPDOs (core.drive.live_pose.BusPositions sets them up once the script has opened the
        bus)."""
        self._pose_timer.stop()
        self._stop_sampler()
        self.live_track = []
        self._live_counts = None
        nodes = [d.node for d in self.engine.robot.drives]
        if not nodes or not any(c.moves_axis for c in commands):
            return
        from core.drive.live_pose import BusPositions, PositionSampler

        if target == TARGET_SIMULATED:
            if not self._drive_nodes_simulated():
                return
            robot = self.simulated_robot
            self._sampler = PositionSampler(lambda: robot.positions(nodes), LIVE_POSE_MS)
        else:
            feed = BusPositions(self._server(), nodes, period_ms=LIVE_POSE_MS)
            self._sampler = PositionSampler(feed.latest, LIVE_POSE_MS, source=feed)
        self._live_nodes = nodes
        self.telemetry_plot.start(nodes, self.simulated_robot if target == TARGET_SIMULATED else None,
                                  LIVE_POSE_MS / 1000.0)
        self.live_deviation_max = 0.0
        self.liveStarted.emit()
        self._sampler.start()
        self._pose_timer.start()
        self._sample_pose()

    def _stop_sampler(self) -> None:
        if self._sampler is not None:
            self._sampler.stop()
        self.telemetry_plot.stop()

    def _live_start_pose(self):
        path = self.engine.path
        return path.configurations[0] if path is not None and path.configurations else self.engine.robot.start

    def _sample_pose(self) -> None:
        """GUI timer: every sample the sampler took since the last call."""
        if self._sampler is None:
            return
        for counts in self._sampler.take():
            self._take_counts(counts)
            self.telemetry_plot.add_counts(counts)
        self.telemetry_plot.refresh()

    def _take_counts(self, counts: list[int]) -> None:
        from core.drive.drives import pose_from_counts

        robot = self.engine.robot
        if all(c == 0 for c in counts):          # every drive homed at the start pose
            self.live_track = [self._live_start_pose()]
            self._live_counts = counts
        elif self._live_counts is not None and counts != self._live_counts:
            self.live_track.append(pose_from_counts(robot, self.live_track[-1], self._live_counts, counts))
            self._live_counts = counts
        if self.live_track:
            p = self.live_track[-1]
            from core.drive.playback import distance_to_path

            dev = distance_to_path(self.engine.path, p.x, p.y)
            if dev == dev:  # not NaN: there is a planned path
                self.live_deviation_max = max(self.live_deviation_max, dev)
            self.live_deviation = dev
            self.pose_label.setText(f"robot x={p.x:.3f} y={p.y:.3f} θ={math.degrees(p.theta):.1f}°"
                                    + (f"  off the plan {dev * 100:.1f} cm" if dev == dev else ""))
            self.livePose.emit(p, dev)

    def do_command(self, text: str | None = None) -> bool:
        """The thesis's DoCommand: run one command at once (from the command line below the editor)."""
        text = (self.command_line.text() if text is None else text).strip()
        if not text or self.is_running():
            return False
        try:
            command = compile_line(text, 1)
            if command is None:
                raise ScriptError(1, "no command given")
        except ScriptError as e:
            self._log(f"> {text}  ✗ {e.message}")
            self._status(e.message, error=True)
            return False
        target = self.target()
        parser = self._parser(target)
        prelude = []
        if target == TARGET_SIMULATED and not self._on_simulated_bus():
            # the simulated robot is there to be talked to: open its bus, as a script's Open would
            prelude = ["Open virtual:robot"]
            self._log(f"> Open virtual:robot  (the simulated robot's bus, opened for {command.name})")
        self._log(f"> {text}")
        self.runner.start(parser, single_command=command, prelude=prelude)
        self._update_actions()
        return True

    def _on_simulated_bus(self) -> bool:
        """Is the server open on the simulated robot's virtual bus?"""
        server = self.server
        if server is None or not server.is_open or self._sim_channel is None:
            return False
        return server.interface == "virtual" and self._sim_channel in str(server.channel)

    def stop(self) -> None:
        if self.is_running():
            self.runner.stop()
            self._status("Stopping…")

    def _on_step(self, ev) -> None:
        if ev.kind == "start":
            self.editor.set_running_line(ev.line)
            self.status_label.setText(f"line {ev.line} ({ev.index + 1}/{ev.count})")
        elif ev.kind == "ok":
            self._log(f"line {ev.line:>4}  {ev.text}  ✓ {ev.message}")
        elif ev.kind == "error":
            self._log(f"line {ev.line:>4}  {ev.text}  ✗ {ev.message}")
        elif ev.kind == "quick-stop":
            self._log(f"— {ev.message}")

    def _on_finished(self, outcome: RunOutcome) -> None:
        self.last_outcome = outcome
        if self._pose_timer.isActive():
            self._stop_sampler()
            self._sample_pose()
            self._pose_timer.stop()
        self.editor.set_running_line(None)
        self.status_label.setText(f"last run: {outcome.status}")
        self.editor.setReadOnly(False)
        if outcome.single:
            if outcome.status == "failed":
                self._log(f"  ✗ {outcome.message}")
                self._status(outcome.message, error=True)
            else:
                self._log(f"  ✓ {outcome.message}")
        elif outcome.status == "completed":
            n = len(outcome.run.results)
            self._log(f"— finished: {n} steps in {outcome.run.elapsed:.2f} s")
            self._status(f"Finished: {n} steps ok")
            self._report_odometry(outcome)
        elif outcome.status == "cancelled":
            where = f" at line {outcome.line}" if outcome.line else ""
            self._log(f"— stopped by the user after {len(outcome.results or [])} steps{where}")
            self._status("Stopped")
        else:
            self.failed_line = outcome.line
            if outcome.line:
                self.editor.set_errors({outcome.line: outcome.message})
                item = QListWidgetItem(f"line {outcome.line}: {outcome.message}")
                item.setData(Qt.ItemDataRole.UserRole, outcome.line)
                item.setForeground(Qt.GlobalColor.darkRed)
                self.errors_list.clear()
                self.errors_list.addItem(item)
                self.editor.go_to_line(outcome.line, focus=False)
            self._log(f"— failed at line {outcome.line}: {outcome.message}")
            self._status(f"Failed at line {outcome.line}: {outcome.message}", error=True)
        self._update_actions()
        self.monitor.drain()
        self.runFinished.emit(outcome)

    def _report_odometry(self, outcome: RunOutcome) -> None:
        """After a generated script: the robot's pose from the drives' actual positions."""
        robot = self.engine.robot
        nodes = [d.node for d in robot.drives]
        if not nodes:
            return
        try:
            from core.drive.drives import odometry, positions_from_run

            samples = positions_from_run(outcome.run, nodes)
            if len(samples) < 2:
                return
            start = self.engine.path.configurations[0] if self.engine.path else robot.start
            poses = odometry(robot, start, samples)
        except Exception:
            return
        self.odometry = poses
        from core.drive.drives import odometry_path

        self.odometryReady.emit(odometry_path(robot, start, samples))
        p = poses[-1]
        g = self.engine.path.configurations[-1] if self.engine.path else robot.goal  # where it should end
        self.final_error = math.hypot(p.x - g.x, p.y - g.y)
        self._log(f"— pose from the drives: x={p.x:.3f} y={p.y:.3f} θ={math.degrees(p.theta):.1f}° "
                  f"(planned end x={g.x:g} y={g.y:g} θ={math.degrees(g.theta):g}°, "
                  f"off by {self.final_error * 100:.1f} cm)")
        if self.live_track:
            self._log(f"— live: {len(self.live_track)} poses during the run, at most "
                      f"{self.live_deviation_max * 100:.1f} cm off the planned path")

    def _update_actions(self, *_) -> None:
        running = self.is_running()
        self.act_run.setEnabled(not running)
        self.act_compile.setEnabled(not running)
        self.act_stop.setEnabled(running)
        self.act_generate.setEnabled(not running)
        self.command_line.setEnabled(not running)
        bus = self.target_combo.currentData() == TARGET_BUS
        for w in (self.interface_combo, self.channel_edit, self.bitrate_combo):
            w.setEnabled(bus and not running)
        self.target_combo.setEnabled(not running)
        self.act_connection.setEnabled(not running)

    # ------------------------------------------------------------------ generate
    def generate_from_path(self, *, time_scale: float = 1.0, **options) -> bool:
        """Turn the engine's planned path into a script and open it in the editor
        (``options`` go to ``core.drive.drives.export_script``, e.g. ``margin_ms``, ``verify``)."""
        from core.drive.drives import DriveError, export_script

        path = self.engine.path
        if path is None or len(path.configurations) < 2:
            return self._fail("There is no planned path: plan one in Build RRT first")
        if not self._confirm_discard():
            return False
        bus = "virtual:robot"
        bitrate = "500k"
        if self.target() == TARGET_BUS:
            bus = f"{self.interface_combo.currentText()}:{self.channel_edit.text().strip() or 'can0'}"
            bitrate = self.bitrate_combo.currentText()
        try:
            text = export_script(self.engine.project, path, bus=bus, bitrate=bitrate, time_scale=time_scale,
                                 **options)
        except DriveError as e:
            return self._fail(f"Cannot generate a script: {e}")
        self.file_path, self.project_href = None, "scripts/path.cos"
        self.set_text(text, modified=True)
        self._update_title()
        n = text.count("\n# motion ")
        self._status(f"Generated {n} motions from the path ({len(path.configurations)} configurations)")
        return True

    # ------------------------------------------------------------------ messages
    def _log(self, line: str) -> None:
        self.log_lines.append(line)
        self.log_view.appendPlainText(line)

    def _status(self, text: str, error: bool = False) -> None:
        self.statusBar().showMessage(text, 0 if error else 8000)
        self.statusBar().setStyleSheet("color: #b00020;" if error else "")

    def _fail(self, message: str) -> bool:
        self._status(message, error=True)
        self._log(message)
        return False

    def _on_engine_event(self, event: str) -> None:
        if event != "project" or self.is_running():
            return
        if not self.editor.document().isModified() and self.file_path is None:
            # an untouched project script or the template: show the new project's script
            self.project_href = None
            self.set_text(NEW_SCRIPT)
            self._open_first_project_script()
        elif self.project_href and self.project_href not in self.engine.project.files:
            self.project_href = None
        self._update_title()

    def showEvent(self, event) -> None:  # noqa: N802
        super().showEvent(event)
        if not getattr(self, "_sized", False):
            self._sized = True
            if self._restored:
                return  # the docks as the user left them
            self.resizeDocks([self.errors_dock], [150], Qt.Orientation.Vertical)
            self.resizeDocks([self.monitor_dock], [560], Qt.Orientation.Horizontal)

    # ------------------------------------------------------------------ closing
    def shutdown(self) -> None:
        """Stop the run, the simulated robot, the recording and the bus."""
        self._stop_sampler()
        if self.is_running():
            self.runner.stop()
            self.runner.wait(5.0)
        self.monitor.stop_recording()
        if self.server is not None:
            self.monitor.detach()
            self.server.close()
        self._stop_simulated_robot()

    def closeEvent(self, event) -> None:  # noqa: N802
        if not self._confirm_discard():
            event.ignore()
            return
        self.shutdown()
        save_state(self, "command_editor", self.settings)
        super().closeEvent(event)


__all__ = ["CommandEditor", "TARGET_SIMULATED", "TARGET_BUS", "TARGET_SCRIPT"]
