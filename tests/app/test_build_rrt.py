"""The Build RRT window: plan, watch the tree grow, abort, optimise, table, robot pose, save."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
import threading
from pathlib import Path as FsPath

import numpy as np
import pytest
from PySide6.QtCore import QCoreApplication, Qt

from app.build_rrt import BuildRRTWindow
from app.rrt_plot import closed_xy
from core.motion.collision import ConfigurationChecker
from core.session.engine import MobileRobotEngine
from core.world.model import Block, Pose
from core.world.project import path_from_xml, read_project
from core.drive.simulation import Simulation

ROOT = FsPath(__file__).resolve().parents[2]
ROOM = ROOT / "projects" / "room.mrp"
#: every wait for the window has a time-out that a loaded machine must never trip: the planner
#: process runs at nice 10 (the GUI wins the CPU), so with both cores busy it gets about a tenth
#: of one core and a plan takes ten times as long
PLAN_TIMEOUT_MS = 300_000
WAIT_MS = 60_000
pytestmark = pytest.mark.timeout(900)  # the hang guard, above the longest wait
#: the planner's time limit in the tests (the spin box's maximum): whether a path is found depends
#: on the seed and the iteration bound, never on the machine's speed
NO_TIME_LIMIT = 3600.0


def _path_valid(world, robot, path) -> bool:
    from core.planning import path_is_valid

    return path_is_valid(world, robot, path)


@pytest.fixture
def room_copy(tmp_path) -> FsPath:
    target = tmp_path / "room.mrp"
    shutil.copyfile(ROOM, target)
    return target


@pytest.fixture
def engine(room_copy) -> MobileRobotEngine:
    e = MobileRobotEngine()
    e.open(room_copy)
    return e


@pytest.fixture
def window(open_build_rrt, engine):
    return open_build_rrt(engine)


def _configure(w: BuildRRTWindow, *, seed=3, step=0.4, iterations=20_000, timeout=NO_TIME_LIMIT, planner="rrt") -> None:
    w.planner_combo.setCurrentText(planner)
    w.seed_spin.setValue(seed)
    w.step_spin.setValue(step)
    w.iter_spin.setValue(iterations)
    w.time_spin.setValue(timeout)


def _plan(qtbot, w: BuildRRTWindow):
    with qtbot.waitSignal(w.planFinished, timeout=PLAN_TIMEOUT_MS) as blocker:
        qtbot.mouseClick(w.generate_button, Qt.MouseButton.LeftButton)
    return blocker.args[0]


def _stop_requested(window: BuildRRTWindow, job) -> bool:
    """Has the running plan's stop flag been raised (the planner checks it every iteration)?"""
    if hasattr(job, "abort_event"):  # a thread job
        return job.abort_event.is_set()
    return job.aborted and window.controller.process.aborted_up_to() >= job.id


def _enclose_goal(engine: MobileRobotEngine) -> None:
    """Make the room unsolvable: the goal corner (9, 7) is cut off by two blocks that, with the
    wall, form a closed ring around it (the goal itself stays free)."""
    world = engine.world
    world.blocks.append(Block(name="ring-bottom", points=[(7.8, 5.8), (10.5, 5.8), (10.5, 6.0), (7.8, 6.0)]))
    world.blocks.append(Block(name="ring-left", points=[(7.8, 5.8), (8.0, 5.8), (8.0, 8.5), (7.8, 8.5)]))
    engine.world_changed()


# ---------------------------------------------------------------------------- planning

def test_generate_plans_a_valid_path_and_draws_tree_and_path(qtbot, window, engine):
    _configure(window, seed=3)
    assert window.generate_button.isEnabled()
    items_before = len(window.tree_plot.getPlotItem().items)
    result = _plan(qtbot, window)
    # hundreds of edges, but no new graphics items: the tree is one item fed from arrays
    assert len(window.tree_plot.getPlotItem().items) == items_before
    assert result is not None and result.found, window.status_label.text()
    path = window.raw_path
    c = path.configurations
    assert (c[0].x, c[0].y) == pytest.approx((engine.robot.start.x, engine.robot.start.y))
    assert (c[-1].x, c[-1].y) == pytest.approx((engine.robot.goal.x, engine.robot.goal.y))
    assert _path_valid(engine.world, engine.robot, path)
    # the whole final tree is drawn in the tree item(s), the path over it
    assert window.tree_plot.edge_count() == len(result.edges) > 0
    x, y = window.tree_plot.raw_path_item.getData()
    assert np.allclose(np.c_[x, y], path.as_array()[:, :2])
    assert f"{len(path)} configurations" in window.tree_plot.plotItem.titleLabel.text
    assert window.optimise_button.isEnabled() and window.save_button.isEnabled()


