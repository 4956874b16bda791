"""The engine's events as a Qt signal, delivered on the GUI thread.

``core.session.engine.MobileRobotEngine`` knows nothing of Qt; every window that shows the model
connects to ``EngineBridge.changed(event)`` instead of subscribing to the engine directly, so
that an event emitted from a worker thread still reaches the widgets on the GUI thread.
"""
from __future__ import annotations

from PySide6.QtCore import QObject, Qt, Signal

from core.session.engine import MobileRobotEngine


class EngineBridge(QObject):
    changed = Signal(str)  # "project", "world", "path", "saved", "dirty"
    _relay = Signal(str)

    def __init__(self, engine: MobileRobotEngine, parent: QObject | None = None):
        super().__init__(parent)
        self.engine = engine
        self._relay.connect(self.changed, Qt.ConnectionType.QueuedConnection)
        self._unsubscribe = engine.subscribe(self._relay.emit)
        self.destroyed.connect(lambda *_: self._unsubscribe())


_bridges: dict[int, EngineBridge] = {}


def bridge_for(engine: MobileRobotEngine) -> EngineBridge:
    """The one bridge of ``engine`` (created on first use, on the GUI thread)."""
    b = _bridges.get(id(engine))
    if b is None or b.engine is not engine:
        b = _bridges[id(engine)] = EngineBridge(engine)
    return b
