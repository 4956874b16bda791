"""``PoseEditor``: x [m], y [m], theta [deg] of one configuration with its validity message
(Build RRT's start and goal)."""
from __future__ import annotations

import math

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QDoubleSpinBox, QGridLayout, QGroupBox, QLabel, QWidget

from core.world.model import Pose

from . import messages

INVALID_STYLE = "QDoubleSpinBox { background: #ffd6d6; color: #a00000; }"


class PoseEditor(QGroupBox):
    """x [m], y [m], theta [deg] of one configuration, with a validity message."""

    changed = Signal()

    def __init__(self, title: str, parent: QWidget | None = None):
        super().__init__(title, parent)
        lay = QGridLayout(self)
        lay.setContentsMargins(6, 4, 6, 4)
        self.x = self._spin(-1e4, 1e4, 3, 0.1, " m")
        self.y = self._spin(-1e4, 1e4, 3, 0.1, " m")
        self.theta = self._spin(-360, 360, 1, 5, " °")
        self.theta.setWrapping(True)
        for col, (name, w) in enumerate((("x", self.x), ("y", self.y), ("θ", self.theta))):
            lay.addWidget(QLabel(name), 0, 2 * col)
            lay.addWidget(w, 0, 2 * col + 1)
        self.message = messages.plain_label("")  # names the blocks
        self.message.setWordWrap(True)
        self.message.setStyleSheet("color: #b00000;")
        self.message.setVisible(False)
        lay.addWidget(self.message, 1, 0, 1, 6)
        self.valid = True

    def _spin(self, lo, hi, decimals, step, suffix) -> QDoubleSpinBox:
        s = QDoubleSpinBox()
        s.setRange(lo, hi)
        s.setDecimals(decimals)
        s.setSingleStep(step)
        s.setSuffix(suffix)
        s.setKeyboardTracking(False)
        s.valueChanged.connect(lambda *_: self.changed.emit())
        return s

    def pose(self) -> Pose:
        return Pose(self.x.value(), self.y.value(), math.radians(self.theta.value()))

    def set_pose(self, pose: Pose) -> None:
        for w in (self.x, self.y, self.theta):
            w.blockSignals(True)
        self.x.setValue(pose.x)
        self.y.setValue(pose.y)
        deg = math.degrees(pose.theta)
        self.theta.setValue(((deg + 180.0) % 360.0) - 180.0 if abs(deg) > 360 else deg)
        for w in (self.x, self.y, self.theta):
            w.blockSignals(False)

    def set_problem(self, message: str | None) -> None:
        self.valid = message is None
        style = "" if self.valid else INVALID_STYLE
        for w in (self.x, self.y, self.theta):
            w.setStyleSheet(style)
        self.message.setText(message or "")
        self.message.setVisible(not self.valid)