def test_clearance_box_plans_a_path_that_keeps_it(qtbot, window, engine):
    """The Clearance box starts at the robot's clearance and goes into the problem: the path
    planned keeps it (the check with the footprint grown by it passes)."""
    from core.motion.validator import MotionValidator

    assert window.clearance_spin.value() == engine.robot.clearance == 0.0
    window.clearance_spin.setValue(0.05)
    assert window.problem().clearance == 0.05
    _configure(window, seed=3)
    result = _plan(qtbot, window)
    assert result is not None and result.found, window.status_label.text()
    assert MotionValidator(engine.world, engine.robot, clearance=0.05).path_valid(window.raw_path)


def test_same_seed_gives_the_same_path(qtbot, window):
    _configure(window, seed=11)
    first = _plan(qtbot, window).path.as_array()
    second = _plan(qtbot, window).path.as_array()
    assert np.array_equal(first, second)


def test_invalid_start_is_shown_in_red_and_blocks_generate(qtbot, window, engine):
    block = engine.world.blocks[0]
    bx = sum(p[0] for p in block.points) / len(block.points)
    by = sum(p[1] for p in block.points) / len(block.points)
    window.start_editor.x.setValue(bx)
    window.start_editor.y.setValue(by)
    assert not window.start_editor.valid
    assert window.start_editor.message.isVisible()
    assert block.name in window.start_editor.message.text()
    assert "background" in window.start_editor.x.styleSheet()
    assert not window.generate_button.isEnabled()
    assert window.generate() is False
    # outside the wall
    window.start_editor.x.setValue(-3.0)
    assert "wall" in window.start_editor.message.text()
    # and back to a free configuration
    window.start_editor.x.setValue(1.0)
    window.start_editor.y.setValue(1.0)
    assert window.start_editor.valid and not window.start_editor.message.isVisible()
    assert window.start_editor.x.styleSheet() == ""
    assert window.generate_button.isEnabled()


@pytest.mark.parametrize("backend", ["process", "thread"])
def test_abort_on_an_unsolvable_world_stops_the_planner(qtbot, window, engine, backend):
    """Abort raises the planner's stop flag at once (the planner then stops at its next iteration:
    tests/core/test_planning.py) and the window ends the plan as aborted; how fast is measured in
    bench/bench_build_rrt.py, never asserted here."""
    window.controller.backend = backend
    _enclose_goal(engine)
    qtbot.waitUntil(lambda: len(window.tree_plot.world_items()) == 1 + len(engine.world.blocks), timeout=WAIT_MS)
    assert window.goal_editor.valid  # the goal itself is free, just unreachable
    _configure(window, seed=5, iterations=10_000_000)
    qtbot.mouseClick(window.generate_button, Qt.MouseButton.LeftButton)
    job = window.controller.job
    assert window.busy and window.abort_button.isEnabled() and not window.generate_button.isEnabled()
    # the tree grows on screen while the planner is still running
    qtbot.waitUntil(lambda: window.tree_plot.edge_count() > 50, timeout=WAIT_MS)
    assert window.busy
    grown = window.tree_plot.edge_count()
    qtbot.waitUntil(lambda: window.tree_plot.edge_count() > grown, timeout=WAIT_MS)
    assert not _stop_requested(window, job)
    with qtbot.waitSignal(window.planFinished, timeout=WAIT_MS) as blocker:
        qtbot.mouseClick(window.abort_button, Qt.MouseButton.LeftButton)
        assert _stop_requested(window, job)  # by the click itself, before any further event
        assert "Aborting" in window.status_label.text()
    result = blocker.args[0]
    assert result.stop_reason == "aborted" and not result.found and result.iterations < 10_000_000
    assert window.last_abort_latency is not None  # measured for the benchmark
    assert not window.busy and window.generate_button.isEnabled()
    assert "aborted" in window.status_label.text()
    assert type(job).__name__ == {"process": "ProcessJob", "thread": "Job"}[backend]


def test_time_limit_stops_an_unsolvable_plan_with_a_message(qtbot, window, engine):
    _enclose_goal(engine)
    _configure(window, seed=5, iterations=10_000_000, timeout=0.5)
    result = _plan(qtbot, window)
    assert result.stop_reason == "timeout"
    assert "time limit" in window.status_label.text()
    assert not window.save_button.isEnabled()


