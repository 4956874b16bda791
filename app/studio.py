"""``mobile-robot-studio [PROJECT]``: the desktop studio.

``run(argv)`` creates the QApplication, shows the main window and opens ``PROJECT`` (a ``.mrp``
file or an unpacked project folder).  A broken project is reported in a dialog with the
messages from ``core`` (``entry:line: message``) and the studio keeps running with a new
project.
"""
from __future__ import annotations

import argparse
import sys

from PySide6.QtWidgets import QApplication

from core.session.engine import MobileRobotEngine

from .qt_workarounds import collect_in_main_thread, share_gl_contexts
from .main_window import APPLICATION, ORGANIZATION, MainWindow, application_icon


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="mobile-robot-studio", description="Mobile Robot Studio: plan, simulate "
                                 "and drive a mobile robot in a pseudo-3D world.")
    ap.add_argument("project", nargs="?", help="a project to open (.mrp file or unpacked folder)")
    ap.add_argument("--no-rotate", action="store_true", help="do not auto-rotate the camera on opening")
    ap.add_argument("--no-intro", action="store_true", help="do not show the intro picture on start")
    return ap.parse_args(argv)


def intro():
    """The intro shown while the studio starts (as in the thesis), closed when the window shows."""
    from PySide6.QtCore import QRect, Qt
    from PySide6.QtGui import QColor, QFont, QLinearGradient, QPainter, QPixmap
    from PySide6.QtWidgets import QSplashScreen

    pm = QPixmap(520, 260)
    p = QPainter(pm)
    g = QLinearGradient(0, 0, 0, 260)
    g.setColorAt(0, QColor("#2b3442"))
    g.setColorAt(1, QColor("#161b22"))
    p.fillRect(pm.rect(), g)
    icon = application_icon()
    if not icon.isNull():
        icon.paint(p, QRect(30, 40, 96, 96))
    p.setPen(QColor("#f4f4f4"))
    f = QFont()
    f.setPointSize(22)
    f.setBold(True)
    p.setFont(f)
    p.drawText(QRect(145, 50, 360, 50), Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignVCenter, APPLICATION)
    f.setPointSize(10)
    f.setBold(False)
    p.setFont(f)
    p.setPen(QColor("#b8c4d4"))
    p.drawText(QRect(145, 100, 360, 60), Qt.AlignmentFlag.AlignLeft | Qt.TextFlag.TextWordWrap,
               "Path planning with RRT and RRPC in a pseudo-3D world, simulation, CANopen drives.")
    p.drawText(QRect(30, 210, 460, 30), Qt.AlignmentFlag.AlignLeft, "Checking the 3D device\u2026")
    p.end()
    s = QSplashScreen(pm)
    s.show()
    QApplication.processEvents()
    return s


def create(argv: list[str]) -> tuple[QApplication, MainWindow]:
    """The application and its shown main window, with ``PROJECT`` opened (if given)."""
    args = parse_args(argv)
    share_gl_contexts()
    app = QApplication.instance() or QApplication([sys.argv[0] if sys.argv else "mobile-robot-studio"])
    app.setOrganizationName(ORGANIZATION)
    app.setApplicationName(APPLICATION)
    app.setWindowIcon(application_icon())
    gc_guard = collect_in_main_thread()   # Qt objects of dead cycles are never destroyed in a worker thread
    splash = intro() if not args.no_intro else None
    engine = MobileRobotEngine()
    win = MainWindow(engine, auto_rotate=not args.no_rotate)
    win.show()
    if splash is not None:
        splash.finish(win)
    gc_guard.freeze()   # what lives now lives as long as the studio: no full collection walks it
    if args.project:
        win.open_project(args.project, confirm=False)
    return app, win  # type: ignore[return-value]


def run(argv: list[str]) -> int:
    try:
        app, win = create(argv)
    except SystemExit as e:  # argparse: --help or bad arguments
        return int(e.code or 0)
    win.raise_()
    return int(app.exec())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(run(sys.argv[1:]))
