"""Telemetry you can look at: per drive, the demanded and actual position and velocity over
time and the following error (pyqtgraph), from :class:`canopen.telemetry.DriveTelemetry`.

The Command editor feeds it from the live pose feed during a run (a simulated robot's drives
report demand and actual; on a bus the actual positions of the feed, velocity derived) and
*Export CSV…* writes the samples beside the bus trace (``trace.asc`` -> ``trace-telemetry.csv``).
"""
from __future__ import annotations

import time

import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QComboBox, QFileDialog, QHBoxLayout, QLabel, QPushButton, QVBoxLayout, QWidget

from canopen.errors import CanOpenError
from core.world.storage import atomic_write, check_output
from core.world.text import clean
from canopen.telemetry import DriveTelemetry, TelemetrySampler, default_csv_path

_DEMAND = pg.mkPen((90, 90, 90), width=1.5, style=Qt.PenStyle.DashLine)
_ACTUAL = pg.mkPen((30, 110, 220), width=2)
_ERROR = pg.mkPen((210, 60, 40), width=2)


class TelemetryPlot(QWidget):
    """Three plots of the drive chosen in the box (or of every drive, a row each): position
    (demand dashed, actual), velocity (demand dashed, actual), following error.  ``telemetry``
    is the data; :meth:`refresh` redraws."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.telemetry = DriveTelemetry()
        self.trace_path: str | None = None      # the bus trace the CSV goes beside
        self.trace_source = None                # or a callable that names it (the bus monitor's last recording)
        self._robot = None                      # a simulated robot sampled directly (demand and actual)
        self._sampler: TelemetrySampler | None = None
        self._nodes: list[int] = []
        self._t0 = 0.0
        self._period = 0.025
        self._k = 0
        self.graphics = pg.GraphicsLayoutWidget()
        self.graphics.setBackground("w")
        self.summary = QLabel("no samples yet: run a script that moves the drives")
        self.summary.setTextFormat(Qt.TextFormat.PlainText)
        self.btn_export = QPushButton("Export CSV…")
        self.btn_export.setToolTip("write the samples as CSV (beside the bus trace, if one was recorded)")
        self.btn_export.clicked.connect(self.export_dialog)
        self.drive_combo = QComboBox()
        self.drive_combo.setToolTip("the drive to plot")
        self.drive_combo.currentIndexChanged.connect(self._on_drive_chosen)
        top = QHBoxLayout()
        top.addWidget(QLabel("Drive"))
        top.addWidget(self.drive_combo)
        top.addWidget(self.summary, 1)
        top.addWidget(self.btn_export)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(top)
        lay.addWidget(self.graphics, 1)
        self._curves: dict[int, dict[str, pg.PlotDataItem]] = {}
        self._count = -1

    # ------------------------------------------------------------------ data
    def start(self, nodes, robot=None, period_s: float = 0.025) -> None:
        """A new run: forget the samples, one row of plots per drive in ``nodes``.  With
        ``robot`` (a SimulatedRobot) :meth:`sample` reads its drives' demand and actual; else
        :meth:`add_counts` takes the live feed's actual positions, ``period_s`` apart."""
        self.stop()
        self.telemetry = DriveTelemetry(nodes)
        self._nodes, self._robot, self._period, self._k = list(nodes), robot, period_s, 0
        self._t0 = time.monotonic()
        self.drive_combo.blockSignals(True)
        self.drive_combo.clear()
        for n in self._nodes:
            self.drive_combo.addItem(f"drive {n}", [n])
        if len(self._nodes) > 1:
            self.drive_combo.addItem("all drives", list(self._nodes))
        self.drive_combo.blockSignals(False)
        self._build(self._nodes[:1])
        if robot is not None:                   # a thread, 10 ms apart: smooth curves whatever the GUI does
            nodes_now = list(self._nodes)
            batch = getattr(robot, "telemetries", None)   # drives in a child process: one request
            read = (lambda: batch(nodes_now)) if batch else (lambda: {n: robot[n].telemetry() for n in nodes_now})
            # drives in a child process say how often a request is worth it (each one wakes a thread here)
            period = getattr(robot, "telemetry_period", 0.01)
            self._sampler = TelemetrySampler(read, self.telemetry, period).start()
        self.refresh()

    def stop(self) -> None:
        """The run is over: stop sampling (the samples stay)."""
        if self._sampler is not None:
            self._sampler.stop()
            self._sampler = None

    def show_drives(self, nodes) -> None:
        """Plot these drives (a row each)."""
        i = self.drive_combo.findData(list(nodes))
        if i >= 0:
            self.drive_combo.setCurrentIndex(i)

    def _on_drive_chosen(self, index: int) -> None:
        nodes = self.drive_combo.itemData(index)
        if nodes:
            self._build(nodes)
            self._count = -1
            self.refresh()

    def add_counts(self, counts, t: float | None = None) -> None:
        """One sample of the live feed (the drives' actual positions, in ``nodes`` order), now."""
        if self._robot is not None or len(counts) != len(self._nodes):
            return
        self.telemetry.add_positions(time.monotonic() - self._t0 if t is None else t, dict(zip(self._nodes, counts)))

    def _build(self, nodes: list[int]) -> None:
        self.graphics.clear()
        self._curves = {}
        for row, n in enumerate(nodes):
            pos = self.graphics.addPlot(row=row, col=0, title=f"drive {n}: position [counts]")
            vel = self.graphics.addPlot(row=row, col=1, title="velocity [counts/s]")
            err = self.graphics.addPlot(row=row, col=2, title="following error [counts]")
            for p in (pos, vel, err):
                p.showGrid(x=True, y=True, alpha=0.25)
                p.setLabel("bottom", "time [s]")
                p.getAxis("left").setWidth(52)
            if row == 0:
                pos.addLegend(offset=(4, 4))
                vel.addLegend(offset=(4, 4))
            self._curves[n] = {
                "demand_position": pos.plot(pen=_DEMAND, name="demanded"),
                "actual_position": pos.plot(pen=_ACTUAL, name="actual"),
                "demand_velocity": vel.plot(pen=_DEMAND, name="demanded"),
                "actual_velocity": vel.plot(pen=_ACTUAL, name="actual"),
                "following_error": err.plot(pen=_ERROR),
            }
            for p in (vel, err):
                p.setXLink(pos)

    def refresh(self) -> None:
        """Redraw (cheap when nothing was added)."""
        count = len(self.telemetry)
        if count == self._count:
            return
        self._count = count
        for n, curves in self._curves.items():
            for key, curve in curves.items():
                curve.setData(*self.telemetry.series(n, key))
        if count:
            errors = {n: self.telemetry.max_following_error(n) for n in self._curves}
            shown = ", ".join(f"drive {n} {e:.0f}" for n, e in errors.items() if e is not None)
            self.summary.setText(f"{count} samples" + (f"; largest following error: {shown} counts" if shown else
                                                       "; demand unknown on this bus (actual positions only)"))

    # ------------------------------------------------------------------ export
    def default_csv_path(self) -> str:
        trace = self.trace_source() if self.trace_source is not None else self.trace_path
        return default_csv_path(trace or self.trace_path)

    def export_csv(self, path: str) -> str:
        """Write the CSV through the project's output rule (a regular file or a new one, symlinks
        followed, never a FIFO, device or folder) and atomically; returns the path written."""
        target = check_output(path, "telemetry CSV")
        atomic_write(target, self.telemetry.csv_text().encode("utf-8"))
        return str(target)

    def export_dialog(self) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Export telemetry", self.default_csv_path(), "CSV (*.csv)")
        if not name:
            return
        try:
            written = self.export_csv(name)
        except (CanOpenError, OSError) as e:
            self.summary.setText(clean(e) if not isinstance(e, OSError) or not e.strerror
                                 else f"cannot write {clean(name)}: {clean(e.strerror)}")
            return
        self.summary.setText(f"{len(self.telemetry)} samples written to {written}")