def test_closing_the_window_aborts_and_joins_the_worker(qtbot, engine):
    _enclose_goal(engine)
    w = BuildRRTWindow(engine)
    qtbot.addWidget(w)
    w.show()
    _configure(w, seed=5, iterations=10_000_000)
    assert w.generate()
    job = w.controller.job
    child = w.controller.process.child
    assert child.is_alive()
    qtbot.waitUntil(lambda: w.tree_plot.edge_count() > 0, timeout=WAIT_MS)
    assert not _stop_requested(w, job)
    w.close()
    assert job.aborted and w.controller.process is None
    # the close waits (bounded) for the worker; on a loaded machine it may end just after
    assert job.join(30.0) and job.result.stop_reason == "aborted"
    child.join(30.0)
    assert not child.is_alive()
    qtbot.waitUntil(lambda: not any(t.name.startswith("build-rrt") and t.is_alive() for t in threading.enumerate()),
                    timeout=WAIT_MS)


def test_closing_aborts_and_joins_a_planner_thread(qtbot, engine):
    _enclose_goal(engine)
    w = BuildRRTWindow(engine)
    w.controller.backend = "thread"
    qtbot.addWidget(w)
    _configure(w, seed=5, iterations=10_000_000)
    assert w.generate()
    job = w.controller.job
    qtbot.waitUntil(lambda: w.tree_plot.edge_count() > 0, timeout=WAIT_MS)
    w.close()
    assert job.abort_event.is_set()
    assert job.join(30.0) and job.result.stop_reason == "aborted"
    qtbot.waitUntil(lambda: not any(t.name == "build-rrt-plan" and t.is_alive() for t in threading.enumerate()),
                    timeout=WAIT_MS)


def test_a_failing_planner_gives_a_message_not_a_traceback(qtbot, window):
    def broken(problem, planner, progress=None, abort=None, report_interval=None):
        raise ValueError("step must be positive")

    window.plan_fn = broken  # a replaced function runs in a thread
    with qtbot.waitSignal(window.planFinished, timeout=WAIT_MS) as blocker:
        window.generate()
    assert blocker.args[0] is None
    assert "Planning failed" in window.status_label.text() and "step must be positive" in window.status_label.text()
    assert window.generate_button.isEnabled() and not window.busy


def test_a_dead_planner_process_is_reported_and_restarted(qtbot, window, engine):
    _enclose_goal(engine)
    _configure(window, seed=5, iterations=10_000_000)
    assert window.generate()
    qtbot.waitUntil(lambda: window.tree_plot.edge_count() > 0, timeout=WAIT_MS)
    old = window.controller.process
    with qtbot.waitSignal(window.planFinished, timeout=WAIT_MS) as blocker:
        old.child.kill()
    assert blocker.args[0] is None
    assert "ended unexpectedly" in window.status_label.text()
    # the next Generate starts a new process and works
    engine.world.blocks = engine.world.blocks[:-2]
    engine.world_changed()
    qtbot.waitUntil(lambda: window.goal_editor.valid, timeout=WAIT_MS)
    _configure(window, seed=3)
    result = _plan(qtbot, window)
    assert result.found and window.controller.process is not old


# ---------------------------------------------------------------------------- optimise, table, robot

def test_optimise_reduces_the_path_and_shows_both(qtbot, window, engine):
    _configure(window, seed=3)
    raw = _plan(qtbot, window).path
    window.emax_spin.setValue(30)
    with qtbot.waitSignal(window.optimiseFinished, timeout=PLAN_TIMEOUT_MS) as blocker:
        qtbot.mouseClick(window.optimise_button, Qt.MouseButton.LeftButton)
    r = blocker.args[0]
    assert r is not None, window.status_label.text()
    opt = r.path
    assert r.raw_count == len(raw) and r.count == len(opt) < len(raw)
    assert opt.configurations[0] == raw.configurations[0] and opt.configurations[-1] == raw.configurations[-1]
    assert _path_valid(engine.world, engine.robot, opt)
    expected = 100.0 * (len(raw) - len(opt)) / len(raw)
    assert window.reduction_percent() == pytest.approx(expected)
    title = window.opt_plot.plotItem.titleLabel.text
    assert f"{len(raw)} → {len(opt)} configurations" in title and f"{expected:.0f} %" in title
    # raw (faint) and optimised both drawn in the right picture
    x, y = window.opt_plot.optimised_item.getData()
    assert np.allclose(np.c_[x, y], opt.as_array()[:, :2])
    x, y = window.opt_plot.raw_path_item.getData()
    assert len(x) == len(raw)
    # the table now shows the optimised path
    assert window.path is opt and window.table.rowCount() == len(opt)


