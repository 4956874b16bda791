"""Frames per second of the studio's 3D view with a 500-block world, and the time from start
to the first frame.  needs-display: scripts/bench runs this under xvfb-run (OpenGL).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python bench/bench_view3d.py [--frames N]

Each frame is forced with ``view.gl.update()`` and counted on ``frameSwapped`` (so no vsync or
timer limits it); the camera orbits 1 degree per frame.  Two modes: one GLMeshItem per block
drawn (``per-block``) and the blocks drawn as one merged mesh with the per-block items hidden
(``merged``, the default above ``View3D.merge_threshold`` blocks).  Results also go to
bench/results/view3d.json.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
T0 = time.perf_counter()  # "start" = the process got here
if os.environ.get("MRS_BENCH_TRACE"):
    import faulthandler

    faulthandler.dump_traceback_later(float(os.environ["MRS_BENCH_TRACE"]), exit=True)


def world_project(n_blocks: int, seed: int = 1):
    """A 60 x 45 m hall with ``n_blocks`` blocks (boxes, triangles, L-shapes, 8-gons)."""
    from core.world import geometry as geo
    from core.world.model import Block, Pose, new_project

    rnd = random.Random(seed)
    p = new_project(f"{n_blocks} blocks")
    W, H = 60.0, 45.0
    p.world.wall.points = geo.rectangle(W, H, (W / 2, H / 2))
    cols = math.ceil(math.sqrt(n_blocks * W / H))
    rows = math.ceil(n_blocks / cols)
    dx, dy = W / (cols + 1), H / (rows + 1)
    blocks = []
    for i in range(n_blocks):
        cx, cy = dx * (1 + i % cols), dy * (1 + i // cols)
        s = min(dx, dy) * 0.35
        kind = i % 4
        if kind == 0:
            pts = geo.rectangle(s * 1.6, s, (cx, cy))
        elif kind == 1:
            pts = geo.regular_polygon(3, s, (cx, cy), rnd.uniform(0, 6.28))
        elif kind == 2:
            pts = [(cx - s, cy - s), (cx + s, cy - s), (cx + s, cy - s / 3), (cx - s / 3, cy - s / 3),
                   (cx - s / 3, cy + s), (cx - s, cy + s)]
        else:
            pts = geo.regular_polygon(8, s, (cx, cy))
        blocks.append(Block(name=f"b{i}", points=pts, height=rnd.uniform(0.2, 1.0)))
    p.world.blocks = blocks
    p.robot.start = Pose(0.6, 0.6, 0)
    p.robot.goal = Pose(W - 0.6, H - 0.6, 0)
    return p


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--blocks", type=int, default=500)
    ap.add_argument("--frames", type=int, default=120)
    args = ap.parse_args()

    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtWidgets import QApplication

    from app.view3d import View3D
    from core.session.engine import MobileRobotEngine

    app = QApplication([sys.argv[0]])
    t_app = time.perf_counter()
    project = world_project(args.blocks)
    results = {"blocks": args.blocks, "frames": args.frames}

    def wait_frame(view, swaps, timeout=30.0):
        target = swaps[0] + 1
        end = time.perf_counter() + timeout
        while swaps[0] < target:
            app.processEvents()
            if time.perf_counter() > end:
                raise SystemExit("no frame was drawn (is there a display?)")

    for mode, threshold in (("merged", 150), ("per-block", 10 ** 9)):
        t_build0 = time.perf_counter()
        view = View3D(MobileRobotEngine(project.copy()), merge_threshold=threshold, auto_rotate=False)
        t_build = time.perf_counter() - t_build0
        swaps = [0]
        view.gl.frameSwapped.connect(lambda: swaps.__setitem__(0, swaps[0] + 1))
        view.resize(1280, 800)
        view.show()
        wait_frame(view, swaps)
        t_first = time.perf_counter()
        if mode == "merged":
            results["start_to_first_frame_s"] = t_first - T0
            results["qapp_to_first_frame_s"] = t_first - t_app
        # warm up, then time N forced frames
        for _ in range(5):
            view.gl.orbit(1.0, 0)
            view.gl.update()
            wait_frame(view, swaps)
        t = time.perf_counter()
        for _ in range(args.frames):
            view.gl.orbit(1.0, 0)
            view.gl.update()
            wait_frame(view, swaps)
        dt = time.perf_counter() - t
        t_rb = time.perf_counter()
        view.rebuild(reset_camera=False)
        t_rebuild = time.perf_counter() - t_rb
        results[mode] = {
            "fps": args.frames / dt,
            "ms_per_frame": 1000 * dt / args.frames,
            "build_s": t_build,
            "first_frame_after_show_s": t_first - (t_build0 + t_build),
            "rebuild_s": t_rebuild,
            "mesh_items": len(view.mesh_items()),
            "visible_block_items": sum(i.visible() for i in view.block_items),
        }
        view.close()
        view.deleteLater()
        app.processEvents()

    # the whole main window: construct, show, open the 500-block project, first frame of it
    import tempfile

    from PySide6.QtCore import QSettings

    from app.main_window import MainWindow
    from core.world.project import save_project

    tmp = tempfile.mkdtemp(prefix="mrs-bench-")
    location = os.path.join(tmp, "blocks.mrp")
    save_project(project, location)
    t = time.perf_counter()
    win = MainWindow(MobileRobotEngine(), QSettings(os.path.join(tmp, "s.ini"), QSettings.Format.IniFormat),
                     auto_rotate=False)
    def fail(title, message):
        raise SystemExit(f"{title}: {message}")

    win.show_error = fail
    swaps = [0]
    win.view.gl.frameSwapped.connect(lambda: swaps.__setitem__(0, swaps[0] + 1))
    win.show()
    win.open_project(location, confirm=False)
    end = time.perf_counter() + 30
    while win.view.build_count < 2 or swaps[0] < 1:
        app.processEvents()
        if time.perf_counter() > end:
            raise SystemExit("the main window drew no frame")
    n = swaps[0]
    while swaps[0] == n:  # a frame after the project's scene was built
        win.view.gl.update()
        app.processEvents()
    results["main_window_open_to_first_frame_s"] = time.perf_counter() - t
    info = win.view.gl_info()
    win.engine._dirty = False
    win.close()
    results["renderer"] = info.get("OpenGL renderer", "?")
    print(f"3D view, {args.blocks} blocks, {args.frames} frames, renderer: {results['renderer']}")
    print(f"  start -> first frame (merged, incl. imports+QApplication): {results['start_to_first_frame_s']:.2f} s"
          f"  (QApplication -> first frame {results['qapp_to_first_frame_s']:.2f} s)")
    print(f"  main window: construct + open the {args.blocks}-block project -> first frame: "
          f"{results['main_window_open_to_first_frame_s']:.2f} s")
    for mode in ("merged", "per-block"):
        r = results[mode]
        print(f"  {mode:9s}: {r['fps']:6.1f} fps ({r['ms_per_frame']:.1f} ms/frame), build {r['build_s']:.2f} s, "
              f"first frame after show {r['first_frame_after_show_s']:.2f} s, rebuild {r['rebuild_s']:.2f} s, "
              f"{r['mesh_items']} mesh items ({r['visible_block_items']} block items drawn)")
    os.makedirs(os.path.join(ROOT, "bench", "results"), exist_ok=True)
    with open(os.path.join(ROOT, "bench", "results", "view3d.json"), "w") as f:
        json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
