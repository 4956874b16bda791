"""Frames per second of the studio's 3D view, the drawing before and after the frame-rate work side
by side in one run (needs a display: Xvfb + llvmpipe is the case that matters).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python bench/bench_view_fps.py [--frames 40] [--rounds 2]

Scenes: the room sample, an imported SLAM-like 2048 x 2048 map (``bench_maps.slam_grid``, seed 1),
the real SLAM map ``tests/data/maps/tb3_sandbox`` and a 20 000-block world (``bench_view3d.world_project``).
Per scene both drawings are built once (``View3D(legacy_draw=True)``: a GLTextItem per label, every
outline edge, no back-face culling, blocks merged above 150; the new one: one painter for all labels,
outlines within ``app.scene.OUTLINE_BUDGET``, back faces culled, blocks merged above 40) and their
frames are timed in alternating rounds (old, new, old, new ...) so that both see the same load.
A frame = ``orbit(1 degree)`` + ``update()`` until ``frameSwapped``.  Reported: frames/s, ms per
frame p50 and p95, and new/old ratios.

Three drawings: ``old`` (``legacy_draw``), ``prev`` (the drawing before the 45 000-block work,
``View3D(flat_blocks=False)``) and ``new``; beside the wall time per frame, the GUI thread's CPU time
per frame (``time.thread_time``: less swayed by the load; run with ``LP_NUM_THREADS=0`` and it is all
of llvmpipe's work).  For merged worlds also the pause when a finished build goes on screen
(``View3D._install`` + the first frame).

Then the GUI thread while orbiting the 20 000- and 45 000-block worlds with the studio's own auto-rotation (its
40 ms timer): the lateness of a 10 ms timer (how much later than 10 ms each tick came), p50 / p95 /
max, for both drawings.  Results: bench/results/view_fps.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))] if v else float("nan")


def install_pause(app, v, project):
    """What the GUI thread does when a build off the thread has finished: ``View3D._install`` of the
    finished meshes (the same ones again) and the first frame with them (which uploads them)."""
    from app import scene

    m = scene.world_meshes(project.world, wall_rgba=(0.72, 0.69, 0.63, 1.0),
                           block_rgbas=[v._block_color(b) for b in project.world.blocks], floor_rgba=(0.85, 0.85, 0.82, 1.0),
                           merge=True, outline_budget=None if v.legacy_draw else scene.OUTLINE_BUDGET,
                           flat_blocks=v.flat_blocks)
    keep = list(v.gl.items)
    for it in keep:
        v.gl.removeItem(it)
    t, c = time.perf_counter(), time.thread_time()
    v._install(m)
    target = v.swaps + 1
    v.gl.update()
    while v.swaps < target:
        app.processEvents()
    out = {"install_first_frame_ms": 1000 * (time.perf_counter() - t), "install_first_frame_cpu_ms": 1000 * (time.thread_time() - c)}
    for it in list(v.gl.items):
        v.gl.removeItem(it)
    for it in keep:
        v.gl.addItem(it)
    return out


def scenes(which):
    from bench_maps import slam_grid, write_map
    from bench_view3d import world_project
    from core.world.maps.build import import_map, make_project
    from core.world.project import read_project

    out = []
    if "room" in which:
        out.append(("room sample", lambda: read_project(ROOT / "projects" / "room.mrp")))
    if "slam" in which:
        def slam():
            folder = Path(tempfile.mkdtemp(prefix="mrs-fps-"))
            return make_project(import_map(write_map(folder, "slam2048", slam_grid(2048))))
        out.append(("SLAM-like 2048x2048", slam))
    if "tb3" in which:
        out.append(("tb3_sandbox (real)", lambda: make_project(import_map(ROOT / "tests/data/maps/tb3_sandbox/tb3_sandbox.yaml"))))
    if "big" in which:
        out.append(("20 000 blocks", lambda: world_project(20000)))
    if "huge" in which:  # not in the default set: the 45 000-block case
        out.append(("45 000 blocks", lambda: world_project(45000)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40, help="frames per round and drawing")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--orbit-s", type=float, default=6.0, help="seconds of auto-rotation for the lateness")
    ap.add_argument("--scenes", default="room,slam,tb3,big", help="of room, slam, tb3, big, huge (45 000 blocks)")
    ap.add_argument("--size", default="1100x650", help="the view's size in pixels")
    args = ap.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))

    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QElapsedTimer, QTimer
    from PySide6.QtWidgets import QApplication

    from app.view3d import View3D
    from core.session.engine import MobileRobotEngine

    app = QApplication.instance() or QApplication([sys.argv[0]])
    results = {"frames": args.frames, "rounds": args.rounds, "size": args.size, "scenes": {}}

    def make(project, kind):
        legacy = kind == "old"
        v = View3D(MobileRobotEngine(project.copy()), auto_rotate=False, legacy_draw=legacy,
                   flat_blocks=kind == "new", **({"merge_threshold": 150} if legacy else {}))
        v.resize(width, height)
        v.show()
        end = time.monotonic() + 900
        while v.building() and time.monotonic() < end:
            app.processEvents()
        for _ in range(10):
            app.processEvents()
        v.swaps = 0

        def swapped(v=v):
            v.swaps += 1
        v.gl.frameSwapped.connect(swapped)
        return v

    def frames(v, n, cpu=None):
        out = []
        for _ in range(n):
            t, c = time.perf_counter(), time.thread_time()
            target = v.swaps + 1
            v.gl.orbit(1.0, 0)
            v.gl.update()
            while v.swaps < target:
                app.processEvents()
            out.append(1000 * (time.perf_counter() - t))
            if cpu is not None:
                cpu.append(1000 * (time.thread_time() - c))
        return out

    renderer = None
    for name, load in scenes(args.scenes.split(",")):
        project = load()
        kinds = ("old", "prev", "new")
        views = {k: make(project, k) for k in kinds}
        if renderer is None:
            renderer = views["new"].gl_info().get("OpenGL renderer", "?")
        ms = {k: [] for k in kinds}
        cpu = {k: [] for k in kinds}
        for k in views:
            frames(views[k], 3)  # warm-up
        for r in range(args.rounds):
            for k in (kinds if r % 2 == 0 else kinds[::-1]):
                views[k].raise_()
                ms[k].extend(frames(views[k], args.frames, cpu[k]))
        row = {"vertices": project.world.vertex_count(), "blocks": len(project.world.blocks)}
        for k in ms:
            row[k] = {"fps": 1000 * len(ms[k]) / sum(ms[k]), "p50_ms": statistics.median(ms[k]),
                      "p95_ms": pct(ms[k], 0.95), "gui_cpu_p50_ms": statistics.median(cpu[k]),
                      "items": len(views[k].gl.items), "outline": views[k].outline_kind}
        if len(project.world.blocks) > 40:  # merged: the pause when a finished build is put on screen
            for k in kinds:
                row[k].update(install_pause(app, views[k], project))
        row["fps_ratio_new_old"] = row["new"]["fps"] / row["old"]["fps"]
        row["fps_ratio_new_prev"] = row["new"]["fps"] / row["prev"]["fps"]
        row["p95_ratio_new_prev"] = row["new"]["p95_ms"] / row["prev"]["p95_ms"]
        row["gui_cpu_ratio_new_prev"] = row["new"]["gui_cpu_p50_ms"] / row["prev"]["gui_cpu_p50_ms"]
        results["scenes"][name] = row
        print(f"{name:22s} {row['vertices']:7d} vertices {row['blocks']:6d} blocks | "
              + " | ".join(f"{k}: {row[k]['fps']:5.1f} fps p50 {row[k]['p50_ms']:6.1f} ms p95 {row[k]['p95_ms']:6.1f} ms"
                           f" GUI CPU {row[k]['gui_cpu_p50_ms']:5.1f} ms" for k in kinds)
              + f" | new/old fps {row['fps_ratio_new_old']:.2f}x, new/prev fps {row['fps_ratio_new_prev']:.2f}x"
              f" p95 {row['p95_ratio_new_prev']:.2f}x GUI CPU {row['gui_cpu_ratio_new_prev']:.2f}x", flush=True)
        if "install_first_frame_ms" in row["new"]:
            print("  install + first frame (GUI thread): " + " | ".join(
                f"{k}: {row[k]['install_first_frame_ms']:.0f} ms (CPU {row[k]['install_first_frame_cpu_ms']:.0f} ms)"
                for k in kinds), flush=True)
        if name in ("20 000 blocks", "45 000 blocks"):
            lateness = results.setdefault("orbit_lateness", {}).setdefault(name, {})
            order = kinds + kinds[::-1]
            for k in order[: len(kinds) * max(1, min(2, args.rounds))]:
                v = views[k]
                v.raise_()
                late = []
                clock = QElapsedTimer()
                timer = QTimer()
                timer.setInterval(10)
                last = [0]

                def tick():
                    now = clock.elapsed()
                    late.append(max(0, now - last[0] - 10))
                    last[0] = now
                clock.start()
                timer.timeout.connect(tick)
                timer.start()
                v.set_auto_rotate(True)
                shown0 = v.swaps
                t0 = time.perf_counter()
                while time.perf_counter() - t0 < args.orbit_s:
                    app.processEvents()
                v.set_auto_rotate(False)
                timer.stop()
                prev = lateness.get(k, {"late": [], "frames": 0, "s": 0.0})
                prev["late"] += late[1:]
                prev["frames"] += v.swaps - shown0
                prev["s"] += args.orbit_s
                lateness[k] = prev
            for k, d in lateness.items():
                lat = d.pop("late")
                d.update({"p50_ms": pct(lat, 0.5), "p95_ms": pct(lat, 0.95), "max_ms": max(lat) if lat else None,
                          "fps": d["frames"] / d["s"]})
                print(f"  orbit (auto-rotate) on {name}, {k}: 10 ms timer late p50 {d['p50_ms']} ms, "
                      f"p95 {d['p95_ms']} ms, max {d['max_ms']} ms; {d['fps']:.1f} frames/s", flush=True)
        for v in views.values():
            v.close()
            v.deleteLater()
        app.processEvents()
    results["renderer"] = renderer
    print(f"renderer: {renderer}")
    out = ROOT / "bench" / "results" / "view_fps.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
