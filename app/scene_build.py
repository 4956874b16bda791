"""The 3D scene built off the GUI thread, with a progress bar and Cancel (issue 24, item 4).

:func:`app.scene.world_meshes` (numpy and shapely: the floor's and the wall's triangulation,
every block's prism, the merged mesh, the outlines) runs in a worker thread; the GUI thread only
makes the GL items from the finished meshes.  A build that a newer one replaces, or that the
user cancels, stops at its next check (every 1 % of the blocks).  Small worlds
(``View3D.sync_vertices``) are built at once, as before: they take milliseconds.
"""
from __future__ import annotations

import threading

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import QFrame, QHBoxLayout, QLabel, QProgressBar, QPushButton

from . import scene


class SceneBuild(QObject):
    """One build of a world's meshes in a thread; ``finished(result)`` in the GUI thread gives
    :class:`app.scene.WorldMeshes`, or None when cancelled; ``progress(done, total)`` as it goes."""

    progress = Signal(int, int)
    finished = Signal(object)

    def __init__(self, world, parent: QObject | None = None, **kwargs):
        super().__init__(parent)
        self._cancel = threading.Event()
        self.cancelled = False
        self.thread_id: int | None = None  # where the meshes were computed (the tests look)
        self._thread = threading.Thread(target=self._run, args=(world, kwargs), name="scene-build", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()
        self.cancelled = True

    def wait(self, timeout: float | None = None) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _run(self, world, kwargs) -> None:
        self.thread_id = threading.get_ident()
        result = None
        try:
            result = scene.world_meshes(world, progress=self._emit_progress, cancelled=self._cancel.is_set, **kwargs)
        except scene.BuildCancelled:
            result = None
        except Exception as e:  # never lost in the thread: the view shows it
            result = e
        try:
            self.finished.emit(result)
        except RuntimeError:  # the view was closed meanwhile
            pass

    def _emit_progress(self, done: int, total: int) -> None:
        try:
            self.progress.emit(done, total)
        except RuntimeError:
            self._cancel.set()


class BuildProgress(QFrame):
    """The strip over the view while a scene builds: what, how far, and Cancel."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setObjectName("buildProgress")
        self.setStyleSheet("QFrame#buildProgress { background: rgba(0, 0, 0, 170); border-radius: 4px; }"
                           " QLabel { color: #f4f4f4; }")
        lay = QHBoxLayout(self)
        lay.setContentsMargins(8, 4, 8, 4)
        self.label = QLabel("Building the scene\u2026", self)
        self.bar = QProgressBar(self)
        self.bar.setRange(0, 100)
        self.bar.setFixedWidth(180)
        self.bar.setTextVisible(True)
        self.cancel_button = QPushButton("Cancel", self)
        self.cancel_button.setCursor(Qt.CursorShape.ArrowCursor)
        lay.addWidget(self.label)
        lay.addWidget(self.bar)
        lay.addWidget(self.cancel_button)
        self.hide()

    def show_progress(self, done: int, total: int, blocks: int) -> None:
        pct = int(100 * done / total) if total else 0
        self.bar.setValue(pct)
        self.label.setText(f"Building the scene\u2026 {blocks} blocks")
        self.adjustSize()
        self.show()
        self.raise_()
