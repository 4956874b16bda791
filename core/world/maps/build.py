"""Polygons to a world, maps to projects: the part every importer shares.

A block of the project format is a simple polygon, so an outline with holes (a room's walls
around it) is cut into simple pieces whose union it is (:func:`core.world.maps.grid.split_holes`).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

from core.world import geometry as geo
from core.world.maps.files import MapError
from core.world.model import Block, Pose, Project, Robot, Wall, World


#: the default speck area (cells): lone cells and pairs, a scan's salt noise (docs/maps.md)
SPECK_AREA = 3.0


@dataclass
class ImportOptions:
    """How a map becomes a world (the CLI's options and the Import dialog's controls)."""

    #: unknown cells: "block" (the default) or "free"
    unknown: str = "block"
    #: simplification tolerance in cells (0: none): a quarter of a cell keeps the round trip
    #: within one cell both ways (docs/maps.md)
    simplify: float = 0.25
    #: groups of fewer blocked cells than this are specks; holes of fewer free cells are filled
    speck_area: float = SPECK_AREA
    keep_specks: bool = False
    #: thresholds instead of the YAML's (None: the YAML's)
    occupied_thresh: float | None = None
    free_thresh: float | None = None
    block_height: float = 0.4
    wall_height: float = 0.6
    # DXF
    layers: list[str] | None = None  # None: every layer
    wall_layer: str | None = None
    thickness: float = 0.1  # metres
    units: str | None = None  # None: the drawing's $INSUNITS


@dataclass
class MapImport:
    """An imported world and what the import did (the ``--json`` fields)."""

    world: World
    source: str
    kind: str  # "ros" or "dxf"
    stats: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: the polygons before they were cut into simple blocks (for previews), world frame
    outlines: list = field(default_factory=list)


def world_from_polygons(wall_poly, polygons, *, block_height: float, wall_height: float, prefix: str = "map") -> World:
    """A world whose wall is ``wall_poly`` and whose blocks cover ``polygons`` (holes cut).

    Vectorised: only the outlines with holes are cut one by one; the pieces are cleaned
    (repeated vertices), oriented and checked in shapely calls over all of them, and a piece is
    a block when :func:`core.world.geometry.polygon_problem` finds nothing (asked only of the
    pieces shapely does not already find valid with an area)."""
    import numpy as np
    import shapely

    from core.world.maps.grid import split_holes

    wall = Wall(name="wall", points=geo.from_shapely(shapely.geometry.polygon.orient(wall_poly, 1.0)), height=wall_height)
    pieces: list = []
    cut: list = []
    for poly in polygons:
        if poly.interiors:
            cut.extend(split_holes(poly))
        else:
            pieces.append(poly)
    # the cut pieces as GEOS cut them, not snapped to a grid: a ring that passes within 1e-15 m of
    # itself (cutting through a hole's vertices) is valid as given, and the exact checks decompose
    # every block as given (core.motion.pieces); snapping moved the outlines by up to a micrometre
    pieces.extend(cut)
    if not pieces:
        return World(wall=wall, blocks=[])
    arr = shapely.orient_polygons(shapely.simplify(np.array(pieces, dtype=object), 0.0))
    coords, index = shapely.get_coordinates(shapely.get_exterior_ring(arr), return_index=True)
    counts = np.bincount(index, minlength=len(arr))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fine = shapely.is_valid(arr) & (shapely.area(arr) >= geo.EPS) & (counts >= 4) & np.isfinite(coords).all(axis=1).all()
    blocks: list[Block] = []
    rows = coords.tolist()
    for i in range(len(arr)):
        pts = [tuple(p) for p in rows[starts[i]:starts[i] + counts[i] - 1]]  # without the closing point
        if not fine[i] and (len(pts) < 3 or geo.polygon_problem(pts) is not None):
            continue
        blocks.append(Block(name=f"{prefix}{len(blocks) + 1}", points=pts, height=block_height))
    return World(wall=wall, blocks=blocks)


def import_map(path: str | os.PathLike, options: ImportOptions | None = None, *, cancelled=None) -> MapImport:
    """A ROS map YAML or a DXF floor plan (by its extension) as a world."""
    p = os.fspath(path)
    if p.lower().endswith(".dxf"):
        from core.world.maps.dxf import import_dxf

        return import_dxf(p, options, cancelled=cancelled)
    return import_ros(p, options, cancelled=cancelled)


def import_ros(path: str | os.PathLike, options: ImportOptions | None = None, *, cancelled=None, rosmap=None) -> MapImport:
    """A ROS occupancy map as a world: blocked cells traced, the map's extent the wall."""
    from canopen import clock

    import numpy as np
    import shapely

    from core.world.maps import grid, rosmap as rm

    opt = options or ImportOptions()
    if opt.unknown not in ("block", "free"):
        raise MapError(None, "must be block or free", "unknown")
    if not (math.isfinite(opt.simplify) and opt.simplify >= 0):
        raise MapError(None, "must be zero or more cells", "simplify")
    if not (math.isfinite(opt.speck_area) and opt.speck_area >= 0):
        raise MapError(None, "must be zero or more cells^2", "speck area")
    t0 = clock.perf_counter()
    m = rosmap or rm.load(path, occupied_thresh=opt.occupied_thresh, free_thresh=opt.free_thresh)
    res = m.info.resolution
    blocked = m.blocked(opt.unknown)
    tr = grid.trace(blocked, res, simplify=opt.simplify, speck_area=opt.speck_area, keep_specks=opt.keep_specks,
                    cancelled=cancelled)
    ox, oy, yaw = m.info.origin

    c, s = math.cos(yaw), math.sin(yaw)

    def place(xy):  # the map's frame to the world's: turned by the yaw about the origin, then moved to it
        return np.column_stack([ox + c * xy[:, 0] - s * xy[:, 1], oy + s * xy[:, 0] + c * xy[:, 1]]) if yaw else \
            xy + np.array([ox, oy])

    wall_poly = shapely.transform(shapely.box(0.0, 0.0, m.width * res, m.height * res), place)
    outlines = shapely.transform(np.array(tr.polygons, dtype=object), place).tolist() if tr.polygons else []
    world = world_from_polygons(wall_poly, outlines, block_height=opt.block_height, wall_height=opt.wall_height)
    elapsed = clock.perf_counter() - t0
    counts = {"occupied": int((m.cells == rm.OCCUPIED).sum()), "free": int((m.cells == rm.FREE).sum()),
              "unknown": int((m.cells == rm.UNKNOWN).sum())}
    stats = {
        "cells": [m.width, m.height],
        "resolution_m": res,
        "cell_counts": counts,
        "outlines": len(tr.polygons),
        "blocks": len(world.blocks),
        "vertices": world.vertex_count(),
        "simplification_error_m": round(tr.simplification_error, 6),
        "simplification_error_cells": round(tr.simplification_error / res, 4),
        "blocked_area_m2": round(tr.cell_area, 6),
        "traced_area_m2": round(tr.traced_area, 6),
        "area_kept_m2": round(tr.kept_area, 6),
        "area_kept": round(tr.kept_area / tr.traced_area, 6) if tr.traced_area else 1.0,
        "specks_dropped": tr.specks_dropped,
        "holes_filled": tr.holes_filled,
        "unknown": opt.unknown,
        "import_time_s": round(elapsed, 4),
    }
    return MapImport(world, os.fspath(path), "ros", stats, outlines=outlines)


