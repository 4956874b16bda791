"""Real-time playback and the live drive pose, measured in the studio's main window.
needs-display: run under xvfb-run (OpenGL).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python bench/bench_playback.py [--seconds S]

1. Playback on the 500-block world (bench_view3d's hall): for each rate the SimulationControl
   plays for S wall-clock seconds; reported: path time advanced / wall time (1.00 = real time at
   1x), timer ticks and 3D frames drawn per second, frames dropped.  The thesis's frame stepping
   (40 ms) is measured beside it: its path-time ratio shows how far rendering sets its pace.
2. Live pose: the Command editor runs the generated drive script on the simulated robot (room.mrp),
   then on a bus (the same drives as remote nodes on a virtual channel); reported: live poses per
   second, and the delay to the next 3D frame swapped on screen (median and 95th percentile): on
   the simulated robot from a pose's emission (the sampling interval, LIVE_POSE_MS, comes on top
   at worst), on the bus from the newest drive frame (TPDO4, its send timestamp).
Results also go to bench/results/playback.json.  Absolute times swing with the machine's load:
compare the ratios within one run.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="mrs-bench-")


def pump(app, seconds, until=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        app.processEvents()
        time.sleep(0.002)


def measure_live(app, w, ed, target: str) -> dict:
    """One run of the generated script; ``target`` "simulated" (the studio's own drives) or "bus"
    (simulated drives as remote nodes on a virtual channel, seen only through the server).  On
    the bus the delay counts from the drive's newest TPDO frame (its send timestamp) to the
    screen; on the simulated robot from the pose's emission (sampling comes on top)."""
    drives = None
    if target == "bus":
        from canopen.devices import SimulatedRobot

        channel = f"bench-live-{os.getpid()}"
        drives = SimulatedRobot([d.node for d in ed.engine.robot.drives], interface="virtual",
                                channel=channel).start()
        ed.set_target("bus", interface="virtual", channel=channel)
    ed.editor.document().setModified(False)  # the last run's script: no question
    ed.generate_from_path(time_scale=2, margin_ms=500)
    emitted, delays, pending, newest = [], [], [], [0.0]

    def on_frame(frame):
        if frame.direction == "rx" and 0x480 <= frame.can_id < 0x500:   # the feed's TPDO4
            newest[0] = max(newest[0], frame.timestamp or time.time())

    def on_pose(*_):
        emitted.append(time.perf_counter())
        age = time.time() - newest[0] if drives is not None and newest[0] else 0.0
        pending.append((emitted[-1], age))

    def on_swap():
        now = time.perf_counter()
        while pending:
            t, age = pending.pop()
            delays.append(now - t + age)

    server = ed._server()
    server.add_listener(on_frame)
    ed.livePose.connect(on_pose)
    w.view.gl.frameSwapped.connect(on_swap)
    redraw = lambda *_: w.view.gl.update()  # noqa: E731
    ed.livePose.connect(redraw)
    ed.last_outcome = None
    t0 = time.perf_counter()
    ed.run(target)
    pump(app, 120, until=lambda: ed.last_outcome is not None)  # runFinished arrives after the thread ends
    wall = time.perf_counter() - t0
    for sig, slot in ((ed.livePose, on_pose), (ed.livePose, redraw), (w.view.gl.frameSwapped, on_swap)):
        sig.disconnect(slot)
    server.remove_listener(on_frame)
    span = (emitted[-1] - emitted[0]) if len(emitted) > 1 else float("nan")
    live = {"target": target, "poses": len(emitted), "run_s": round(wall, 2),
            "poses_per_s_while_moving": round((len(emitted) - 1) / span, 1) if span == span and span > 0 else None,
            "delay_to_screen_ms_median": round(1000 * statistics.median(delays), 1) if delays else None,
            "delay_to_screen_ms_p95": round(1000 * sorted(delays)[int(0.95 * (len(delays) - 1))], 1) if delays else None,
            "sampling_interval_ms": 25, "final_error_cm": round(100 * ed.final_error, 2) if ed.final_error is not None else None}
    live["status"] = ed.last_outcome.status if ed.last_outcome else None
    print(live)
    if drives is not None:
        if ed.server is not None:
            ed.server.close()
        drives.stop()
    return live


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args(argv)
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow
    from bench_view3d import world_project
    from core.session.engine import MobileRobotEngine
    from core.world.model import Path, Pose

    app = QApplication([sys.argv[0]])
    engine = MobileRobotEngine()
    engine.set_project(world_project(500), dirty=False)
    settings = QSettings(os.path.join(os.environ["XDG_CONFIG_HOME"], "s.ini"), QSettings.Format.IniFormat)
    w = MainWindow(engine, settings, auto_rotate=False)
    w.show()
    pump(app, 1.0)
    engine.set_path(Path([Pose(0.6, 0.6, 0.0), Pose(30.0, 0.6, 0.0), Pose(59.0, 0.6, 1.57)]))
    pump(app, 0.5)
    sc = w.sim_control
    swaps = [0]
    w.view.gl.frameSwapped.connect(lambda: swaps.__setitem__(0, swaps[0] + 1))
    # every pose change repaints the view (what the main window does on poseChanged, made visible)
    sc.poseChanged.connect(lambda *_: w.view.gl.update())
    last_pose_at = [0.0]
    sc.poseChanged.connect(lambda *_: last_pose_at.__setitem__(0, time.perf_counter()))
    results = {"world": "500 blocks", "total_path_s": round(sc.total(), 2), "playback": []}
    modes = [("real time", r) for r in (1.0, 4.0)] + [("frames 40 ms", None)]
    for mode, rate in modes:
        sc.stop()
        if rate is None:
            sc.set_speed(40)
        else:
            sc.set_rate(rate)
        swaps[0] = 0
        t0 = time.perf_counter()
        sc.run()
        pump(app, args.seconds, until=lambda: not sc.is_running())
        wall = time.perf_counter() - t0
        path_t = sc.elapsed()
        shown_wall = last_pose_at[0] - t0  # the wall time of the pose last shown
        sc.pause()
        row = {"mode": mode, "rate": rate, "wall_s": round(wall, 3), "path_s": round(path_t, 3),
               "path_per_wall": round(path_t / wall, 4),
               "real_time_ratio": round(path_t / shown_wall / rate, 4) if rate else None,
               "ticks_per_s": round(sc.ticks / wall, 1) if rate else None,
               "frames_drawn_per_s": round(swaps[0] / wall, 1), "frames_dropped": sc.dropped_frames if rate else 0}
        results["playback"].append(row)
        print(row)

    # live pose: room.mrp, a generated script on the simulated robot, then on a bus
    engine.open(os.path.join(ROOT, "projects", "room.mrp"))
    r = engine.robot
    engine.set_path(Path([r.start, Pose(1.0, 5.0, 0.0), Pose(3.0, 6.0, 0.5)]))
    pump(app, 0.5)
    ed = w.open_tool("command_editor")
    results["live_pose"] = measure_live(app, w, ed, "simulated")
    results["live_pose_bus"] = measure_live(app, w, ed, "bus")
    ed.editor.document().setModified(False)
    ed.shutdown()
    engine._dirty = False
    w.close()
    out = os.path.join(ROOT, "bench", "results")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "playback.json"), "w") as f:
        json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
