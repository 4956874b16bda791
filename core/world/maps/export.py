"""A world out as a ROS map: a PGM (P5) image and its YAML, at a chosen resolution.

The grid covers the wall's bounding box and one cell around it.  A cell is occupied (black, 0)
when a block or the outside of the wall comes within half a cell of its centre (the cell's
inscribed disc touches it), and a block that reaches no centre (smaller than a cell) occupies
the cell of a point inside it: no obstacle disappears, and a line of any direction passes within
half a cell of some centre, so thin walls stay whole.  The rest is free (254).  The rule is the
import's counterpart (:mod:`core.world.maps.grid` traces near the occupied centres): the round
trip keeps every obstacle within one cell, both ways (``tests/core/test_maps_export.py``).
``occupied_thresh`` 0.65 and ``free_thresh`` 0.196 as nav2's ``map_saver`` writes.
"""
from __future__ import annotations

import math
import os

import numpy as np

from core.world.maps.files import MapError, check_output, write_file
from core.world.maps.rosmap import MAX_SIDE
from core.world.model import World

OCCUPIED_SHADE, FREE_SHADE = 0, 254


#: a cell is occupied when an obstacle comes within this much of its centre (cells): half a cell,
#: the cell's inscribed disc (module docstring)
REACH = 0.5


def rasterize(world: World, resolution: float, *, cancelled=None, reach: float = REACH) -> tuple[np.ndarray, tuple[float, float]]:
    """Occupied cells (bool, rows bottom to top) and the grid's origin (x, y).

    A cell is occupied when a block or the outside of the wall comes within ``reach`` cells of
    its centre, and a block that reaches no centre (smaller than a cell) occupies the cell of a
    point inside it: no obstacle disappears."""
    import shapely

    from core.world.maps.build import block_polygons
    from core.world.maps.grid import _check

    if not (math.isfinite(resolution) and resolution > 0):
        raise MapError(None, "must be a positive number of metres per cell", "--resolution")
    wall = world.wall.polygon()
    if not wall.is_valid:
        wall = shapely.make_valid(wall)
    minx, miny, maxx, maxy = wall.bounds
    # one cell of margin around the wall: its outline is marked like the blocks', inside the grid
    minx, miny, maxx, maxy = minx - resolution, miny - resolution, maxx + resolution, maxy + resolution
    w = max(1, int(math.ceil((maxx - minx) / resolution - 1e-9)))
    h = max(1, int(math.ceil((maxy - miny) / resolution - 1e-9)))
    if w > MAX_SIDE or h > MAX_SIDE:
        raise MapError(None, f"{resolution:g} m gives {w} x {h} cells, over the limit of {MAX_SIDE} x {MAX_SIDE}",
                       "--resolution")
    # the buffers' chords are moved out to touch the true circle (quad_segs 8: 1/cos(pi/32))
    r = reach * resolution / math.cos(math.pi / 32) * (1 + 1e-9)
    inner = wall.buffer(-r, quad_segs=8)  # a centre outside it is within r of the outside of the wall
    blocks = block_polygons(world.blocks)
    blocks = np.array([g if g.is_valid else shapely.make_valid(g) for g in blocks], dtype=object)
    grown = shapely.union_all(shapely.buffer(blocks, r, quad_segs=8)) if len(blocks) else shapely.Polygon()
    free = inner.difference(grown)
    shapely.prepare(free)
    occ = np.zeros((h, w), dtype=bool)
    xs = minx + (np.arange(w) + 0.5) * resolution
    for row in range(0, h, 256):  # rows in chunks: bounded memory
        rows = np.arange(row, min(h, row + 256))
        X, Y = np.meshgrid(xs, miny + (rows + 0.5) * resolution)
        occ[rows[0]:rows[-1] + 1] = ~shapely.contains_xy(free, X, Y)
        _check(cancelled)
    # a block smaller than a cell may reach no centre: it occupies the cell of a point inside it
    if len(blocks):
        b = shapely.bounds(blocks)
        small = np.flatnonzero((b[:, 2] - b[:, 0] < 2 * resolution) | (b[:, 3] - b[:, 1] < 2 * resolution))
        for k in small:
            c0, c1 = np.clip(np.floor((b[k, [0, 2]] - minx) / resolution + [-1, 1]).astype(int), 0, w - 1)
            r0, r1 = np.clip(np.floor((b[k, [1, 3]] - miny) / resolution + [-1, 1]).astype(int), 0, h - 1)
            cc, rr = np.meshgrid(np.arange(c0, c1 + 1), np.arange(r0, r1 + 1))
            reached = shapely.distance(shapely.points(minx + (cc + 0.5) * resolution, miny + (rr + 0.5) * resolution),
                                       blocks[k]) <= r
            if not reached.any():
                x, y = shapely.get_coordinates(shapely.point_on_surface(blocks[k]))[0]
                occ[min(max(int((y - miny) // resolution), 0), h - 1), min(max(int((x - minx) // resolution), 0), w - 1)] = True
    return occ, (minx, miny)


def export_map(world: World, out: str | os.PathLike, resolution: float, *, force: bool = False, cancelled=None) -> dict:
    """Write ``out`` (the YAML) and the PGM beside it (same name, ``.pgm``); the stats."""
    out = os.fspath(out)
    if not out.lower().endswith((".yaml", ".yml")):
        raise MapError(out, "the map's name must end in .yaml", "--out")
    yaml_target = check_output(out, force=force)
    pgm_name = os.path.splitext(os.path.basename(out))[0] + ".pgm"
    pgm_target = check_output(os.path.join(os.path.dirname(out), pgm_name), force=force)
    occ, (ox, oy) = rasterize(world, resolution, cancelled=cancelled)
    h, w = occ.shape
    img = np.where(occ[::-1], OCCUPIED_SHADE, FREE_SHADE).astype(np.uint8)  # image rows top to bottom
    pgm = f"P5\n# Mobile Robot Studio\n{w} {h}\n255\n".encode("ascii") + img.tobytes()
    text = (f"image: {pgm_name}\nmode: trinary\nresolution: {resolution!r}\norigin: [{ox!r}, {oy!r}, 0.0]\n"
            f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    write_file(pgm_target, pgm)
    write_file(yaml_target, text.encode("ascii"))
    return {"yaml": out, "image": os.path.join(os.path.dirname(out), pgm_name), "cells": [w, h],
            "resolution_m": resolution, "origin": [ox, oy, 0.0], "occupied_cells": int(occ.sum())}
