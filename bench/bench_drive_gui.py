"""The studio's event loop during *Drive with sensing*: how late a 10 ms QTimer fires while the
window runs a drive, side by side in one run (interleaved), on the same project, seed and speed:

- ``thread``: the loop in a thread of the GUI's process (``DriveThread``, the first version);
- ``process-before``: the loop in a child process as first done (every pose of the trajectory
  streamed and kept as a list turned into an array per message, the hits a ``pg.ScatterPlotItem``);
- ``process``: what the window uses now (``DriveProcess``: trajectory points >= 1 cm apart in a
  growing buffer, the hits one ``drawPoints``, ``app.drive_sensing.PointsItem``).

Lateness of a tick = (time since the previous timeout) - 10 ms (``bench/_lateness.py``, the one probe
of the GUI benchmarks).  Reported: p50 / p99 / max per mode, the
GUI thread's paint time per frame (wall and CPU), the GUI process's own CPU time (all its
threads; less sensitive to the machine's load than the lateness), and the ratios against
``process``.  The machine is shared: the
ratios are what counts.

Run: ``QT_QPA_PLATFORM=offscreen PYTHONPATH=. .venv/bin/python bench/bench_drive_gui.py [--runs 2]
[--project projects/corridor-detour.mrp] [--speed 0] [--modes thread,process-before,process]
[--json bench/results/drive_gui.json]``
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _lateness import Lateness  # noqa: E402


def _window_class(mode: str):
    import pyqtgraph as pg

    from app.drive_sensing import DriveSensingWindow
    from core.drive.worker import DriveProcess, DriveThread

    if mode == "thread":
        return type("ThreadWindow", (DriveSensingWindow,), {"worker_class": DriveThread})
    if mode == "process":
        return type("ProcessWindow", (DriveSensingWindow,), {"worker_class": DriveProcess})

    class _ListTrajectory(DriveProcess):      # every pose, a list made an array per message
        def __init__(self, project, seed, speed):
            super().__init__(project, seed, speed, trajectory_step=0.0)
            self._list = []

        def _scan(self, t, pose, hits, seen, path, traj):
            from core.drive.worker import Snapshot

            self._list.extend(traj)
            with self._lock:
                old = self._snapshot
                self._snapshot = Snapshot(time=t, pose=pose, hits=np.asarray(hits).reshape(-1, 2),
                                          seen=old.seen if seen is None else seen,
                                          path=old.path if path is None else path,
                                          trajectory=np.asarray(self._list), seq=old.seq + 1)

    class BeforeWindow(DriveSensingWindow):
        worker_class = _ListTrajectory

        def _build_ui(self):
            super()._build_ui()
            self.plot.removeItem(self.hits_item)
            self.hits_item = pg.ScatterPlotItem(size=3, pen=None, brush=pg.mkBrush("#1f5fbf"))
            self.hits_item.setZValue(4)
            self.plot.addItem(self.hits_item)

    return BeforeWindow


def one(app, project: str, seed: int, speed: float, mode: str) -> dict:
    from PySide6.QtCore import QEventLoop

    from app.drive_sensing import SPEEDS
    from core.session.engine import MobileRobotEngine

    engine = MobileRobotEngine()
    engine.open(project)
    w = _window_class(mode)(engine)
    paints: list[float] = []
    view = w.plot
    original = type(view).paintEvent

    paint_cpu: list[float] = []

    def timed_paint(ev, _view=view):
        t, c = time.perf_counter(), time.thread_time()
        original(_view, ev)
        paints.append(time.perf_counter() - t)
        paint_cpu.append(time.thread_time() - c)

    view.paintEvent = timed_paint
    w.resize(1366, 768)
    w.show()
    w.seed_box.setValue(seed)
    w.speed_box.setCurrentIndex([v for _, v in SPEEDS].index(speed))
    probe = Lateness(10)
    done = []
    loop = QEventLoop()
    w.finished.connect(lambda r: (done.append(r), loop.quit()))
    t0, cpu0 = time.perf_counter(), time.process_time()
    w.start()
    probe.start()
    loop.exec()                    # the studio's own event loop, until the drive ends
    probe.stop()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0          # the GUI process's own CPU time (all its threads)
    r = done[0]
    w.close()
    app.processEvents()
    paint = np.asarray(paints or [0.0]) * 1000
    return {"mode": mode, "stop_reason": getattr(r, "stop_reason", None),
            "sim_time_s": getattr(r, "sim_time_s", None), "wall_s": wall, **probe.summary(), "frames": len(paints),
            "paint_p50_ms": float(np.percentile(paint, 50)), "paint_p99_ms": float(np.percentile(paint, 99)),
            "paint_cpu_p50_ms": float(np.percentile(np.asarray(paint_cpu or [0.0]) * 1000, 50)),
            "gui_cpu_s": cpu, "gui_cpu_per_sim_s_ms": 1000 * cpu / max(getattr(r, "sim_time_s", 0) or 0, 1e-9)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--project", default=str(ROOT / "projects" / "corridor-detour.mrp"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--speed", type=float, default=0.0, help="speed factor (0: as fast as possible)")
    ap.add_argument("--modes", default="thread,process-before,process",
                    help="comma-separated: thread, process-before, process")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication([])
    from app.qt_workarounds import collect_in_main_thread

    collect_in_main_thread()      # as the studio does (app.main)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    keys = ("late_p50_ms", "late_p99_ms", "late_max_ms", "paint_p50_ms", "paint_p99_ms", "paint_cpu_p50_ms",
            "gui_cpu_s", "gui_cpu_per_sim_s_ms")
    rows = []
    for _ in range(args.runs):
        for mode in modes:        # interleaved
            row = one(app, args.project, args.seed, args.speed, mode)
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for mode in modes:
        mine = [r for r in rows if r["mode"] == mode]
        summary[mode] = {k: float(np.median([r[k] for r in mine])) for k in keys}
    if "process" in modes:
        for mode in modes:
            if mode != "process":
                summary[f"ratio_p99_{mode}_over_process"] = (summary[mode]["late_p99_ms"]
                                                             / max(summary["process"]["late_p99_ms"], 1e-3))
    summary["load_average"] = os.getloadavg()
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
