"""DXF floor plans in (ezdxf): LINE, LWPOLYLINE, POLYLINE, CIRCLE, ARC and INSERTed blocks.

Units come from the header's ``$INSUNITS`` (unitless drawings are read as metres unless the
caller names the units).  Lines, arcs and open polylines become walls of a chosen thickness;
closed polylines and circles become blocks; everything on the chosen layers is united, so walls
that meet make one outline.  The outer boundary of that union is the wall of the world, or the
closed shapes of a chosen layer are.

Bounded work on any file: at most 32 MiB, block references nested at most 16 deep, at most
200 000 entities after the references are expanded (a "DXF bomb" of blocks inserting blocks
stops there, with a message), and at most 256 segments per curve.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from core.world.maps.files import MapError, read_regular

MAX_DXF_BYTES = 32 << 20
MAX_DEPTH = 16
MAX_ENTITIES = 200_000
MAX_SEGMENTS = 256
KINDS = ("LINE", "LWPOLYLINE", "POLYLINE", "CIRCLE", "ARC", "INSERT")
UNIT_NAMES = {"m": 1.0, "mm": 0.001, "cm": 0.01, "dm": 0.1, "km": 1000.0, "in": 0.0254, "ft": 0.3048, "yd": 0.9144}


@dataclass
class Drawing:
    """The usable shapes of a DXF file, in metres: ``(layer, points, closed)``."""

    path: str
    shapes: list[tuple[str, list[tuple[float, float]], bool]] = field(default_factory=list)
    layers: dict[str, int] = field(default_factory=dict)  # layer -> usable shapes on it
    units: str = "m"
    factor: float = 1.0
    skipped: dict[str, int] = field(default_factory=dict)  # entity types not used


class _Budget:
    def __init__(self, path: str):
        self.path = path
        self.count = 0

    def take(self, n: int = 1) -> None:
        self.count += n
        if self.count > MAX_ENTITIES:
            raise MapError(self.path, f"more than {MAX_ENTITIES} entities after expanding the block references; refused "
                                      "(a DXF bomb, or a drawing too big to import)", "ENTITIES")


def _units(doc, path: str, override: str | None) -> tuple[str, float]:
    import ezdxf.units as u

    if override is not None:
        if override not in UNIT_NAMES:
            raise MapError(None, f"must be one of {', '.join(UNIT_NAMES)} (got {override[:20]!r})", "--units")
        return override, UNIT_NAMES[override]
    code = doc.header.get("$INSUNITS", 0)
    try:
        code = int(code)
    except (TypeError, ValueError):
        code = 0
    if code == 0:
        return "m", 1.0  # unitless: metres (documented; --units says otherwise)
    try:
        return u.decode(code) or "?", float(u.conversion_factor(code, u.InsertUnits.Meters))
    except (ValueError, KeyError, TypeError, ZeroDivisionError):
        raise MapError(path, f"unknown drawing units code {code}", "$INSUNITS") from None


def _arc_points(cx, cy, r, a0, a1, tol):
    """Points along an arc (angles in radians, counter-clockwise from a0 to a1)."""
    sweep = (a1 - a0) % (2 * math.pi) or 2 * math.pi
    step = 2 * math.acos(max(-1.0, min(1.0, 1 - tol / r))) if r > tol else math.pi / 2
    n = max(2, min(MAX_SEGMENTS, int(math.ceil(sweep / max(step, 1e-9)))))
    return [(cx + r * math.cos(a0 + sweep * i / n), cy + r * math.sin(a0 + sweep * i / n)) for i in range(n + 1)]


def _finite(pts) -> bool:
    return all(math.isfinite(x) and math.isfinite(y) for x, y in pts)


def read_dxf(path: str | os.PathLike, *, units: str | None = None, tolerance: float = 0.01) -> Drawing:
    """The usable shapes of a DXF floor plan (metres), or :class:`MapError`."""
    import io

    import ezdxf
    from ezdxf import recover

    path = os.fspath(path)
    data = read_regular(path, MAX_DXF_BYTES, "DXF file")
    if data[:22] == b"AutoCAD Binary DXF\r\n\x1a\x00":
        pass  # binary DXF: ezdxf reads it from bytes below
    try:
        doc, _auditor = recover.read(io.BytesIO(data))
    except (ezdxf.DXFStructureError, ezdxf.DXFError) as e:
        raise MapError(path, f"not a readable DXF file: {e}") from None
    except (UnicodeDecodeError, ValueError, TypeError, IndexError, KeyError, AttributeError, RecursionError) as e:
        raise MapError(path, f"not a readable DXF file: {type(e).__name__}: {e}") from None
    unit_name, factor = _units(doc, path, units)
    out = Drawing(path, units=unit_name, factor=factor)
    budget = _Budget(path)
    tol = tolerance / factor  # drawing units

    def add(layer: str, pts, closed: bool):
        pts = [(x * factor, y * factor) for x, y in pts]
        if len(pts) < 2 or not _finite(pts):
            return
        out.shapes.append((layer, pts, closed))
        out.layers[layer] = out.layers.get(layer, 0) + 1

    def visit(entities, parent_layer: str | None, depth: int):
        for e in entities:
            budget.take()
            kind = e.dxftype()
            layer = e.dxf.get("layer", "0")
            if parent_layer is not None and layer == "0":
                layer = parent_layer  # entities on layer 0 inside a block take the reference's layer
            try:
                if kind == "LINE":
                    s, t = e.dxf.start, e.dxf.end
                    add(layer, [(s.x, s.y), (t.x, t.y)], False)
                elif kind in ("LWPOLYLINE", "POLYLINE"):
                    if kind == "POLYLINE" and (e.is_poly_face_mesh or e.is_polygon_mesh):
                        out.skipped[kind] = out.skipped.get(kind, 0) + 1
                        continue
                    closed = bool(e.closed if kind == "LWPOLYLINE" else e.is_closed)
                    pts = _polyline_points(e, tol, budget)
                    if len(pts) > 2 and math.dist(pts[0], pts[-1]) <= 1e-9 * max(1.0, abs(pts[0][0]) + abs(pts[0][1])):
                        closed, pts = True, pts[:-1]
                    add(layer, pts, closed)
                elif kind in ("CIRCLE", "ARC"):
                    ocs = e.ocs()
                    c = e.dxf.center
                    r = float(e.dxf.radius)
                    if not (math.isfinite(r) and r > 0):
                        continue
                    if kind == "CIRCLE":
                        pts = _arc_points(c.x, c.y, r, 0.0, 2 * math.pi, tol)[:-1]
                    else:
                        pts = _arc_points(c.x, c.y, r, math.radians(e.dxf.start_angle), math.radians(e.dxf.end_angle), tol)
                    budget.take(len(pts) // 16)
                    pts = [(p.x, p.y) for p in ocs.points_to_wcs([(x, y, c.z) for x, y in pts])]
                    add(layer, pts, kind == "CIRCLE")
                elif kind == "INSERT":
                    if depth >= MAX_DEPTH:
                        raise MapError(path, f"block references nested more than {MAX_DEPTH} deep; refused", "INSERT")
                    n = max(1, int(e.dxf.get("row_count", 1))) * max(1, int(e.dxf.get("column_count", 1)))
                    budget.take(n - 1)
                    block = e.block()
                    if block is None:
                        continue
                    budget.take(len(block) * n)
                    parts = e.multi_insert() if n > 1 else [e]
                    for one in parts:
                        visit(one.virtual_entities(), layer, depth + 1)
                else:
                    out.skipped[kind] = out.skipped.get(kind, 0) + 1
            except MapError:
                raise
            except Exception:  # one entity ezdxf cannot transform (degenerate, bad extrusion): skipped
                out.skipped[kind] = out.skipped.get(kind, 0) + 1

    total = _expanded_count(doc, path)
    if total > MAX_ENTITIES:
        raise MapError(path, f"{total if total < 10 ** 15 else 'over 10^15'} entities after expanding the block "
                             f"references, over the limit of {MAX_ENTITIES}; refused (a DXF bomb, or a drawing too big "
                             "to import)", "ENTITIES")
    visit(doc.modelspace(), None, 0)
    return out


def _expanded_count(doc, path: str) -> int:
    """How many entities the model space holds once every block reference is expanded, counted
    from the block definitions (each counted once, memoised) before anything is expanded; a
    block that inserts itself, or references nested deeper than MAX_DEPTH, are refused."""
    memo: dict[str, int] = {}
    cap = 10 ** 15

    def count(entities, depth: int, stack: tuple[str, ...]) -> int:
        n = 0
        for e in entities:
            n += 1
            if e.dxftype() != "INSERT":
                continue
            name = e.dxf.get("name", "")
            if name in stack:
                raise MapError(path, f"block {name[:60]!r} inserts itself; refused", "INSERT")
            if depth >= MAX_DEPTH:
                raise MapError(path, f"block references nested more than {MAX_DEPTH} deep; refused", "INSERT")
            if name not in memo:
                block = doc.blocks.get(name)
                memo[name] = 0 if block is None else count(block, depth + 1, stack + (name,))
            reps = max(1, int(e.dxf.get("row_count", 1))) * max(1, int(e.dxf.get("column_count", 1)))
            n = min(cap, n + reps * memo[name])
        return n

    return count(doc.modelspace(), 0, ())


def _polyline_points(e, tol, budget) -> list[tuple[float, float]]:
    from ezdxf import path as ezpath

    p = ezpath.make_path(e)
    budget.take(len(p) // 16)
    if len(p) > MAX_ENTITIES:
        raise MapError(None, "a polyline with too many vertices", "POLYLINE")
    if p.has_curves:
        pts = list(p.flattening(max(tol, 1e-9), segments=4))
    else:
        pts = list(p.control_vertices())
    budget.take(len(pts) // 16)
    return [(v.x, v.y) for v in pts]


def layers(path: str | os.PathLike, *, units: str | None = None) -> dict[str, int]:
    """Layer name -> number of usable shapes on it (the Import dialog's layer list)."""
    return read_dxf(path, units=units).layers


def import_dxf(path: str | os.PathLike, options=None, *, cancelled=None, drawing: Drawing | None = None):
    """A DXF floor plan as a world (:class:`core.world.maps.build.MapImport`)."""
    import time

    import shapely

    from core.world.maps.build import ImportOptions, MapImport, world_from_polygons
    from core.world.maps.grid import _check

    opt = options or ImportOptions()
    if not (math.isfinite(opt.thickness) and opt.thickness > 0):
        raise MapError(None, "must be a positive number of metres", "--thickness")
    t0 = time.perf_counter()
    d = drawing or read_dxf(path, units=opt.units, tolerance=min(0.01, opt.thickness / 4))
    path = os.fspath(path)
    chosen = set(opt.layers) if opt.layers is not None else set(d.layers)
    unknown = sorted(set(opt.layers or ()) - set(d.layers))
    if unknown:
        raise MapError(path, f"no usable entities on layer {unknown[0][:60]!r} (layers: {', '.join(sorted(d.layers))[:200]})", "--layer")
    if opt.wall_layer is not None and opt.wall_layer not in d.layers:
        raise MapError(path, f"no usable entities on layer {opt.wall_layer[:60]!r}", "--wall-layer")
    half = opt.thickness / 2
    obstacles, wall_parts = [], []
    for layer, pts, closed in d.shapes:
        if layer == opt.wall_layer:
            if closed and len(pts) >= 3:
                g = shapely.Polygon(pts)
                wall_parts.append(g if g.is_valid else shapely.make_valid(g))
            else:
                wall_parts.append(shapely.LineString(pts).buffer(half, cap_style="square", join_style="mitre"))
            continue
        if layer not in chosen:
            continue
        if closed and len(pts) >= 3:
            g = shapely.Polygon(pts)
            if not g.is_valid:
                g = shapely.make_valid(g)
            if g.area <= 0:
                g = shapely.LinearRing(pts).buffer(half, join_style="mitre")
        else:
            g = shapely.LineString(pts).buffer(half, cap_style="square", join_style="mitre")
        if not g.is_empty:
            obstacles.append(g)
    _check(cancelled)
    if not obstacles and not wall_parts:
        raise MapError(path, "no usable entities (LINE, LWPOLYLINE, POLYLINE, CIRCLE, ARC, INSERT) on the chosen layers"
                       + (f"; skipped: {', '.join(f'{k} x{v}' for k, v in sorted(d.skipped.items()))}"[:300] if d.skipped else ""),
                       "ENTITIES")
    union = shapely.union_all(obstacles) if obstacles else shapely.Polygon()
    _check(cancelled)
    polys = [g for g in shapely.get_parts(union) if g.geom_type == "Polygon" and g.area > 0]
    if wall_parts:
        wu = shapely.union_all(wall_parts)
        parts = [g for g in shapely.get_parts(wu) if g.geom_type == "Polygon"]
        wall_poly = shapely.Polygon(max(parts, key=lambda g: shapely.Polygon(g.exterior).area).exterior)
        wall_source = f"layer {opt.wall_layer}"
    else:
        outer = max(polys, key=lambda g: shapely.Polygon(g.exterior).area)
        shell = shapely.Polygon(outer.exterior)
        if all(shell.buffer(1e-9).contains(g) for g in polys):
            wall_poly, wall_source = shell, "outer boundary"
        else:  # shapes beside the plan: the bounding box with a margin of one wall thickness
            wall_poly = shapely.box(*union.bounds).buffer(opt.thickness, join_style="mitre")
            wall_source = "bounding box"
    polys = [g.intersection(wall_poly) for g in polys]
    polys = [q for g in polys for q in shapely.get_parts(g) if q.geom_type == "Polygon" and q.area > 0]
    world = world_from_polygons(wall_poly, polys, block_height=opt.block_height, wall_height=opt.wall_height, prefix="plan")
    stats = {
        "units": d.units,
        "metres_per_unit": d.factor,
        "layers": {k: d.layers[k] for k in sorted(d.layers)},
        "layers_used": sorted(chosen & set(d.layers)),
        "wall": wall_source,
        "entities": sum(d.layers.values()),
        "skipped": dict(sorted(d.skipped.items())),
        "outlines": len(polys),
        "blocks": len(world.blocks),
        "vertices": world.vertex_count(),
        "simplification_error_m": 0.0,
        "area_kept_m2": round(float(sum(p.area for p in polys)), 6),
        "area_kept": 1.0,
        "thickness_m": opt.thickness,
        "import_time_s": round(time.perf_counter() - t0, 4),
    }
    imp = MapImport(world, path, "dxf", stats, outlines=polys)
    if d.units == "m" and opt.units is None and float(d.factor) == 1.0:
        pass
    return imp
