"""Bus monitor: every frame the CAN server sends or receives, decoded as CANopen.

Frames arrive from the server's threads (``server.add_listener``) into a thread-safe deque;
a GUI timer moves them into the table model at a bounded rate, so a busy bus cannot freeze the
window.  A filter narrows the rows (service, node, COB-ID, text); *Record* writes every frame
to a trace file with python-can's writers (``.asc``, ``.log`` candump, ``.blf``, ``.csv``, ``.trc``).
"""
from __future__ import annotations

import collections
import datetime as _dt
import threading

from PySide6.QtCore import QAbstractTableModel, QModelIndex, QSortFilterProxyModel, Qt, QTimer
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (QCheckBox, QFileDialog, QHBoxLayout, QHeaderView, QLabel, QLineEdit,
                               QPushButton, QTableView, QVBoxLayout, QWidget)

from canopen.trace import TraceRecorder
from core.world.storage import check_output
from core.world.text import clean

try:
    from canopen.decode import classify, describe
except ImportError:  # pragma: no cover - the canopen package ships decode
    def classify(frame):
        return "CAN"

    def describe(frame):
        return str(frame)

COLUMNS = ("Time", "Dir", "COB-ID", "Service", "Node", "CANopen", "Data")
MAX_ROWS = 20000


class FrameModel(QAbstractTableModel):
    def __init__(self, parent=None):
        super().__init__(parent)
        self.rows: collections.deque = collections.deque()

    def rowCount(self, parent=QModelIndex()) -> int:  # noqa: N802
        return 0 if parent.isValid() else len(self.rows)

    def columnCount(self, parent=QModelIndex()) -> int:  # noqa: N802
        return len(COLUMNS)

    def headerData(self, section, orientation, role=Qt.ItemDataRole.DisplayRole):  # noqa: N802
        if role == Qt.ItemDataRole.DisplayRole and orientation == Qt.Orientation.Horizontal:
            return COLUMNS[section]
        return None

    def data(self, index, role=Qt.ItemDataRole.DisplayRole):
        if not index.isValid():
            return None
        row = self.rows[index.row()]
        if role == Qt.ItemDataRole.DisplayRole:
            return row[index.column()]
        if role == Qt.ItemDataRole.ForegroundRole:
            if row[3] == "EMCY" or "abort" in row[5].lower():
                return QColor("#c62828")
            if row[1] == "tx":
                return QColor("#1f4fbf")
        return None

    def append(self, rows: list[tuple]) -> None:
        if not rows:
            return
        overflow = len(self.rows) + len(rows) - MAX_ROWS
        if overflow > 0:
            self.beginResetModel()
            self.rows.extend(rows)
            for _ in range(overflow):
                self.rows.popleft()
            self.endResetModel()
            return
        first = len(self.rows)
        self.beginInsertRows(QModelIndex(), first, first + len(rows) - 1)
        self.rows.extend(rows)
        self.endInsertRows()

    def clear(self) -> None:
        self.beginResetModel()
        self.rows.clear()
        self.endResetModel()


class _Filter(QSortFilterProxyModel):
    def __init__(self, parent=None):
        super().__init__(parent)
        self.terms: list[str] = []

    def set_text(self, text: str) -> None:
        if hasattr(self, "beginFilterChange"):     # Qt >= 6.9
            self.beginFilterChange()
            self.terms = text.lower().split()
            self.endFilterChange()
        else:  # pragma: no cover - older Qt
            self.terms = text.lower().split()
            self.invalidateFilter()

    def filterAcceptsRow(self, row, parent) -> bool:  # noqa: N802
        if not self.terms:
            return True
        r = self.sourceModel().rows[row]
        hay = " ".join(str(c) for c in r).lower() + f" node{r[4]} 0x{r[2].lower()}"
        return all(t in hay for t in self.terms)


def frame_row(frame) -> tuple:
    ts = frame.timestamp or 0.0
    when = _dt.datetime.fromtimestamp(ts).strftime("%H:%M:%S.%f")[:-3] if ts else ""
    kind = classify(frame)
    node = frame.can_id & 0x7F if kind not in ("NMT", "SYNC", "TIME", "LSS", "CAN") else ""
    data = "RTR" if frame.rtr else " ".join(f"{b:02X}" for b in frame.data)
    return (when, frame.direction or "", f"{frame.can_id:03X}", kind, node, describe(frame), data)


