"""Screenshots of the studio for the docs: docs/img/studio-main.png (room.mrp with a planned
path, the robot part-way along it) and docs/img/studio-project-info.png.

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python scripts/screenshot_studio.py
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


def planned_path(project):
    """A path from core.planning (RRT + RRPC), else a hand-made valid one."""
    from core.world.model import Path, Pose
    from core.planning import PlanningProblem, path_is_valid, plan, rrpc

    problem = PlanningProblem.from_project(project, seed=7, timeout=20.0)
    result = plan(problem, "rrt")
    if result.found:
        path = rrpc(problem, result.path).path
        if path_is_valid(project.world, project.robot, path):
            return path
    print("planning did not find a path:", result.stop_reason)
    r = project.robot
    return Path([r.start, Pose(1.0, 6.5, 0.0), Pose(3.5, 6.5, 0.0), Pose(3.5, 1.5, 0.0),
                 Pose(6.5, 1.5, 0.0), Pose(6.5, 7.0, 0.0), r.goal])


def pump(app, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.processEvents()
        time.sleep(0.01)


def main() -> int:
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from core.session.engine import MobileRobotEngine

    app = QApplication([sys.argv[0]])
    engine = MobileRobotEngine()
    settings = QSettings(os.path.join(os.environ["XDG_CONFIG_HOME"], "s.ini"), QSettings.Format.IniFormat)
    w = MainWindow(engine, settings, auto_rotate=False)
    w.resize(1360, 900)
    w.show()
    w.open_project(os.path.join(ROOT, "projects", "room.mrp"), confirm=False)
    pump(app, 0.3)
    path = planned_path(engine.project)
    print(f"path: {len(path.configurations)} configurations, {path.length():.2f} m")
    engine.set_path(path)
    pump(app, 0.3)
    sim = w.sim_control.simulation()
    w.sim_control.set_frame(int(len(sim) * 0.42))
    w.view.gl.setCameraPosition(elevation=42, azimuth=-68)
    pump(app, 0.5)
    out = os.path.join(ROOT, "docs", "img")
    os.makedirs(out, exist_ok=True)
    w.grab().save(os.path.join(out, "studio-main.png"))
    # the differential robot's project: an L-shaped (non-convex) block, turn-then-drive path
    w.open_project(os.path.join(ROOT, "projects", "differential.mrp"), confirm=False)
    pump(app, 0.3)
    dpath = planned_path(engine.project)
    engine.set_path(dpath)
    pump(app, 0.3)
    w.view.set_auto_rotate(False)
    w.view.reset_camera()
    w.view.gl.setCameraPosition(elevation=48, azimuth=-100)
    w.sim_control.set_frame(int(len(w.sim_control.simulation()) * 0.6))
    pump(app, 0.5)
    w.view.grab().save(os.path.join(out, "studio-differential.png"))
    engine._dirty = False
    w.open_project(os.path.join(ROOT, "projects", "room.mrp"), confirm=False)
    engine.set_path(path)
    pump(app, 0.3)
    d = w.show_project_info()
    d.resize(520, 640)
    tree = d.tree
    for i in range(tree.topLevelItemCount()):
        if tree.topLevelItem(i).text(0) == "Blocks":
            tree.topLevelItem(i).setExpanded(True)
            tree.topLevelItem(i).child(0).setExpanded(True)
    pump(app, 0.3)
    d.grab().save(os.path.join(out, "studio-project-info.png"))
    engine._dirty = False  # nothing to ask on exit
    w.close()
    print("wrote", os.path.join(out, "studio-main.png"), "and studio-project-info.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
