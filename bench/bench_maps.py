"""Map import: time, vertices and simplification error against map size; planning on the imported
maps, ours against OMPL RRTConnect as in ``bench/bench_families.py``; the 3D view on them.

    .venv/bin/python bench/bench_maps.py [--seeds 5] [--sizes 256 512 1024 2048 4096] [--quick]
    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python bench/bench_maps.py --view

Import (one process, side by side): the real maps of ``tests/data/maps`` and generated SLAM-like
grids (free inside, walls, pillars and salt noise, an unknown rim) of N x N cells at 5 cm, seed 1.
Per map: our import (contourpy's marching squares + shapely's simplification within half a cell),
its vertex count, the measured simplification error and the area kept, and the other well-kept way
to trace a raster -- a shapely union of one box per blocked cell (``--no-union`` skips it; it is
only run up to ``--union-up-to`` cells a side, 1024 by default) -- as a time ratio.

Planning: each imported real map and generated map up to 512 x 512, start and goal as ``mrs
import`` picks them; ours as ``mrs plan`` runs (default planner, then RRPC) and OMPL RRTConnect
(+ simplifyMax), ``--seeds`` seeds each, 10 s limit, every path checked with our exact check.

``--view`` (needs a display): frames per second of the studio's 3D view orbiting each imported
map, and the longest the GUI thread went without an event (a 5 ms timer) while a big world (20 000
blocks) built off the GUI thread.  Results: bench/results/maps.json; figures in docs/maps.md.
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

import numpy as np  # noqa: E402

MAPS = ROOT / "tests" / "data" / "maps"
RESULTS = ROOT / "bench" / "results" / "maps.json"


def slam_grid(n: int, seed: int = 1) -> np.ndarray:
    """A generated SLAM-like map, rows top to bottom, nav2's shades (0 occupied, 254 free, 205 unknown)."""
    rng = np.random.default_rng(seed)
    img = np.full((n, n), 205, dtype=np.uint8)
    yy, xx = np.mgrid[0:n, 0:n]
    c = n / 2
    r = np.hypot(xx - c, yy - c) + 0.04 * n * np.sin(np.arctan2(yy - c, xx - c) * 7)
    inside = r < 0.45 * n
    img[inside] = 254
    img[(r >= 0.45 * n) & (r < 0.45 * n + 2)] = 0  # the scanned outer wall
    for _ in range(max(4, n // 16)):  # inner walls and pillars
        x, y = rng.integers(0, n, 2)
        if rng.random() < 0.5:
            length = rng.integers(n // 20, n // 5)
            if rng.random() < 0.5:
                img[y:y + 2, x:x + length] = 0
            else:
                img[y:y + length, x:x + 2] = 0
        else:
            rr = int(rng.integers(2, max(3, n // 60)))
            y0, x0 = max(0, y - rr), max(0, x - rr)
            win = (slice(y0, y + rr + 1), slice(x0, x + rr + 1))
            img[win][(xx[win] - x) ** 2 + (yy[win] - y) ** 2 <= rr * rr] = 0
    noise = rng.random((n, n)) < 0.003
    img[noise & inside] = 0  # salt noise: single-cell specks
    ragged = rng.random((n, n)) < 0.3  # the rim of the scan: ragged unknown cells
    img[ragged & (r > 0.44 * n) & (r < 0.45 * n)] = 205
    return img


def write_map(folder: Path, name: str, img: np.ndarray, res: float = 0.05) -> Path:
    from PIL import Image

    Image.fromarray(img, "L").save(folder / f"{name}.pgm")
    y = folder / f"{name}.yaml"
    n = img.shape[0]
    y.write_text(f"image: {name}.pgm\nresolution: {res}\norigin: [{-n * res / 2}, {-n * res / 2}, 0]\n"
                 "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    return y


def union_of_boxes(blocked: np.ndarray, res: float):
    import shapely

    r, c = np.nonzero(blocked)
    return shapely.union_all(shapely.box(c * res, r * res, (c + 1) * res, (r + 1) * res))


def bench_import(maps: list[tuple[str, Path]], union_up_to: int) -> list[dict]:
    from core.world.maps import rosmap
    from core.world.maps.build import import_map

    rows = []
    for name, path in maps:
        t0 = time.perf_counter()
        imp = import_map(path)
        ours = time.perf_counter() - t0
        s = imp.stats
        row = {"map": name, "cells": s["cells"], "time_s": ours, "blocks": s["blocks"], "vertices": s["vertices"],
               "simplification_error_cells": s["simplification_error_cells"], "area_kept": s["area_kept"],
               "specks_dropped": s["specks_dropped"]}
        m = rosmap.load(path)
        if max(m.width, m.height) <= union_up_to:
            t0 = time.perf_counter()
            union_of_boxes(m.blocked(), m.info.resolution)
            row["shapely_union_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            from core.world.maps import grid

            grid.trace(m.blocked(), m.info.resolution, simplify=0.0, speck_area=0.0, keep_specks=True)
            row["contourpy_trace_s"] = time.perf_counter() - t0
        rows.append(row)
        print(f"import {name:22s} {s['cells'][0]:5d}x{s['cells'][1]:<5d} {ours * 1000:8.0f} ms  {s['blocks']:5d} blocks"
              f" {s['vertices']:7d} vertices  error {s['simplification_error_cells']:.2f} cell  kept {100 * s['area_kept']:.2f} %"
              + (f"  union/contourpy {row['shapely_union_s'] / max(row['contourpy_trace_s'], 1e-9):.0f}x" if "shapely_union_s" in row else ""),
              flush=True)
    return rows


def bench_planning(maps: list[tuple[str, Path]], seeds: int, timeout: float) -> list[dict]:
    from bench_families import run_ompl, run_ours, summarise
    from bench_planning import Ompl
    from core.motion.validator import MotionValidator
    from core.world.maps.build import import_map, make_project

    try:
        ompl = Ompl()
    except ImportError:
        ompl = None
        print("OMPL is not installed (the bench extra): ours only")
    out = []
    for name, path in maps:
        project = make_project(import_map(path))
        if project.robot.start.distance(project.robot.goal) < 1e-9:
            print(f"plan   {name:22s} the robot fits nowhere: skipped")
            continue
        validator = MotionValidator(project.world, project.robot)
        ours, theirs = [], []
        for seed in range(seeds):
            jobs = [("ours", lambda: ours.append(run_ours(project, seed, timeout, validator)))]
            if ompl is not None:
                jobs.append(("ompl", lambda: theirs.append(run_ompl(ompl, project, seed, timeout, validator))))
            for _, job in (jobs if seed % 2 else jobs[::-1]):
                job()
        row = {"map": name, "vertices": project.world.vertex_count(), "ours": summarise(ours)}
        if theirs:
            row["ompl"] = summarise(theirs)
        out.append(row)
        o, t = row["ours"], row.get("ompl")
        print(f"plan   {name:22s} {row['vertices']:6d} vertices  ours {o['success']}/{o['runs']} median "
              f"{o['median_s'] * 1000:.0f} ms" + (f"  OMPL {t['success']}/{t['runs']} median {t['median_s'] * 1000:.0f} ms"
                                                   f"  ratio {o['median_s'] / t['median_s']:.2f}x" if t else ""), flush=True)
    return out


def bench_view(maps: list[tuple[str, Path]], frames: int) -> dict:
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from app.qt_workarounds import share_gl_contexts

    share_gl_contexts()
    from PySide6.QtCore import QElapsedTimer, QTimer
    from PySide6.QtWidgets import QApplication

    from app.view3d import View3D
    from core.session.engine import MobileRobotEngine
    from core.world import geometry as geo
    from core.world.maps.build import import_map, make_project
    from core.world.model import Block

    app = QApplication.instance() or QApplication([sys.argv[0]])
    from core.world.project import read_project

    out = {"fps": {}, "gui_gap_ms": None}
    # the room sample first: the reference the imported maps are compared with (same run, same load)
    for name, path in [("room sample", None)] + maps:
        project = read_project(ROOT / "projects" / "room.mrp") if path is None else make_project(import_map(path))
        v = View3D(MobileRobotEngine(project), auto_rotate=False)
        v.resize(1100, 650)
        v.show()
        end = time.monotonic() + 600
        while v.building() and time.monotonic() < end:
            app.processEvents()
        for _ in range(10):
            app.processEvents()
        count = [0]
        v.gl.frameSwapped.connect(lambda: count.__setitem__(0, count[0] + 1))
        t0 = time.perf_counter()
        while count[0] < frames and time.perf_counter() - t0 < 120:
            v.gl.orbit(1.0, 0)
            v.gl.update()
            app.processEvents()
        fps = count[0] / (time.perf_counter() - t0)
        out["fps"][name] = fps
        print(f"view   {name:22s} {project.world.vertex_count():6d} vertices  {fps:6.1f} frames/s", flush=True)
        v.close()
    # the GUI thread while a big world builds off it
    p = make_project(import_map(maps[0][1]))  # noqa: the robot of an imported map
    p.world.wall.points = geo.rectangle(120, 120, (60, 60))
    p.world.blocks = [Block(name=f"b{i}", points=geo.square(0.25, (1 + (i % 140) * 0.85, 1 + (i // 140) * 0.85)))
                      for i in range(20000)]
    gaps = []
    clock = QElapsedTimer()
    clock.start()
    last = [clock.elapsed()]

    def tick():
        now = clock.elapsed()
        gaps.append(now - last[0])
        last[0] = now

    timer = QTimer()
    timer.setInterval(5)
    timer.timeout.connect(tick)
    timer.start()
    t0 = time.perf_counter()
    v = View3D(MobileRobotEngine(p), auto_rotate=False)
    v.resize(1100, 650)
    v.show()
    while v.building() and time.perf_counter() - t0 < 1200:
        app.processEvents()
    build = time.perf_counter() - t0
    for _ in range(20):
        app.processEvents()
    timer.stop()
    out["gui_gap_ms"] = max(gaps) if gaps else None
    out["big_build_s"] = build
    out["big_blocks"] = len(p.world.blocks)
    print(f"view   20 000 blocks built in {build:.1f} s off the GUI thread; longest GUI pause {out['gui_gap_ms']} ms", flush=True)
    v.close()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sizes", type=int, nargs="*", default=[256, 512, 1024, 2048, 4096])
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--quick", action="store_true", help="sizes 256 512, 2 seeds")
    ap.add_argument("--no-union", action="store_true", help="skip the shapely union of boxes")
    ap.add_argument("--union-up-to", type=int, default=1024, metavar="N", help="the union only on maps up to N x N")
    ap.add_argument("--no-plan", action="store_true")
    ap.add_argument("--view", action="store_true", help="3D view frames per second (needs a display)")
    ap.add_argument("--frames", type=int, default=120)
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.seeds = [256, 512], 2
    tmp = Path(tempfile.mkdtemp(prefix="mrs-bench-maps-"))
    real = [(p.parent.name, p) for p in sorted(MAPS.glob("*/*.yaml"))]
    generated = [(f"slam {n}x{n}", write_map(tmp, f"slam{n}", slam_grid(n))) for n in args.sizes]
    results = {"maps": [n for n, _ in real + generated]}
    if not (args.view and args.no_plan):  # --view --no-plan: the view alone
        results["import"] = bench_import(real + generated, 0 if args.no_union else args.union_up_to)
    if not args.no_plan:
        results["planning"] = bench_planning(real + [g for g in generated if int(g[0].split("x")[-1]) <= 512],
                                             args.seeds, args.timeout)
    if args.view:
        results["view"] = bench_view([m for m in real if m[0] in ("turtlebot3_world", "tb3_sandbox")]
                                     + [g for g in generated if int(g[0].split("x")[-1]) <= 1024], args.frames)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    old = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    old.update(results)
    RESULTS.write_text(json.dumps(old, indent=1))
    print("wrote", RESULTS)
    return 0


if __name__ == "__main__":
    sys.exit(main())
