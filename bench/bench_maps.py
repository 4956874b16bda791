"""Map import: time, vertices and simplification error against map size; planning on the imported
maps, ours against OMPL RRTConnect as in ``bench/bench_families.py``; the 3D view on them.

    .venv/bin/python bench/bench_maps.py [--seeds 5] [--sizes 256 512 1024 2048 4096] [--quick]
        [--commands 2048 4096 8000 [--before REV] [--before-up-to 2048]] [--round-trip SEEDS]
    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python bench/bench_maps.py --view

Import (one process, side by side): the real maps of ``tests/data/maps`` and generated SLAM-like
grids (free inside, walls, pillars and salt noise, an unknown rim) of N x N cells at 5 cm, seed 1.
Per map: our import (contourpy's marching squares + shapely's simplification within half a cell),
its vertex count, the measured simplification error and the area kept, and the other well-kept way
to trace a raster -- a shapely union of one box per blocked cell (``--no-union`` skips it; it is
only run up to ``--union-up-to`` cells a side, 1024 by default) -- as a time ratio.

``--commands``: the whole ``mrs import`` in fresh processes on the real maps and generated maps of
these sides, time and peak memory, alternately with the code of ``--before`` (a git revision,
checked out to a temporary folder) on maps up to ``--before-up-to`` cells a side.
``--round-trip``: export then import SEEDS seeded worlds at 2, 5, 10 and 20 cm, the Hausdorff
distances both ways in cells.

Planning: each imported real map and generated map up to ``--plan-up-to`` (1024) cells a side, start and goal as ``mrs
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
    yy, xx = np.ogrid[0:n, 0:n]
    c = n / 2
    dy, dx = (yy - c).astype(np.float32), (xx - c).astype(np.float32)
    r = np.hypot(dx, dy) + np.float32(0.04 * n) * np.sin(np.arctan2(dy, dx) * np.float32(7))
    del dy, dx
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
            wy, wx = np.ogrid[y0:min(n, y + rr + 1), x0:min(n, x + rr + 1)]
            img[y0:y + rr + 1, x0:x + rr + 1][(wx - x) ** 2 + (wy - y) ** 2 <= rr * rr] = 0
    for k in range(0, n, 1024):  # rows in chunks: bounded memory on 8 000 x 8 000
        rows = slice(k, min(n, k + 1024))
        noise = rng.random((rows.stop - k, n), dtype=np.float32) < 0.003
        img[rows][noise & inside[rows]] = 0  # salt noise: single-cell specks
        ragged = rng.random((rows.stop - k, n), dtype=np.float32) < 0.3  # the rim of the scan: ragged unknown cells
        rr_ = r[rows]
        img[rows][ragged & (rr_ > 0.44 * n) & (rr_ < 0.45 * n)] = 205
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


# the peak resident memory of the command's own image: VmHWM (ru_maxrss would carry the bench's
# own peak into the child across fork and exec on Linux)
RUNNER = ("import atexit, resource, sys\n"
          "def peak():\n"
          "    for line in open('/proc/self/status'):\n"
          "        if line.startswith('VmHWM:'):\n"
          "            return int(line.split()[1])\n"
          "    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
          "atexit.register(lambda: print('MAXRSS', peak(), file=sys.stderr))\n"
          "from core.cli import main\n"
          "sys.exit(main(sys.argv[1:]))\n")


def mrs_import(code_root: Path, map_path: Path, out: Path) -> dict:
    """The whole ``mrs import MAP --out OUT --json`` (interpreter start, read, classify, trace,
    simplify, build, start and goal, validate, write) in a fresh process of ``code_root``'s code:
    wall time and peak memory (ru_maxrss)."""
    import subprocess

    env = dict(os.environ, PYTHONPATH=str(code_root))
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", RUNNER, "import", str(map_path), "--out", str(out), "--force", "--json"],
                       cwd=str(code_root), env=env, capture_output=True, text=True, timeout=3600)
    dt = time.perf_counter() - t0
    rss = [int(line.split()[1]) for line in p.stderr.splitlines() if line.startswith("MAXRSS")]
    row = {"wall_s": dt, "maxrss_mb": rss[-1] / 1024 if rss else None, "exit": p.returncode}
    try:
        j = json.loads(p.stdout.strip().splitlines()[-1])
        row.update(vertices=j.get("vertices"), blocks=j.get("blocks"))
    except (ValueError, IndexError):
        row["error"] = p.stderr[-300:]
    return row


def before_tree(rev: str) -> Path | None:
    """The code of revision ``rev`` (core and canopen) in a temporary folder, or None."""
    import subprocess

    dest = Path(tempfile.mkdtemp(prefix="mrs-bench-maps-before-"))
    try:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "core", "canopen"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"cannot check out {rev} ({e}): no before figures")
        return None
    return dest


def bench_commands(maps: list[tuple[str, Path]], before: Path | None, before_up_to: int) -> list[dict]:
    """``mrs import`` end to end, this code and (up to ``before_up_to`` cells a side) the code
    before, alternately in one run: the ratio is what counts on a loaded machine."""
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="mrs-bench-maps-out-"))
    for name, path in maps:
        from core.world.maps import rosmap

        info = rosmap.read_yaml(path)
        from PIL import Image

        with Image.open(info.image_path) as im:
            side = max(im.size)
        row = {"map": name, "side": side}
        jobs = [("after", ROOT)]
        if before is not None and side <= before_up_to:
            jobs.append(("before", before))
        for label, code in (jobs if len(rows) % 2 else jobs[::-1]):
            row[label] = mrs_import(code, path, tmp / f"{label}.mrp")
        a, b = row["after"], row.get("before")
        ratio = f"  before/after {b['wall_s'] / a['wall_s']:.1f}x (before {b['wall_s']:.1f} s, {b['maxrss_mb']:.0f} MB)" if b else ""
        print(f"mrs import {name:22s} {a['wall_s']:7.2f} s {a['maxrss_mb'] or 0:7.0f} MB  {a.get('vertices')} vertices{ratio}",
              flush=True)
        rows.append(row)
    return rows


def random_world(rng):
    """A seeded world for the round trip: a polygonal wall, blocks of 3-8 sides and thin rotated walls."""
    import math

    from core.world import geometry as geo
    from core.world.model import Block, Wall, World

    cx, cy = rng.uniform(-5, 5), rng.uniform(-5, 5)
    r = rng.uniform(3, 8)
    wall = Wall(name="wall", points=geo.regular_polygon(rng.randint(4, 9), r, (cx, cy), rng.uniform(0, 6)))
    blocks = []
    for i in range(rng.randint(1, 15)):
        c = (cx + rng.uniform(-r, r) * 0.6, cy + rng.uniform(-r, r) * 0.6)
        if rng.random() < 0.3:
            pts = geo.rotate(geo.rectangle(rng.uniform(0.5, 3), rng.uniform(0.005, 0.05), c), rng.uniform(0, math.pi), c)
        else:
            pts = geo.regular_polygon(rng.randint(3, 8), rng.uniform(0.1, 1.0), c, rng.uniform(0, 6))
        blocks.append(Block(name=f"b{i}", points=pts))
    return World(wall=wall, blocks=blocks)


def directed(a, b, cell: float) -> float:
    """The directed Hausdorff distance from area ``a`` to area ``b`` in cells (bisection on
    ``a - b.buffer(d)`` being empty, to 1/500 of a cell)."""
    lo, hi = 0.0, 2.0
    if a.difference(b).area < 1e-12 * max(1.0, a.area):
        return 0.0
    while a.difference(b.buffer(hi * cell, quad_segs=16)).area > 1e-12 * max(1.0, a.area):
        hi *= 2
    while hi - lo > 0.002:
        mid = 0.5 * (lo + hi)
        if a.difference(b.buffer(mid * cell, quad_segs=16)).area > 1e-12 * max(1.0, a.area):
            lo = mid
        else:
            hi = mid
    return hi


def bench_round_trip(seeds: int) -> list[dict]:
    """Export then import seeded worlds at 2, 5, 10 and 20 cm: Hausdorff distance both ways."""
    import random

    import shapely

    from core.world.maps.build import ImportOptions, import_map
    from core.world.maps.export import export_map

    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="mrs-bench-maps-rt-"))
    for res in (0.02, 0.05, 0.1, 0.2):
        worst = [0.0, 0.0]
        for seed in range(seeds):
            world = random_world(random.Random(seed))
            export_map(world, tmp / "m.yaml", res, force=True)
            imp = import_map(tmp / "m.yaml", ImportOptions(keep_specks=True))
            extent = imp.world.wall.polygon()
            original = shapely.union_all([b.polygon() for b in world.blocks]
                                         + [extent.difference(world.wall.polygon())]).intersection(extent)
            back = shapely.union_all([b.polygon() for b in imp.world.blocks])
            worst = [max(worst[0], directed(original, back, res)), max(worst[1], directed(back, original, res))]
        rows.append({"resolution_m": res, "worlds": seeds, "obstacles_to_import_cells": worst[0],
                     "import_to_obstacles_cells": worst[1]})
        print(f"round trip at {res * 100:4.0f} cm, {seeds} worlds: obstacles within {worst[0]:.3f} cell of the import, "
              f"the import within {worst[1]:.3f} cell of the obstacles", flush=True)
    return rows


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
        t0 = time.perf_counter()
        validator = MotionValidator(project.world, project.robot)
        setup = time.perf_counter() - t0  # the collision set-up every plan pays (core/motion)
        ours, theirs = [], []
        for seed in range(seeds):
            jobs = [("ours", lambda: ours.append(run_ours(project, seed, timeout, validator)))]
            if ompl is not None:
                jobs.append(("ompl", lambda: theirs.append(run_ompl(ompl, project, seed, timeout, validator))))
            for _, job in (jobs if seed % 2 else jobs[::-1]):
                job()
        row = {"map": name, "vertices": project.world.vertex_count(), "blocks": len(project.world.blocks),
               "validator_setup_s": setup, "ours": summarise(ours)}
        if theirs:
            row["ompl"] = summarise(theirs)
        out.append(row)
        o, t = row["ours"], row.get("ompl")
        print(f"plan   {name:22s} {row['vertices']:6d} vertices  set-up {setup * 1000:.0f} ms  ours {o['success']}/{o['runs']} median "
              f"{o['median_s'] * 1000:.0f} ms, whole {o['total_median_s'] * 1000:.0f} ms"
              + (f"  OMPL {t['success']}/{t['runs']} median {t['median_s'] * 1000:.0f} ms, whole {t['total_median_s'] * 1000:.0f} ms"
                 f"  ratio {o['median_s'] / t['median_s']:.2f}x, whole {o['total_median_s'] / t['total_median_s']:.2f}x"
                 if t else ""), flush=True)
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
    ap.add_argument("--plan-up-to", type=int, default=1024, metavar="N", help="planning on generated maps up to N x N")
    ap.add_argument("--commands", type=int, nargs="*", default=None, metavar="N",
                    help="also run mrs import end to end on generated maps of these sides (e.g. 2048 4096 8000)")
    ap.add_argument("--before", default="e42fbda", metavar="REV", help="the code to compare with (git revision; '' for none)")
    ap.add_argument("--before-up-to", type=int, default=2048, metavar="N", help="the code before only on maps up to N cells a side")
    ap.add_argument("--round-trip", type=int, default=0, metavar="SEEDS", help="export -> import of SEEDS worlds per resolution")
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
    if args.commands is not None:
        big = [(f"slam {n}x{n}", write_map(tmp, f"slam{n}", slam_grid(n))) for n in args.commands]
        before = before_tree(args.before) if args.before else None
        results["commands"] = bench_commands(real + big, before, args.before_up_to)
        results["commands_before"] = args.before
    if args.round_trip:
        results["round_trip"] = bench_round_trip(args.round_trip)
    if not args.no_plan:
        results["planning"] = bench_planning(real + [g for g in generated if int(g[0].split("x")[-1]) <= args.plan_up_to],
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
