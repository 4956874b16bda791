"""A live table of the simulated robot's drives: NMT state, CiA 402 state, mode, position,
velocity and statusword (refreshed by a GUI timer while the panel is visible)."""
from __future__ import annotations

from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QHeaderView, QLabel, QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget

COLUMNS = ("Node", "NMT", "CiA 402 state", "Mode", "Position", "Velocity", "Statusword")


class DrivesPanel(QWidget):
    def __init__(self, robot_source, parent: QWidget | None = None, interval_ms: int = 200):
        """``robot_source()`` returns the SimulatedRobot, or the DrivesProcess of drives in a
        child process (or None when none is running)."""
        super().__init__(parent)
        self._source = robot_source
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setHorizontalHeaderLabels(COLUMNS)
        self.table.verticalHeader().hide()
        self.table.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        # sized to the contents when the rows change, not on every new value: ResizeToContents
        # measured every cell again on each setText (the panel's main cost during a run)
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.Interactive)
        header.setStretchLastSection(True)
        self.note = QLabel("No simulated robot yet: run a script on “Simulated robot”.")
        lay = QVBoxLayout(self)
        lay.setContentsMargins(2, 2, 2, 2)
        lay.addWidget(self.note)
        lay.addWidget(self.table)
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self.refresh)
        self.timer.start()

    def rows(self) -> list[tuple]:
        robot = self._source()
        if robot is None:
            return []
        from core.session.drives_process import DrivesGone, drive_rows

        if hasattr(robot, "rows"):        # drives in a child process: one request for the table
            try:
                return robot.rows()
            except DrivesGone:
                return []
        return drive_rows(robot)

    def refresh(self) -> None:
        if not self.isVisible():
            return
        rows = self.rows()
        if rows == getattr(self, "_shown", None):
            return
        widths = [max((len(str(row[c])) for row in rows), default=0) for c in range(len(COLUMNS))]
        known = getattr(self, "_widths", [0] * len(COLUMNS))
        resize = len(rows) != self.table.rowCount() or any(a > b for a, b in zip(widths, known))  # a longer text
        self._widths = [max(a, b) for a, b in zip(widths, known)]
        self._shown = rows
        self.note.setVisible(not rows)
        self.table.setRowCount(len(rows))
        for r, row in enumerate(rows):
            for c, value in enumerate(row):
                item = self.table.item(r, c)
                if item is None:
                    item = QTableWidgetItem()
                    self.table.setItem(r, c, item)
                if item.text() != str(value):
                    item.setText(str(value))
        if resize:
            for c in range(len(COLUMNS) - 1):     # (the last one stretches)
                self.table.resizeColumnToContents(c)
