"""Windows that fit the screen and come back as they were left (QSettings).

Every top-level window of the studio calls :func:`fit_to_screen` with the size it would like
and :func:`restore_state` / :func:`save_state` with its own key: geometry, a main window's
docks and toolbars, and every *named* ``QSplitter`` inside it.  A restored geometry is clamped
to the screen as well (a window saved on a larger monitor must not open cut off).
"""
from __future__ import annotations

from PySide6.QtCore import QSettings
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QMainWindow, QSplitter, QWidget

ORGANIZATION = "MobileRobotStudio"
APPLICATION = "Mobile Robot Studio"
#: room left for the window manager's title bar and borders, and a panel or task bar
FRAME_MARGIN = (16, 48)


def default_settings() -> QSettings:
    return QSettings(ORGANIZATION, APPLICATION)


def settings_for(parent) -> QSettings:
    """The studio's settings (the main window's, so tests can give their own), else the user's."""
    s = getattr(parent, "settings", None)
    return s if isinstance(s, QSettings) else default_settings()


def _available(widget: QWidget):
    screen = widget.screen() if widget.screen() is not None else QGuiApplication.primaryScreen()
    return screen.availableGeometry() if screen is not None else None


def fit_to_screen(widget: QWidget, width: int | None = None, height: int | None = None) -> None:
    """Resize ``widget`` to ``width`` x ``height`` (default: its size), but never larger than
    the screen's available area, and move it onto the screen."""
    avail = _available(widget)
    if widget.isMaximized() or widget.isFullScreen():
        return
    w = width if width is not None else widget.width()
    h = height if height is not None else widget.height()
    if avail is None:
        widget.resize(w, h)
        return
    if widget.layout() is not None:
        widget.layout().activate()  # before the first show the hint is not computed yet
    least = widget.minimumSizeHint().expandedTo(widget.minimumSize())  # smaller would cut it
    w = max(least.width(), min(w, avail.width() - FRAME_MARGIN[0]))
    h = max(least.height(), min(h, avail.height() - FRAME_MARGIN[1]))
    widget.resize(w, h)
    x = min(max(widget.x(), avail.x()), avail.x() + avail.width() - w - FRAME_MARGIN[0])
    y = min(max(widget.y(), avail.y()), avail.y() + avail.height() - h - FRAME_MARGIN[1])
    widget.move(max(avail.x(), x), max(avail.y(), y))


def _splitters(widget: QWidget) -> list[QSplitter]:
    return [s for s in widget.findChildren(QSplitter) if s.objectName()]


def save_state(widget: QWidget, key: str, settings: QSettings | None = None) -> None:
    s = settings if settings is not None else default_settings()
    s.setValue(f"{key}/geometry", widget.saveGeometry())
    if isinstance(widget, QMainWindow):
        s.setValue(f"{key}/state", widget.saveState())
    for sp in _splitters(widget):
        s.setValue(f"{key}/splitter/{sp.objectName()}", sp.saveState())
    s.sync()


def restore_state(widget: QWidget, key: str, settings: QSettings | None = None) -> bool:
    """Restore what :func:`save_state` stored (True when there was a geometry); the result is
    clamped to the screen."""
    s = settings if settings is not None else default_settings()
    geo = s.value(f"{key}/geometry")
    restored = geo is not None and widget.restoreGeometry(geo)
    if isinstance(widget, QMainWindow):
        state = s.value(f"{key}/state")
        if state is not None:
            widget.restoreState(state)
    for sp in _splitters(widget):
        st = s.value(f"{key}/splitter/{sp.objectName()}")
        if st is not None:
            sp.restoreState(st)
    fit_to_screen(widget)
    return bool(restored)


__all__ = ["ORGANIZATION", "APPLICATION", "default_settings", "settings_for", "fit_to_screen", "save_state", "restore_state"]
