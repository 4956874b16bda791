"""``mrs import`` keeps the traced outlines exactly (issue 27 item 1): the blocks cut around holes
and at the map's edge are no longer snapped to a micrometre grid, and still every block is a
valid simple polygon that the exact checks decompose; the blocks tile the outlines (union equal
within 1e-9 of the area, no overlaps), on seeded grids full of holes and on the real maps."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from core.motion.checker import MotionChecker
from core.world import geometry as geo
from core.world.maps import rosmap
from core.world.maps.build import import_map
from core.world.model import Robot

from test_maps import write_map

DATA = Path(__file__).resolve().parents[1] / "data" / "maps"
ROBOT = Robot(name="r", shape=[(-0.1, -0.08), (0.1, -0.08), (0.1, 0.08), (-0.1, 0.08)])


def holey_grid(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Rooms: occupied rectangles with free rooms (holes) inside, pillars in the rooms, walls
    touching corner to corner, salt noise and an unknown rim -- many holes to cut around."""
    cells = np.full((h, w), rosmap.FREE, dtype=np.int8)
    for _ in range(int(rng.integers(3, 12))):
        y0, x0 = int(rng.integers(0, h - 12)), int(rng.integers(0, w - 12))
        y1, x1 = y0 + int(rng.integers(10, max(11, h // 2))), x0 + int(rng.integers(10, max(11, w // 2)))
        t = int(rng.integers(1, 4))
        cells[y0:y1, x0:x1] = rosmap.OCCUPIED
        cells[y0 + t:y1 - t, x0 + t:x1 - t] = rosmap.FREE
        for _ in range(int(rng.integers(0, 6))):  # pillars inside: holes with islands
            py, px = int(rng.integers(y0, y1)), int(rng.integers(x0, x1))
            cells[py:py + 2, px:px + 2] = rosmap.OCCUPIED
    cells[rng.random((h, w)) < 0.01] = rosmap.OCCUPIED
    cells[:2] = cells[-2:] = rosmap.UNKNOWN
    cells[:, :2] = cells[:, -2:] = rosmap.UNKNOWN
    return cells


def assert_exact(imp):
    blocks = [geo.to_shapely(b.points) for b in imp.world.blocks]
    assert blocks
    assert all(b.is_valid and b.area > 0 and not b.interiors for b in blocks)
    outlines = shapely.union_all(imp.outlines)
    union = shapely.union_all(blocks)
    scale = max(1.0, outlines.area)
    assert outlines.symmetric_difference(union).area <= 1e-9 * scale
    assert abs(sum(b.area for b in blocks) - union.area) <= 1e-9 * scale  # the pieces do not overlap
    mc = MotionChecker(imp.world, ROBOT, cache=False)  # every block decomposes
    assert set(mc.obs_owner) >= set(range(len(blocks)))


@pytest.mark.parametrize("seed", range(8))
def test_generated_maps_with_holes_import_exactly(tmp_path, seed):
    rng = np.random.default_rng(2700 + seed)
    h, w = int(rng.integers(80, 220)), int(rng.integers(80, 220))
    res = float(rng.choice([0.05, 0.025, 0.1, 1 / 30]))
    imp = import_map(write_map(tmp_path, holey_grid(rng, h, w), resolution=res,
                               origin=(float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50)), 0.0)))
    assert any(p.interiors for p in imp.outlines)  # there were holes to cut around
    assert_exact(imp)


@pytest.mark.parametrize("yaml_path", sorted(DATA.glob("*/*.yaml")), ids=lambda p: p.parent.name)
def test_real_maps_import_exactly(yaml_path):
    imp = import_map(yaml_path)
    if imp.world.blocks:
        assert_exact(imp)
