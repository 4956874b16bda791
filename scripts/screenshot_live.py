"""Screenshots of issue 16's studio at 1366 x 768, for docs/img/:

- studio-1366.png: the main window with real-time playback part-way (elapsed / total shown);
- build-rrt-pose-tools.png: Build RRT, the start dragged by mouse onto a block (red), the goal turned;
- build-rrt-rrpc-status.png: Build RRT after Generate and Optimise (room, rrt, seed 7): the
  two-line RRPC status (defect 1 of issue 16);
- studio-display-panel.png, command-editor-live.png: written by later parts when present.

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python scripts/screenshot_live.py [NAME ...]

NAMEs (file names without .png) take only those shots.  The project is opened from
/tmp/MobileRobotStudio/projects/room.mrp, so no checkout's path shows in the status bar.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="mrs-shot-")  # keep ~ clean
OUT = os.path.join(ROOT, "docs", "img")
ONLY = set(sys.argv[1:])
SHOWN_PROJECT = os.path.join(tempfile.gettempdir(), "MobileRobotStudio", "projects", "room.mrp")


def want(name: str) -> bool:
    return not ONLY or name in ONLY


def shown_project() -> str:
    """room.mrp copied to a neutral path (the status bar shows where the project is)."""
    import shutil

    os.makedirs(os.path.dirname(SHOWN_PROJECT), exist_ok=True)
    shutil.copyfile(os.path.join(ROOT, "projects", "room.mrp"), SHOWN_PROJECT)
    return SHOWN_PROJECT


def pump(app, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.processEvents()
        time.sleep(0.01)


def plan(project, seed=7):
    from core.planning import PlanningProblem, plan as run_plan, rrpc

    problem = PlanningProblem.from_project(project, seed=seed, timeout=20.0)
    result = run_plan(problem, "rrt")
    return rrpc(problem, result.path).path if result.found else None


def drag(plot, a, b, steps=10):
    from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication
    import pyqtgraph as pg

    pg.setConfigOption("mouseRateLimit", 0)
    vb, vp = plot.getViewBox(), plot.viewport()

    def px(x, y):
        return plot.mapFromScene(vb.mapViewToScene(QPointF(x, y)))

    def send(kind, p, buttons, button):
        QApplication.sendEvent(vp, QMouseEvent(kind, QPointF(p), QPointF(vp.mapToGlobal(p)), button, buttons,
                                               Qt.KeyboardModifier.NoModifier))

    pa, pb = px(*a), px(*b)
    L, N = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton
    send(QEvent.Type.MouseMove, pa, N, N)
    send(QEvent.Type.MouseButtonPress, pa, L, L)
    for k in range(1, steps + 1):
        send(QEvent.Type.MouseMove, QPoint(pa.x() + (pb.x() - pa.x()) * k // steps,
                                           pa.y() + (pb.y() - pa.y()) * k // steps), L, N)
    send(QEvent.Type.MouseButtonRelease, pb, N, L)


def shot_display_panel(app, w, engine, path):
    """Top view with the last plan's tree and raw path, labels on, grid off."""
    rrt = w.open_tool("build_rrt")
    rrt.start_editor.set_pose(engine.robot.start)  # the pose-tool shot left it on a block
    rrt.goal_editor.set_pose(engine.robot.goal)
    rrt.validate_endpoints()
    rrt.seed_spin.setValue(7)
    done = []
    rrt.planFinished.connect(done.append)
    rrt.generate()
    end = time.monotonic() + 60
    while not done and time.monotonic() < end:
        app.processEvents()
        time.sleep(0.01)
    rrt.shutdown()
    rrt.hide()
    panel = w.display_panel
    for name, on in (("tree", True), ("raw_path", True), ("labels", True), ("grid", False)):
        panel.boxes[name].setChecked(on)
    panel.top_button.click()
    w.activateWindow()
    pump(app, 0.8)
    # the screen, not w.grab(): pyqtgraph's text labels paint on the widget, not into the frame buffer
    app.primaryScreen().grabWindow(w.winId()).save(os.path.join(OUT, "studio-display-panel.png"))
    v = w.view
    print("plan:", bool(done), v.tree_item is not None and v.tree_item.visible(),
          v.raw_path_item is not None and v.raw_path_item.visible(), len(v.label_items),
          [i.visible() for i in v.label_items][:2])
    panel.boxes["grid"].setChecked(True)
    w.view.reset_camera()


def shot_live_drive(app, w, engine, path):
    """The Command editor runs the generated drive script on the simulated robot; the 3D robot
    follows its drives live (green track beside the red plan); taken part-way through the run."""
    ed = w.open_tool("command_editor")
    ed.generate_from_path(time_scale=2, margin_ms=500)
    w.view.gl.setCameraPosition(elevation=55, azimuth=-80)
    ed.run("simulated")
    target = 0.55 * len(path.configurations)
    end = time.monotonic() + 120
    # part-way: the live track is long enough to see and the robot still moving
    while ed.is_running() and time.monotonic() < end:
        app.processEvents()
        time.sleep(0.01)
        if len(ed.live_track) > 20 and ed.live_track[-1].distance(path.configurations[int(target)]) < 0.4:
            break
    w.raise_()
    w.activateWindow()
    pump(app, 0.3)
    app.primaryScreen().grabWindow(w.winId()).save(os.path.join(OUT, "studio-live-drive.png"))
    ed.move(w.x() + 40, w.y() + 40)
    ed.resize(1200, 640)
    ed.raise_()
    pump(app, 0.3)
    app.primaryScreen().grabWindow(ed.winId()).save(os.path.join(OUT, "command-editor-live.png"))
    print("live:", len(ed.live_track), "poses;", ed.pose_label.text())
    ed.stop()
    ed.runner.wait(10)
    pump(app, 0.3)
    ed.editor.document().setModified(False)


