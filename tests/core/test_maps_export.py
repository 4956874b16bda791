"""ROS maps out (issue 27): export -> import keeps every obstacle within one cell; the files
written are nav2's format; outputs that are not ours are refused."""
from __future__ import annotations

import math
import os
import random
from pathlib import Path

import numpy as np
import pytest
import shapely

from core.world import geometry as geo
from core.world.maps import MapError, rosmap
from core.world.maps.build import ImportOptions, import_map
from core.world.maps.export import export_map, rasterize
from core.world.model import Block, Wall, World
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "projects").glob("*.mrp"))


def within(a, b, d: float) -> bool:
    return a.difference(b.buffer(d + 1e-9, quad_segs=16)).area < 1e-12 * max(1.0, a.area)


def random_world(rng: random.Random) -> World:
    cx, cy = rng.uniform(-5, 5), rng.uniform(-5, 5)
    r = rng.uniform(3, 8)
    wall = Wall(name="wall", points=geo.regular_polygon(rng.randint(4, 9), r, (cx, cy), rng.uniform(0, 6)))
    blocks = []
    for i in range(rng.randint(1, 15)):
        c = (cx + rng.uniform(-r, r) * 0.6, cy + rng.uniform(-r, r) * 0.6)
        if rng.random() < 0.3:  # thin walls, thinner than a cell
            pts = geo.rotate(geo.rectangle(rng.uniform(0.5, 3), rng.uniform(0.005, 0.05), c), rng.uniform(0, 3), c)
        else:
            pts = geo.regular_polygon(rng.randint(3, 8), rng.uniform(0.1, 1.0), c, rng.uniform(0, 6))
        blocks.append(Block(name=f"b{i}", points=pts))
    return World(wall=wall, blocks=blocks)


def round_trip(tmp_path, world: World, res: float):
    """The world's obstacles (blocks and the outside of its wall, on the map's extent) and the
    obstacles imported back from its exported map (at the import's defaults)."""
    f = tmp_path / "map.yaml"
    export_map(world, f, res, force=True)
    imp = import_map(f, ImportOptions(keep_specks=True))
    extent = imp.world.wall.polygon()
    original = shapely.union_all([b.polygon() for b in world.blocks] + [extent.difference(world.wall.polygon())])
    back = shapely.union_all([b.polygon() for b in imp.world.blocks])
    return original.intersection(extent), back


@pytest.mark.parametrize("seed", range(24))
def test_export_then_import_keeps_every_obstacle_within_one_cell_both_ways(tmp_path, seed):
    """The round trip's Hausdorff distance is at most one cell both ways: every point of every
    obstacle is within a cell of an imported block, and every imported block within a cell of an
    obstacle (no obstacle lost, none made up); the tolerance is the cell, for every resolution."""
    rng = random.Random(seed)
    world = random_world(rng)
    res = [0.02, 0.05, 0.1, 0.2][seed % 4]
    original, back = round_trip(tmp_path, world, res)
    assert within(original, back, 1.0 * res)
    assert within(back, original, 1.0 * res)


