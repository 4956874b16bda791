"""Convex decomposition of a non-convex block: the greedy merge (before issue 14) against the
constrained triangulation merged a la Hertel-Mehlhorn (``core.world.geometry.convex_decomposition``),
side by side in one run, and what it costs to prepare a MotionChecker for such a block.

Run: ``.venv/bin/python bench/bench_decomposition.py [--old-max 200]``

Shapes: stars with N vertices (N/2 tips; inner radius 0.8 of the outer) and seeded random
star-shaped polygons.  The old algorithm is roughly cubic, so it only runs up to ``--old-max``
vertices.  Figures: best of 3 (1 for the old one above 100 vertices), milliseconds.
"""
from __future__ import annotations

import argparse
import math
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import shapely  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.motion.collision import MotionChecker, _PIECES_CACHE  # noqa: E402
from core.world.model import Block, Pose, Robot, Wall, World  # noqa: E402


def greedy_before(poly) -> list:
    """The decomposition of core/motion/collision.py before issue 14 (kept here for the comparison)."""
    tris = [g for g in shapely.get_parts(shapely.constrained_delaunay_triangles(poly)) if g.area > 1e-15]
    pieces = list(tris)
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                shared = a.boundary.intersection(b.boundary)
                if shared.length <= 1e-12:
                    continue
                u = shapely.union(a, b)
                if u.geom_type == "Polygon" and abs(u.convex_hull.area - u.area) <= 1e-12 * max(1.0, u.area):
                    pieces[i] = shapely.simplify(u.convex_hull, 0.0)
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return [geo.from_shapely(p) for p in pieces]


def best(fn, repeat: int) -> tuple[float, object]:
    out, t = None, math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t = min(t, time.perf_counter() - t0)
    return t, out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--old-max", type=int, default=200)
    args = ap.parse_args()
    rng = random.Random(14)
    print(f"{'shape':<8}{'N':>6}{'new ms':>10}{'pieces':>8}{'old ms':>10}{'pieces':>8}{'old/new':>9}"
          f"{'prepare ms':>12}")
    for n in (100, 200, 400, 1000, 2000):
        shapes = {"star": geo.star(n // 2, 5.0, 4.0, (10, 10))}
        radii = [rng.uniform(2.0, 5.0) for _ in range(n)]
        shapes["random"] = [(10 + r * math.cos(2 * math.pi * i / n), 10 + r * math.sin(2 * math.pi * i / n))
                            for i, r in enumerate(radii)]
        for kind, pts in shapes.items():
            poly = geo.to_shapely(pts)
            t_new, new = best(lambda: geo.convex_decomposition(poly), 3)
            if n <= args.old_max:
                t_old, old = best(lambda: greedy_before(poly), 3 if n <= 100 else 1)
                old_s = f"{t_old * 1000:>10.0f}{len(old):>8}{t_old / t_new:>8.0f}x"
            else:
                old_s = f"{'-':>10}{'-':>8}{'-':>9}"
            world = World(wall=Wall(points=geo.square(40, (10, 10))), blocks=[Block(name="b", points=pts)])
            robot = Robot(shape=geo.rectangle(0.4, 0.3), start=Pose(-5, -5, 0), goal=Pose(25, 25, 0))

            def prepare():
                _PIECES_CACHE.clear()
                return MotionChecker(world, robot)

            t_prep, _ = best(prepare, 3)
            print(f"{kind:<8}{n:>6}{t_new * 1000:>10.1f}{len(new):>8}{old_s}{t_prep * 1000:>12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
