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
import math
import os

from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (QLabel, QLineEdit, QListWidget, QListWidgetItem, QMainWindow, QMessageBox,
                               QPlainTextEdit, QVBoxLayout, QWidget)

from canopen.script import CommandParser, ScriptError, compile_line
from core.session.engine import MobileRobotEngine

from .. import messages
from ..bridge import bridge_for
from ..window_state import fit_to_screen, restore_state, save_state, settings_for
from .code_editor import CodeEditor
from .drives_panel import DrivesPanel
from .find_replace import FindReplaceBar
from .monitor import BusMonitor
from . import actions, files
from .actions import TARGET_BUS, TARGET_SCRIPT, TARGET_SIMULATED
from .files import NEW_SCRIPT
from .runner import PUMP_MS, RunOutcome, ScriptRunner
from ..telemetry_plot import TelemetryPlot

LIVE_POSE_MS = 25   # the live pose is sampled 40 times a second (the issue asks for at least 20)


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

    def __init__(self, engine: MobileRobotEngine | None = None, parent: QWidget | None = None, *,
                 run_mode: str | None = None):
        """``run_mode``: where the runs go (``app.command_editor.runner.MODES``): ``worker``
        (the default: the whole run in a worker process), ``thread`` (in this process)."""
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
        #: the run and what it needs (server, simulated robot, live pose, odometry): core.session.script_session
        self.runner = ScriptRunner(self, mode=run_mode)
        self.runner.steps.connect(self._on_steps)
        self.runner.telemetry.connect(self._on_telemetry)
        self._telemetry_streamed = False    # the worker samples the simulated drives' telemetry
        self.runner.finished.connect(self._on_finished)
        self.runner.liveStarted.connect(self.liveStarted)
        self.runner.livePose.connect(self._on_live_pose)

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
        self.errors_dock = actions.dock(self, "Compile errors", "ErrorsDock", self.errors_list,
                                      Qt.DockWidgetArea.BottomDockWidgetArea)
        self.log_view = QPlainTextEdit()
        self.log_view.setReadOnly(True)
        self.log_view.setMaximumBlockCount(20000)
        self.log_view.setFont(self.editor.font())
        self.log_dock = actions.dock(self, "Log", "LogDock", self.log_view, Qt.DockWidgetArea.BottomDockWidgetArea)
        self.monitor = BusMonitor()
        self.monitor_dock = actions.dock(self, "Bus monitor", "BusMonitorDock", self.monitor,
                                       Qt.DockWidgetArea.RightDockWidgetArea)
        self.drives_panel = DrivesPanel(lambda: self.simulated_robot)
        self.drives_dock = actions.dock(self, "Simulated drives", "DrivesDock", self.drives_panel,
                                      Qt.DockWidgetArea.BottomDockWidgetArea)
        self.tabifyDockWidget(self.errors_dock, self.log_dock)
        self.tabifyDockWidget(self.log_dock, self.drives_dock)
        self.telemetry_plot = TelemetryPlot()       # per drive: demanded/actual position, velocity, following error
        self.telemetry_plot.trace_source = lambda: self.monitor.last_trace
        self.telemetry_dock = actions.dock(self, "Telemetry", "TelemetryDock", self.telemetry_plot,
                                           Qt.DockWidgetArea.BottomDockWidgetArea)
        self.tabifyDockWidget(self.drives_dock, self.telemetry_dock)
        self.errors_dock.raise_()

        actions.make_actions(self)
        actions.make_toolbars(self)
        actions.make_menus(self)
        self.status_label = messages.plain_label()  # script errors quote the script
        self.pose_label = QLabel()
        self.pose_label.setToolTip("The robot's pose from the drives' positions (forward kinematics), live during a run")
        self.statusBar().addPermanentWidget(self.pose_label)
        self.statusBar().addPermanentWidget(self.status_label)
        self.final_error: float | None = None  # the drives' pose at the end vs the goal [m]
        self._pose_timer = QTimer(self)
        self._pose_timer.setInterval(LIVE_POSE_MS)
        self._pose_timer.timeout.connect(self._poll_live)
        self.update_actions()
        self._bridge = bridge_for(self.engine)
        self._bridge.changed.connect(self._on_engine_event)
        self.set_text(NEW_SCRIPT)
        self._open_first_project_script()
        self.update_title()
        self._restored = restore_state(self, "command_editor", self.settings)

    def _open_first_project_script(self) -> None:
        scripts = [h for h in self.engine.project.scripts if h in self.engine.project.files]
        if scripts:
            self.open_project_script(scripts[0])

    # ------------------------------------------------------------------ construction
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

    def recompile_pending(self) -> bool:
        """Is a re-compile of the edited text waiting (the old marks may no longer fit)?"""
        return hasattr(self, "_recompile_timer") and self._recompile_timer.isActive()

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

    def update_title(self) -> None:
        if self.file_path:
            name = os.path.basename(self.file_path)
        elif self.project_href:
            name = f"{self.project_href} (project)"
        else:
            name = "untitled.cos"
        self.setWindowTitle(f"Command editor — {name}[*]")

    def confirm_discard(self) -> bool:
        """True if the current text may be replaced (not modified, or the user agrees)."""
        if not self.editor.document().isModified():
            return True
        answer = messages.question(self, "Command editor", "The script has unsaved changes. Discard them?",
                                   QMessageBox.StandardButton.Discard | QMessageBox.StandardButton.Cancel,
                                   QMessageBox.StandardButton.Cancel)
        return answer == QMessageBox.StandardButton.Discard

    def new_script(self) -> None:
        return files.new_script(self)
    def open_dialog(self) -> None:
        return files.open_dialog(self)
    def open_file(self, path: str) -> bool:
        return files.open_file(self, path)
    def save(self) -> bool:
        return files.save(self)
    def save_as_dialog(self) -> bool:
        return files.save_as_dialog(self)
    def save_file(self, path: str) -> bool:
        return files.save_file(self, path)
    def project_scripts(self) -> list[str]:
        return files.project_scripts(self)
    def open_project_script(self, href: str) -> bool:
        return files.open_project_script(self, href)
    def save_to_project_dialog(self) -> bool:
        return files.save_to_project_dialog(self)
    def save_to_project(self, href: str) -> bool:
        """Store the script as ``href`` (e.g. ``scripts/path.cos``) in the engine's project; the
        project becomes unsaved (File > Save in the studio writes it)."""
        return files.save_to_project(self, href)
    def go_to_line_dialog(self) -> None:
        return files.go_to_line_dialog(self)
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
            self.show_status(f"Compile: {len(errors)} error{'s' if len(errors) != 1 else ''}", error=True)
        elif not quiet:
            self.show_status(f"Compile: {len(parser.commands)} commands, no errors")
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

    def is_running(self) -> bool:
        return self.runner.is_running()

    @property
    def session(self):
        """The runs' session: a core.session.script_worker.ScriptWorker (the run in a worker
        process) or, with ``run_mode="thread"``, a core.session.script_session.ScriptSession."""
        return self.runner.session

    def set_run_mode(self, mode: str) -> None:
        """Where the next runs go (``worker``, ``thread``, ``child``: see app.command_editor.runner)."""
        if self.is_running():
            raise RuntimeError("a script is running")
        if self.session.server is not None:
            self.monitor.detach()
        self.runner.set_mode(mode)

    # the session's parts, for the studio and the tests
    @property
    def server(self):
        """The canopen.CanOpenServer of the runs (None before the first)."""
        return self.session.server

    @property
    def simulated_robot(self):
        """The canopen.devices.SimulatedRobot (a core.session.drives_process.DrivesProcess with
        ``session.drives_in_child``) while "simulated robot" is used, else None."""
        return self.session.simulated_robot

    @property
    def live_track(self) -> list:
        """The poses from the drives while a generated script runs."""
        return self.session.live_track

    @property
    def live_counts(self) -> list | None:
        """The drives' positions [counts] of the last live pose."""
        return self.session.live_counts

    @property
    def live_deviation(self) -> float:
        """The last live pose's distance from the planned path [m] (NaN: none)."""
        return self.session.live_deviation

    @property
    def live_deviation_max(self) -> float:
        return self.session.live_deviation_max

    def open_server(self):
        """The runs' server (created and shown in the bus monitor on the first call)."""
        server = self.session.open_server()
        self.monitor.attach(server)         # (once: attach ignores the same server again)
        return server

    def sim_nodes(self) -> tuple[int, ...]:
        nodes = tuple(d.node for d in self.engine.robot.drives)
        return nodes if nodes else (1, 2, 3)

    def _parser(self, target: str):
        self.open_server()
        stop = self.act_stop_drives.isChecked()
        if target == TARGET_SIMULATED:
            return self.session.parser(simulated_nodes=self.sim_nodes(), stop_drives=stop)
        if target == TARGET_BUS:
            iface, channel = self.interface_combo.currentText(), self.channel_edit.text().strip() or None
            return self.session.parser(redirect_open=(iface, channel), bitrate=self.bitrate_combo.currentData(),
                                       stop_drives=stop)
        return self.session.parser(stop_drives=stop)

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
            return self.fail(f"Cannot start: {e}")
        parser.set_compiled(*self._compiled)
        if not parser.commands:
            self.show_status("Nothing to run: the script has no commands")
            return False
        self._cancel_recompile()
        self.editor.setReadOnly(True)
        self.odometry = None
        self.log_dock.show()
        self.log_dock.raise_()
        self._log(f"— run on {self._describe_target(target)}, {_dt.datetime.now():%H:%M:%S}, "
                  f"{len(parser.commands)} commands")
        self.final_error = None
        self.session.robot, self.session.path = self.engine.robot, self.engine.path
        self.runner.start(parser)
        if self.session.live_active():
            # in the worker the simulated drives' demand and actual are sampled there and streamed
            self._telemetry_streamed = self.runner.in_worker and target == TARGET_SIMULATED
            robot = self.simulated_robot if target == TARGET_SIMULATED and not self.runner.in_worker else None
            self.telemetry_plot.start(self.session.live_nodes, robot)
            # in the worker the poses are computed there: the GUI reads them as its stream comes
            self._pose_timer.setInterval(PUMP_MS if self.runner.in_worker else LIVE_POSE_MS)
            self._pose_timer.start()
            self._poll_live()
        self.update_actions()
        self.show_status("Running…")
        return True

    # -- the robot's pose from the drives' positions, live (ScriptSession samples them)
    def _poll_live(self) -> None:
        if not self.runner.in_worker:       # (the worker's poses come with its stream: runner's timer)
            self.session.poll_live()
        if self.session.live_counts is not None and not self._telemetry_streamed:  # a bus: the live feed's actual positions
            self.telemetry_plot.add_counts(self.session.live_counts)
        self.telemetry_plot.refresh()

    def _on_live_pose(self, p, dev: float) -> None:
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
            self.show_status(e.message, error=True)
            return False
        target = self.target()
        parser = self._parser(target)
        prelude = []
        if target == TARGET_SIMULATED and not self.session.on_simulated_bus():
            # the simulated robot is there to be talked to: open its bus, as a script's Open would
            prelude = ["Open virtual:robot"]
            self._log(f"> Open virtual:robot  (the simulated robot's bus, opened for {command.name})")
        self._log(f"> {text}")
        self.runner.start(parser, single_command=command, prelude=prelude)
        self.update_actions()
        return True

    def stop(self) -> None:
        if self.is_running():
            self.runner.stop()
            self.show_status("Stopping…")

    def _on_steps(self, events) -> None:
        """Step events, in order (a batch from the worker's stream): one log update and one
        running-line move per batch, not per step."""
        lines, start = [], None
        for ev in events:
            if ev.kind == "start":
                start = ev
            elif ev.kind == "ok":
                lines.append(f"line {ev.line:>4}  {ev.text}  ✓ {ev.message}")
            elif ev.kind == "error":
                lines.append(f"line {ev.line:>4}  {ev.text}  ✗ {ev.message}")
            elif ev.kind == "quick-stop":
                lines.append(f"— {ev.message}")
        if start is not None:
            self.editor.set_running_line(start.line)
            self.status_label.setText(f"line {start.line} ({start.index + 1}/{start.count})")
        if lines:
            self._log("\n".join(lines), lines)

    def _on_telemetry(self, samples) -> None:
        """The simulated drives' demand and actual, sampled in the worker."""
        if not self._telemetry_streamed:
            return
        add = self.telemetry_plot.telemetry.add
        for t, n, dp, ap, dv, av in samples:
            add(t, n, demand_position=dp, actual_position=ap, demand_velocity=dv, actual_velocity=av)

    def _on_finished(self, outcome: RunOutcome) -> None:
        self.last_outcome = outcome
        if self._pose_timer.isActive():
            self._pose_timer.stop()
        self.session.end_live()
        self._telemetry_streamed = False
        self.telemetry_plot.stop()
        self.telemetry_plot.refresh()
        self.editor.set_running_line(None)
        self.status_label.setText(f"last run: {outcome.status}")
        self.editor.setReadOnly(False)
        if outcome.single:
            if outcome.status == "failed":
                self._log(f"  ✗ {outcome.message}")
                self.show_status(outcome.message, error=True)
            else:
                self._log(f"  ✓ {outcome.message}")
        elif outcome.status == "completed":
            n = len(outcome.run.results)
            self._log(f"— finished: {n} steps in {outcome.run.elapsed:.2f} s")
            self.show_status(f"Finished: {n} steps ok")
            self._report_odometry(outcome)
        elif outcome.status == "cancelled":
            where = f" at line {outcome.line}" if outcome.line else ""
            self._log(f"— stopped by the user after {len(outcome.results or [])} steps{where}")
            self.show_status("Stopped")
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
            where = f" at line {outcome.line}" if outcome.line else ""      # (None: the worker died)
            self._log(f"— failed{where}: {outcome.message}")
            self.show_status(f"Failed{where}: {outcome.message}", error=True)
        self.update_actions()
        self.monitor.drain()
        self.runFinished.emit(outcome)

    def _report_odometry(self, outcome: RunOutcome) -> None:
        """After a generated script: the robot's pose from the drives' actual positions
        (computed by the session; an error computing it is shown, not hidden)."""
        if outcome.odometry_error:
            self.fail(f"— {outcome.odometry_error}")
            return
        if not outcome.odometry:
            return
        self.odometry = outcome.odometry
        self.odometryReady.emit(outcome.odometry_path)
        p, g = outcome.odometry[-1], outcome.goal
        self.final_error = outcome.final_error
        self._log(f"— pose from the drives: x={p.x:.3f} y={p.y:.3f} θ={math.degrees(p.theta):.1f}° "
                  f"(planned end x={g.x:g} y={g.y:g} θ={math.degrees(g.theta):g}°, "
                  f"off by {self.final_error * 100:.1f} cm)")
        if self.live_track:
            self._log(f"— live: {len(self.live_track)} poses during the run, at most "
                      f"{self.live_deviation_max * 100:.1f} cm off the planned path")

    def update_actions(self, *_) -> None:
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
            return self.fail("There is no planned path: plan one in Build RRT first")
        if not self.confirm_discard():
            return False
        bus = "virtual:robot"
        bitrate = "500k"
        if self.target() == TARGET_BUS:
            bus = f"{self.interface_combo.currentText()}:{self.channel_edit.text().strip() or 'can0'}"
            bitrate = self.bitrate_combo.currentText()
        options.setdefault("margin_ms", 100)    # a rest at each motion's end: the live pose sees it
        try:
            text = export_script(self.engine.project, path, bus=bus, bitrate=bitrate, time_scale=time_scale,
                                 **options)
        except DriveError as e:
            return self.fail(f"Cannot generate a script: {e}")
        self.file_path, self.project_href = None, "scripts/path.cos"
        self.set_text(text, modified=True)
        self.update_title()
        n = text.count("\n# motion ")
        self.show_status(f"Generated {n} motions from the path ({len(path.configurations)} configurations)")
        return True

    # ------------------------------------------------------------------ messages
    def _log(self, line: str, lines: list[str] | None = None) -> None:
        """Append ``line`` to the log (``lines``: the lines it joins, for ``log_lines``)."""
        self.log_lines.extend(lines if lines is not None else [line])
        self.log_view.appendPlainText(line)

    def show_status(self, text: str, error: bool = False) -> None:
        self.statusBar().showMessage(text, 0 if error else 8000)
        self.statusBar().setStyleSheet("color: #b00020;" if error else "")

    def fail(self, message: str) -> bool:
        self.show_status(message, error=True)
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
        self.update_title()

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
        self._pose_timer.stop()
        self.telemetry_plot.stop()
        self.session.stop_live()
        if self.is_running():
            self.runner.stop()
            self.runner.wait(5.0)
        self.monitor.stop_recording()
        if self.server is not None:
            self.monitor.detach()
        self.runner.close()

    def closeEvent(self, event) -> None:  # noqa: N802
        if not self.confirm_discard():
            event.ignore()
            return
        self.shutdown()
        save_state(self, "command_editor", self.settings)
        super().closeEvent(event)


__all__ = ["CommandEditor", "TARGET_SIMULATED", "TARGET_BUS", "TARGET_SCRIPT"]
