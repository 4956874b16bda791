"""The *Build RRT* window (thesis chapter 4.4.4, figure 26): plan, optimise, inspect, save.

Left: the start and goal configurations (validated against the world at once), the planner's
parameters and the buttons *Generate*, *Abort*, *Optimise*, *Save path*, *Export path.xml*,
*Simulate*.  Middle: two pictures side by side, the growing RRT tree with the found (raw) path,
and the optimised path over the raw one, with configuration counts and the RRPC reduction
(thesis figures 27 and 28).  Right: the numeric table of the path; selecting a row shows the
robot's footprint at that configuration.  Bottom: the SimulationControl.

The window is a view: what runs, on which backend, and what the status line says is decided
by a Qt-free :class:`core.session.plan_control.PlanController` (jobs in :mod:`core.session.plan_jobs`).  The
planner's progress callback only stores new edges in a locked buffer; a GUI ``QTimer`` (40 Hz)
drains it into one pyqtgraph item per tree and polls the controller for the end of the job.
"""
from __future__ import annotations

import copy
import math
import os
import time

from PySide6.QtCore import QItemSelectionModel, Qt, QTimer, Signal
from PySide6.QtGui import QCloseEvent
from PySide6.QtWidgets import QFileDialog, QLabel, QMainWindow, QTableWidgetItem, QWidget

from core.motion.collision import ConfigurationChecker
from core.session.engine import MobileRobotEngine
from core.world.model import Path, Pose
from core.session.plan_control import CLOSE_JOIN_TIMEOUT, PLAN, PlanController, reduction_percent
from core.planning import PLANNERS, PlanningProblem, PlanResult
from core.world.project import atomic_write, path_to_xml
from core.world.text import clean
from core.drive.sensing import SegmentWorld

from . import build_rrt_ui, messages
from .pose_editor import INVALID_STYLE, PoseEditor  # noqa: F401 (PoseEditor: part of this module's face)
from .bridge import bridge_for
from .simulation_control import SimulationControl
from .window_state import fit_to_screen, restore_state, save_state, settings_for

REFRESH_HZ = 40  # GUI refreshes of the growing tree per second (at most)


