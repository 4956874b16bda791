"""Screenshots of the robot link in the studio for docs/robot.md: docs/img/robot-link-running.png
(a job running on a control unit with simulated drives: the live robot and its track, the link
in the status bar, the E-STOP button) and docs/img/robot-link-send.png (the Send to robot dialog).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python scripts/screenshot_robot_link.py
"""
from __future__ import annotations

import os
import sys

from _shots import ROOT, img_dir, pump, settings as shot_settings


def main() -> int:
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from app.robot_link import SendToRobotDialog
    from core.robot.server import RobotServer
    from core.session.engine import MobileRobotEngine
    from core.world.project import read_project

    room = os.path.join(ROOT, "projects", "room.mrp")
    token = b"screenshot-token-0123456789abcdef"
    tf = os.path.join(os.environ["XDG_CONFIG_HOME"], "token")
    with open(tf, "wb") as f:
        f.write(token)
    os.chmod(tf, 0o600)
    server = RobotServer(read_project(room), simulate=[1, 2, 3], token=token, time_scale=4.0,
                         keepalive_timeout=5.0).start()
    app = QApplication([sys.argv[0]])
    settings = shot_settings()
    w = MainWindow(MobileRobotEngine(), settings, auto_rotate=False)
    w.resize(1366, 768)
    w.move(0, 0)
    w.show()
    w.open_project(room, confirm=False)
    pump(app, 0.5)
    out = img_dir()
    d = SendToRobotDialog(w, server.url, tf, has_path=w.engine.project.path is not None)
    d.show()
    pump(app, 0.5)
    app.primaryScreen().grabWindow(0).save(os.path.join(out, "robot-link-send.png"))
    d.close()
    w.robot_link.start(server.url, tf, w.engine.project)
    pump(app, 120, until=lambda: server.job is not None and server.job.line and server.job.line > 300)
    w.view.gl.setCameraPosition(elevation=50, azimuth=-70)
    pump(app, 1.0)
    app.primaryScreen().grabWindow(0).save(os.path.join(out, "robot-link-running.png"))
    w.robot_link.estop()
    pump(app, 5, until=lambda: server.job.done.is_set())
    w.robot_link.disconnect()
    w.engine._dirty = False
    w.close()
    server.close()
    print("wrote", os.path.join(out, "robot-link-running.png"), "and robot-link-send.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
