"""DXF floor plans in (issue 27): real drawings, generated plans, layers, units, bombs and bad files."""
from __future__ import annotations

import math
import random
from pathlib import Path

import ezdxf
import pytest
import shapely

from core.world.maps import MapError
from core.world.maps import dxf as mdxf
from core.world.maps.build import ImportOptions, import_map, make_project

DATA = Path(__file__).resolve().parents[1] / "data" / "maps" / "dxf"
REAL = sorted(DATA.glob("*.dxf")) + sorted(DATA.glob("*.DXF"))


def union(world):
    return shapely.union_all([b.polygon() for b in world.blocks])


@pytest.mark.parametrize("path", REAL, ids=[p.name for p in REAL])
def test_every_real_drawing_imports_to_a_valid_world(path):
    imp = import_map(path)
    assert imp.world.blocks
    wall = imp.world.wall.polygon()
    assert wall.is_valid and wall.area > 0
    for b in imp.world.blocks:
        p = b.polygon()
        assert p.is_valid and p.area > 0 and not p.interiors
        assert wall.buffer(1e-6 * math.sqrt(wall.area)).contains(p)
    assert imp.stats["blocks"] == len(imp.world.blocks)


def test_the_architectural_drawing_reads_its_inserted_door_blocks_and_inches():
    d = mdxf.read_dxf(DATA / "wipeout_door.dxf")
    assert d.units == "in" and d.factor == pytest.approx(0.0254)
    assert "A.Wall_Internal" in d.layers
    doc = ezdxf.readfile(DATA / "wipeout_door.dxf")
    inserted = sum(len(doc.blocks[i.dxf.name]) for i in doc.modelspace().query("INSERT"))
    direct = sum(1 for e in doc.modelspace() if e.dxftype() in ("LINE", "LWPOLYLINE", "CIRCLE", "ARC"))
    assert sum(d.layers.values()) > direct  # the blocks' entities came in too
    assert inserted > 0
    only_walls = import_map(DATA / "wipeout_door.dxf", ImportOptions(layers=["A.Wall_Internal"]))
    assert only_walls.stats["layers_used"] == ["A.Wall_Internal"]
    assert 0 < len(only_walls.world.blocks) < len(import_map(DATA / "wipeout_door.dxf").world.blocks)


def test_r12_polylines_without_insunits_are_read_as_metres_or_as_told():
    m = import_map(DATA / "POLI-ALL210_12.DXF")
    mm = import_map(DATA / "POLI-ALL210_12.DXF", ImportOptions(units="mm"))
    assert m.stats["units"] == "m" and mm.stats["units"] == "mm"
    a = mdxf.read_dxf(DATA / "POLI-ALL210_12.DXF")
    b = mdxf.read_dxf(DATA / "POLI-ALL210_12.DXF", units="mm")
    assert len(a.shapes) == len(b.shapes) > 0
    for (_, pa, _), (_, pb, _) in zip(a.shapes, b.shapes):
        assert len(pa) >= len(pb)  # curves flattened at 1 cm of the metres they are
        assert shapely.LineString(pb).bounds == pytest.approx(tuple(v / 1000 for v in shapely.LineString(pa).bounds), abs=0.011)  # the flattening tolerance, 1 cm


