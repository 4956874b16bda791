"""Load and check a 10 000-vertex world: how long do reading, validating and saving take?

Run: ``.venv/bin/python bench/bench_project.py`` (or ``scripts/bench bench/bench_project.py``).
"""
from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from core.world import geometry as geo  # noqa: E402
from core.world.model import Block, Pose, Project, Robot, Wall, World  # noqa: E402
from core.world.project import read_project, save_project  # noqa: E402
from core.motion.validate import validate  # noqa: E402


def big_world(vertices: int = 10_000, per_block: int = 20) -> Project:
    """A 100 x 100 m wall (a 400-gon) with blocks of ``per_block`` vertices on a grid."""
    wall = Wall(name="wall", points=geo.regular_polygon(400, 70.0, (50, 50), math.pi / 400), height=0.6)
    n_blocks = (vertices - len(wall.points)) // per_block
    side = math.ceil(math.sqrt(n_blocks))
    blocks = []
    for k in range(n_blocks):
        i, j = divmod(k, side)
        c = (5 + i * 90 / side, 5 + j * 90 / side)
        pts = geo.star(per_block // 2, 0.8, 0.4, c) if k % 2 else geo.regular_polygon(per_block, 0.8, c)
        blocks.append(Block(name=f"b{k}", points=pts, height=0.4))
    robot = Robot(shape=geo.rectangle(0.5, 0.3), start=Pose(1.2, 50, 0), goal=Pose(98.8, 50, 0))
    return Project(name="10k", world=World(wall=wall, blocks=blocks), robot=robot)


def timed(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    project = big_world()
    with tempfile.TemporaryDirectory() as d:
        target = Path(d) / "big.mrp"
        t_save = timed(lambda: save_project(project, target))
        t_read = timed(lambda: read_project(target, check=False))
        loaded = read_project(target, check=False)
        t_check = timed(lambda: validate(loaded))
        t_both = timed(lambda: read_project(target))
        size = target.stat().st_size
    print(f"world: {project.world.vertex_count()} vertices in {len(project.world.blocks)} blocks, "
          f"archive {size / 1024:.0f} KiB")
    print(f"save          {t_save * 1000:8.1f} ms")
    print(f"read (parse)  {t_read * 1000:8.1f} ms")
    print(f"check         {t_check * 1000:8.1f} ms")
    print(f"read + check  {t_both * 1000:8.1f} ms   (median of 5)")


if __name__ == "__main__":
    main()