def import_ros_cached(path: str, options: ImportOptions, cache: dict, *, cancelled=None) -> MapImport:
    """:func:`import_ros` reading the YAML and the image once per ``cache`` (a dict the caller
    keeps while only the options change: the Import dialog's sliders)."""
    from core.world.maps import rosmap as rm

    if cache.get("ros_path") != path:
        info = rm.read_yaml(path)
        cache.update(ros_path=path, ros=(info, *rm.read_image(info)))
    info, shade, alpha = cache["ros"]
    m = rm.RosMap(info, rm.classify(info, shade, alpha, occupied_thresh=options.occupied_thresh,
                                    free_thresh=options.free_thresh))
    return import_ros(path, options, cancelled=cancelled, rosmap=m)


def import_dxf_cached(path: str, options: ImportOptions, cache: dict, *, cancelled=None) -> MapImport:
    """:func:`core.world.maps.dxf.import_dxf` reading the drawing once per ``cache`` and units."""
    from core.world.maps import dxf

    key = (path, options.units)
    if cache.get("dxf_key") != key:
        cache.update(dxf_key=key, dxf=dxf.read_dxf(path, units=options.units, tolerance=0.01))
    return dxf.import_dxf(path, options, cancelled=cancelled, drawing=cache["dxf"])


def block_polygons(blocks):
    """The blocks' outlines as an array of shapely polygons, made in one call (not repaired)."""
    import numpy as np
    import shapely

    if not blocks:
        return np.array([], dtype=object)
    counts = np.array([len(b.points) for b in blocks])
    xy = np.array([p for b in blocks for p in b.points], dtype=float).reshape(-1, 2)
    rings = shapely.linearrings(xy, indices=np.repeat(np.arange(len(blocks)), counts))
    return shapely.polygons(rings)


