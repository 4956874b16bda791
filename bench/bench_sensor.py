"""The simulated range sensor: how many rays per second does a scan cast, vectorised (STRtree broad
phase + one numpy intersection) against shapely's line intersection ray by ray, on generated
forests of 25, 100, 400 and 800 blocks?  Both are run side by side, interleaved, on the same
poses; the distances are compared too.

Run: ``.venv/bin/python bench/bench_sensor.py [--scans N] [--json bench/results/sensor.json]``
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.world import geometry as geo  # noqa: E402
from core.world.model import Block, Pose, Wall, World  # noqa: E402
from core.drive.sensing import RangeSensor, SegmentWorld, cast_reference  # noqa: E402


def forest(n: int, seed: int) -> World:
    """``n`` small blocks (squares, hexagons, stars) at random in a 30 x 30 m wall."""
    rng = np.random.default_rng(seed)
    blocks = []
    for i in range(n):
        c = (float(rng.uniform(1, 29)), float(rng.uniform(1, 29)))
        k = i % 3
        pts = (geo.square(float(rng.uniform(0.2, 0.6)), c) if k == 0 else
               geo.regular_polygon(6, float(rng.uniform(0.15, 0.4)), c) if k == 1 else
               geo.star(5, 0.4, 0.15, c))
        blocks.append(Block(name=f"b{i}", points=pts))
    return World(wall=Wall(name="wall", points=[(0, 0), (30, 0), (30, 30), (0, 30)]), blocks=blocks)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scans", type=int, default=20, help="scans per world (default 20)")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    sensor = RangeSensor(noise_sd=0.0)  # the defaults: 360 rays, 8 m
    rows = []
    print(f"{'world':>12} {'edges':>6} {'ours rays/s':>12} {'shapely rays/s':>15} {'ratio':>7} {'max |diff| m':>13}")
    for n in (25, 100, 400, 800):
        world = forest(n, seed=n)
        segs = SegmentWorld.from_world(world)
        rng = np.random.default_rng(1)
        poses = [Pose(float(rng.uniform(1, 29)), float(rng.uniform(1, 29)), float(rng.uniform(-math.pi, math.pi)))
                 for _ in range(args.scans)]
        t_ours, t_ref, diff = [], [], 0.0
        for p in poses:  # interleaved: one of ours, one reference, same pose
            t = time.perf_counter()
            scan = sensor.scan(segs, p)
            t_ours.append(time.perf_counter() - t)
            ox, oy, ot = sensor.origin(p)
            t = time.perf_counter()
            ref = cast_reference(world, ox, oy, ot + sensor.angles(), sensor.range_max)
            t_ref.append(time.perf_counter() - t)
            both = np.isfinite(ref) & scan.hit
            if both.any():
                diff = max(diff, float(np.abs(scan.ranges[both] - ref[both]).max()))
        rays = sensor.ray_count
        ours, theirs = rays / statistics.median(t_ours), rays / statistics.median(t_ref)
        rows.append(dict(blocks=n, edges=len(segs.segments), ours_rays_per_s=round(ours),
                         shapely_rays_per_s=round(theirs), ratio=round(ours / theirs, 1), max_abs_diff_m=diff))
        print(f"{'forest ' + str(n):>12} {len(segs.segments):>6} {ours:>12.0f} {theirs:>15.0f} {ours / theirs:>6.1f}x {diff:>13.2e}")
    if args.json:
        Path(args.json).write_text(json.dumps(dict(sensor=dict(rays=sensor.ray_count, range_max=sensor.range_max),
                                                   scans=args.scans, rows=rows), indent=1))


if __name__ == "__main__":
    main()
