"""*Tools -> Benchmark*: N seeds x the chosen planners on the open project, as ``mrs bench`` runs
them (``core.session.benchmark``: a process pool, off the GUI thread), with a progress bar, Cancel, a
table per planner and box plots; the runs export as CSV or JSON."""
from __future__ import annotations

import json
import threading

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import (QComboBox, QFileDialog, QFormLayout, QHBoxLayout, QHeaderView, QLabel, QListWidget,
                               QListWidgetItem, QMainWindow, QProgressBar, QPushButton, QSpinBox, QSplitter,
                               QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

from core.session.benchmark import BenchSettings, run_benchmark, settings_dict, summarise, to_csv
from core.world.project import atomic_write
from core.world.text import clean

from . import messages
from .window_state import fit_to_screen, restore_state, save_state, settings_for

#: what the box plot can show: label -> the run's field
METRICS = {"Planning time [s]": "plan_time_s", "Path length after RRPC [m]": "rrpc_length_m",
           "Configurations (tree size)": "configurations", "RRPC reduction [%]": "reduction_percent"}
COLUMNS = ("Planner", "Found", "Time [s]", "Length [m]", "Configurations", "RRPC −%")


class TitledAxis(pg.AxisItem):
    """A vertical axis whose title keeps clear of its tick labels.

    pyqtgraph (0.14) reserves 0.8 of the title's height beside the tick labels but draws the
    title ``NUDGE`` px outside the axis, over its full height: with a title font of more than
    about 25 px, or tick labels that just grew, the two touch or overlap.  This axis reserves the
    title's whole height plus ``GAP`` px."""

    NUDGE = 5   # AxisItem.resizeEvent places a left title this far left of the axis
    GAP = 6

    def _updateWidth(self):  # noqa: N802 - pyqtgraph's name
        super()._updateWidth()
        if self.orientation not in ("left", "right") or self.fixedWidth is not None:
            return
        if not (self.isVisible() and self.label.isVisible() and self.style["showValues"]):
            return
        h = self.label.boundingRect().height()
        w = self.maximumWidth() + max(0.0, h - self.NUDGE - 0.8 * h) + self.GAP
        self.setMaximumWidth(w)
        self.setMinimumWidth(w)


class BenchmarkWindow(QMainWindow):
    """``run()``, ``cancel()``, ``rows`` (one dict per run), ``summary``; ``finished(rows)``."""

    finished = Signal(object)

    def __init__(self, engine, parent: QWidget | None = None):
        super().__init__(parent)
        from core.planning import PLANNERS

        self.engine = engine
        self.setObjectName("Benchmark")
        self.setWindowTitle("Benchmark")
        self.settings = settings_for(parent)
        self.rows: list[dict] = []
        self.summary: dict = {}
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._progress = (0, 0)
        self._result: list[dict] | None = None
        self._error: str | None = None

        central = QWidget()
        self.setCentralWidget(central)
        root = QHBoxLayout(central)
        left = QWidget()
        form = QFormLayout(left)
        self.planner_list = QListWidget()
        for name in PLANNERS:
            item = QListWidgetItem(name)
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(Qt.CheckState.Checked)
            self.planner_list.addItem(item)
        self.planner_list.setMaximumHeight(90)
        form.addRow("Planners", self.planner_list)
        self.seeds_spin = QSpinBox()
        self.seeds_spin.setRange(1, 10_000)
        self.seeds_spin.setValue(10)
        form.addRow("Seeds (1 … N)", self.seeds_spin)
        self.iter_spin = QSpinBox()
        self.iter_spin.setRange(1, 10_000_000)
        self.iter_spin.setSingleStep(1000)
        self.iter_spin.setValue(BenchSettings.max_iterations)
        form.addRow("Max iterations", self.iter_spin)
        self.workers_spin = QSpinBox()
        self.workers_spin.setRange(0, 64)
        self.workers_spin.setSpecialValueText("one per core")
        form.addRow("Processes", self.workers_spin)
        self.run_button = QPushButton("Run")
        self.run_button.clicked.connect(self.run)
        self.cancel_button = QPushButton("Cancel")
        self.cancel_button.clicked.connect(self.cancel)
        buttons = QHBoxLayout()
        buttons.addWidget(self.run_button)
        buttons.addWidget(self.cancel_button)
        form.addRow(buttons)
        self.progress = QProgressBar()
        form.addRow(self.progress)
        self.csv_button = QPushButton("Export CSV…")
        self.csv_button.clicked.connect(lambda: self._export_dialog("csv"))
        self.json_button = QPushButton("Export JSON…")
        self.json_button.clicked.connect(lambda: self._export_dialog("json"))
        ex = QHBoxLayout()
        ex.addWidget(self.csv_button)
        ex.addWidget(self.json_button)
        form.addRow(ex)
        self.status = messages.plain_label("")
        self.status.setWordWrap(True)
        form.addRow(self.status)
        left.setMaximumWidth(340)

        right = QSplitter(Qt.Orientation.Vertical)
        right.setObjectName("results")
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        right.addWidget(self.table)
        plot_box = QWidget()
        pv = QVBoxLayout(plot_box)
        pv.setContentsMargins(0, 0, 0, 0)
        self.metric_combo = QComboBox()
        self.metric_combo.addItems(list(METRICS))
        self.metric_combo.currentIndexChanged.connect(lambda *_: self._draw_boxes())
        pv.addWidget(self.metric_combo)
        self.plot = pg.PlotWidget(background="w", axisItems={"left": TitledAxis("left")})
        self.plot.showGrid(x=False, y=True, alpha=0.2)
        pv.addWidget(self.plot, 1)
        right.addWidget(plot_box)
        right.setSizes([180, 360])
        root.addWidget(left)
        root.addWidget(right, 1)

        self._timer = QTimer(self)
        self._timer.setInterval(100)
        self._timer.timeout.connect(self._poll)
        fit_to_screen(self, 1100, 640)
        restore_state(self, "benchmark", self.settings)
        self._update_buttons()

    # ------------------------------------------------------------------ running
    def planners(self) -> list[str]:
        return [self.planner_list.item(i).text() for i in range(self.planner_list.count())
                if self.planner_list.item(i).checkState() == Qt.CheckState.Checked]

    def set_planners(self, names) -> None:
        for i in range(self.planner_list.count()):
            item = self.planner_list.item(i)
            item.setCheckState(Qt.CheckState.Checked if item.text() in names else Qt.CheckState.Unchecked)

    def bench_settings(self) -> BenchSettings:
        return BenchSettings(max_iterations=self.iter_spin.value())

    def is_running(self) -> bool:
        return self._thread is not None

    def run(self) -> bool:
        planners = self.planners()
        if self.is_running() or not planners:
            if not planners:
                self.status.setText("Choose at least one planner.")
            return False
        project = self.engine.project.copy()
        seeds, settings = self.seeds_spin.value(), self.bench_settings()
        workers = self.workers_spin.value() or None
        self._cancel = threading.Event()
        self._progress = (0, len(planners) * seeds)
        self._result, self._error = None, None

        def work():
            try:
                self._result = run_benchmark(project, planners, seeds, settings, workers=workers,
                                             progress=lambda d, t: setattr(self, "_progress", (d, t)),
                                             cancel=self._cancel)
            except Exception as e:  # shown, never a traceback
                self._error = f"{type(e).__name__}: {e}"

        self._thread = threading.Thread(target=work, name="benchmark", daemon=True)
        self._thread.start()
        self._timer.start()
        self.status.setText(f"Running {len(planners)} planner(s) × {seeds} seeds…")
        self._update_buttons()
        return True

    def cancel(self) -> None:
        if self.is_running():
            self._cancel.set()
            self.status.setText("Cancelling…")

    def _poll(self) -> None:
        done, total = self._progress
        self.progress.setRange(0, max(1, total))
        self.progress.setValue(done)
        if self._thread is None or self._thread.is_alive():
            return
        self._thread = None
        self._timer.stop()
        if self._error:
            self.status.setText(f"Benchmark failed: {self._error}")
        else:
            self.rows = self._result or []
            self.summary = summarise(self.rows) if self.rows else {}
            self._fill_table()
            self._draw_boxes()
            what = "cancelled after" if self._cancel.is_set() else "finished:"
            self.status.setText(f"Benchmark {what} {len(self.rows)} runs.")
        self._update_buttons()
        self.finished.emit(self.rows)

    def _update_buttons(self) -> None:
        running = self.is_running()
        self.run_button.setEnabled(not running)
        self.cancel_button.setEnabled(running)
        self.csv_button.setEnabled(not running and bool(self.rows))
        self.json_button.setEnabled(not running and bool(self.rows))

    # ------------------------------------------------------------------ results
    def _fill_table(self) -> None:
        self.table.setRowCount(len(self.summary))
        for r, (name, s) in enumerate(self.summary.items()):
            def med(key, fmt):
                return format(s[key]["median"], fmt) if s[key] else "–"
            vals = (name, f"{s['found']}/{s['runs']} ({100 * s['success_rate']:.0f} %)", med("plan_time_s", ".3f"),
                    med("path_length_m", ".2f"), med("configurations", ".0f"), med("reduction_percent", ".1f"))
            for c, v in enumerate(vals):
                item = QTableWidgetItem(v)
                item.setFlags(item.flags() & ~Qt.ItemFlag.ItemIsEditable)
                self.table.setItem(r, c, item)

    def table_text(self) -> list[list[str]]:
        return [[self.table.item(r, c).text() for c in range(self.table.columnCount())]
                for r in range(self.table.rowCount())]

    def box_values(self, field: str) -> dict[str, list[float]]:
        out: dict[str, list[float]] = {}
        for r in self.rows:
            if r.get(field) is not None:
                out.setdefault(r["planner"], []).append(float(r[field]))
        return out

    def _draw_boxes(self) -> None:
        """One box per planner: quartiles, the median line, whiskers to min and max, every run a dot."""
        self.plot.clear()
        field = METRICS[self.metric_combo.currentText()]
        data = self.box_values(field)
        names = list(self.summary) or list(data)
        ticks = []
        for i, name in enumerate(names):
            v = np.asarray(data.get(name, []), dtype=float)
            ticks.append((i, name))
            if not len(v):
                continue
            q1, med, q3 = np.percentile(v, [25, 50, 75])
            lo, hi = float(v.min()), float(v.max())
            w = 0.3
            pen = pg.mkPen("#2b5d9c", width=2)
            self.plot.addItem(pg.PlotCurveItem([i - w, i + w, i + w, i - w, i - w], [q1, q1, q3, q3, q1], pen=pen))
            self.plot.addItem(pg.PlotCurveItem([i - w, i + w], [med, med], pen=pg.mkPen("#d62728", width=3)))
            self.plot.addItem(pg.PlotCurveItem([i, i], [q3, hi], pen=pen))
            self.plot.addItem(pg.PlotCurveItem([i, i], [lo, q1], pen=pen))
            self.plot.addItem(pg.ScatterPlotItem(np.full(len(v), float(i)), v, size=5, brush="#55555588", pen=None))
        self.plot.getAxis("bottom").setTicks([ticks])
        self.plot.setLabel("left", self.metric_combo.currentText())
        self.plot.setXRange(-0.6, max(0.6, len(names) - 0.4))

    # ------------------------------------------------------------------ export
    def export_csv(self, filename) -> None:
        atomic_write(filename, to_csv(self.rows).encode())

    def export_json(self, filename) -> None:
        data = {"project": self.engine.project.name, "settings": settings_dict(self.bench_settings()),
                "runs": self.rows, "summary": self.summary}
        atomic_write(filename, json.dumps(data, indent=1).encode())

    def _export_dialog(self, kind: str) -> None:
        name, _ = QFileDialog.getSaveFileName(self, "Export the benchmark", f"benchmark.{kind}",
                                              f"{kind.upper()} (*.{kind});;All files (*)")
        if not name:
            return
        try:
            (self.export_csv if kind == "csv" else self.export_json)(name)
        except OSError as e:
            self.status.setText(f"Could not write {clean(name)}: {clean(e.strerror or e)}")
            return
        self.status.setText(f"Exported to {clean(name)}.")

    def closeEvent(self, event) -> None:  # noqa: N802
        self.cancel()
        if self._thread is not None:
            self._thread.join(10.0)
        save_state(self, "benchmark", self.settings)
        super().closeEvent(event)


__all__ = ["BenchmarkWindow", "METRICS"]
