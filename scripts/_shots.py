"""What the screenshot scripts share (``scripts/screenshot_*.py``): the repository on the path,
the xcb platform, a throw-away settings folder, an event pump that waits for a condition, the
studio's settings in that folder and the folder the images go to.

Importing this module sets the environment, so a script imports it before Qt or the app.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="mrs-shot-")


def pump(app, seconds: float, until=None) -> None:
    """Process events for up to ``seconds``, or until ``until()`` is true."""
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        app.processEvents()
        time.sleep(0.01)


def settings():
    """The studio's settings in the throw-away folder (an INI file)."""
    from PySide6.QtCore import QSettings

    return QSettings(os.path.join(os.environ["XDG_CONFIG_HOME"], "s.ini"), QSettings.Format.IniFormat)


def img_dir() -> str:
    """docs/img, made if missing."""
    out = os.path.join(ROOT, "docs", "img")
    os.makedirs(out, exist_ok=True)
    return out