def _free_space(world: World, clearance: float):
    """The free space shrunk by ``clearance``: the wall shrunk minus the blocks grown.

    The same set as (wall - blocks).buffer(-clearance), but each block is grown on its own (one
    vectorised call) before the union: shrinking one polygon with thousands of holes costs GEOS
    minutes on a 2048 x 2048 SLAM map, growing its small blocks a fraction of a second."""
    import shapely

    wall = world.wall.polygon()
    if not wall.is_valid:
        wall = shapely.make_valid(wall)
    free = wall.buffer(-clearance)
    blocks = block_polygons([b for b in world.blocks if b.known])
    if len(blocks) and not free.is_empty:
        grown = shapely.buffer(blocks, clearance)  # GEOS's arcs, as its buffer of the free space would make them
        grown = grown[~shapely.is_empty(grown)]
        tree = shapely.STRtree(grown)  # only the grown blocks that reach the shrunk wall
        near = tree.query(free, predicate="intersects")
        if len(near):
            free = free.difference(shapely.union_all(grown[near]))
    return free


def pick_start_goal(world: World, robot: Robot) -> tuple[Pose, Pose] | None:
    """A start and a goal far apart in one free region the robot fits in, or None.

    The free space (inside the wall, outside the blocks) shrunk by the robot's radius and a
    margin (10 %); in its largest part, shrunk by a quarter of that more (so both lie strictly
    inside), the start is the vertex nearest the lower left and the goal the vertex farthest from
    it.  Both are inside the part, so a path joins them."""
    import shapely

    import numpy as np

    clearance = robot.radius * 1.1 + 0.01
    free = _free_space(world, clearance)
    parts = [g for g in shapely.get_parts(free) if g.geom_type == "Polygon" and not g.is_empty]
    if not parts:
        return None
    part = shapely.geometry.polygon.orient(max(parts, key=lambda g: g.area), 1.0)
    ring = np.asarray(part.exterior.coords)[:-1]
    if len(ring) < 3:
        return None
    # strictly inside: a quarter of the clearance more from the part's edge, found by moving a
    # vertex inwards and measuring (shrinking one part with a thousand holes is slow)
    shapely.prepare(part)
    edge = part.boundary
    shapely.prepare(edge)
    inward = np.roll(ring, -1, axis=0) - np.roll(ring, 1, axis=0)  # along the ring at each vertex
    inward = np.column_stack([-inward[:, 1], inward[:, 0]])  # to its left: inside (counter-clockwise)
    inward /= np.maximum(np.hypot(*inward.T), 1e-300)[:, None]
    margin = 0.25 * clearance

    def inside(order):
        for i in order[:200]:
            for k in (1.2, 2.0, 4.0):
                q = ring[i] + k * margin * inward[i]
                pt = shapely.Point(q)
                if part.contains(pt) and edge.distance(pt) >= margin:
                    return q
        return None

    start = inside(np.argsort(ring[:, 0] + ring[:, 1], kind="stable"))
    if start is None:
        return None
    goal = inside(np.argsort(-np.hypot(*(ring - start).T), kind="stable"))
    if goal is None:
        return None
    return Pose(float(start[0]), float(start[1]), 0.0), Pose(float(goal[0]), float(goal[1]), 0.0)


def make_project(imp: MapImport, *, name: str | None = None, robot: Robot | None = None,
                 start: Pose | None = None, goal: Pose | None = None) -> Project:
    """A project around an imported world: ``robot`` (or the default robot), start and goal
    (chosen by :func:`pick_start_goal` when not given)."""
    import copy

    robot = copy.deepcopy(robot) if robot is not None else Robot()
    if start is None or goal is None:
        picked = pick_start_goal(imp.world, robot)
        if picked is None:
            imp.warnings.append("no free place the robot fits in: start and goal left at the origin; give --start and --goal")
            picked = (Pose(), Pose())
        start = start or picked[0]
        goal = goal or picked[1]
    robot.start, robot.goal = start, goal
    base = os.path.splitext(os.path.basename(imp.source))[0] or "map"
    desc = f"Imported from {os.path.basename(imp.source)} ({'ROS map' if imp.kind == 'ros' else 'DXF floor plan'})."
    return Project(name=name or base, description=desc, world=imp.world, robot=robot)
