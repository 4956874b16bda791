"""ROS occupancy maps in (issue 27): real maps, generated grids, every field of the YAML, bad input."""
from __future__ import annotations

import io
import math
import os
import random
import shutil
from pathlib import Path

import numpy as np
import pytest
import shapely

from core.world.maps import MapError
from core.world.maps import grid, rosmap
from core.world.maps.build import ImportOptions, import_map, make_project, pick_start_goal

DATA = Path(__file__).resolve().parents[1] / "data" / "maps"
REAL = sorted(DATA.glob("*/*.yaml"))


def write_map(folder: Path, cells: np.ndarray, *, name="m", resolution=0.05, origin=(0.0, 0.0, 0.0), extra="",
              fmt="pgm", negate=0) -> Path:
    """A map_server map of ``cells`` (OCCUPIED/FREE/UNKNOWN, rows top to bottom) as nav2 writes it."""
    from PIL import Image

    shade = np.full(cells.shape, 205, dtype=np.uint8)
    shade[cells == rosmap.OCCUPIED] = 0
    shade[cells == rosmap.FREE] = 254
    if negate:
        shade = 255 - shade
    img = f"{name}.{fmt}"
    Image.fromarray(shade, "L").save(folder / img)
    y = folder / f"{name}.yaml"
    y.write_text(f"image: {img}\nresolution: {resolution}\norigin: [{origin[0]}, {origin[1]}, {origin[2]}]\n"
                 f"negate: {negate}\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
    return y


def random_grid(rng: np.random.Generator, h: int, w: int, *, blobs: int, noise: float) -> np.ndarray:
    """A SLAM-like grid: free inside, rectangles and discs occupied, salt noise, unknown rim."""
    cells = np.full((h, w), rosmap.FREE, dtype=np.int8)
    yy, xx = np.mgrid[0:h, 0:w]
    for _ in range(blobs):
        cx, cy, r = rng.integers(0, w), rng.integers(0, h), rng.integers(1, max(2, min(h, w) // 6))
        if rng.random() < 0.5:
            cells[(xx - cx) ** 2 + (yy - cy) ** 2 <= r * r] = rosmap.OCCUPIED
        else:
            cells[max(0, cy - r):cy + r, max(0, cx - r // 3):cx + r // 3 + 1] = rosmap.OCCUPIED
    cells[rng.random((h, w)) < noise] = rosmap.OCCUPIED
    rim = max(1, min(h, w) // 12)
    cells[:rim] = cells[-rim:] = rosmap.UNKNOWN
    cells[:, :rim] = cells[:, -rim:] = rosmap.UNKNOWN
    return cells


def within(a, b, d: float) -> bool:
    """Every point of ``a`` is within ``d`` of ``b`` (areas: ``a`` inside ``b`` grown by ``d``)."""
    return a.difference(b.buffer(d + 1e-9, quad_segs=16)).area < 1e-12 * max(1.0, a.area)


def cell_union(blocked: np.ndarray, res: float):
    """The exact union of the blocked cells (rows bottom to top), for checking the tracer."""
    r, c = np.nonzero(blocked)
    return shapely.union_all(shapely.box(c * res, r * res, (c + 1) * res, (r + 1) * res))


# ---------------------------------------------------------------------------------------- real maps

@pytest.mark.parametrize("yaml_path", REAL, ids=[p.parent.name for p in REAL])
def test_every_real_map_imports_to_a_valid_world(yaml_path):
    imp = import_map(yaml_path)
    s = imp.stats
    m = rosmap.load(yaml_path)
    assert s["cells"] == [m.width, m.height]
    assert s["blocks"] == len(imp.world.blocks) and s["vertices"] == imp.world.vertex_count()
    assert s["simplification_error_m"] <= 0.5 * m.info.resolution + 1e-12
    # the wall is the map's extent: width x height cells, turned by the origin's yaw
    assert imp.world.wall.polygon().area == pytest.approx(m.width * m.height * m.info.resolution ** 2, rel=1e-9)
    for b in imp.world.blocks:
        poly = b.polygon()
        assert poly.is_valid and poly.area > 0 and not poly.interiors
        assert imp.world.wall.polygon().buffer(1e-9).contains(poly)


def test_tb3_sandbox_is_traced_within_a_cell_of_its_blocked_cells():
    """The SLAM-scanned sandbox: the blocks cover the blocked cells within one cell both ways."""
    path = DATA / "tb3_sandbox" / "tb3_sandbox.yaml"
    m = rosmap.load(path)
    res = m.info.resolution
    imp = import_map(path, ImportOptions(keep_specks=True))
    cells = cell_union(m.blocked(), res)
    ox, oy, _ = m.info.origin
    cells = shapely.affinity.translate(cells, ox, oy)
    blocks = shapely.union_all([b.polygon() for b in imp.world.blocks])
    assert within(cells, blocks, 1.0 * res) and within(blocks, cells, 1.0 * res)
    assert blocks.area == pytest.approx(cells.area, rel=0.02)


def test_unknown_cells_free_leaves_only_the_occupied_cells():
    path = DATA / "tb3_sandbox" / "tb3_sandbox.yaml"
    blocked = import_map(path)
    free = import_map(path, ImportOptions(unknown="free"))
    m = rosmap.load(path)
    occupied_area = m.stats if False else (m.cells == rosmap.OCCUPIED).sum() * m.info.resolution ** 2
    assert free.stats["blocked_area_m2"] == pytest.approx(occupied_area)
    assert blocked.stats["blocked_area_m2"] > 50 * free.stats["blocked_area_m2"]
    assert free.stats["unknown"] == "free"


def test_png_and_pgm_of_the_same_map_give_the_same_world(tmp_path):
    base = DATA / "map_server_testmap"
    png = import_map(base / "testmap.yaml")  # the YAML names the PNG
    y = tmp_path / "pgm.yaml"
    shutil.copy(base / "testmap.pgm", tmp_path / "testmap.pgm")
    y.write_text((base / "testmap.yaml").read_text().replace("testmap.png", "testmap.pgm"))
    pgm = import_map(y)
    assert [b.points for b in png.world.blocks] == [b.points for b in pgm.world.blocks]
    assert png.world.blocks


def test_the_origin_yaw_turns_the_map_about_its_origin(tmp_path):
    cells = np.full((20, 30), rosmap.FREE, dtype=np.int8)
    cells[5:8, 10:25] = rosmap.OCCUPIED
    flat = import_map(write_map(tmp_path, cells, name="a", resolution=0.1, origin=(1.0, 2.0, 0.0)))
    turned = import_map(write_map(tmp_path, cells, name="b", resolution=0.1, origin=(1.0, 2.0, math.pi / 2)))
    expect = shapely.affinity.rotate(shapely.union_all([b.polygon() for b in flat.world.blocks]), 90, origin=(1.0, 2.0))
    got = shapely.union_all([b.polygon() for b in turned.world.blocks])
    assert grid.hausdorff(expect, got) < 1e-9
    assert turned.world.wall.polygon().equals_exact(
        shapely.affinity.rotate(flat.world.wall.polygon(), 90, origin=(1.0, 2.0)), 1e-9) or \
        shapely.affinity.rotate(flat.world.wall.polygon(), 90, origin=(1.0, 2.0)).symmetric_difference(
            turned.world.wall.polygon()).area < 1e-9


# ---------------------------------------------------------------------------------------- generated grids

@pytest.mark.parametrize("seed", range(12))
def test_generated_grids_are_traced_within_a_cell_with_holes_and_specks(tmp_path, seed):
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(20, 120)), int(rng.integers(20, 120))
    cells = random_grid(rng, h, w, blobs=int(rng.integers(1, 12)), noise=float(rng.choice([0.0, 0.002, 0.02])))
    res = float(rng.choice([0.025, 0.05, 0.1]))
    y = write_map(tmp_path, cells, resolution=res, fmt=str(rng.choice(["pgm", "png"])))
    m = rosmap.load(y)
    assert np.array_equal(m.cells, cells)  # nav2's classification of nav2's shades
    for keep in (True, False):
        imp = import_map(y, ImportOptions(keep_specks=keep))
        blocks = shapely.union_all([b.polygon() for b in imp.world.blocks])
        exact = cell_union(m.blocked(), res)
        assert imp.stats["simplification_error_m"] <= 0.5 * res + 1e-12
        if keep:
            # every blocked cell is within one cell of a block, and every block within one cell of a blocked cell
            assert within(exact, blocks, 1.0 * res) and within(blocks, exact, 1.0 * res)
        else:
            # only specks (outlines under one cell) went: what is left is a subset, up to the simplification
            assert blocks.difference(exact.buffer(0.5 * res + 1e-9)).area < 1e-9
            assert imp.stats["specks_dropped"] >= 0


def test_specks_are_dropped_or_kept_and_small_holes_filled(tmp_path):
    cells = np.full((40, 40), rosmap.FREE, dtype=np.int8)
    cells[3, 3] = rosmap.OCCUPIED  # a speck
    cells[10:30, 10:30] = rosmap.OCCUPIED
    cells[20, 20] = rosmap.FREE  # a one-cell hole: filled
    cells[14:18, 14:18] = rosmap.FREE  # a 16-cell hole: kept
    y = write_map(tmp_path, cells, resolution=1.0)
    dropped = import_map(y, ImportOptions(speck_area=2.0))
    kept = import_map(y, ImportOptions(speck_area=2.0, keep_specks=True))
    assert dropped.stats["specks_dropped"] == 1 and kept.stats["specks_dropped"] == 0
    assert dropped.stats["holes_filled"] == 1
    pt = shapely.Point(3.5, 40 - 3.5)
    assert not any(b.polygon().contains(pt) for b in dropped.world.blocks)
    assert any(b.polygon().buffer(0.5).contains(pt) for b in kept.world.blocks)
    union = shapely.union_all([b.polygon() for b in dropped.world.blocks])
    assert union.contains(shapely.Point(20.5, 40 - 20.5))  # the filled hole
    assert not union.contains(shapely.Point(16.0, 40 - 16.0))  # the kept hole is free
    assert all(not b.polygon().interiors for b in dropped.world.blocks)


def test_thresholds_negate_and_modes_follow_map_server(tmp_path):
    shades = np.array([[0, 50, 100, 150, 200, 230, 254, 255]], dtype=np.uint8)
    from PIL import Image

    Image.fromarray(shades, "L").save(tmp_path / "s.pgm")
    base = "image: s.pgm\nresolution: 1\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    (tmp_path / "t.yaml").write_text(base + "negate: 0\nmode: trinary\n")
    (tmp_path / "n.yaml").write_text(base + "negate: 1\n")
    (tmp_path / "r.yaml").write_text(base + "mode: raw\n")
    occ = 1 - shades / 255.0
    expect = np.where(occ > 0.65, 100, np.where(occ < 0.196, 0, -1))
    assert rosmap.load(tmp_path / "t.yaml").cells.tolist() == expect.tolist()
    occ_n = shades / 255.0
    expect_n = np.where(occ_n > 0.65, 100, np.where(occ_n < 0.196, 0, -1))
    assert rosmap.load(tmp_path / "n.yaml").cells.tolist() == expect_n.tolist()
    raw = rosmap.load(tmp_path / "r.yaml").cells[0].tolist()
    # raw: the pixel is the occupancy in percent, classified by the thresholds x 100; above 100 unknown
    assert raw == [0, -1, 100, -1, -1, -1, -1, -1]
    # the dialog's sliders: thresholds instead of the YAML's
    assert rosmap.load(tmp_path / "t.yaml", occupied_thresh=0.1, free_thresh=0.05).cells[0].tolist().count(100) == 5


def test_start_and_goal_are_chosen_free_for_the_robot():
    imp = import_map(DATA / "turtlebot3_world" / "map.yaml")
    project = make_project(imp)
    from core.motion.validate import validate

    assert validate(project) == []
    assert project.robot.start.distance(project.robot.goal) > 1.0


def test_an_imported_slam_map_plans_with_a_seed():
    """The SLAM-scanned TurtleBot3 world (thousands of cells of noisy walls) plans: found within
    an iteration limit with a fixed seed, and the path is valid on the imported world."""
    from core.planning import PlanningProblem, path_is_valid, plan

    imp = import_map(DATA / "turtlebot3_world" / "map.yaml")
    project = make_project(imp)
    problem = PlanningProblem.from_project(project, seed=3, max_iterations=20000, timeout=1e9)
    result = plan(problem)
    assert result.found
    assert path_is_valid(project.world, project.robot, result.path)


# ---------------------------------------------------------------------------------------- bad input

def _expect(tmp_path, text: str, *, field: str, image: bytes | None = b"P5\n1 1\n255\n\xfe"):
    y = tmp_path / "bad.yaml"
    y.write_text(text)
    if image is not None:
        (tmp_path / "i.pgm").write_bytes(image)
    with pytest.raises(MapError) as e:
        import_map(y)
    msg = str(e.value)
    assert str(y) in msg or "i.pgm" in msg or "i.png" in msg
    assert field in msg
    return msg


GOOD = "image: i.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"


@pytest.mark.parametrize("text,field", [
    ("image: i.pgm\nresolution: [0.05\n", "malformed YAML"),
    ("- just\n- a list\n", "not a map YAML"),
    ("resolution: 0.05\norigin: [0, 0, 0]\n", "image"),
    ("image: i.pgm\norigin: [0, 0, 0]\n", "resolution"),
    (GOOD.replace("0.05", "0"), "resolution"),
    (GOOD.replace("0.05", "-1"), "resolution"),
    (GOOD.replace("0.05", ".nan"), "resolution"),
    (GOOD.replace("0.05", "fast"), "resolution"),
    (GOOD.replace("[0, 0, 0]", "[0, 0, 0, 0]"), "origin"),
    (GOOD.replace("[0, 0, 0]", "here"), "origin"),
    (GOOD.replace("[0, 0, 0]", "[0, .inf, 0]"), "origin"),
    (GOOD + "mode: fancy\n", "mode"),
    (GOOD + "negate: 2\n", "negate"),
    (GOOD + "occupied_thresh: 1.5\n", "occupied_thresh"),
    (GOOD + "free_thresh: 0.9\n", "free_thresh"),
    (GOOD + "image: !!python/object/apply:os.system ['true']\n", "malformed YAML"),
])
def test_bad_yaml_fields_are_named(tmp_path, text, field):
    _expect(tmp_path, text, field=field)


def test_the_line_of_a_bad_field_is_named(tmp_path):
    msg = _expect(tmp_path, "image: i.pgm\n\norigin: [0, 0, 0]\nresolution: -3\n", field="resolution")
    assert "bad.yaml:4" in msg


@pytest.mark.parametrize("image,why", [
    (None, "does not exist"),
    (b"", "cannot read the image"),
    (b"P5\n10 10\n255\n\x00", "cannot read the image"),
    (b"GIF89a not really", "cannot read the image"),
    (b"P5\n9000 10\n255\n" + b"\x00" * 16, "over the limit"),
])
def test_missing_unreadable_and_oversized_images_are_named(tmp_path, image, why):
    msg = _expect(tmp_path, GOOD, field=why, image=image)
    assert "i.pgm" in msg


def test_a_png_bomb_is_refused_from_its_header(tmp_path):
    """A PNG of 9 000 x 9 000 cells compresses to a few kB: refused before it is decoded."""
    from PIL import Image

    Image.new("L", (9000, 9000), 254).save(tmp_path / "i.png")
    assert (tmp_path / "i.png").stat().st_size < 1 << 20
    _expect(tmp_path, GOOD.replace("i.pgm", "i.png"), field="8000 x 8000", image=None)


def test_an_image_over_64_mib_is_refused_without_reading_it(tmp_path):
    with open(tmp_path / "i.pgm", "wb") as f:
        f.truncate((64 << 20) + 1)
    _expect(tmp_path, GOOD, field="larger than 64 MiB", image=None)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs need POSIX")
def test_a_fifo_as_yaml_or_image_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "i.pgm")
    _expect(tmp_path, GOOD, field="a FIFO", image=None)
    os.mkfifo(tmp_path / "f.yaml")
    with pytest.raises(MapError, match="a FIFO"):
        import_map(tmp_path / "f.yaml")


def test_a_yaml_over_the_limit_and_deep_nesting_are_refused(tmp_path):
    y = tmp_path / "big.yaml"
    y.write_text("a: " + "x" * (rosmap.MAX_YAML_BYTES + 10))
    with pytest.raises(MapError, match="larger than 1 MiB"):
        import_map(y)
    y.write_text("image: " + "[" * 50000 + "]" * 50000 + "\n")
    with pytest.raises(MapError):
        import_map(y)


def test_alias_bomb_is_bounded(tmp_path):
    """Billion laughs: PyYAML's SafeLoader shares aliased nodes, the fields are checked by type."""
    lines = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 20):
        lines.append(f"{chr(97 + i)}: &{chr(97 + i)} [*{chr(96 + i)}, *{chr(96 + i)}, *{chr(96 + i)}, *{chr(96 + i)}]")
    lines.append("image: *t")
    y = tmp_path / "bomb.yaml"
    y.write_text("\n".join(lines) + "\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match="image"):
        import_map(y)


# ---------------------------------------------------------------------------------------- helpers

def test_split_holes_gives_simple_pieces_of_the_same_area():
    rng = random.Random(5)
    for _ in range(20):
        outer = shapely.box(0, 0, 10, 10)
        holes = [shapely.Point(rng.uniform(1, 9), rng.uniform(1, 9)).buffer(rng.uniform(0.05, 0.4)) for _ in range(rng.randint(1, 15))]
        poly = outer.difference(shapely.union_all(holes))
        for part in shapely.get_parts(poly):
            pieces = grid.split_holes(part)
            assert all(not p.interiors and p.is_valid for p in pieces)
            assert sum(p.area for p in pieces) == pytest.approx(part.area, rel=1e-9)
            assert shapely.union_all(pieces).symmetric_difference(part).area < 1e-9


def test_no_free_place_is_a_warning_not_a_crash():
    imp = import_map(DATA / "map_server_testmap" / "testmap.yaml")  # 1 m x 1 m: the default robot does not fit
    project = make_project(imp)
    assert imp.warnings and "--start" in imp.warnings[0]
    assert pick_start_goal(imp.world, project.robot) is None


@pytest.mark.parametrize("seed", range(4))
def test_lone_cells_and_pairs_are_the_groups_scipy_labels(seed):
    """The default speck area (3) counts groups of one and two cells in numpy; they are exactly
    the groups scipy's labelling finds (four-connected blocked, eight-connected free, none on the
    edge a hole), on random grids of every density."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    for _ in range(60):
        h, w = (int(v) for v in rng.integers(3, 50, 2))
        z = np.ones((h + 2, w + 2))
        z[1:-1, 1:-1] = rng.random((h, w)) < rng.choice([0.1, 0.3, 0.5, 0.7, 0.9])
        for area in (1.0, 2.0, 3.0):
            fast = z.copy()
            counts = grid._clean(fast, area, False)
            ref = z.copy()
            lab, n = ndimage.label(ref > 0.5)
            small = np.bincount(lab.ravel(), minlength=n + 1) < area
            small[0] = small[lab[0, 0]] = False
            ref[small[lab]] = 0.0
            dropped = int(small.sum())
            edge = np.zeros(ref.shape, dtype=bool)
            edge[1, :] = edge[-2, :] = edge[:, 1] = edge[:, -2] = True
            lab, n = ndimage.label(ref < 0.5, structure=np.ones((3, 3), dtype=bool))
            small = np.bincount(lab.ravel(), minlength=n + 1) < area
            small[0] = False
            small[np.unique(lab[edge])] = False
            ref[small[lab]] = 1.0
            assert counts == (dropped, int(small.sum()))
            assert np.array_equal(fast, ref)


@pytest.mark.parametrize("seed", range(6))
def test_imported_grids_build_the_exact_checks(tmp_path, seed):
    """Every imported block, cut around holes and at the map's edge, decomposes into the convex
    pieces the exact checks use (a ring passing within 1e-15 m of itself once failed there), and
    the project checks clean with a start and goal chosen free."""
    from core.motion.pieces import convex_pieces
    from core.motion.validate import validate

    rng = np.random.default_rng(100 + seed)
    h, w = int(rng.integers(150, 300)), int(rng.integers(150, 300))
    cells = random_grid(rng, h, w, blobs=int(rng.integers(4, 16)), noise=0.01)
    imp = import_map(write_map(tmp_path, cells, resolution=0.05))
    for b in imp.world.blocks:
        assert convex_pieces(b.points)
    project = make_project(imp)
    problems = validate(project)
    assert not [p for p in problems if "start" in str(p) or "goal" in str(p)], problems
