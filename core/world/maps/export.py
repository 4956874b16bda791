"""A world out as a ROS map: a PGM (P5) image and its YAML, at a chosen resolution.

The grid covers the wall's bounding box and one cell around it.  A cell is occupied (black, 0)
when a block or the outside of the wall covers its centre or when the outline of a block or of
the wall passes through it
(the outlines are walked at a quarter of a cell), so thin obstacles are never lost and every
obstacle is covered; the rest is free (254).  ``occupied_thresh`` 0.65 and ``free_thresh`` 0.196
as nav2's ``map_saver`` writes.  Reading the map back (:mod:`core.world.maps.rosmap`) keeps every
obstacle within about one cell (``tests/core/test_maps_export.py``).
"""
from __future__ import annotations

import math
import os

import numpy as np

from core.world.maps.files import MapError, check_output, write_file
from core.world.maps.rosmap import MAX_SIDE
from core.world.model import World

OCCUPIED_SHADE, FREE_SHADE = 0, 254


def rasterize(world: World, resolution: float, *, cancelled=None) -> tuple[np.ndarray, tuple[float, float]]:
    """Occupied cells (bool, rows bottom to top) and the grid's origin (x, y)."""
    import shapely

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
    blocks = [b.polygon() for b in world.blocks]
    blocks = [g if g.is_valid else shapely.make_valid(g) for g in blocks]
    obstacles = shapely.union_all(blocks) if blocks else shapely.Polygon()
    free = wall.difference(obstacles)
    shapely.prepare(free)
    occ = np.zeros((h, w), dtype=bool)
    xs = minx + (np.arange(w) + 0.5) * resolution
    for r in range(0, h, 256):  # rows in chunks: bounded memory
        rows = np.arange(r, min(h, r + 256))
        X, Y = np.meshgrid(xs, miny + (rows + 0.5) * resolution)
        occ[rows[0]:rows[-1] + 1] = ~shapely.contains_xy(free, X, Y)
        _check(cancelled)
    # the outlines of the wall and the blocks, walked at a quarter of a cell: a cell they pass
    # through is occupied (no obstacle is lost, no free space is made up)
    for ring in [world.wall.points] + [b.points for b in world.blocks]:
        c = np.asarray(ring, dtype=float).reshape(-1, 2)
        if len(c) < 2:
            continue
        a, b = c, np.roll(c, -1, axis=0)
        seg = np.hypot(*(b - a).T)
        n = np.maximum(1, np.ceil(seg / (0.25 * resolution)).astype(int))
        t = np.concatenate([np.arange(k + 1) / k for k in n])
        idx = np.repeat(np.arange(len(a)), n + 1)
        p = a[idx] + (b[idx] - a[idx]) * t[:, None]
        ci = np.floor((p[:, 0] - minx) / resolution).astype(int).clip(0, w - 1)
        ri = np.floor((p[:, 1] - miny) / resolution).astype(int).clip(0, h - 1)
        occ[ri, ci] = True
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
