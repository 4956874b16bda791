"""The studio's event loop during *Drive with sensing*: how late a 10 ms QTimer fires while the
window runs a drive, with the loop in a child process (``core.drive.worker.DriveProcess``, what
the window uses) against a thread of the GUI's process (``DriveThread``, as before), side by side
in one run (interleaved), on the same project, seed and speed.

Lateness of a tick = (time between two timeouts) - 10 ms.  Reported: p50 / p99 / max per mode and
the ratio thread / process.  The machine is shared: the ratio is what counts.

Run: ``QT_QPA_PLATFORM=offscreen PYTHONPATH=. .venv/bin/python bench/bench_drive_gui.py [--runs 2]
[--project projects/corridor-detour.mrp] [--speed 0] [--json bench/results/drive_gui.json]``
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


def one(app, project: str, seed: int, speed: float, worker_class) -> dict:
    from PySide6.QtCore import QEventLoop, QTimer

    from app.drive_sensing import SPEEDS, DriveSensingWindow
    from core.session.engine import MobileRobotEngine

    engine = MobileRobotEngine()
    engine.open(project)
    w = DriveSensingWindow(engine)
    w.worker_class = worker_class
    w.resize(1366, 768)
    w.show()
    w.seed_box.setValue(seed)
    w.speed_box.setCurrentIndex([v for _, v in SPEEDS].index(speed))
    gaps: list[float] = []
    last = [None]

    def tick():
        now = time.perf_counter()
        if last[0] is not None:
            gaps.append(now - last[0])
        last[0] = now

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    done = []
    loop = QEventLoop()
    w.finished.connect(lambda r: (done.append(r), loop.quit()))
    t0 = time.perf_counter()
    w.start()
    timer.start()
    loop.exec()                    # the studio's own event loop, until the drive ends
    timer.stop()
    wall = time.perf_counter() - t0
    r = done[0]
    w.close()
    app.processEvents()
    late = np.maximum(np.asarray(gaps) - 0.010, 0.0)
    return {"mode": worker_class.__name__, "stop_reason": getattr(r, "stop_reason", None),
            "sim_time_s": getattr(r, "sim_time_s", None), "wall_s": wall, "ticks": len(gaps),
            "late_p50_ms": float(np.percentile(late, 50) * 1000), "late_p99_ms": float(np.percentile(late, 99) * 1000),
            "late_max_ms": float(late.max() * 1000)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--project", default=str(ROOT / "projects" / "corridor-detour.mrp"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--speed", type=float, default=0.0, help="speed factor (0: as fast as possible)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtWidgets import QApplication

    from core.drive.worker import DriveProcess, DriveThread

    app = QApplication.instance() or QApplication([])
    rows = []
    for _ in range(args.runs):
        for cls in (DriveThread, DriveProcess):        # interleaved
            row = one(app, args.project, args.seed, args.speed, cls)
            rows.append(row)
            print(json.dumps(row), flush=True)
    summary = {}
    for mode in ("DriveThread", "DriveProcess"):
        mine = [r for r in rows if r["mode"] == mode]
        summary[mode] = {k: float(np.median([r[k] for r in mine])) for k in ("late_p50_ms", "late_p99_ms", "late_max_ms")}
    summary["ratio_p99_thread_over_process"] = (summary["DriveThread"]["late_p99_ms"]
                                                / max(summary["DriveProcess"]["late_p99_ms"], 1e-3))
    summary["load_average"] = os.getloadavg()
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