def plan_doc(rng: random.Random, units: int = 6):
    """A generated floor plan: an outer room of lines, inner walls, columns (circles), closed
    furniture polylines with bulges, an arc, and a door block inserted at several places."""
    doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = units
    k = {6: 1.0, 4: 1000.0, 5: 100.0}[units]
    msp = doc.modelspace()
    for name in ("WALLS", "COLUMNS", "FURNITURE", "DOORS"):
        doc.layers.add(name)
    w, h = rng.uniform(8, 20), rng.uniform(6, 15)
    corners = [(0, 0), (w, 0), (w, h), (0, h)]
    for a, b in zip(corners, corners[1:] + corners[:1]):
        msp.add_line((a[0] * k, a[1] * k), (b[0] * k, b[1] * k), dxfattribs={"layer": "WALLS"})
    for _ in range(rng.randint(1, 4)):
        x = rng.uniform(0.3, 0.7) * w
        msp.add_line((x * k, 0), (x * k, rng.uniform(0.3, 0.7) * h * k), dxfattribs={"layer": "WALLS"})
    for _ in range(rng.randint(0, 5)):
        msp.add_circle((rng.uniform(1, w - 1) * k, rng.uniform(1, h - 1) * k), rng.uniform(0.1, 0.3) * k,
                       dxfattribs={"layer": "COLUMNS"})
    for _ in range(rng.randint(0, 4)):
        x, y = rng.uniform(1, w - 2), rng.uniform(1, h - 2)
        msp.add_lwpolyline([(x * k, y * k, 0, 0, 0), ((x + 1) * k, y * k, 0, 0, 0.4), ((x + 1) * k, (y + 0.6) * k),
                            (x * k, (y + 0.6) * k)], format="xyseb", close=True, dxfattribs={"layer": "FURNITURE"})
    msp.add_arc((w / 2 * k, h / 2 * k), 0.8 * k, 0, 120, dxfattribs={"layer": "WALLS"})
    door = doc.blocks.new("DOOR")
    door.add_line((0, 0), (0.9 * k, 0))
    door.add_arc((0, 0), 0.9 * k, 0, 90)
    for _ in range(rng.randint(1, 3)):
        msp.add_blockref("DOOR", (rng.uniform(1, w - 1) * k, rng.uniform(1, h - 1) * k),
                         dxfattribs={"layer": "DOORS", "rotation": rng.uniform(0, 360)})
    return doc, w, h


@pytest.mark.parametrize("seed", range(8))
def test_generated_plans_become_the_room_they_draw(tmp_path, seed):
    rng = random.Random(seed)
    units = rng.choice([6, 4, 5])
    doc, w, h = plan_doc(rng, units)
    f = tmp_path / "plan.dxf"
    doc.saveas(f)
    t = rng.choice([0.05, 0.1, 0.2])
    imp = import_map(f, ImportOptions(thickness=t))
    wall = imp.world.wall.polygon()
    # the outer boundary of the walls (lines thickened by t, square ends) is the wall
    assert imp.stats["wall"] == "outer boundary"
    assert wall.bounds == pytest.approx((-t / 2, -t / 2, w + t / 2, h + t / 2), abs=1e-6)
    u = union(imp.world)
    # every line of the outer room is a wall of the chosen thickness
    for a, b in ((0, 0), (w, 0)), ((w, 0), (w, h)), ((w, h), (0, h)), ((0, h), (0, 0)):
        seg = shapely.LineString([a, b])
        assert u.buffer(1e-6).contains(seg)
        assert u.buffer(1e-6).contains(seg.buffer(t / 2 - 1e-6, cap_style="flat"))
    # circles and closed polylines are filled blocks
    for e in doc.modelspace().query("CIRCLE"):
        k = mdxf.UNIT_NAMES[{6: "m", 4: "mm", 5: "cm"}[units]]
        c = shapely.Point(e.dxf.center.x * k, e.dxf.center.y * k)
        assert u.contains(c)
    # the start and goal are in the free rooms
    project = make_project(imp)
    from core.motion.validate import validate

    assert [str(i) for i in validate(project)] == []


def test_the_layers_chosen_and_the_wall_layer(tmp_path):
    doc, w, h = plan_doc(random.Random(1))
    f = tmp_path / "p.dxf"
    doc.saveas(f)
    assert set(mdxf.layers(f)) == {"WALLS", "COLUMNS", "FURNITURE", "DOORS"}
    walls = import_map(f, ImportOptions(layers=["WALLS"]))
    everything = import_map(f)
    assert union(walls.world).area < union(everything.world).area
    boundary = doc.modelspace().add_lwpolyline([(-1, -1), (w + 1, -1), (w + 1, h + 1), (-1, h + 1)], close=True,
                                               dxfattribs={"layer": "OUTLINE"})
    assert boundary
    doc.saveas(f)
    framed = import_map(f, ImportOptions(wall_layer="OUTLINE"))
    assert framed.stats["wall"] == "layer OUTLINE"
    assert framed.world.wall.polygon().bounds == pytest.approx((-1, -1, w + 1, h + 1))
    with pytest.raises(MapError, match="--layer"):
        import_map(f, ImportOptions(layers=["NOPE"]))
    with pytest.raises(MapError, match="--wall-layer"):
        import_map(f, ImportOptions(wall_layer="NOPE"))


