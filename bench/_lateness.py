"""The one event-loop lateness probe of the GUI benchmarks: a QTimer of ``interval_ms`` on the
GUI thread; the lateness of a tick is the time since the previous tick (the first: since
``start()``) minus the interval, never below zero.  A busy GUI thread shows as lateness: while
the thread is held the timer cannot fire.

    probe = Lateness(10)
    probe.start()
    ...                       # the studio's own event loop runs the work
    probe.stop()
    row.update(probe.summary())   # ticks, late_p50_ms, late_p95_ms, late_p99_ms, late_max_ms

``context`` (optional) is called at each tick that is the latest so far; its value is kept as
``worst_context`` (what was going on at the worst tick).  Used by ``bench_drive_gui.py`` and
``bench_command_editor.py``; the other benches with a timer of their own (``bench_editor_edit.py``,
``bench_view_fps.py``, ``bench_build_rrt.py``'s ``LatencyProbe``) should switch to it.
"""
from __future__ import annotations

import time

import numpy as np


def summarise(late_s, prefix: str = "late_") -> dict:
    """``ticks`` and p50 / p95 / p99 / max in ms of the lateness values ``late_s`` (seconds);
    NaN when there is none."""
    a = np.asarray(late_s, dtype=float) * 1000.0
    out = {"ticks": int(len(a))}
    for name, q in (("p50", 50), ("p95", 95), ("p99", 99)):
        out[f"{prefix}{name}_ms"] = float(np.percentile(a, q)) if len(a) else float("nan")
    out[f"{prefix}max_ms"] = float(a.max()) if len(a) else float("nan")
    return out


class Lateness:
    """How late a ``interval_ms`` QTimer fires on the GUI thread (create it on that thread)."""

    def __init__(self, interval_ms: int = 10, context=None, clock=time.perf_counter):
        from PySide6.QtCore import QTimer

        self.interval = interval_ms / 1000.0
        self.context = context
        self.clock = clock
        self.late: list[float] = []
        self.worst_context = None
        self._last: float | None = None
        self._timer = QTimer()
        self._timer.setInterval(int(interval_ms))
        self._timer.timeout.connect(self._tick)

    @property
    def running(self) -> bool:
        return self._timer.isActive()

    def start(self) -> "Lateness":
        """Start (again): what was measured before is dropped."""
        self.late.clear()
        self.worst_context = None
        self._last = self.clock()
        self._timer.start()
        return self

    def stop(self) -> None:
        self._timer.stop()

    def _tick(self) -> None:
        now = self.clock()
        if self._last is not None:
            late = max(0.0, now - self._last - self.interval)
            if self.context is not None and (not self.late or late > max(self.late)):
                self.worst_context = self.context()
            self.late.append(late)
        self._last = now

    def summary(self, prefix: str = "late_") -> dict:
        return summarise(self.late, prefix)
