"""The studio's event loop during a Command editor run with the live robot: how late a 10 ms
QTimer fires while the main window's Command editor runs a script generated from the planned path
on the simulated robot (or on drives on a virtual CAN bus, ``--target bus``), with the live pose
in the 3D view, the telemetry dock and the bus monitor, as a user sees it.

Lateness of a tick = (time between two timeouts) - 10 ms; reported p50 / p99 / max per run and
the median over the runs, with the load average, and the GUI process's own CPU time (all its
threads) per wall-clock second: with the run in the process, the simulated drives' threads
(``sim-node-*``, ``sim-robot-clock``), the script runner and the live-pose sampler take the GIL
beside the GUI thread (py-spy, ``--threads``: together more samples than the GUI thread's Python).
``--modes`` (interleaved, side by side; default ``thread worker idle``): ``thread`` the whole run in
threads of the GUI's process (before), ``child`` the same with the simulated drives alone in a
child process (``run_mode="child"``), ``worker`` the whole run -- server, drives, runner,
live pose, telemetry -- in one worker process (``core.session.script_worker``, the studio's
default), ``idle`` the window without a run; with ratios worker/thread (and child/thread).
``--target bus``: the drives in the benchmark's process behind python-can-remote on loopback
(a bus the worker can open too).

Run (an X server for the 3D view: ``xvfb-run -a -s "-screen 0 1366x768x24"``):
``QT_QPA_PLATFORM=xcb PYTHONPATH=. .venv/bin/python bench/bench_command_editor.py [--runs 2]
[--target simulated|bus] [--time-scale 3] [--without-3d] [--modes thread worker idle]
[--json bench/results/command_editor_worker.json]``
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from _lateness import Lateness  # noqa: E402  (the one lateness probe of the GUI benches)


IDLE_S = 6.0   # how long the "idle" mode measures (about as long as a run)


def one(app, target: str, time_scale: float, view3d: bool = True, mode: str = "worker") -> dict:
    from PySide6.QtCore import QEventLoop, QSettings, QTimer

    from app import messages
    from app.main_window import MainWindow
    from core.session.engine import MobileRobotEngine
    from core.world.model import Path as RobotPath
    from core.world.model import Pose

    messages.question = lambda *a, **k: messages.QMessageBox.StandardButton.Discard
    engine = MobileRobotEngine()
    engine.open(ROOT / "projects" / "room.mrp")
    r = engine.robot
    engine.set_path(RobotPath([r.start, Pose(2.0, 1.2, 0.2), Pose(3.0, 1.4, 0.4)]))
    tmp = tempfile.mkdtemp(prefix="bench-ce-")
    w = MainWindow(engine, QSettings(os.path.join(tmp, "s.ini"), QSettings.Format.IniFormat), auto_rotate=False)
    w.ask_discard = lambda: "discard"
    w.resize(1366, 768)
    w.show()
    ed = w.open_tool("command_editor")
    # "worker": the whole run in a worker process (the studio's way); "thread": in threads of the
    # GUI's process, as before (the baseline, side by side); "child": the simulated drives alone in a child
    ed.set_run_mode("thread" if mode == "idle" else mode)
    if not view3d:         # the 3D view hidden: what the run alone costs the event loop
        w.view.hide()
    bus_robot = front = None
    if target == "bus":
        from canopen.devices import SimulatedRobot
        from canopen.devices.__main__ import _RemoteFront

        channel = f"bench-ce-{os.getpid()}-{time.monotonic_ns()}"
        bus_robot = SimulatedRobot([d.node for d in r.drives], interface="virtual", channel=channel).start()
        front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
        ed.set_target("bus", interface="remote", channel=front.url)
    assert ed.generate_from_path(time_scale=time_scale, margin_ms=500)
    for _ in range(20):
        app.processEvents()
    poses = [0]
    probe = Lateness(10)
    ed.livePose.connect(lambda p, d: poses.__setitem__(0, poses[0] + 1))
    done = []
    loop = QEventLoop()
    ed.runFinished.connect(lambda o: (done.append(o), loop.quit()))
    t0, cpu0 = time.perf_counter(), time.process_time()
    if mode == "idle":      # no run: the same window, the same machine -- the scheduler's share of the lateness
        run_call = 0.0
        QTimer.singleShot(int(IDLE_S * 1000), loop.quit)
    else:
        assert ed.run(target)
        run_call = time.perf_counter() - t0   # the GUI thread in run(): with "child" the first run starts the process
    probe.start()
    loop.exec()
    probe.stop()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - cpu0      # the GUI process's CPU time, all its threads (the run's included)
    outcome = done[0] if done else type("NoRun", (), {"status": "no run"})()
    ed.shutdown()
    if front is not None:
        front.close()
    if bus_robot is not None:
        bus_robot.stop()
    w.close()
    app.processEvents()
    return {"mode": mode, "view3d": view3d, "run_call_ms": run_call * 1000, "target": target, "status": outcome.status, "wall_s": wall,
            "live_poses": poses[0], **probe.summary(), "gui_cpu_s": cpu, "gui_cpu_share": cpu / wall}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--target", choices=("simulated", "bus"), default="simulated")
    ap.add_argument("--time-scale", type=float, default=3.0, help="the generated script's time scale")
    ap.add_argument("--without-3d", action="store_true",
                    help="also runs with the 3D view hidden, interleaved (software GL under Xvfb is slow)")
    ap.add_argument("--modes", nargs="+", choices=("thread", "child", "worker", "idle"),
                    default=["thread", "worker", "idle"],
                    help="where the run goes: threads of the GUI's process (before), the simulated drives "
                         "alone in a child, the whole run in a worker process (the studio's default); "
                         "idle: the window without a run (what the loaded machine alone costs); "
                         "interleaved, side by side")
    ap.add_argument("--hidden-only", action="store_true", help="only runs with the 3D view hidden")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    from PySide6.QtWidgets import QApplication

    from app.qt_workarounds import collect_in_main_thread, share_gl_contexts

    share_gl_contexts()  # as the studio does: each run's window has its own GL context (shaders are shared)
    app = QApplication.instance() or QApplication([])

    collect_in_main_thread()
    rows = []
    views = (False,) if args.hidden_only else (True, False) if args.without_3d else (True,)
    for _ in range(args.runs):
        for view3d in views:        # interleaved
            for mode in args.modes:
                row = one(app, args.target, args.time_scale, view3d, mode)
                rows.append(row)
                print(json.dumps(row), flush=True)
    summary = {}
    keys = ("late_p50_ms", "late_p99_ms", "late_max_ms", "gui_cpu_s", "gui_cpu_share", "run_call_ms")
    for view3d in views:
        name = "with 3D view" if view3d else "3D view hidden"
        for mode in args.modes:
            mine = [r for r in rows if r["view3d"] == view3d and r["mode"] == mode]
            summary[f"{name}, run: {mode}"] = {k: float(np.median([r[k] for r in mine])) for k in keys}
        for other in ("worker", "child"):     # ratios: other / thread (< 1: better)
            if other in args.modes and "thread" in args.modes:
                a, b = summary[f"{name}, run: {other}"], summary[f"{name}, run: thread"]
                summary[f"{name}, ratio {other}/thread"] = {k: (a[k] / b[k] if b[k] else float("nan"))
                                                            for k in keys[:5]}
    summary["load_average"] = os.getloadavg()
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
