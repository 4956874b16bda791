"""Screenshots: docs/img/connection-dialog.png (Test listing three simulated drives) and
docs/img/telemetry.png (the Command editor's telemetry after a move of drives that reach half
the demanded speed: demand dashed, actual, following error).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python scripts/screenshot_connection_telemetry.py
"""
from __future__ import annotations

import os
import sys

from _shots import ROOT, img_dir, pump, settings as shot_settings


def main() -> int:
    from PySide6.QtWidgets import QApplication

    from app.command_editor.connection import ConnectionDialog
    from app.command_editor.window import CommandEditor
    from canopen.devices import SimulatedRobot
    from core.session.engine import MobileRobotEngine

    app = QApplication([sys.argv[0]])
    settings = shot_settings()
    out = img_dir()
    with SimulatedRobot((1, 2, 3), "virtual", "shot"):
        dlg = ConnectionDialog(settings)
        dlg.set_values("virtual", "shot", 500_000)
        dlg.show()
        dlg.test()
        pump(app, 60, lambda: not dlg.busy())
        pump(app, 0.3)
        dlg.grab().save(os.path.join(out, "connection-dialog.png"))
        dlg.close()

    engine = MobileRobotEngine()
    engine.open(os.path.join(ROOT, "projects", "room.mrp"))
    w = CommandEditor(engine)
    w.resize(1366, 768)
    w.show()
    w.set_text("# three drives, the third one held back to half the demanded speed\n"
               "Open virtual:robot\nDriveEnable 1\nDriveEnable 2\nDriveEnable 3\n"
               "DriveMove 1 8000 velocity 6000 acceleration 12000 nowait\n"
               "DriveMove 2 -5000 velocity 4000 acceleration 12000 nowait\n"
               "DriveMove 3 6000 velocity 6000 acceleration 12000 nowait\n"
               "DriveWaitTarget 1 20000\nDriveWaitTarget 2 20000\nDriveWaitTarget 3 20000\n")
    w._ensure_simulated_robot()
    w.simulated_robot[3].speed = 0.5
    w.telemetry_dock.show()
    w.telemetry_dock.raise_()
    w.run("simulated")
    pump(app, 90, lambda: not w.is_running())
    from PySide6.QtCore import Qt

    w.monitor_dock.hide()
    w.telemetry_dock.raise_()
    w.resizeDocks([w.telemetry_dock], [430], Qt.Orientation.Vertical)
    w.telemetry_plot.show_drives([3])
    pump(app, 0.8)
    w.grab().save(os.path.join(out, "telemetry.png"))
    w.shutdown()
    w.editor.document().setModified(False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
