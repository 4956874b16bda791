"""*SimulationControl*: the panel that plays a simulation (the thesis's figure 32).

first, previous, next, last, run, pause, stop, repeat, and two ways to play:

- **Real time** (the default): the robot moves along the path at its real speed, with the
  timing the drives run (``core.drive.playback.Timeline`` on ``core.drive.drives.time_parametrise``: the
  robot's motion limits), at 0.25x ... 4x.  Each tick of the GUI timer asks the clock where the
  robot is *now*; when drawing is slower than the timer, frames are dropped, the time is not.
  The label shows the frame and elapsed / total seconds.
- **Frame by frame** (the thesis's *speed*, :meth:`set_speed`): one frame per timer tick, the
  pause between frames in ms; rendering sets the pace.

``frameChanged(int)`` is emitted on every change of the current frame (the slider, Build RRT's
table), ``poseChanged(Pose)`` on every change of the shown pose (the 3D view and the plots: in
real time also between frames).  The clock is injectable (``clock=`` or :meth:`set_clock`) so
that tests drive the playback with a fake clock and :meth:`advance`.

- *run* plays from the current position (from the start when it stands at the end);
- *pause* stops where it is; *stop* stops and goes back to the first frame;
- at the end *run* stops, or starts again from the beginning when *repeat* is on.
"""
from __future__ import annotations

import time
from typing import Callable

from PySide6.QtCore import QSignalBlocker, Qt, QTimer, Signal, Slot
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (QCheckBox, QComboBox, QHBoxLayout, QLabel, QSlider, QSpinBox, QStyle, QToolButton,
                               QVBoxLayout, QWidget)

from core.world.model import Pose, Robot
from core.drive.playback import Timeline
from core.drive.simulation import Simulation

DEFAULT_SPEED_MS = 40
REAL_TIME = "time"
FRAMES = "frames"
RATES = (0.25, 0.5, 1.0, 2.0, 4.0)
TICK_MS = 15  # real time: the timer asks the clock about 60 times a second (drawing may take longer)


def _rate_text(r: float) -> str:
    return f"{r:g}\u00d7"