# ---------------------------------------------------------------------------------------- bad input

def test_a_file_that_is_not_dxf_is_named(tmp_path):
    for data in (b"", b"hello world\n", b"0\nSECTION\n2\nENTITIES\n0\nLINE\n10\nnot a number\n", bytes(range(256)) * 50):
        f = tmp_path / "bad.dxf"
        f.write_bytes(data)
        with pytest.raises(MapError) as e:
            import_map(f)
        assert "bad.dxf" in str(e.value)


def test_a_drawing_without_usable_entities_is_named(tmp_path):
    doc = ezdxf.new()
    doc.modelspace().add_text("only text")
    doc.modelspace().add_point((1, 2))
    f = tmp_path / "text.dxf"
    doc.saveas(f)
    with pytest.raises(MapError, match="no usable entities") as e:
        import_map(f)
    assert "text.dxf" in str(e.value) and "TEXT" in str(e.value)


def test_a_block_bomb_stops_at_the_entity_limit(tmp_path):
    """Ten blocks each inserting the previous one ten times: 10^10 lines if expanded."""
    doc = ezdxf.new()
    prev = doc.blocks.new("L0")
    prev.add_line((0, 0), (1, 0))
    for i in range(1, 11):
        b = doc.blocks.new(f"L{i}")
        for j in range(10):
            b.add_blockref(prev.name, (j * 2.0 ** i, 0))
        prev = b
    doc.modelspace().add_blockref(prev.name, (0, 0))
    f = tmp_path / "bomb.dxf"
    doc.saveas(f)
    with pytest.raises(MapError, match="entities") as e:
        import_map(f)
    assert "bomb.dxf" in str(e.value)


def test_an_minsert_bomb_is_refused_before_expanding(tmp_path):
    doc = ezdxf.new()
    b = doc.blocks.new("B")
    b.add_circle((0, 0), 0.1)
    ref = doc.modelspace().add_blockref("B", (0, 0))
    ref.dxf.row_count, ref.dxf.column_count = 30000, 30000
    ref.dxf.row_spacing = ref.dxf.column_spacing = 1.0
    f = tmp_path / "minsert.dxf"
    doc.saveas(f)
    with pytest.raises(MapError, match="entities"):
        import_map(f)


def test_references_nested_too_deep_are_refused(tmp_path):
    doc = ezdxf.new()
    prev = doc.blocks.new("D0")
    prev.add_line((0, 0), (1, 0))
    for i in range(1, mdxf.MAX_DEPTH + 3):
        b = doc.blocks.new(f"D{i}")
        b.add_blockref(prev.name, (0, 0))
        prev = b
    doc.modelspace().add_blockref(prev.name, (0, 0))
    f = tmp_path / "deep.dxf"
    doc.saveas(f)
    with pytest.raises(MapError, match="nested"):
        import_map(f)


def test_a_huge_circle_is_a_bounded_number_of_segments(tmp_path):
    doc = ezdxf.new()
    doc.modelspace().add_circle((0, 0), 1e9)
    doc.modelspace().add_arc((0, 0), 1e-9, 0, 90)
    f = tmp_path / "c.dxf"
    doc.saveas(f)
    d = mdxf.read_dxf(f)
    assert all(len(pts) <= mdxf.MAX_SEGMENTS + 1 for _, pts, _ in d.shapes)


def test_bad_options_are_named(tmp_path):
    doc, *_ = plan_doc(random.Random(2))
    f = tmp_path / "p.dxf"
    doc.saveas(f)
    with pytest.raises(MapError, match="--units"):
        import_map(f, ImportOptions(units="furlong"))
    with pytest.raises(MapError, match="--thickness"):
        import_map(f, ImportOptions(thickness=0))
    with pytest.raises(MapError, match="--thickness"):
        import_map(f, ImportOptions(thickness=float("nan")))