def shot_benchmark(app, w, engine, path):
    """Tools -> Benchmark: three planners x 10 seeds on room.mrp, the RRPC-reduction box plot."""
    dlg = w.open_tool("benchmark")
    dlg.seeds_spin.setValue(10)
    done = []
    dlg.finished.connect(done.append)
    dlg.run()
    end = time.monotonic() + 300
    while not done and time.monotonic() < end:
        app.processEvents()
        time.sleep(0.02)
    dlg.metric_combo.setCurrentIndex(3)
    dlg.raise_()
    pump(app, 0.5)
    dlg.grab().save(os.path.join(OUT, "benchmark-dialog.png"))
    print("benchmark:", dlg.table_text())
    dlg.close()


def shot_pose_tool_3d(app, w, engine, path):
    """View > Set goal by mouse: pressed on the floor, dragging the heading (before the release)."""
    from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
    from PySide6.QtGui import QMouseEvent, QVector4D

    w.view.reset_camera()
    w.view.gl.setCameraPosition(elevation=50, azimuth=-70)
    pump(app, 0.3)
    w.act_set_goal.trigger()
    g = w.view.gl
    vp = g.getViewport()

    def px(x, y):
        p = (g.projectionMatrix(vp, vp) * g.viewMatrix()).map(QVector4D(x, y, 0.0, 1.0))
        return QPoint(round((p.x() / p.w() + 1) / 2 * g.width()), round((1 - p.y() / p.w()) / 2 * g.height()))

    def send(kind, p, buttons, button):
        QApplication.sendEvent(g, QMouseEvent(kind, QPointF(p), QPointF(g.mapToGlobal(p)), button, buttons,
                                              Qt.KeyboardModifier.NoModifier))

    from PySide6.QtWidgets import QApplication

    L, N = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton
    a, b = px(8.0, 2.0), px(7.0, 3.2)
    send(QEvent.Type.MouseButtonPress, a, L, L)
    send(QEvent.Type.MouseMove, b, L, N)
    w.raise_()
    pump(app, 0.4)
    app.primaryScreen().grabWindow(w.winId()).save(os.path.join(OUT, "studio-pose-tool.png"))
    send(QEvent.Type.MouseButtonRelease, b, N, L)
    pump(app, 0.3)
    print("3d pose tool: goal", engine.robot.goal)


def shot_rrpc_status(app, rrt) -> None:
    """Generate and Optimise with rrt, seed 7: the status line must show both lines of RRPC."""
    rrt.planner_combo.setCurrentText("rrt")
    rrt.seed_spin.setValue(7)
    done = []
    rrt.planFinished.connect(lambda r: done.append(r))
    rrt.optimiseFinished.connect(lambda r: done.append(r))
    rrt.generate()
    end = time.monotonic() + 120
    while len(done) < 1 and time.monotonic() < end:
        pump(app, 0.05)
    rrt.optimise()
    while len(done) < 2 and time.monotonic() < end:
        pump(app, 0.05)
    pump(app, 0.3)
    rrt.grab().save(os.path.join(OUT, "build-rrt-rrpc-status.png"))
    label = rrt.status_label
    print("rrpc status", repr(label.text()), "label", label.size().toTuple(), "line spacing",
          label.fontMetrics().lineSpacing())


def main() -> int:
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from core.session.engine import MobileRobotEngine

    app = QApplication([sys.argv[0]])
    os.makedirs(OUT, exist_ok=True)
    engine = MobileRobotEngine()
    settings = QSettings(os.path.join(os.environ["XDG_CONFIG_HOME"], "s.ini"), QSettings.Format.IniFormat)
    w = MainWindow(engine, settings, auto_rotate=False)
    w.show()
    w.open_project(shown_project(), confirm=False)
    pump(app, 0.3)
    path = plan(engine.project)
    engine.set_path(path)
    pump(app, 0.3)
    w.view.set_auto_rotate(False)
    sc = w.sim_control
    sc.set_rate(2.0)
    sc.set_time(sc.total() * 0.45)
    w.view.gl.setCameraPosition(elevation=42, azimuth=-68)
    pump(app, 0.5)
    if want("studio-1366"):
        w.grab().save(os.path.join(OUT, "studio-1366.png"))
    print("main window", w.size().toTuple())

    rrt = w.open_tool("build_rrt")
    pump(app, 0.8)
    if want("build-rrt-rrpc-status"):
        shot_rrpc_status(app, rrt)
    block = engine.world.blocks[0]
    bx = sum(p[0] for p in block.points) / len(block.points)
    by = sum(p[1] for p in block.points) / len(block.points)
    s = rrt.start_editor.pose()
    drag(rrt.tree_plot, (s.x, s.y), (bx, by - 1.0))
    tip = rrt.tree_plot.arrow_tip("goal")
    g = rrt.goal_editor.pose()
    drag(rrt.tree_plot, tip, (g.x - 1.0, g.y - 0.6))
    pump(app, 0.5)
    if want("build-rrt-pose-tools"):
        rrt.grab().save(os.path.join(OUT, "build-rrt-pose-tools.png"))
    print("build rrt", rrt.size().toTuple(), rrt.start_editor.message.text())
    rrt.shutdown()

    for extra in ("display_panel", "live_drive", "benchmark", "pose_tool_3d"):
        fn = globals().get(f"shot_{extra}")
        if fn is not None and not ONLY:
            fn(app, w, engine, path)
    engine._dirty = False
    for win in list(w.windows.values()):
        if hasattr(win, "ask_unsaved"):
            win.ask_unsaved = lambda: "discard"
    w.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