def test_table_matches_the_path_and_a_selected_row_shows_the_robot(qtbot, window, engine):
    _configure(window, seed=3)
    path = _plan(qtbot, window).path
    rows = window.table_rows()
    assert len(rows) == len(path)
    for (i, x, y, th), c in zip(rows, path.configurations):
        assert (x, y) == pytest.approx((c.x, c.y), abs=5e-4)
        assert th == pytest.approx(math.degrees(c.theta), abs=0.05)
    assert [r[0] for r in rows] == list(range(len(path)))
    row = len(path) // 2
    window.table.setFocus()
    window.select_row(row)
    pose = path.configurations[row]
    ex, ey = closed_xy(engine.robot.footprint_at(pose))
    for plot in window.plots:
        assert plot.robot_item.isVisible()
        x, y = plot.robot_item.getData()
        assert np.allclose(x, ex) and np.allclose(y, ey)
        assert plot.robot_pose == pose
    # a click on another row moves it at once
    rect = window.table.visualRect(window.table.model().index(0, 1))
    qtbot.mouseClick(window.table.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
    x, y = window.tree_plot.robot_item.getData()
    sx, sy = closed_xy(engine.robot.footprint_at(path.configurations[0]))
    assert np.allclose(x, sx) and np.allclose(y, sy)


def test_simulate_moves_the_robot_along_the_path(qtbot, window, engine):
    _configure(window, seed=3)
    path = _plan(qtbot, window).path
    sc = window.sim_control
    assert sc is not None
    sc.set_speed(5)
    qtbot.mouseClick(window.simulate_button, Qt.MouseButton.LeftButton)
    sim = sc.simulation()
    assert isinstance(sim, Simulation) and sim.path is path
    qtbot.waitUntil(lambda: sc.current_frame() > 3, timeout=WAIT_MS)
    sc.pause()
    i = sc.current_frame()
    pose = sim.pose(i)
    x, y = window.tree_plot.robot_item.getData()
    ex, ey = closed_xy(engine.robot.footprint_at(pose))
    assert np.allclose(x, ex) and np.allclose(y, ey)
    # stepping with the control moves the drawn robot too
    sc.next()
    x, y = window.tree_plot.robot_item.getData()
    ex, ey = closed_xy(engine.robot.footprint_at(sim.pose(i + 1)))
    assert np.allclose(x, ex) and np.allclose(y, ey)


# ---------------------------------------------------------------------------- save / export

def test_save_writes_the_path_into_the_project_and_it_reloads(qtbot, window, engine, room_copy):
    _configure(window, seed=3)
    _plan(qtbot, window)
    with qtbot.waitSignal(window.optimiseFinished, timeout=PLAN_TIMEOUT_MS):
        window.optimise()
    events: list[str] = []
    engine.subscribe(events.append)
    qtbot.mouseClick(window.save_button, Qt.MouseButton.LeftButton)
    assert "path" in events and "saved" in events
    assert engine.path is not None and not engine.dirty
    saved = window.optimised_path
    reread = read_project(room_copy)
    assert reread.path is not None
    assert len(reread.path) == len(saved)
    for a, b in zip(reread.path.configurations, saved.configurations):
        assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-6)
        assert math.cos(a.theta - b.theta) == pytest.approx(1.0, abs=1e-9)
    assert reread.path.robot == engine.robot.name
    assert reread.path.kinematics == engine.robot.kinematics.type
    assert reread.path.seed == 3


def test_save_with_moved_start_updates_the_robot(qtbot, window, engine, room_copy):
    window.start_editor.x.setValue(1.5)
    window.start_editor.y.setValue(1.2)
    _configure(window, seed=4)
    assert _plan(qtbot, window).found
    assert window.save_path()
    reread = read_project(room_copy)
    assert (reread.robot.start.x, reread.robot.start.y) == pytest.approx((1.5, 1.2))
    assert (reread.path.configurations[0].x, reread.path.configurations[0].y) == pytest.approx((1.5, 1.2))