class SimulationControl(QWidget):
    frameChanged = Signal(int)
    #: the pose to show (a core.world.model.Pose); in real time also between frames
    poseChanged = Signal(object)
    runningChanged = Signal(bool)
    simulationChanged = Signal()

    def __init__(self, parent: QWidget | None = None, *, clock: Callable[[], float] | None = None):
        super().__init__(parent)
        self.setObjectName("SimulationControl")
        self.setWindowTitle("SimulationControl")
        self._sim: Simulation | None = None
        self._timeline: Timeline | None = None
        self._frame = 0
        self._t = 0.0                      # the playback time [s] along the path
        self._pose: Pose | None = None
        self._clock: Callable[[], float] = clock or time.monotonic
        self._anchor: tuple[float, float] | None = None  # (clock, playback time) when the run (re)started
        self._mode = REAL_TIME
        self._rate = 1.0
        self._speed_ms = DEFAULT_SPEED_MS
        self.ticks = 0                     # real time: timer ticks since run
        self.dropped_frames = 0            # real time: frames skipped because a tick came late
        self._timer = QTimer(self)
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.setInterval(TICK_MS)
        self._timer.timeout.connect(self.advance)

        st = self.style()
        SP = QStyle.StandardPixmap

        def button(name: str, text: str, tip: str, keys: str, icon, slot) -> QToolButton:
            # one QAction per button: its shortcut works in whatever window shows the control
            # (the main window's dock, Build RRT), and the tool tip names the key that works
            a = QAction(st.standardIcon(icon), text, self)
            a.setObjectName(f"act_{name}")
            a.setShortcut(QKeySequence(keys))
            a.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
            key = a.shortcut().toString(QKeySequence.SequenceFormat.NativeText)
            a.setToolTip(f"{tip} ({key})")
            a.setStatusTip(tip)
            a.triggered.connect(slot)
            self.addAction(a)
            b = QToolButton(self)
            b.setObjectName(name)
            b.setIcon(a.icon())
            b.setToolTip(a.toolTip())
            b.setAutoRaise(True)
            b.clicked.connect(slot)
            self.actions_by_name[name] = a
            return b

        self.actions_by_name: dict[str, QAction] = {}
        self.first_button = button("first", "&First frame", "First frame", "Ctrl+Home", SP.SP_MediaSkipBackward,
                                   self.first)
        self.previous_button = button("previous", "Pre&vious frame", "Previous frame", "Ctrl+Left",
                                      SP.SP_MediaSeekBackward, self.previous)
        self.next_button = button("next", "&Next frame", "Next frame", "Ctrl+Right", SP.SP_MediaSeekForward,
                                  self.next)
        self.last_button = button("last", "&Last frame", "Last frame", "Ctrl+End", SP.SP_MediaSkipForward, self.last)
        self.run_button = button("run", "&Run", "Run the simulation", "F6", SP.SP_MediaPlay, self.run)
        self.pause_button = button("pause", "&Pause", "Pause", "F7", SP.SP_MediaPause, self.pause)
        self.stop_button = button("stop", "&Stop", "Stop and go back to the first frame", "F8", SP.SP_MediaStop,
                                  self.stop)
        self.buttons = [self.first_button, self.previous_button, self.next_button, self.last_button,
                        self.run_button, self.pause_button, self.stop_button]

        self.speed_box = QSpinBox(self)
        self.speed_box.setObjectName("speed")
        self.speed_box.setRange(1, 5000)
        self.speed_box.setSingleStep(10)
        self.speed_box.setSuffix(" ms")
        self.speed_box.setValue(DEFAULT_SPEED_MS)
        self.speed_box.setToolTip("Frame by frame: the pause between frames (the thesis's speed)")
        self.speed_box.valueChanged.connect(self.set_speed)
        self.mode_box = QComboBox(self)
        self.mode_box.setObjectName("mode")
        self.mode_box.addItem("Real time", REAL_TIME)
        self.mode_box.addItem("Frame by frame", FRAMES)
        self.mode_box.setToolTip("Real time: the robot's speed from its motion limits (the drives' timing);\n"
                                 "frame by frame: one frame, then the pause set on the right")
        self.mode_box.currentIndexChanged.connect(lambda i: self.set_mode(self.mode_box.itemData(i)))
        self.rate_box = QComboBox(self)
        self.rate_box.setObjectName("rate")
        for r in RATES:
            self.rate_box.addItem(_rate_text(r), r)
        self.rate_box.setCurrentIndex(RATES.index(1.0))
        self.rate_box.setToolTip("Real time: how many times faster than the robot")
        self.rate_box.currentIndexChanged.connect(lambda i: self.set_rate(self.rate_box.itemData(i)))
        self.repeat_box = QCheckBox("Repeat", self)
        self.repeat_box.setObjectName("repeat")
        self.repeat_box.setToolTip("Start again from the first frame after the last one")

        self.slider = QSlider(Qt.Orientation.Horizontal, self)
        self.slider.setObjectName("position")
        self.slider.valueChanged.connect(self.set_frame)
        self.label = QLabel(self)
        self.label.setObjectName("frameLabel")
        self.label.setMinimumWidth(210)

        row = QHBoxLayout()
        row.setContentsMargins(0, 0, 0, 0)
        for b in self.buttons:
            row.addWidget(b)
        row.addSpacing(8)
        row.addWidget(self.mode_box)
        row.addWidget(self.rate_box)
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
    def set_simulation(self, sim: Simulation | None, robot: Robot | None = None) -> None:
        """Show ``sim`` (or nothing) from its first frame; stops a running simulation.
        ``robot``: whose motion limits time the real-time playback (default limits without)."""
        self._timer.stop()
        self._anchor = None
        self._sim = sim
        self._frame = 0
        self._t = 0.0
        self._timeline = None
        if sim is not None:
            try:
                self._timeline = Timeline(sim, robot)
            except Exception:  # a robot the drives' timing cannot handle: frame stepping only
                self._timeline = None
        self._pose = sim.pose(0) if sim is not None else None
        self._update_widgets()
        self.simulationChanged.emit()
        self.runningChanged.emit(False)
        if sim is not None:
            self.frameChanged.emit(0)
            self.poseChanged.emit(self._pose)

    def simulation(self) -> Simulation | None:
        return self._sim

    def timeline(self) -> Timeline | None:
        return self._timeline

    def current_frame(self) -> int:
        return self._frame

    def frame_count(self) -> int:
        return len(self._sim) if self._sim is not None else 0

    def pose(self) -> Pose | None:
        """The pose shown now (between frames while playing in real time)."""
        return self._pose

    def is_running(self) -> bool:
        return self._timer.isActive()

    def speed(self) -> int:
        """Frame by frame: the pause between frames [ms]."""
        return self._speed_ms

    def repeat(self) -> bool:
        return self.repeat_box.isChecked()

    def mode(self) -> str:
        return self._mode if self._timeline is not None else FRAMES

    def rate(self) -> float:
        return self._rate

    def elapsed(self) -> float:
        """Seconds along the path (the robot's time, not the wall clock's)."""
        return self._t

    def total(self) -> float:
        return self._timeline.duration if self._timeline is not None else 0.0

    def set_clock(self, clock: Callable[[], float]) -> None:
        """The clock real-time playback reads (seconds, monotonic); tests give a fake one."""
        self._clock = clock
        self._reanchor()

    def _reanchor(self) -> None:
        self._anchor = (self._clock(), self._t) if self._timer.isActive() else None

    @Slot(str)
    def set_mode(self, mode: str) -> None:
        mode = REAL_TIME if mode == REAL_TIME else FRAMES
        if mode != self._mode:
            self._mode = mode
            if self._timeline is not None:
                self._t = self._timeline.time_of_frame(self._frame)
            self._timer.setInterval(TICK_MS if self.mode() == REAL_TIME else self._speed_ms)
            self._reanchor()
        i = self.mode_box.findData(self._mode)
        if self.mode_box.currentIndex() != i:
            with QSignalBlocker(self.mode_box):
                self.mode_box.setCurrentIndex(i)
        self._update_widgets()

    @Slot(float)
    def set_rate(self, rate: float) -> None:
        """Real-time playback at ``rate`` times the robot's speed (keeps the position)."""
        rate = float(rate)
        if not 0 < rate <= 100:
            raise ValueError(f"rate {rate!r} out of range")
        self._rate = rate
        self._reanchor()
        if rate in RATES and self.rate_box.currentIndex() != RATES.index(rate):
            with QSignalBlocker(self.rate_box):
                self.rate_box.setCurrentIndex(RATES.index(rate))
        if self._mode != REAL_TIME:
            self.set_mode(REAL_TIME)

    @Slot(int)
    def set_speed(self, ms: int) -> None:
        """The thesis's speed: frame by frame, ``ms`` between frames."""
        ms = max(1, int(ms))
        self._speed_ms = ms
        if self.speed_box.value() != ms:
            with QSignalBlocker(self.speed_box):
                self.speed_box.setValue(ms)
        self.set_mode(FRAMES)
        self._timer.setInterval(ms)

    @Slot(bool)
    def set_repeat(self, on: bool) -> None:
        self.repeat_box.setChecked(bool(on))

    def _show(self, frame: int, t: float, pose: Pose) -> None:
        changed = frame != self._frame
        self._frame, self._t, self._pose = frame, t, pose
        self._update_widgets()
        if changed:
            self.frameChanged.emit(frame)
        self.poseChanged.emit(pose)

    @Slot(int)
    def set_frame(self, i: int) -> None:
        if self._sim is None:
            return
        i = max(0, min(int(i), len(self._sim) - 1))
        if i == self._frame:
            return
        t = self._timeline.time_of_frame(i) if self._timeline is not None else 0.0
        self._show(i, t, self._sim.pose(i))
        self._reanchor()

    def set_time(self, t: float) -> None:
        """Real time: show the robot ``t`` seconds along the path."""
        tl = self._timeline
        if self._sim is None or tl is None:
            return
        t = tl.clamp(t)
        self._show(tl.frame_at(t), t, tl.pose_at(t))
        self._reanchor()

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
        at_end = (self._frame >= len(self._sim) - 1 if self.mode() == FRAMES
                  else self._t >= self.total() - 1e-9)
        if at_end:
            self._show(0, 0.0, self._sim.pose(0))
        self.ticks = 0
        self.dropped_frames = 0
        self._timer.setInterval(TICK_MS if self.mode() == REAL_TIME else self._speed_ms)
        self._timer.start()
        self._reanchor()
        self._update_widgets()
        self.runningChanged.emit(True)

    @Slot()
    def pause(self) -> None:
        if self._timer.isActive():
            self._timer.stop()
            self._anchor = None
            self._update_widgets()
            self.runningChanged.emit(False)

    @Slot()
    def stop(self) -> None:
        self.pause()
        if self._sim is not None and (self._frame != 0 or self._t != 0.0):
            self._show(0, 0.0, self._sim.pose(0))

    @Slot()
    def advance(self) -> None:
        """One timer tick: real time asks the clock, frame by frame steps one frame."""
        if self._sim is None:
            self._timer.stop()
            return
        if self.mode() == REAL_TIME:
            self._advance_time()
        else:
            self._advance_frame()

    _tick = advance  # the old name

    def _advance_time(self) -> None:
        tl = self._timeline
        if self._anchor is None:
            self._anchor = (self._clock(), self._t)
        wall0, t0 = self._anchor
        t = t0 + (self._clock() - wall0) * self._rate
        self.ticks += 1
        if t >= tl.duration:
            if self.repeat() and tl.duration > 0:
                t = t % tl.duration
                self._anchor = (self._clock(), t)
                self._show(tl.frame_at(t), t, tl.pose_at(t))
                return
            self._show(len(self._sim) - 1, tl.duration, self._sim.pose(len(self._sim) - 1))
            self.pause()
            return
        frame = tl.frame_at(t)
        self.dropped_frames += max(0, frame - self._frame - 1)
        self._show(frame, t, tl.pose_at(t))

    def _advance_frame(self) -> None:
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
        frames = f"{self._frame}/{len(self._sim) - 1}"
        if self.mode() == REAL_TIME:
            return f"{frames}  {self._t:.1f} / {self.total():.1f} s"
        return f"{frames}  ({self._sim.progress(self._frame):.1f} %)"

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
        self.stop_button.setEnabled(has and (running or self._frame > 0 or self._t > 0))
        real = self.mode() == REAL_TIME
        self.mode_box.setEnabled(self._timeline is not None or not has)
        self.rate_box.setEnabled(real)
        self.speed_box.setEnabled(not real)
        with QSignalBlocker(self.slider):
            self.slider.setEnabled(has)
            self.slider.setRange(0, max(0, n - 1))
            self.slider.setValue(self._frame)
        self.label.setText(self.text())
