"""*SimulationControl*: the panel that steps through a simulation (the thesis's figure 32).

first, previous, next, last, run, pause, stop, speed (the pause between frames in ms) and
repeat.  Frames come from ``core.simulation.Simulation``; a ``QTimer`` drives *run*.  Every
change of the current frame emits ``frameChanged(int)``: the 3D view and any open Build RRT
window listen to it.

- *run* plays from the current frame (from the first when it stands on the last);
- *pause* stops where it is; *stop* stops and goes back to the first frame;
- at the last frame *run* stops, or starts again from the first frame when *repeat* is on.
"""
from __future__ import annotations

from PySide6.QtCore import QSignalBlocker, Qt, QTimer, Signal, Slot
from PySide6.QtWidgets import (QCheckBox, QHBoxLayout, QLabel, QSlider, QSpinBox, QStyle, QToolButton,
                               QVBoxLayout, QWidget)

from core.simulation import Simulation

DEFAULT_SPEED_MS = 40


class SimulationControl(QWidget):
    frameChanged = Signal(int)
    runningChanged = Signal(bool)
    simulationChanged = Signal()

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("SimulationControl")
        self.setWindowTitle("SimulationControl")
        self._sim: Simulation | None = None
        self._frame = 0
        self._timer = QTimer(self)
        self._timer.setInterval(DEFAULT_SPEED_MS)
        self._timer.timeout.connect(self._tick)

        st = self.style()
        SP = QStyle.StandardPixmap

        def button(name: str, tip: str, icon, slot) -> QToolButton:
            b = QToolButton(self)
            b.setObjectName(name)
            b.setIcon(st.standardIcon(icon))
            b.setToolTip(tip)
            b.setAutoRaise(True)
            b.clicked.connect(slot)
            return b

        self.first_button = button("first", "First frame (Home)", SP.SP_MediaSkipBackward, self.first)
        self.previous_button = button("previous", "Previous frame", SP.SP_MediaSeekBackward, self.previous)
        self.next_button = button("next", "Next frame", SP.SP_MediaSeekForward, self.next)
        self.last_button = button("last", "Last frame (End)", SP.SP_MediaSkipForward, self.last)
        self.run_button = button("run", "Run the simulation", SP.SP_MediaPlay, self.run)
        self.pause_button = button("pause", "Pause", SP.SP_MediaPause, self.pause)
        self.stop_button = button("stop", "Stop and go back to the first frame", SP.SP_MediaStop, self.stop)
        self.buttons = [self.first_button, self.previous_button, self.next_button, self.last_button,
                        self.run_button, self.pause_button, self.stop_button]

        self.speed_box = QSpinBox(self)
        self.speed_box.setObjectName("speed")
        self.speed_box.setRange(1, 5000)
        self.speed_box.setSingleStep(10)
        self.speed_box.setSuffix(" ms")
        self.speed_box.setValue(DEFAULT_SPEED_MS)
        self.speed_box.setToolTip("Speed: the pause between frames")
        self.speed_box.valueChanged.connect(self.set_speed)
        self.repeat_box = QCheckBox("Repeat", self)
        self.repeat_box.setObjectName("repeat")
        self.repeat_box.setToolTip("Start again from the first frame after the last one")

        self.slider = QSlider(Qt.Orientation.Horizontal, self)
        self.slider.setObjectName("position")
        self.slider.valueChanged.connect(self.set_frame)
        self.label = QLabel(self)
        self.label.setObjectName("frameLabel")
        self.label.setMinimumWidth(130)

        row = QHBoxLayout()
        row.setContentsMargins(0, 0, 0, 0)
        for b in self.buttons:
            row.addWidget(b)
        row.addSpacing(8)
        row.addWidget(QLabel("Speed:", self))
        row.addWidget(self.speed_box)
        row.addWidget(self.repeat_box)
        row.addStretch(1)
        row2 = QHBoxLayout()
        row2.setContentsMargins(0, 0, 0, 0)
        row2.addWidget(self.slider, 1)
        row2.addWidget(self.label)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(6, 4, 6, 4)
        lay.addLayout(row)
        lay.addLayout(row2)
        self._update_widgets()

    # ------------------------------------------------------------------ state
    def set_simulation(self, sim: Simulation | None) -> None:
        """Show ``sim`` (or nothing) from its first frame; stops a running simulation."""
        self._timer.stop()
        self._sim = sim
        self._frame = 0
        self._update_widgets()
        self.simulationChanged.emit()
        self.runningChanged.emit(False)
        if sim is not None:
            self.frameChanged.emit(0)

    def simulation(self) -> Simulation | None:
        return self._sim

    def current_frame(self) -> int:
        return self._frame

    def frame_count(self) -> int:
        return len(self._sim) if self._sim is not None else 0

    def is_running(self) -> bool:
        return self._timer.isActive()

    def speed(self) -> int:
        return self._timer.interval()

    def repeat(self) -> bool:
        return self.repeat_box.isChecked()

    @Slot(int)
    def set_speed(self, ms: int) -> None:
        ms = max(1, int(ms))
        self._timer.setInterval(ms)
        if self.speed_box.value() != ms:
            with QSignalBlocker(self.speed_box):
                self.speed_box.setValue(ms)

    @Slot(bool)
    def set_repeat(self, on: bool) -> None:
        self.repeat_box.setChecked(bool(on))

    @Slot(int)
    def set_frame(self, i: int) -> None:
        if self._sim is None:
            return
        i = max(0, min(int(i), len(self._sim) - 1))
        if i == self._frame:
            return
        self._frame = i
        self._update_widgets()
        self.frameChanged.emit(i)

    # ------------------------------------------------------------------ the buttons
    @Slot()
    def first(self) -> None:
        self.set_frame(0)

    @Slot()
    def previous(self) -> None:
        self.set_frame(self._frame - 1)

    @Slot()
    def next(self) -> None:
        self.set_frame(self._frame + 1)

    @Slot()
    def last(self) -> None:
        if self._sim is not None:
            self.set_frame(len(self._sim) - 1)

    @Slot()
    def run(self) -> None:
        if self._sim is None or len(self._sim) < 2 or self._timer.isActive():
            return
        if self._frame >= len(self._sim) - 1:
            self.set_frame(0)
        self._timer.start()
        self._update_widgets()
        self.runningChanged.emit(True)

    @Slot()
    def pause(self) -> None:
        if self._timer.isActive():
            self._timer.stop()
            self._update_widgets()
            self.runningChanged.emit(False)

    @Slot()
    def stop(self) -> None:
        self.pause()
        self.set_frame(0)

    def _tick(self) -> None:
        if self._sim is None:
            self._timer.stop()
            return
        last = len(self._sim) - 1
        if self._frame >= last:
            if self.repeat():
                self.set_frame(0)
                return
            self.pause()
            return
        self.set_frame(self._frame + 1)
        if self._frame >= last and not self.repeat():
            self.pause()

    # ------------------------------------------------------------------ widgets
    def text(self) -> str:
        if self._sim is None:
            return "no path"
        return f"{self._frame}/{len(self._sim) - 1}  ({self._sim.progress(self._frame):.1f} %)"

    def _update_widgets(self) -> None:
        has = self._sim is not None
        n = len(self._sim) if has else 0
        running = self._timer.isActive()
        self.first_button.setEnabled(has and self._frame > 0)
        self.previous_button.setEnabled(has and self._frame > 0)
        self.next_button.setEnabled(has and self._frame < n - 1)
        self.last_button.setEnabled(has and self._frame < n - 1)
        self.run_button.setEnabled(has and n > 1 and not running)
        self.pause_button.setEnabled(running)
        self.stop_button.setEnabled(has and (running or self._frame > 0))
        with QSignalBlocker(self.slider):
            self.slider.setEnabled(has)
            self.slider.setRange(0, max(0, n - 1))
            self.slider.setValue(self._frame)
        self.label.setText(self.text())
