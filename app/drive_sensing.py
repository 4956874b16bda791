"""*Simulation → Drive with sensing*: the drive-sense-re-plan loop (``core.drive.loop``) live.

The loop runs in a child process (``core.drive.worker.DriveProcess``: never in the GUI's
interpreter, so it does not compete for the GIL) on simulated CiA 402 drives over a virtual CAN
bus.  It paces itself to real time times the speed factor (or runs as fast as it can) and can
be paused and aborted at any time; an abort quick-stops the drives.  The child streams at most
about 30 snapshots a second (pose, scan hits, seen polygons and path when they change) and
every event; a reader thread keeps the latest under a lock and a GUI timer picks them up at
about 30 frames per second, so a fast run never floods the event loop.

The picture: the known map (grey), the blocks the map does not know (dashed red, the real
world), what the robot has seen (orange), the last scan's hits (blue dots), the previous plan
(faint dashed) and the current one (orange), the driven trajectory (red) and the robot.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QPen
from PySide6.QtWidgets import (QComboBox, QGraphicsPathItem, QHBoxLayout, QLabel, QMainWindow, QPlainTextEdit,
                               QPushButton, QSpinBox, QSplitter, QVBoxLayout, QWidget)

from core.drive.worker import DriveProcess, DriveThread, Snapshot  # noqa: F401  (Snapshot, DriveThread: re-exported)
from core.session.engine import MobileRobotEngine
from core.world.model import Path

from . import messages
from .rrt_plot import WorldPlot, polygon_path

#: speed factors offered (simulated seconds per wall-clock second); 0 = as fast as possible
SPEEDS = (("1x (real time)", 1.0), ("2x", 2.0), ("5x", 5.0), ("10x", 10.0), ("as fast as possible", 0.0))

#: the worker the window runs (``core.drive.worker``: a child process; ``DriveThread`` for comparison)
DriveWorker = DriveProcess


class PointsItem(pg.GraphicsObject):
    """Points drawn as dots of a few pixels (the last scan's hits): one ``drawPoints`` of a
    polygon filled straight from the numpy array.  A ``pg.ScatterPlotItem`` rebuilt its spots on
    every frame of a drive (~2 ms per frame on the GUI thread, bench/bench_drive_gui.py)."""

    def __init__(self, color: str, size: float = 3.0):
        super().__init__()
        self._pen = QPen(QColor(color))
        self._pen.setWidthF(size)
        self._pen.setCosmetic(True)
        self._pen.setCapStyle(Qt.PenCapStyle.RoundCap)
        self._poly = pg.functions.create_qpolygonf(0)
        self._rect = QRectF()
        self.data = np.zeros((0, 2))

    def setData(self, x, y) -> None:  # noqa: N802 - the pyqtgraph items' name
        xy = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)]) if len(x) else np.zeros((0, 2))
        self.prepareGeometryChange()
        self.data = xy
        self._poly = pg.functions.create_qpolygonf(len(xy))
        if len(xy):
            pg.functions.ndarray_from_qpolygonf(self._poly)[:] = xy
            x0, y0 = xy.min(axis=0)
            x1, y1 = xy.max(axis=0)
            self._rect = QRectF(x0, y0, max(x1 - x0, 1e-9), max(y1 - y0, 1e-9))
        else:
            self._rect = QRectF()
        self.informViewBoundsChanged()
        self.update()

    def boundingRect(self) -> QRectF:  # noqa: N802 - Qt override
        if self._rect.isNull():
            return QRectF()
        px = self.pixelLength(pg.Point(1, 0)) or 0.0     # room for the dots' radius
        pad = self._pen.widthF() * (px or 0.0)
        return self._rect.adjusted(-pad, -pad, pad, pad)

    def dataBounds(self, ax, frac=1.0, orthoRange=None):  # noqa: N802 - pyqtgraph's auto-range
        if not len(self.data):
            return None, None
        return float(self.data[:, ax].min()), float(self.data[:, ax].max())

    def paint(self, p, *args) -> None:
        if len(self.data):
            p.setPen(self._pen)
            p.drawPoints(self._poly)


class DriveSensingWindow(QMainWindow):
    """Drive the engine's project with sensing: start, pause/resume, abort; a live picture and a log."""

    #: emitted on the GUI thread when a run ends (the DriveResult, or None after an error)
    finished = Signal(object)
    #: the worker class (bench/bench_drive_gui.py compares DriveProcess with DriveThread)
    worker_class = DriveProcess

    def __init__(self, engine: MobileRobotEngine, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("Drive with sensing")
        self.resize(1300, 720)
        self.engine = engine
        self.worker: DriveWorker | None = None
        self.result = None
        self._shown_seq = -1
        self._previous_path: Path | None = None
        self._current_path: Path | None = None
        self._build_ui()
        self._unsubscribe = engine.subscribe(lambda ev: self.load_world())
        self.timer = QTimer(self)
        self.timer.setInterval(33)
        self.timer.timeout.connect(self._poll)
        self.load_world()

    # -------------------------------------------------------------- UI
    def _build_ui(self) -> None:
        central = QWidget(self)
        lay = QVBoxLayout(central)
        bar = QHBoxLayout()
        self.start_button = QPushButton("Start")
        self.pause_button = QPushButton("Pause")
        self.abort_button = QPushButton("Abort")
        for b, slot in ((self.start_button, self.start), (self.pause_button, self.toggle_pause),
                        (self.abort_button, self.abort)):
            b.clicked.connect(slot)
            bar.addWidget(b)
        bar.addWidget(QLabel("Seed"))
        self.seed_box = QSpinBox()
        self.seed_box.setRange(0, 1_000_000)
        self.seed_box.setValue(1)
        bar.addWidget(self.seed_box)
        bar.addWidget(QLabel("Speed"))
        self.speed_box = QComboBox()
        for label, value in SPEEDS:
            self.speed_box.addItem(label, value)
        self.speed_box.setCurrentIndex(3)
        bar.addWidget(self.speed_box)
        bar.addStretch(1)
        self.state_label = messages.plain_label("ready")
        bar.addWidget(self.state_label)
        lay.addLayout(bar)
        split = QSplitter(Qt.Orientation.Horizontal)
        self.plot = WorldPlot("", show_tree=False)
        split.addWidget(self.plot)
        self.log = QPlainTextEdit()
        self.log.setReadOnly(True)
        self.log.setMaximumBlockCount(5000)
        split.addWidget(self.log)
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 1)
        split.setSizes([900, 380])
        lay.addWidget(split, 1)
        self.setCentralWidget(central)
        # overlays
        self.unknown_items: list = []
        self.seen_items: list = []
        self.hits_item = PointsItem("#1f5fbf", 3.0)
        self.hits_item.setZValue(4)
        self.plot.addItem(self.hits_item)
        self.trajectory_item = pg.PlotCurveItem(pen=pg.mkPen("#d02020", width=2))
        self.trajectory_item.setZValue(7)
        self.plot.addItem(self.trajectory_item)
        self._set_buttons(running=False)

    def _set_buttons(self, running: bool) -> None:
        self.start_button.setEnabled(not running)
        self.pause_button.setEnabled(running)
        self.abort_button.setEnabled(running)
        self.seed_box.setEnabled(not running)
        self.speed_box.setEnabled(not running)
        if not running:
            self.pause_button.setText("Pause")

    def load_world(self) -> None:
        if self.worker is not None and self.worker.is_alive():
            return
        project = self.engine.project
        world = project.world
        self.plot.set_world(world.known_world())
        for it in self.unknown_items:
            self.plot.removeItem(it)
        self.unknown_items = []
        for b in world.blocks:
            if b.known or len(b.points) < 3:
                continue
            pen = QPen(QColor("#b03030"))
            pen.setCosmetic(True)
            pen.setWidthF(2)
            pen.setStyle(Qt.PenStyle.DashLine)
            item = QGraphicsPathItem(polygon_path(b.points))
            item.setPen(pen)
            item.setBrush(QBrush(Qt.BrushStyle.NoBrush))
            item.setZValue(3)
            item.setToolTip(f"{b.name} (not on the map)")
            self.plot.addItem(item)
            self.unknown_items.append(item)
        robot = project.robot
        self.plot.set_endpoints(robot, robot.start, robot.goal)
        self.plot.show_robot(robot, robot.start)

    def _set_seen(self, polygons) -> None:
        for it in self.seen_items:
            self.plot.removeItem(it)
        self.seen_items = []
        for pts in polygons:
            item = QGraphicsPathItem(polygon_path(pts))
            item.setBrush(QBrush(QColor(230, 140, 40, 130)))
            pen = QPen(QColor("#c06000"))
            pen.setCosmetic(True)
            item.setPen(pen)
            item.setZValue(2)
            self.plot.addItem(item)
            self.seen_items.append(item)

    # -------------------------------------------------------------- actions
    def start(self) -> None:
        if self.worker is not None and self.worker.is_alive():
            return
        project = self.engine.project.copy()
        self.load_world()
        self.log.clear()
        self._set_seen([])
        self.hits_item.setData([], [])
        self.trajectory_item.setData([], [])
        self.plot.set_raw_path(None)
        self.plot.set_optimised_path(None)
        self._previous_path = self._current_path = None
        self._shown_seq = -1
        self.result = None
        self.worker = self.worker_class(project, self.seed_box.value(), float(self.speed_box.currentData()))
        self.worker.start()
        self.state_label.setText("running")
        self._set_buttons(running=True)
        self.timer.start()

    def toggle_pause(self) -> None:
        w = self.worker
        if w is None or not w.is_alive():
            return
        if self.pause_button.text() == "Pause":
            w.pause()
            self.pause_button.setText("Resume")
            self.state_label.setText("paused")
        else:
            w.resume()
            self.pause_button.setText("Pause")
            self.state_label.setText("running")

    def abort(self) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.worker.abort()
            self.state_label.setText("aborting: stopping the drives")

    def is_running(self) -> bool:
        return self.worker is not None and self.worker.is_alive()

    # -------------------------------------------------------------- the timer
    def _poll(self) -> None:
        w = self.worker
        if w is None:
            self.timer.stop()
            return
        snap, events = w.take()
        for ev in events:
            self.log.appendPlainText(f"{ev.time:7.2f} s  {ev.kind:<8} {ev.message}")
        if snap.seq != self._shown_seq and snap.pose is not None:
            self._shown_seq = snap.seq
            robot = w.project.robot
            self.plot.show_robot(robot, snap.pose)
            hits = snap.hits
            self.hits_item.setData(hits[:, 0], hits[:, 1]) if len(hits) else self.hits_item.setData([], [])
            if len(snap.trajectory):
                self.trajectory_item.setData(snap.trajectory[:, 0], snap.trajectory[:, 1])
            if len(snap.seen) != len(self.seen_items) or snap.seen and self._seen_key != id(snap.seen[-1]):
                self._set_seen(snap.seen)
                self._seen_key = id(snap.seen[-1]) if snap.seen else None
            if snap.path is not None and snap.path is not self._current_path:
                self._previous_path, self._current_path = self._current_path, snap.path
                self.plot.set_raw_path(self._previous_path)
                self.plot.set_optimised_path(self._current_path)
            if not w.paused and self.state_label.text().startswith("running"):
                self.state_label.setText(f"running: {snap.time:.1f} s simulated")
        if not w.is_alive():
            self.timer.stop()
            self._finish()

    _seen_key = None

    def _finish(self) -> None:
        w = self.worker
        self.result = w.result
        if w.error:
            self.log.appendPlainText(f"error: {w.error}")
            self.state_label.setText("error")
        elif w.result is not None:
            r = w.result
            self._set_seen(r.seen_polygons)
            if r.trajectory:
                a = np.array([(p.x, p.y) for p in r.trajectory])
                self.trajectory_item.setData(a[:, 0], a[:, 1])
                self.plot.show_robot(w.project.robot, r.final_pose)
            self.log.appendPlainText(
                f"end: {r.message}; {r.replans} re-plans, {r.distance_m:.2f} m driven, "
                f"{r.sim_time_s:.1f} s simulated; drives {'stopped' if r.drives_stopped else 'NOT stopped'}")
            self.state_label.setText(r.stop_reason)
        self._set_buttons(running=False)
        self.finished.emit(self.result)

    def closeEvent(self, ev) -> None:
        if self.worker is not None and self.worker.is_alive():
            self.worker.abort()
            self.worker.join(10.0)
        self.timer.stop()
        try:
            self._unsubscribe()
        except Exception:
            pass
        super().closeEvent(ev)


def save_screenshot(widget, path) -> str | None:
    """Save a picture of ``widget`` to ``path`` by the one rule for pictures
    (:func:`app.image_file.save_image`: regular files only, a link's target written, atomically);
    None when it was written, else the message (path cleaned)."""
    from core.world.text import clean

    from .image_file import save_image

    try:
        save_image(widget.grab(), path)
    except OSError as e:
        return f"cannot write the screenshot {clean(path)}: {clean(e.strerror or e)}"
    return None


def main(argv: list[str] | None = None) -> int:
    """``python -m app.drive_sensing PROJECT [--seed N] [--screenshot FILE.png]``: the window alone;
    with ``--screenshot`` it runs as fast as possible, saves a 1366x768 picture at the end and quits."""
    import argparse
    import sys

    from PySide6.QtWidgets import QApplication

    ap = argparse.ArgumentParser(prog="python -m app.drive_sensing")
    ap.add_argument("project")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--screenshot", default=None, metavar="FILE.png")
    args = ap.parse_args(argv)
    if args.screenshot is not None:
        from core.world.storage import PathRefused, check_output
        from core.world.text import clean

        try:  # the one output rule, before a run whose picture could not be written
            check_output(args.screenshot, "picture")
        except PathRefused as e:
            print(f"{ap.prog}: --screenshot {clean(args.screenshot)}: {e}", file=sys.stderr)
            return 2
    app = QApplication.instance() or QApplication(sys.argv[:1])
    from .qt_workarounds import collect_in_main_thread

    collect_in_main_thread().freeze()  # the start-up's objects out of every full collection
    engine = MobileRobotEngine()
    engine.open(args.project)
    w = DriveSensingWindow(engine)
    w.seed_box.setValue(args.seed)
    if args.screenshot:
        w.resize(1366, 768)
        w.speed_box.setCurrentIndex(len(SPEEDS) - 1)

        def save_and_quit():
            problem = save_screenshot(w, args.screenshot)
            if problem:
                print(f"{ap.prog}: {problem}", file=sys.stderr)
            app.exit(2 if problem else 0)

        def shot(_result):
            QTimer.singleShot(300, save_and_quit)

        w.finished.connect(shot)
        QTimer.singleShot(200, w.start)
    w.show()
    return app.exec()


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
