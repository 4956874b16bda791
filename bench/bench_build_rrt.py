"""Benchmark: is the Build RRT window responsive while the tree grows?  (needs-display)

Runs the real planner in the window on an unsolvable copy of ``projects/room.mrp`` (the goal
corner is cut off by two blocks) until the drawn tree holds 20 000 edges, then clicks Abort.
Meanwhile it measures:

- the GUI event loop's latency: a 5 ms QTimer probe records how late each tick comes
  (worst, 99th percentile, median) -- target: worst < 50 ms;
- the frame rate of the tree drawing: repaints of the tree item per second while it grows
  (``TreeItem.paint_count``) -- target: >= 30 per second;
- the abort latency (click -> planFinished) and the planner's own rate (edges per second).

Run: ``scripts/bench bench/bench_build_rrt.py`` (uses xvfb-run), or
``QT_QPA_PLATFORM=xcb xvfb-run -a .venv/bin/python bench/bench_build_rrt.py [--edges N] [--backend thread]``.
``--screenshots docs/img`` writes the documentation's pictures instead.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ.setdefault("PYQTGRAPH_QT_LIB", "PySide6")

import numpy as np  # noqa: E402
from PySide6.QtCore import QElapsedTimer, QEventLoop, QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from app.build_rrt import BuildRRTWindow  # noqa: E402
from core.session.engine import MobileRobotEngine  # noqa: E402
from core.world.model import Block  # noqa: E402


class LatencyProbe:
    """A 5 ms timer; lateness = time between ticks minus the interval."""

    def __init__(self, interval_ms: int = 5, context=None):
        self.context = context  # called at each tick; its value is kept with the worst tick
        self.interval = interval_ms / 1000.0
        self.late: list[float] = []
        self._clock = QElapsedTimer()
        self._timer = QTimer()
        self._timer.setInterval(interval_ms)
        self._timer.timeout.connect(self._tick)
        self._last = None

    def start(self):
        self.late.clear()
        self.worst_context = None
        self._clock.start()
        self._last = None
        self._timer.start()

    def stop(self):
        self._timer.stop()

    def _tick(self):
        now = self._clock.nsecsElapsed() / 1e9
        if self._last is not None:
            late = max(0.0, now - self._last - self.interval)
            if not self.late or late > max(self.late):
                self.worst_context = self.context() if self.context else None
            self.late.append(late)
        self._last = now

    def summary(self) -> dict:
        a = np.asarray(self.late) * 1000.0
        if not len(a):
            return {"ticks": 0, "worst_ms": float("nan"), "p99_ms": float("nan"), "median_ms": float("nan")}
        return {"ticks": len(a), "worst_ms": float(a.max()), "p99_ms": float(np.percentile(a, 99)),
                "median_ms": float(np.median(a))}


def spin(app: QApplication, seconds: float, until=None) -> bool:
    """Run a real Qt event loop for ``seconds`` or until ``until()`` is true."""
    loop = QEventLoop()
    end = time.monotonic() + seconds
    check = QTimer()
    check.setInterval(10)
    check.timeout.connect(lambda: loop.quit() if (time.monotonic() >= end or (until is not None and until())) else None)
    check.start()
    loop.exec()
    check.stop()
    return until() if until is not None else True


def screenshots(app: QApplication, out: Path) -> None:
    """The docs' pictures: a growing tree (maze) and raw vs optimised paths (room)."""
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="shots-rrt-"))
    for name in ("maze", "room"):
        shutil.copyfile(ROOT / "projects" / f"{name}.mrp", tmp / f"{name}.mrp")
    engine = MobileRobotEngine()
    engine.open(tmp / "maze.mrp")
    w = BuildRRTWindow(engine)
    w.resize(1500, 820)
    w.show()
    spin(app, 1.0)
    w.seed_spin.setValue(2)
    w.step_spin.setValue(0.4)
    w.generate()
    spin(app, 120, until=lambda: w.tree_plot.edge_count() > 1800 or not w.busy)
    w.grab().save(str(out / "build-rrt-growing.png"))
    print(f"growing tree: {w.tree_plot.edge_count()} edges -> {out / 'build-rrt-growing.png'}")
    w.shutdown()
    w.close()
    engine.open(tmp / "room.mrp")
    w = BuildRRTWindow(engine)
    w.resize(1500, 820)
    w.show()
    spin(app, 1.0)
    w.seed_spin.setValue(7)
    w.step_spin.setValue(0.3)
    w.generate()
    spin(app, 60, until=lambda: not w.busy)
    w.optimise()
    spin(app, 60, until=lambda: not w.busy)
    w.select_row(2)
    spin(app, 0.5)
    w.grab().save(str(out / "build-rrt-optimised.png"))
    print(f"{w.status_label.text()} -> {out / 'build-rrt-optimised.png'}")
    w.shutdown()
    w.close()
    shutil.rmtree(tmp, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", type=int, default=20_000, help="tree size to grow before aborting")
    ap.add_argument("--planner", default="rrt")
    ap.add_argument("--step", type=float, default=0.3)
    ap.add_argument("--backend", choices=("process", "thread"), default="process",
                    help="where the planner runs (the window's default: process)")
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="sys.setswitchinterval for the run (CPython's GIL hand-over, default 0.005 s)")
    ap.add_argument("--screenshots", metavar="DIR", help="only write the docs' screenshots into DIR")
    args = ap.parse_args(argv)
    if args.switch_interval:
        sys.setswitchinterval(args.switch_interval)

    app = QApplication.instance() or QApplication([])
    if args.screenshots:
        screenshots(app, Path(args.screenshots))
        return 0
    tmp = Path(tempfile.mkdtemp(prefix="bench-rrt-"))
    shutil.copyfile(ROOT / "projects" / "room.mrp", tmp / "room.mrp")
    engine = MobileRobotEngine()
    engine.open(tmp / "room.mrp")
    engine.world.blocks.append(Block(name="ring-bottom", points=[(7.8, 5.8), (10.5, 5.8), (10.5, 6.0), (7.8, 6.0)]))
    engine.world.blocks.append(Block(name="ring-left", points=[(7.8, 5.8), (8.0, 5.8), (8.0, 8.5), (7.8, 8.5)]))
    engine.world_changed()

    BuildRRTWindow.backend = args.backend
    w = BuildRRTWindow(engine)
    w.resize(1500, 820)
    w.show()
    spin(app, 0.5)
    w.planner_combo.setCurrentText(args.planner)
    w.seed_spin.setValue(1)
    w.step_spin.setValue(args.step)
    w.iter_spin.setValue(10_000_000)
    w.time_spin.setValue(600.0)

    probe = LatencyProbe(5, context=lambda: w.tree_plot.edge_count())
    # the idle loop, for reference
    probe.start()
    spin(app, 1.0)
    probe.stop()
    idle = probe.summary()

    # time the window's own GUI work per frame: the timer's drain (setData) and the tree's paint
    costs = {"poll": [], "paint": []}
    orig_poll = w._poll

    def timed_poll():
        t = time.perf_counter()
        orig_poll()
        costs["poll"].append(time.perf_counter() - t)

    w._timer.timeout.disconnect()
    w._timer.timeout.connect(timed_poll)
    tree_item = w.tree_plot.trees[0]
    orig_paint = tree_item.paint

    def timed_paint(*a):
        t = time.perf_counter()
        orig_paint(*a)
        costs["paint"].append(time.perf_counter() - t)

    tree_item.paint = timed_paint

    finished = []
    w.planFinished.connect(finished.append)
    tree = w.tree_plot.trees[0]
    paints0 = tree.paint_count
    probe.start()
    t0 = time.monotonic()
    w.generate()
    grown = spin(app, 300.0, until=lambda: w.tree_plot.edge_count() >= args.edges or bool(finished))
    t_grow = time.monotonic() - t0
    paints = tree.paint_count - paints0
    edges_drawn = w.tree_plot.edge_count()
    clicked = time.monotonic()
    w.abort_button.click()
    spin(app, 10.0, until=lambda: bool(finished))
    abort_latency = time.monotonic() - clicked
    probe.stop()
    busy = probe.summary()
    result = finished[0] if finished else None

    print(f"Build RRT responsiveness ({args.planner}, step {args.step} m, unsolvable room, planner in a {w.controller.backend}, "
          f"GIL switch interval {sys.getswitchinterval() * 1000:g} ms)")
    print(f"  idle loop                : worst {idle['worst_ms']:.1f} ms, p99 {idle['p99_ms']:.1f} ms, "
          f"median {idle['median_ms']:.2f} ms ({idle['ticks']} ticks)")
    print(f"  tree grown               : {edges_drawn} edges drawn in {t_grow:.1f} s "
          f"({edges_drawn / t_grow:.0f} edges/s){'' if grown else '  (did not reach the target)'}")
    print(f"  event-loop latency       : worst {busy['worst_ms']:.1f} ms, p99 {busy['p99_ms']:.1f} ms, "
          f"median {busy['median_ms']:.2f} ms ({busy['ticks']} ticks; worst at {probe.worst_context} edges)"
          f"   target worst < 50 ms: "
          f"{'OK' if busy['worst_ms'] < 50 else 'MISSED'}")
    fps = paints / t_grow if t_grow > 0 else 0.0
    print(f"  tree drawing             : {paints} repaints, {fps:.1f} per s   target >= 30/s: "
          f"{'OK' if fps >= 30 else 'MISSED'}")
    for k, label in (("poll", "drain + setData per tick"), ("paint", "tree paint per frame")):
        a = np.asarray(costs[k]) * 1000 if costs[k] else np.zeros(1)
        print(f"  {label:25s}: worst {a.max():.1f} ms, median {np.median(a):.2f} ms ({len(costs[k])} calls)")
    print(f"  abort (click -> finished): {abort_latency * 1000:.0f} ms, stop reason "
          f"{result.stop_reason if result else 'none'}")
    w.shutdown()
    w.close()
    shutil.rmtree(tmp, ignore_errors=True)
    return 0 if (grown and result is not None) else 1


if __name__ == "__main__":
    sys.exit(main())