def test_save_without_a_project_file_keeps_the_path_in_the_engine(qtbot):
    engine = MobileRobotEngine()
    w = BuildRRTWindow(engine)
    qtbot.addWidget(w)
    _configure(w, seed=2, step=0.5)
    result = _plan(qtbot, w)
    assert result.found, w.status_label.text()
    assert w.save_path()
    assert engine.path is not None and len(engine.path) == len(result.path)
    assert "not saved to a file" in w.status_label.text()
    assert w.shutdown(timeout=30.0)


def test_export_writes_path_xml_alone(qtbot, window, tmp_path):
    _configure(window, seed=3)
    path = _plan(qtbot, window).path
    target = tmp_path / "out" / "path.xml"
    target.parent.mkdir()
    assert window.export_path(target)
    back = path_from_xml(target.read_bytes())
    assert len(back) == len(path)
    assert np.allclose(back.as_array()[:, :2], path.as_array()[:, :2], atol=1e-6)
    # an unwritable place gives a message, no exception
    assert not window.export_path(tmp_path / "missing-dir" / "path.xml")
    assert "Could not write" in window.status_label.text()


def test_a_new_project_in_the_engine_resets_the_window(qtbot, window, engine):
    _configure(window, seed=3)
    _plan(qtbot, window)
    engine.new("other")
    qtbot.waitUntil(lambda: window.plan_result is None, timeout=WAIT_MS)
    assert window.table.rowCount() == 0 and window.tree_plot.edge_count() == 0
    assert window.start_editor.pose().x == pytest.approx(engine.robot.start.x)


def test_the_footprint_checker_agrees_with_the_window(window, engine):
    """The red marking uses the same ConfigurationChecker as the planner's validity."""
    checker = ConfigurationChecker(engine.world, engine.robot)
    for pose in (Pose(1, 1, 0), Pose(5.3, 5, 0), Pose(-1, 1, 0), Pose(9, 7, math.pi / 2)):
        window.goal_editor.set_pose(pose)
        window.validate_endpoints()
        assert window.goal_editor.valid == checker.is_free(pose)


def test_many_void_qt_calls_leave_none_safe(qtbot, none_refs):
    """Some PySide6 releases drop a reference to None per void Qt call (app/qt_workarounds.py).
    On any release, far more void calls than None's natural reference count are harmless, and
    the guard is applied exactly where the leak is detected."""
    import sys

    from PySide6.QtWidgets import QWidget

    from app import qt_workarounds

    w = QWidget()
    qtbot.addWidget(w)
    with none_refs() as refs:
        for _ in range(20_000):
            w.update()
    leaks = qt_workarounds.void_calls_leak_none()
    assert leaks == (refs.lost >= 20_000)
    assert qt_workarounds.protected() == (sys.version_info >= (3, 12) or leaks)


