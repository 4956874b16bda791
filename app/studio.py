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

from core.engine import MobileRobotEngine

from .view3d import keep_none_alive, share_gl_contexts  # noqa: F401  (importing applies both)
from .main_window import APPLICATION, ORGANIZATION, MainWindow, application_icon


def parse_args(argv: list[str]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="mobile-robot-studio", description="Mobile Robot Studio: plan, simulate "
                                 "and drive a mobile robot in a pseudo-3D world.")
    ap.add_argument("project", nargs="?", help="a project to open (.mrp file or unpacked folder)")
    ap.add_argument("--no-rotate", action="store_true", help="do not auto-rotate the camera on opening")
    return ap.parse_args(argv)


def create(argv: list[str]) -> tuple[QApplication, MainWindow]:
    """The application and its shown main window, with ``PROJECT`` opened (if given)."""
    args = parse_args(argv)
    share_gl_contexts()
    app = QApplication.instance() or QApplication([sys.argv[0] if sys.argv else "mobile-robot-studio"])
    app.setOrganizationName(ORGANIZATION)
    app.setApplicationName(APPLICATION)
    app.setWindowIcon(application_icon())
    engine = MobileRobotEngine()
    win = MainWindow(engine, auto_rotate=not args.no_rotate)
    win.show()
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