class BuildRRTWindow(QMainWindow):
    """Plan a path for the engine's robot in the engine's world, optimise it and save it.

    The jobs are run by ``self.controller`` (:class:`core.session.plan_control.PlanController`).
    ``backend``: ``"process"`` (default) runs ``core.planning`` in one long-lived child process
    so that the planner never competes with the GUI for the GIL; ``"thread"`` runs
    ``plan_fn`` / ``rrpc_fn`` in a thread of this process (used when they are replaced, e.g. in
    tests, and as the fall-back when no process can be started).
    """

    #: the backend a new window starts with (``controller.backend`` is the one in use)
    backend = "process"

    #: emitted on the GUI thread when a plan ends (the PlanResult, or None on an error)
    planFinished = Signal(object)
    #: emitted on the GUI thread when RRPC ends (the RrpcResult, or None on an error)
    optimiseFinished = Signal(object)
    #: a status text (also shown in the status bar)
    message = Signal(str)
    #: the plan the window draws changed: its tree's edges (an (n, 2, 2) array, or None) and
    #: its raw path (or None) -- cleared when a Generate starts, the final tree when it ends
    #: (found, no path, or failed); the studio's 3D layers show the same
    planShown = Signal(object, object)

    def __init__(self, engine: MobileRobotEngine, sim_control=None, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("Build RRT")
        self.setObjectName("BuildRRT")
        self.settings = settings_for(parent)
        fit_to_screen(self, 1360, 740)
        self.engine = engine
        self.planners = PLANNERS
        self.controller = PlanController(self.backend)
        self.controller.status_listeners.append(self._show_status)

        self._sim = None
        self._title_at = 0.0
        self._scan_world: SegmentWorld | None = None   # the world as segments for the scan (made on use)

        self._build_ui()
        self._own_sim_control = sim_control is None
        self.sim_control = SimulationControl(self) if sim_control is None else sim_control
        self.sim_control.frameChanged.connect(self._on_frame)
        self.sim_control.poseChanged.connect(self._on_pose)
        if self._own_sim_control:
            self.sim_box.layout().addWidget(self.sim_control)
        else:
            note = QLabel("Simulate plays on the main window's simulation control (3D view and here).")
            note.setStyleSheet("color: #555;")
            self.sim_box.layout().addWidget(note)

        self._timer = QTimer(self)
        self._timer.setInterval(int(1000 / REFRESH_HZ))
        self._timer.timeout.connect(self.tick)

        self._bridge = bridge_for(engine)
        self._bridge.changed.connect(self._on_engine_event)
        self._load_from_engine()
        restore_state(self, "build_rrt", self.settings)
        self.controller.ensure_process()  # start it now: its imports are done before the first click

    # the controller's state, as the window's (tests and benchmarks read these)
    plan_fn = property(lambda self: self.controller.plan_fn,
                       lambda self, fn: setattr(self.controller, "plan_fn", fn))
    rrpc_fn = property(lambda self: self.controller.rrpc_fn,
                       lambda self, fn: setattr(self.controller, "rrpc_fn", fn))
    plan_result = property(lambda self: self.controller.plan_result)
    rrpc_result = property(lambda self: self.controller.rrpc_result)
    last_abort_latency = property(lambda self: self.controller.last_abort_latency,
                                  doc="seconds from the Abort click to the end of the job")
    owns_sim_control = property(lambda self: self._own_sim_control,
                                doc="False when it plays on the main window's simulation control")
    simulation = property(lambda self: self._sim, doc="the Simulation that Simulate made (None: none)")

    # ================================================================== UI
    def _build_ui(self) -> None:
        build_rrt_ui.build_ui(self)

    # ================================================================== model
    def _load_from_engine(self) -> None:
        """(Re)load the world, robot, start and goal from the engine; drop old results."""
        self._timer.stop()
        self.controller.discard()  # its result must not land in the new project (says so)
        self.controller.forget_results()
        self.path_choice.setCurrentIndex(0)
        robot = self.engine.robot
        self.start_editor.set_pose(robot.start)
        self.clearance_spin.setValue(getattr(robot, "clearance", 0.0))
        self.goal_editor.set_pose(robot.goal)
        self._show_world()
        self._set_plan_result(None)
        self._set_rrpc_result(None)
        if self.engine.path is not None and self.engine.path.configurations:
            # the project's stored path: show it as the raw path
            self._stored_path = self.engine.path
            for p in self.plots:
                p.set_raw_path(self._stored_path)
            self._fill_table()
        self.validate_endpoints()

    _stored_path: Path | None = None

    def _show_world(self) -> None:
        self._scan_world = None  # the world changed: cast against the new one
        for p in self.plots:
            p.set_world(self.engine.world)
            p.hide_robot()
            p.hide_scan()
        self._update_endpoints()

    def _update_endpoints(self) -> None:
        for p in self.plots:
            p.set_endpoints(self.engine.robot, self.start_editor.pose(), self.goal_editor.pose(),
                            start_free=self.start_editor.valid, goal_free=self.goal_editor.valid)

    def _on_pose_dragged(self, which: str, pose: Pose) -> None:
        """A start / goal marker dragged in a picture: the editor follows (and the check)."""
        if self.busy:
            return
        editor = self.start_editor if which == "start" else self.goal_editor
        editor.set_pose(pose)
        self.validate_endpoints()

    def _on_engine_event(self, event: str) -> None:
        if event == "project":
            self._stored_path = None
            self._load_from_engine()
        elif event == "world":
            self._show_world()
            self.validate_endpoints()

    def _check_pose(self, checker: ConfigurationChecker | None, pose: Pose) -> str | None:
        if checker is None:
            return "the world or the robot shape is not usable"
        try:
            if not checker.inside_wall(pose):
                return "the robot is not inside the wall here"
            hits = checker.colliding_blocks(pose)
        except Exception as e:  # a broken polygon: say so, no traceback
            return f"cannot check this configuration ({e})"
        if hits:
            names = ", ".join(repr(self.engine.world.blocks[i].name or f"block {i + 1}") for i in hits)
            return f"the robot collides with {names}"
        return None

    def _checker(self) -> ConfigurationChecker | None:
        """The configuration checker of the engine's world and robot (kept while they stay)."""
        w, r = self.engine.world, self.engine.robot
        key = (id(w), id(r), id(w.wall.points), len(w.wall.points), id(r.shape), len(r.shape),
               tuple((id(b), id(b.points), len(b.points)) for b in w.blocks))
        if getattr(self, "_checker_key", None) != key:
            try:
                self._checker_cache = ConfigurationChecker(self.engine.world, self.engine.robot)
            except Exception:
                self._checker_cache = None
            self._checker_key = key
        return self._checker_cache

    def validate_endpoints(self) -> bool:
        checker = self._checker()
        s = self._check_pose(checker, self.start_editor.pose())
        g = self._check_pose(checker, self.goal_editor.pose())
        self.start_editor.set_problem(None if s is None else f"Start: {s}.")
        self.goal_editor.set_problem(None if g is None else f"Goal: {g}.")
        self._update_endpoints()
        self._update_buttons()
        return s is None and g is None

    # ================================================================== state
    @property
    def busy(self) -> bool:
        """True from the start of a job until the GUI has taken its result."""
        return self.controller.busy

    @property
    def raw_path(self) -> Path | None:
        if self.plan_result is not None and self.plan_result.found:
            return self.plan_result.path
        return self._stored_path

    @property
    def optimised_path(self) -> Path | None:
        return self.rrpc_result.path if self.rrpc_result is not None else None

    @property
    def path(self) -> Path | None:
        """The path the table, Save, Export and Simulate use (chosen in the combo box)."""
        if self.path_choice.currentIndex() == 1 and self.optimised_path is not None:
            return self.optimised_path
        return self.raw_path

    def _update_buttons(self) -> None:
        busy = self.busy
        valid = self.start_editor.valid and self.goal_editor.valid
        has_path = self.path is not None and bool(self.path.configurations)
        self.generate_button.setEnabled(not busy and valid)
        self.abort_button.setEnabled(self.controller.can_abort)
        self.optimise_button.setEnabled(not busy and self.raw_path is not None)
        self.save_button.setEnabled(not busy and has_path)
        self.export_button.setEnabled(not busy and has_path)
        self.simulate_button.setEnabled(not busy and has_path)
        for w in (self.start_editor, self.goal_editor, self.planner_combo, self.step_spin, self.bias_spin,
                  self.iter_spin, self.time_spin, self.seed_spin, self.emax_spin, self.clearance_spin):
            w.setEnabled(not busy)
        for p in self.plots:
            p.poses_editable = not busy

    def _show_status(self, text: str, error: bool) -> None:
        self._status(text, error=error)

    def _status(self, text: str, *, error: bool = False) -> None:
        self.status_label.setStyleSheet("color: #b00000;" if error else "color: #222;")
        self.status_label.setText(text)
        self.message.emit(text)

    def problem(self) -> PlanningProblem:
        """The planning problem of the current inputs (a copy of world and robot)."""
        return PlanningProblem(
            world=copy.deepcopy(self.engine.world), robot=copy.deepcopy(self.engine.robot),
            start=self.start_editor.pose(), goal=self.goal_editor.pose(), seed=self.seed_spin.value(),
            step=self.step_spin.value() or None, goal_bias=self.bias_spin.value(),
            max_iterations=self.iter_spin.value(), timeout=self.time_spin.value(),
            clearance=self.clearance_spin.value())

    # ================================================================== generate / abort
    def generate(self) -> bool:
        """Start planning off the GUI thread; False (with a message) when it cannot start."""
        if self.busy:
            return False
        if not self.validate_endpoints():
            self._status("Fix the start / goal configuration first.", error=True)
            return False
        problem = self.problem()
        planner = self.planner_combo.currentText()
        self._stop_simulation()
        self._stored_path = None
        self.controller.forget_results()
        self._set_plan_result(None)
        self._set_rrpc_result(None)
        self.path_choice.setCurrentIndex(0)  # a new tree grows: there is no optimised path
        for p in self.plots:
            p.hide_robot()
        if not self.controller.start_plan(problem, planner):
            return False
        self._started()
        return True

    def abort(self) -> None:
        """Ask the running planner / optimiser to stop (it ends within one iteration)."""
        self.controller.abort()

    def _started(self) -> None:
        self._timer.start()
        self._update_buttons()

    def tick(self) -> None:
        """GUI timer: move new edges into the picture and notice the end of the job."""
        ctl = self.controller
        buffer = ctl.buffer
        if buffer is not None:
            self._drain(buffer)
        if not ctl.busy:
            self._timer.stop()
            return
        finished = ctl.poll()
        if finished is None:
            now = time.monotonic()
            if ctl.kind == PLAN and buffer is not None and now - self._title_at > 0.25:
                self._title_at = now  # a title change re-lays out the plot: at most 4 per second
                self.tree_plot.setTitle(f"RRT: {self.tree_plot.edge_count()} edges, {buffer.iterations} iterations, "
                                        f"{buffer.elapsed:.1f} s", color="#222", size="10pt")
            return
        self._timer.stop()
        if finished.kind == PLAN:
            if buffer is not None:
                self._drain(buffer)  # the last reports
            self._plan_done(finished.result)
        else:
            self._rrpc_done(finished.result)

    def _drain(self, buffer) -> None:
        for tree, edges in buffer.drain().items():
            self.tree_plot.trees[min(tree, 1)].append_edges(edges)

    def _plan_done(self, result: PlanResult | None) -> None:
        if result is None:  # failed: the controller said why
            self._update_buttons()
            self.planShown.emit(self.tree_edges(), None)   # the tree as far as it grew
            self.planFinished.emit(None)
            return
        if result.edges is not None and len(result.edges) != self.tree_plot.edge_count():
            # the exact final tree (when the reports missed some edges, e.g. the last ones);
            # PlanResult.edges does not say which tree an edge is in, so it is drawn as one
            self.tree_plot.trees[0].set_edges(result.edges)
            self.tree_plot.trees[1].clear_edges()
        self._set_plan_result(result)
        self._set_rrpc_result(None)
        if result.found:
            self.path_choice.setCurrentIndex(0)
        self._update_buttons()
        self.planFinished.emit(result)

    def _set_plan_result(self, result: PlanResult | None) -> None:
        """Draw the controller's plan result (None: none)."""
        if result is None:
            self.tree_plot.clear_tree()
        path = self.raw_path
        for p in self.plots:
            p.set_raw_path(path)
        if result is None:
            self.tree_plot.setTitle("RRT", color="#222", size="10pt")
        else:
            n_edges = self.tree_plot.edge_count()
            found = (f"found path: {len(result.path)} configurations" if result.found
                     else f"no path ({result.stop_reason})")
            self.tree_plot.setTitle(f"RRT ({result.planner}): {n_edges} edges, {found}", color="#222", size="10pt")
        self._fill_table()
        self._update_buttons()
        if result is None:
            self.planShown.emit(None, None)
        else:
            self.planShown.emit(self.tree_edges(), result.path if result.found else None)

    # ================================================================== optimise
    def optimise(self) -> bool:
        """Run RRPC on the raw path off the GUI thread."""
        raw = self.raw_path
        if self.busy or raw is None:
            return False
        if not self.controller.start_optimise(self.problem(), raw, self.emax_spin.value(), self.seed_spin.value()):
            return False
        self._started()
        return True

    def _rrpc_done(self, result) -> None:
        if result is None:  # aborted or failed: the controller said so
            self._update_buttons()
            self.optimiseFinished.emit(None)
            return
        self._set_rrpc_result(result)
        self.path_choice.setCurrentIndex(1)
        self._update_buttons()
        self.optimiseFinished.emit(result)

    def tree_edges(self):
        """Every edge of the drawn tree(s) as an (n, 2, 2) array."""
        import numpy as np

        return np.concatenate([t.edges() for t in self.tree_plot.trees], axis=0)

    def reduction_percent(self) -> float | None:
        return reduction_percent(self.rrpc_result)

    def _set_rrpc_result(self, result) -> None:
        """Draw the controller's RRPC result (None: none)."""
        self.opt_plot.set_optimised_path(result.path if result is not None else None)
        raw = self.raw_path
        if result is None:
            title = "Optimised path" + (f" — raw: {len(raw)} configurations" if raw is not None else "")
        else:
            title = (f"RRPC: {result.raw_count} → {result.count} configurations, "
                     f"reduction {self.reduction_percent():.0f} %")
        self.opt_plot.setTitle(title, color="#222", size="10pt")
        self._fill_table()
        self._update_buttons()

    # ================================================================== table
    def _on_path_choice(self, *_):
        self._fill_table()
        self._update_buttons()

    def _fill_table(self) -> None:
        path = self.path
        self.table.blockSignals(True)
        self.table.clearSelection()
        confs = path.configurations if path is not None else []
        self.table.setRowCount(len(confs))
        for i, c in enumerate(confs):
            vals = (str(i), f"{c.x:.3f}", f"{c.y:.3f}", f"{math.degrees(c.theta):.1f}")
            for col, v in enumerate(vals):
                item = QTableWidgetItem(v)
                item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                self.table.setItem(i, col, item)
        self.table.blockSignals(False)

    def table_rows(self) -> list[tuple[int, float, float, float]]:
        """The table's contents as numbers (index, x, y, theta in degrees)."""
        out = []
        for r in range(self.table.rowCount()):
            out.append((int(self.table.item(r, 0).text()), float(self.table.item(r, 1).text()),
                        float(self.table.item(r, 2).text()), float(self.table.item(r, 3).text())))
        return out

    def select_row(self, row: int) -> None:
        self.table.selectRow(row)

    def _on_row_selected(self) -> None:
        rows = {i.row() for i in self.table.selectedIndexes()}
        path = self.path
        if not rows or path is None:
            return
        row = min(rows)
        if 0 <= row < len(path.configurations):
            self.show_robot(path.configurations[row])

    def show_robot(self, pose: Pose) -> None:
        for p in self.plots:
            p.show_robot(self.engine.robot, pose)
        self._update_scan()

    def _update_scan(self, *_):
        pose = self.tree_plot.robot_pose
        world = self.engine.world
        if not self.scan_box.isChecked() or pose is None or len(world.wall.points) < 3:
            for p in self.plots:
                p.hide_scan()
            return
        if self._scan_world is None:
            self._scan_world = SegmentWorld.from_world(world)
        scan = self.sensor.scan(self._scan_world, pose)
        for p in self.plots:
            p.show_scan(scan)

    # ================================================================== simulate
    def simulate(self) -> bool:
        path = self.path
        if path is None or not path.configurations:
            return False
        from core.drive.simulation import Simulation

        try:
            sim = Simulation(path, self.engine.robot.kinematics.type)
        except ValueError as e:
            self._status(f"Cannot simulate: {e}", error=True)
            return False
        self._sim = sim
        self.sim_control.set_simulation(sim, self.engine.robot)
        self.sim_control.set_frame(0)
        self._on_frame(0)
        self._on_pose(sim.pose(0))
        self.sim_control.run()
        self._status(f"Simulating {len(sim)} frames.")
        return True

    def _on_frame(self, i: int) -> None:
        sim = self.sim_control.simulation()
        if sim is None or sim is not self._sim:
            return
        frame = sim.frame(i)
        if 0 <= frame.segment < self.table.rowCount():
            sm = self.table.selectionModel()
            self.table.blockSignals(True)
            sm.blockSignals(True)
            sm.select(self.table.model().index(frame.segment, 0),
                      QItemSelectionModel.SelectionFlag.ClearAndSelect | QItemSelectionModel.SelectionFlag.Rows)
            sm.blockSignals(False)
            self.table.blockSignals(False)
            self.table.viewport().update()

    def _on_pose(self, pose) -> None:
        sim = self.sim_control.simulation()
        if sim is None or sim is not self._sim or pose is None:
            return
        self.show_robot(pose)

    def _stop_simulation(self) -> None:
        if self._sim is not None and self.sim_control.simulation() is self._sim:
            self.sim_control.stop()
            if self._own_sim_control:
                self.sim_control.set_simulation(None)
        self._sim = None

    # ================================================================== save / export
    def _path_for_project(self) -> Path | None:
        path = self.path
        if path is None:
            return None
        out = copy.deepcopy(path)
        robot = self.engine.robot
        out.robot = out.robot or robot.name
        out.kinematics = out.kinematics or robot.kinematics.type
        if self.plan_result is not None:
            out.planner = out.planner or self.plan_result.planner
            out.seed = out.seed if out.seed is not None else self.plan_result.seed
        return out

    def save_path(self) -> bool:
        """Put the path into the project (``engine.set_path``) and save the project file if it
        has one.  The robot's start/goal follow the window's, since a path starts at the start."""
        path = self._path_for_project()
        if path is None:
            return False
        robot = self.engine.robot
        first, last = path.configurations[0], path.configurations[-1]
        if (first.as_tuple(), last.as_tuple()) != (robot.start.as_tuple(), robot.goal.as_tuple()):
            robot.start = Pose(first.x, first.y, first.theta)
            robot.goal = Pose(last.x, last.y, last.theta)
            self.engine.world_changed()
        self.engine.set_path(path)
        if not self.engine.location:
            self._status(f"Path of {len(path)} configurations stored in the project (not saved to a file yet).")
            return True
        try:
            target = self.engine.save()
        except Exception as e:
            self._status(f"Could not save the project {self.engine.location}: {e}", error=True)
            return False
        self._status(f"Path of {len(path)} configurations saved in {os.path.basename(target)}.")
        return True

    def export_path(self, filename: str | os.PathLike) -> bool:
        """Write the path alone as a ``path.xml`` file."""
        path = self._path_for_project()
        if path is None:
            return False
        try:
            atomic_write(filename, path_to_xml(path))
        except OSError as e:
            self._status(f"Could not write {clean(filename)}: {clean(e.strerror or e)}", error=True)
            return False
        self._status(f"Path exported to {clean(filename)}.")
        return True

    def export_path_dialog(self) -> bool:
        start = os.path.join(os.path.dirname(self.engine.location or ""), "path.xml")
        name, _ = QFileDialog.getSaveFileName(self, "Export path", start, "Path XML (*.xml);;All files (*)")
        return self.export_path(name) if name else False

    # ================================================================== closing
    def shutdown(self, timeout: float = CLOSE_JOIN_TIMEOUT) -> bool:
        """Abort a running job and wait for its thread / process (bounded); True when it has ended."""
        self._timer.stop()
        ok = self.controller.shutdown(timeout)
        if self._own_sim_control:
            self._stop_simulation()  # a shared control (the main window's) keeps playing in 3D
        return ok

    def closeEvent(self, event: QCloseEvent) -> None:
        save_state(self, "build_rrt", self.settings)
        if not self.shutdown():
            messages.warning(self, "Build RRT", "The planner did not stop in time; it ends in the background.")
        super().closeEvent(event)