@pytest.mark.parametrize("seed", range(8))
def test_the_round_trip_of_rotated_and_thin_blocks_stays_within_one_cell(tmp_path, seed):
    """Rectangles at every angle, blocks thinner than a cell and blocks a few cells apart, on a
    rectangular wall turned by a random angle, at a random resolution."""
    rng = random.Random(1000 + seed)
    res = rng.uniform(0.02, 0.2)
    turn = rng.uniform(0, math.pi)
    wall = Wall(name="wall", points=geo.rotate(geo.rectangle(6.0, 4.0, (0.0, 0.0)), turn, (0.0, 0.0)))
    blocks = []
    for i in range(12):
        c = (rng.uniform(-2.0, 2.0), rng.uniform(-1.2, 1.2))
        long_side = rng.uniform(0.3, 1.5)
        short_side = rng.choice([rng.uniform(0.1, 0.5) * res, rng.uniform(1.0, 4.0) * res, rng.uniform(0.1, 0.6)])
        blocks.append(Block(name=f"r{i}", points=geo.rotate(geo.rectangle(long_side, short_side, c), rng.uniform(0, math.pi), c)))
    world = World(wall=wall, blocks=blocks)
    original, back = round_trip(tmp_path, world, res)
    assert within(original, back, 1.0 * res)
    assert within(back, original, 1.0 * res)
    # and the exported map is conservative for nav2: no block disappears
    occ, (ox, oy) = rasterize(world, res)
    for b in blocks:
        minx, miny, maxx, maxy = b.polygon().bounds
        c0, r0 = int((minx - ox) // res), int((miny - oy) // res)
        c1, r1 = int((maxx - ox) // res), int((maxy - oy) // res)
        assert occ[r0:r1 + 1, c0:c1 + 1].any(), b.name


def test_a_block_smaller_than_a_cell_keeps_a_cell(tmp_path):
    world = World(wall=Wall(name="wall", points=geo.rectangle(4, 4, (2, 2))),
                  blocks=[Block(name="pin", points=geo.square(0.01, (1.27, 1.27)))])
    occ, (ox, oy) = rasterize(world, 0.1)
    assert occ[int((1.27 - oy) // 0.1), int((1.27 - ox) // 0.1)]


def test_thin_walls_thinner_than_a_cell_are_not_lost(tmp_path):
    world = World(wall=Wall(name="wall", points=geo.rectangle(10, 10, (5, 5))),
                  blocks=[Block(name="thin", points=geo.rectangle(6, 0.01, (5, 5.013)))])
    export_map(world, tmp_path / "m.yaml", 0.1)
    m = rosmap.load(tmp_path / "m.yaml")
    assert (m.cells == rosmap.OCCUPIED).sum() >= 60
    back = import_map(tmp_path / "m.yaml", ImportOptions(keep_specks=True))
    assert within(shapely.LineString([(2.0, 5.013), (8.0, 5.013)]).buffer(0.005, cap_style="flat"),
                  shapely.union_all([b.polygon() for b in back.world.blocks]), 0.1)


@pytest.mark.parametrize("sample", SAMPLES, ids=[p.name for p in SAMPLES])
def test_the_samples_export_in_nav2s_format(tmp_path, sample):
    project = read_project(sample)
    stats = export_map(project.world, tmp_path / "s.yaml", 0.05)
    text = (tmp_path / "s.yaml").read_text()
    import yaml

    meta = yaml.safe_load(text)
    assert meta["image"] == "s.pgm" and meta["mode"] == "trinary" and meta["negate"] == 0
    assert meta["resolution"] == 0.05 and len(meta["origin"]) == 3
    data = (tmp_path / "s.pgm").read_bytes()
    assert data.startswith(b"P5\n")
    m = rosmap.load(tmp_path / "s.yaml")
    assert [m.width, m.height] == stats["cells"]
    assert set(np.unique(m.cells).tolist()) <= {rosmap.OCCUPIED, rosmap.FREE}
    occ, _ = rasterize(project.world, 0.05)
    assert np.array_equal(occ[::-1], m.cells == rosmap.OCCUPIED)


def test_bad_resolutions_and_too_many_cells_are_named(tmp_path):
    world = read_project(SAMPLES[0]).world
    for r in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(MapError, match="--resolution"):
            export_map(world, tmp_path / "m.yaml", r)
    with pytest.raises(MapError, match="8000"):
        export_map(world, tmp_path / "m.yaml", 1e-4)
    assert not list(tmp_path.iterdir())


def test_outputs_that_are_not_ours_are_refused(tmp_path):
    world = read_project(SAMPLES[0]).world
    victim = tmp_path / "m.yaml"
    victim.write_text("someone's file")
    with pytest.raises(MapError, match="--force"):
        export_map(world, victim, 0.1)
    assert victim.read_text() == "someone's file"
    (tmp_path / "d.yaml").mkdir()
    with pytest.raises(MapError, match="folder"):
        export_map(world, tmp_path / "d.yaml", 0.1)
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "f.pgm")
        with pytest.raises(MapError, match="a FIFO"):
            export_map(world, tmp_path / "f.yaml", 0.1, force=True)
        assert not (tmp_path / "f.yaml").exists()
    # a symlink is followed: its target is written, the link stays
    target = tmp_path / "real.yaml"
    target.write_text("old")
    (tmp_path / "link.yaml").symlink_to(target)
    export_map(world, tmp_path / "link.yaml", 0.1, force=True)
    assert (tmp_path / "link.yaml").is_symlink() and "image: link.pgm" in target.read_text()
    with pytest.raises(MapError, match=".yaml"):
        export_map(world, tmp_path / "m.txt", 0.1)