def test_a_fresh_process_survives_many_times_nones_count_of_void_calls(tmp_path):
    """Without the guard a leaking PySide6 ends this in 'Fatal Python error: none_dealloc'."""
    code = ("import sys, app\n"
            "from PySide6.QtCore import QPointF\n"
            "p, n = QPointF(), 20 * sys.getrefcount(None)\n"
            "for _ in range(n):\n"
            "    p.setX(1.0)\n"
            "print(n, sys.getrefcount(None))\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    calls, left = map(int, r.stdout.split())
    assert calls >= 20_000 and left > 0


def test_differential_robot_plan_and_optimise_stay_valid(qtbot, tmp_path):
    """The thesis's figure 28 case: forward motion and turns of at most max-turn."""
    target = tmp_path / "differential.mrp"
    shutil.copyfile(ROOT / "projects" / "differential.mrp", target)
    engine = MobileRobotEngine()
    engine.open(target)
    w = BuildRRTWindow(engine)
    qtbot.addWidget(w)
    _configure(w, seed=1, step=0.4)
    result = _plan(qtbot, w)
    assert result.found, w.status_label.text()
    assert _path_valid(engine.world, engine.robot, result.path)
    with qtbot.waitSignal(w.optimiseFinished, timeout=PLAN_TIMEOUT_MS) as blocker:
        w.optimise()
    r = blocker.args[0]
    assert r is not None and r.count <= r.raw_count
    assert _path_valid(engine.world, engine.robot, r.path)
    assert w.save_path()
    assert read_project(target).path.kinematics == "differential"
    assert w.shutdown(timeout=30.0)


def test_a_new_project_during_planning_discards_the_old_plan(qtbot, window, engine):
    _enclose_goal(engine)
    _configure(window, seed=5, iterations=10_000_000)
    assert window.generate()
    old_job = window.controller.job
    qtbot.waitUntil(lambda: window.tree_plot.edge_count() > 0, timeout=WAIT_MS)
    finished = []
    window.planFinished.connect(finished.append)
    engine.new("fresh")
    qtbot.waitUntil(lambda: not window.busy, timeout=WAIT_MS)
    assert old_job.join(30.0) and old_job.result.stop_reason == "aborted"
    # the old job's result is there now: a GUI tick and the pending events must not draw it
    window.tick()
    QCoreApplication.processEvents()
    assert window.plan_result is None and window.tree_plot.edge_count() == 0 and finished == []
    # and the planner process serves the next job normally (a late abort does not leak into it)
    _configure(window, seed=2, step=0.5)
    assert _plan(qtbot, window).found


def test_planner_process_aborts_only_the_job_it_was_asked_to(qtbot, engine):
    from core.session.plan_jobs import EdgeBuffer, PlannerProcess
    from core.planning import PlanningProblem

    proc = PlannerProcess()
    try:
        _enclose_goal(engine)
        long = PlanningProblem.from_project(engine.project, seed=1, max_iterations=10_000_000, timeout=1e9)
        first = proc.submit("plan", (long, "rrt", 0.02), EdgeBuffer())
        first.abort()
        engine.world.blocks = engine.world.blocks[:-2]
        short = PlanningProblem.from_project(engine.project, seed=2, step=0.5, timeout=1e9)
        second = proc.submit("plan", (short, "rrt", 0.02), EdgeBuffer())
        assert first.join(60.0) and first.result.stop_reason == "aborted"
        assert second.join(60.0) and second.result.found
    finally:
        assert proc.close(30.0)


def test_keyboard_generate_and_escape_abort(qtbot, window, engine):
    _enclose_goal(engine)
    _configure(window, seed=5, iterations=10_000_000)
    window.activateWindow()
    qtbot.waitUntil(window.isActiveWindow, timeout=WAIT_MS)
    window.table.setFocus()
    qtbot.keyClick(window.table, Qt.Key.Key_Return, Qt.KeyboardModifier.ControlModifier)
    qtbot.waitUntil(lambda: window.busy, timeout=WAIT_MS)
    with qtbot.waitSignal(window.planFinished, timeout=WAIT_MS) as blocker:
        qtbot.keyClick(window.table, Qt.Key.Key_Escape)
    assert blocker.args[0].stop_reason == "aborted"


def test_opened_from_the_main_window_it_shares_the_simulation_control(qtbot, engine):
    from app.main_window import MainWindow

    main = MainWindow(engine)
    qtbot.addWidget(main)
    w = main.open_tool("build_rrt")
    assert isinstance(w, BuildRRTWindow)
    assert w.sim_control is main.sim_control and not w.owns_sim_control
    _configure(w, seed=3)
    path = _plan(qtbot, w).path
    assert w.save_path()
    assert engine.path is not None and len(engine.path) == len(path)
    qtbot.mouseClick(w.simulate_button, Qt.MouseButton.LeftButton)
    assert main.sim_control.simulation() is w.simulation
    w.close()
    assert w.controller.process is None


def test_a_long_optimisation_can_be_aborted(qtbot, tmp_path):
    target = tmp_path / "maze.mrp"
    shutil.copyfile(ROOT / "projects" / "maze.mrp", target)
    engine = MobileRobotEngine()
    engine.open(target)
    w = BuildRRTWindow(engine)
    qtbot.addWidget(w)
    _configure(w, seed=2, step=0.4)
    raw = _plan(qtbot, w).path
    w.emax_spin.setValue(1_000_000)  # RRPC would run for minutes
    assert w.optimise()
    job = w.controller.job
    assert w.busy and w.abort_button.isEnabled()
    with qtbot.waitSignal(w.optimiseFinished, timeout=WAIT_MS) as blocker:
        qtbot.mouseClick(w.abort_button, Qt.MouseButton.LeftButton)
        assert job.aborted  # RRPC has no stop flag: the click ends the planner process
    assert blocker.args[0] is None and "aborted" in w.status_label.text()
    assert w.raw_path is raw and w.optimised_path is None
    # the planner process is replaced on the next use
    w.emax_spin.setValue(20)
    with qtbot.waitSignal(w.optimiseFinished, timeout=PLAN_TIMEOUT_MS) as blocker:
        assert w.optimise()
    assert blocker.args[0] is not None and blocker.args[0].count < len(raw)
    assert w.shutdown(timeout=30.0)
