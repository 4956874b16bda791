"""The one event-loop lateness probe of the GUI benchmarks (``bench/_lateness.py``): what it
reports is pinned here, the figures themselves are measured in bench/ only."""
from __future__ import annotations

import importlib.util
import math
import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QCoreApplication, QTimer

ROOT = Path(__file__).resolve().parents[2]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


lateness = _module("_lateness")


@pytest.mark.parametrize("seed", range(3))
def test_summarise_is_the_percentiles_of_the_lateness_in_ms(seed):
    rng = np.random.default_rng(seed)
    late = rng.exponential(0.004, size=int(rng.integers(1, 500)))
    s = lateness.summarise(late)
    assert s["ticks"] == len(late)
    for k, q in (("late_p50_ms", 50), ("late_p95_ms", 95), ("late_p99_ms", 99)):
        assert s[k] == pytest.approx(np.percentile(late, q) * 1000)
    assert s["late_max_ms"] == pytest.approx(late.max() * 1000)
    assert s["late_p50_ms"] <= s["late_p95_ms"] <= s["late_p99_ms"] <= s["late_max_ms"]
    empty = lateness.summarise([], prefix="orbit_")
    assert empty["ticks"] == 0 and math.isnan(empty["orbit_max_ms"])


def test_a_held_gui_thread_shows_as_lateness_and_stop_stops(qtbot):
    """A tick that holds the GUI thread 100 ms (on the probe's injected clock, which the hold moves
    on: no busy wait, no real time) makes the next tick at least 90 ms late whatever the load
    (a real delay only adds to it).  The worst tick's context is kept; after stop() no tick comes."""
    marks = []
    held = [0.0]
    probe = None
    probe = lateness.Lateness(10, context=lambda: len(probe.late),  # the index of the tick
                              clock=lambda: time.perf_counter() + held[0])

    def hold():
        marks.append(len(probe.late))
        held[0] += 0.1

    probe.start()
    QTimer.singleShot(30, hold)
    qtbot.waitUntil(lambda: bool(marks) and len(probe.late) >= 10, timeout=60_000)
    probe.stop()
    assert not probe.running
    assert max(probe.late[marks[0]:]) >= 0.09 and all(x >= 0 for x in probe.late)
    assert probe.worst_context == probe.late.index(max(probe.late))
    n = len(probe.late)
    for _ in range(5):
        QCoreApplication.processEvents()
    assert len(probe.late) == n
    assert probe.summary()["ticks"] == n
    probe.start()  # again: a fresh measurement
    assert probe.late == [] and probe.worst_context is None
    probe.stop()


def test_bench_drive_gui_uses_the_shared_probe():
    src = (ROOT / "bench" / "bench_drive_gui.py").read_text()
    assert "from _lateness import Lateness" in src and "QTimer()" not in src
