"""Screenshots of the map import for the docs (1366 x 768): docs/img/import-map-dialog.png (the
World editor's Import map dialog on the TurtleBot3 world), docs/img/import-map-dxf.png (a DXF
floor plan's layers), docs/img/studio-imported-map.png (the imported map planned, in the 3D
view) and docs/img/studio-scene-building.png (a 20 000-block world building off the GUI thread).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python scripts/screenshot_maps.py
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
MAPS = os.path.join(ROOT, "tests", "data", "maps")
OUT = os.path.join(ROOT, "docs", "img")


def pump(app, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.processEvents()
        if until is not None and until():
            break
        time.sleep(0.01)


def main() -> int:
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from app.world_editor.import_dialog import ImportMapDialog, apply_import
    from core.planning import PlanningProblem, plan, optimise
    from core.session.engine import MobileRobotEngine
    from core.world import geometry as geo
    from core.world.maps.build import import_map, make_project
    from core.world.model import Block

    app = QApplication([sys.argv[0]])
    os.makedirs(OUT, exist_ok=True)
    engine = MobileRobotEngine()
    settings = QSettings(os.path.join(os.environ["XDG_CONFIG_HOME"], "s.ini"), QSettings.Format.IniFormat)
    w = MainWindow(engine, settings, auto_rotate=False)
    w.resize(1366, 768)
    w.show()
    w.open_project(os.path.join(ROOT, "projects", "room.mrp"), confirm=False)
    pump(app, 0.3)
    ed = w.open_tool("world_editor")
    ed.resize(1366, 768)
    pump(app, 0.5)
    dlg = ImportMapDialog(ed, robot=ed.doc.robot, path=os.path.join(MAPS, "turtlebot3_world", "map.yaml"))
    dlg.resize(1000, 600)
    dlg.show()
    pump(app, 30, until=lambda: not dlg.busy())
    pump(app, 0.3)
    dlg.grab().save(os.path.join(OUT, "import-map-dialog.png"))
    apply_import(ed, dlg.result_import, dlg.poses)
    dlg.close()
    pump(app, 0.5)
    ed.grab().save(os.path.join(OUT, "world-editor-imported-map.png"))
    dxf = ImportMapDialog(ed, robot=ed.doc.robot, path=os.path.join(MAPS, "dxf", "wipeout_door.dxf"))
    dxf.resize(1000, 600)
    dxf.show()
    pump(app, 30, until=lambda: not dxf.busy())
    pump(app, 0.3)
    dxf.grab().save(os.path.join(OUT, "import-map-dxf.png"))
    dxf.close()
    ed.stack.clear()
    ed.close()
    # the imported map in the studio, planned
    project = make_project(import_map(os.path.join(MAPS, "turtlebot3_world", "map.yaml")))
    problem = PlanningProblem.from_project(project, seed=3, max_iterations=20000, timeout=1e9)
    result = plan(problem)
    if result.found:
        project.path = optimise(problem, result.path, seed=3).path
    engine.set_project(project, dirty=False)
    engine._dirty = False
    pump(app, 1.0)
    w.view.reset_camera()
    w.view.gl.setCameraPosition(elevation=50, azimuth=-70)
    w.view.gl.opts["distance"] *= 0.45
    pump(app, 0.8)
    w.grab().save(os.path.join(OUT, "studio-imported-map.png"))
    # a big world building off the GUI thread: the progress bar and Cancel
    big = make_project(import_map(os.path.join(MAPS, "turtlebot3_world", "map.yaml")))
    big.world.wall.points = geo.rectangle(120, 120, (60, 60))
    big.world.blocks = [Block(name=f"b{i}", points=geo.square(0.25, (1 + (i % 140) * 0.85, 1 + (i // 140) * 0.85)))
                        for i in range(19600)]
    engine.set_project(big, dirty=False)
    engine._dirty = False
    pump(app, 2.0)
    w.grab().save(os.path.join(OUT, "studio-scene-building.png"))
    w.view.cancel_build()
    engine._dirty = False
    w.close()
    print("wrote", OUT)
    return 0


if __name__ == "__main__":
    sys.exit(main())
