"""The stored-path check of ``mrs check``: one linear pass (``MotionValidator.check_path``) against
the old rule, which re-validated every prefix of the path to find the failing motion (quadratic).
Side by side, in one run, on generated corridor paths of 300 ... 20 000 configurations whose one
bad configuration is near the end (the worst case for the old rule).

Run: ``.venv/bin/python bench/bench_path_check.py [--max-old 3000]``
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.world import geometry as geo  # noqa: E402
from core.world.model import Block, Robot, Wall, World  # noqa: E402
from core.motion.validator import MotionValidator  # noqa: E402


def corridor_path(n: int):
    """A 2 m wide, 60 m long corridor with a small block near its upper side at x = 55, and a path
    of ``n`` configurations along it, one of which (near the end) bumps into the block."""
    world = World(wall=Wall(name="w", points=geo.rectangle(60.0, 2.0, (30.0, 1.0))),
                  blocks=[Block(name="b", points=geo.rectangle(0.2, 0.2, (55.0, 1.6)))])
    xs = np.linspace(1.0, 59.0, n)
    ys = np.full(n, 1.0)
    ys[int(np.searchsorted(xs, 55.0))] = 1.45
    return world, np.column_stack([xs, ys, np.zeros(n)])


def old_rule(v: MotionValidator, path) -> int:
    """What mrs check did before: validate the whole path, then every prefix until one fails."""
    if v.check_path(path).ok:
        return -1
    return next(k for k in range(1, len(path)) if not v.check_path(path[:k + 1]).ok) - 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max-old", type=int, default=3000, help="longest path the old rule is timed on")
    args = ap.parse_args()
    robot = Robot(shape=geo.rectangle(0.6, 0.4))
    print(f"{'configurations':>14} {'linear pass s':>14} {'old rule s':>11} {'old / new':>10}")
    for n in (300, 1000, 3000, 20000):
        world, path = corridor_path(n)
        v = MotionValidator(world, robot)
        t = time.perf_counter()
        check = v.check_path(path)
        new = time.perf_counter() - t
        old = None
        if n <= args.max_old:
            t = time.perf_counter()
            m = old_rule(v, path)
            old = time.perf_counter() - t
            assert abs(m - check.first_failing_motion) <= 2, (m, check.first_failing_motion)
        print(f"{n:>14} {new:>14.3f} {'-' if old is None else f'{old:.3f}':>11} "
              f"{'-' if old is None else f'{old / new:.0f}x':>10}")


if __name__ == "__main__":
    main()