class BusMonitor(QWidget):
    """Attach to a CanOpenServer with :meth:`attach`; frames show up within ``interval_ms``."""

    def __init__(self, parent: QWidget | None = None, interval_ms: int = 100):
        super().__init__(parent)
        self._pending: collections.deque = collections.deque(maxlen=MAX_ROWS)
        self._lock = threading.Lock()
        self._server = None
        self._recorder: TraceRecorder | None = None
        self.last_trace: str | None = None    # the file of the last recording (telemetry CSV goes beside it)
        self.frames_seen = 0
        self.model = FrameModel(self)
        self.proxy = _Filter(self)
        self.proxy.setSourceModel(self.model)
        self.table = QTableView()
        self.table.setModel(self.proxy)
        self.table.verticalHeader().hide()
        self.table.verticalHeader().setDefaultSectionSize(self.fontMetrics().height() + 4)
        self.table.setSelectionBehavior(QTableView.SelectionBehavior.SelectRows)
        self.table.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Interactive)
        self.table.horizontalHeader().setStretchLastSection(True)
        for col, width in enumerate((92, 30, 56, 74, 40, 330)):
            self.table.setColumnWidth(col, width)
        self.filter_edit = QLineEdit(placeholderText="Filter: e.g. SDO node1, 0x581, abort, heartbeat")
        self.filter_edit.setClearButtonEnabled(True)
        self.filter_edit.textChanged.connect(self.proxy.set_text)
        self.pause = QCheckBox("Pause")
        self.autoscroll = QCheckBox("Follow")
        self.autoscroll.setChecked(True)
        self.btn_clear = QPushButton("Clear")
        self.btn_clear.clicked.connect(self.clear)
        self.btn_record = QPushButton("Record…")
        self.btn_record.setCheckable(True)
        self.btn_record.clicked.connect(self._toggle_record)
        self.count_label = QLabel("0 frames")
        self.count_label.setTextFormat(Qt.TextFormat.PlainText)
        top = QHBoxLayout()
        top.addWidget(self.filter_edit, 1)
        for w in (self.pause, self.autoscroll, self.btn_clear, self.btn_record, self.count_label):
            top.addWidget(w)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addLayout(top)
        lay.addWidget(self.table)
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.drain)
        self.timer.start()

    # ------------------------------------------------------------------ server
    def attach(self, server) -> None:
        if self._server is server:
            return
        self.detach()
        self._server = server
        server.add_listener(self._on_frame)

    def detach(self) -> None:
        if self._server is not None:
            try:
                self._server.remove_listener(self._on_frame)
            except Exception:
                pass
            self._server = None

    def _on_frame(self, frame) -> None:  # any thread
        with self._lock:
            self._pending.append(frame)
            rec = self._recorder
        if rec is not None:
            rec(frame)

    def drain(self) -> int:
        """Move the frames received since the last call into the table (GUI thread)."""
        with self._lock:
            frames = list(self._pending)
            self._pending.clear()
        if not frames:
            return 0
        self.frames_seen += len(frames)
        self.count_label.setText(f"{self.frames_seen} frames" + (" ● rec" if self._recorder else ""))
        if self.pause.isChecked():
            return 0
        self.model.append([frame_row(f) for f in frames])
        if self.autoscroll.isChecked():
            self.table.scrollToBottom()
        return len(frames)

    def clear(self) -> None:
        self.model.clear()

    def rows(self, filtered: bool = True) -> list[tuple]:
        if not filtered:
            return list(self.model.rows)
        return [self.model.rows[self.proxy.mapToSource(self.proxy.index(r, 0)).row()]
                for r in range(self.proxy.rowCount())]

    # ------------------------------------------------------------------ recording
    def start_recording(self, filename: str) -> None:
        filename = str(check_output(filename, "trace"))  # never a FIFO (the open would block), device, folder
        rec = TraceRecorder(filename)     # CanOpenError with a clear message if it cannot
        with self._lock:
            self._recorder = rec
        self.last_trace = filename
        self.btn_record.setChecked(True)
        self.btn_record.setText("Stop recording")
        self.btn_record.setToolTip(f"recording to {filename}")

    def stop_recording(self) -> str | None:
        with self._lock:
            rec, self._recorder = self._recorder, None
        self.btn_record.setChecked(False)
        self.btn_record.setText("Record…")
        if rec is None:
            return None
        rec.close()
        return rec.filename

    def recording(self) -> bool:
        return self._recorder is not None

    def _toggle_record(self, checked: bool) -> None:
        if not checked:
            self.stop_recording()
            return
        name, _ = QFileDialog.getSaveFileName(self, "Record bus traffic", "trace.asc",
                                              "Vector ASC (*.asc);;candump log (*.log);;BLF (*.blf);;CSV (*.csv)")
        if not name:
            self.btn_record.setChecked(False)
            return
        try:
            self.start_recording(name)
        except Exception as e:
            self.btn_record.setChecked(False)
            self.count_label.setText(f"cannot record to {clean(name)}: {clean(e)}")

    def closeEvent(self, event) -> None:  # noqa: N802
        self.stop_recording()
        self.detach()
        super().closeEvent(event)
