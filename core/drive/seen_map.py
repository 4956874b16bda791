"""What the robot has seen that its map does not show: an occupancy grid of unexplained hits,
merged into inflated polygons the planner and the motion checker take as blocks.

- A scan's hit point is *explained* when it lies within ``tolerance`` of an edge of the known
  map (the wall or a known block): ``tolerance`` = 5 noise standard deviations + 5 mm, so a
  return from a known edge is taken for an obstacle with probability below 1e-6 per ray.
- An unexplained hit marks the grid cell (``cell`` metres square, default 5 cm) it falls in.
  Cells are only ever added (the world is static); memory is bounded by the cells the sensor
  can reach (the wall's area / cell²).
- :meth:`SeenMap.polygons` is the union of the marked cells grown by ``inflation`` (mitred, so
  never smaller than a round offset), simplified by at most ``simplify`` metres *after*
  growing by that much more, and with holes filled: every returned polygon contains the cells
  grown by ``inflation``.  The drive loop takes ``inflation`` = the safety margin + 3 noise
  standard deviations (``docs/sensing.md``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from core.world.model import World
from core.drive.sensing import Scan, SegmentWorld

__all__ = ["SeenMap", "point_segment_distance"]


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distance from each point (k, 2) to the nearest of the segments (m, 4); ``inf`` without segments."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if not len(segments):
        return np.full(len(points), np.inf)
    ax, ay = segments[:, 0], segments[:, 1]
    ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
    px = points[:, 0:1] - ax
    py = points[:, 1:2] - ay
    ee = ex * ex + ey * ey
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ee > 0, (px * ex + py * ey) / ee, 0.0)
    t = np.clip(t, 0.0, 1.0)
    dx, dy = px - t * ex, py - t * ey
    return np.sqrt(dx * dx + dy * dy).min(axis=1)


@dataclass
class SeenMap:
    """Unexplained hits on a grid; ``known`` is the map the planner was given."""

    known: World
    cell: float = 0.05
    tolerance: float = 0.055
    inflation: float = 0.08
    simplify: float = 0.01
    cells: set[tuple[int, int]] = field(default_factory=set)
    #: the same hits on a 1 cm grid (the escape map: where the robot stands closer than a cell)
    fine_cell: float = 0.01
    fine: set[tuple[int, int]] = field(default_factory=set)
    _known_segments: SegmentWorld = field(init=False, repr=False)
    _polygons: list | None = field(default=None, init=False, repr=False)
    _by_inflation: dict = field(default_factory=dict, init=False, repr=False)
    _merged: object = field(default=None, init=False, repr=False)         # union of the cells so far
    _pending: list = field(default_factory=list, init=False, repr=False)  # cells not yet in _merged

    def __post_init__(self) -> None:
        if not (self.cell > 0 and self.tolerance >= 0 and self.inflation >= 0 and self.simplify >= 0):
            raise ValueError("cell must be positive; tolerance, inflation and simplify >= 0")
        self._known_segments = SegmentWorld.from_world(self.known)

    def unexplained(self, scan: Scan) -> np.ndarray:
        """The scan's hit points (k, 2) farther than ``tolerance`` from every known edge."""
        pts = scan.points()
        if not len(pts):
            return pts
        ox, oy, _ = scan.origin
        segs = self._known_segments.near(ox, oy, scan.range_max + self.tolerance)
        return pts[point_segment_distance(pts, segs) > self.tolerance]

    def add(self, scan: Scan) -> list[tuple[int, int]]:
        """Mark the cells of the scan's unexplained hits; returns the newly marked cells."""
        return self.add_points(self.unexplained(scan))

    def add_points(self, points) -> list[tuple[int, int]]:
        """Mark the cells of world points (the scan's unexplained hits, or injected obstacles)."""
        new = []
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        fine_new = False
        for ix, iy in np.floor(pts / self.fine_cell).astype(np.int64).tolist():
            key = (int(ix), int(iy))
            if key not in self.fine:
                self.fine.add(key)
                fine_new = True
        if fine_new:
            self._by_inflation.pop("fine", None)
        for ix, iy in np.floor(pts / self.cell).astype(np.int64).tolist():
            key = (int(ix), int(iy))
            if key not in self.cells:
                self.cells.add(key)
                new.append(key)
                self._pending.append(key)
        if new:
            self._polygons = None
            self._by_inflation = {}
        return new

    def cell_boxes(self) -> list[tuple[float, float, float, float]]:
        c = self.cell
        return [(ix * c, iy * c, (ix + 1) * c, (iy + 1) * c) for ix, iy in sorted(self.cells)]

    def centres(self) -> np.ndarray:
        """The marked cells' centres, (k, 2)."""
        if not self.cells:
            return np.zeros((0, 2))
        return (np.asarray(sorted(self.cells), dtype=float) + 0.5) * self.cell

    def fine_polygons(self) -> list[list[tuple[float, float]]]:
        """The hits' 1 cm cells, merged, not grown (the drive loop's escape map)."""
        if "fine" not in self._by_inflation:
            out = []
            if self.fine:
                c = self.fine_cell
                k = np.asarray(sorted(self.fine), dtype=float)
                merged = shapely.union_all(shapely.box(k[:, 0] * c, k[:, 1] * c, (k[:, 0] + 1) * c, (k[:, 1] + 1) * c))
                for part in shapely.get_parts(merged):
                    shell = shapely.geometry.polygon.orient(shapely.Polygon(part.exterior), 1.0)
                    out.append([(float(x), float(y)) for x, y in list(shell.exterior.coords)[:-1]])
            self._by_inflation["fine"] = out
        return self._by_inflation["fine"]

    def polygons(self) -> list[list[tuple[float, float]]]:
        """The seen obstacles as simple polygons (counter-clockwise point lists), see the module doc."""
        if self._polygons is None:
            self._polygons = self.polygons_at(self.inflation)
        return self._polygons

    def polygons_at(self, inflation: float) -> list[list[tuple[float, float]]]:
        """:meth:`polygons` with the cells grown by ``inflation`` instead (the drive loop's keep and
        bare maps use a smaller one than the planning map); cached until the next new cell."""
        if inflation in self._by_inflation:
            return self._by_inflation[inflation]
        out: list[list[tuple[float, float]]] = []
        if self.cells:
            merged = self._merged_cells()
            grown = merged.buffer(inflation + self.simplify, join_style="mitre", mitre_limit=10.0)
            for part in shapely.get_parts(grown):
                shell = shapely.Polygon(part.exterior)  # holes filled: a hole is unreachable anyway
                if self.simplify > 0:
                    simple = shapely.simplify(shell, self.simplify, preserve_topology=True)
                    # simplification moves the boundary by at most `simplify`: still covers the grown cells
                    shell = simple if simple.is_valid and not simple.is_empty else shell
                shell = shapely.geometry.polygon.orient(shell, 1.0)
                pts = [(float(x), float(y)) for x, y in list(shell.exterior.coords)[:-1]]
                if len(pts) >= 3:
                    out.append(pts)
        self._by_inflation[inflation] = out
        return out

    def _merged_cells(self):
        """The union of the marked cells, grown incrementally (only new cells are merged in)."""
        if self._pending:
            c = self.cell
            k = np.asarray(self._pending, dtype=float)
            boxes = shapely.box(k[:, 0] * c, k[:, 1] * c, (k[:, 0] + 1) * c, (k[:, 1] + 1) * c)
            parts = list(boxes) + ([self._merged] if self._merged is not None else [])
            self._merged = shapely.union_all(parts)
            self._pending = []
        return self._merged

    @staticmethod
    def tolerance_for(noise_sd: float) -> float:
        """The explained-hit tolerance for a sensor's noise: 5 standard deviations + 5 mm."""
        return 5.0 * noise_sd + 0.005

    @staticmethod
    def inflation_for(noise_sd: float, margin: float) -> float:
        """How much seen cells grow: the safety margin + 3 noise standard deviations."""
        return margin + 3.0 * noise_sd

    def __len__(self) -> int:
        return len(self.cells)

