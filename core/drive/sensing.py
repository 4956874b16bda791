"""A simulated 2D range sensor (a planar lidar) on the robot, ray-cast against a world.

The thesis's chapter 6 closes the loop: *sensors give feedback to the application, so that it
can react to changes of the environment by planning a new trajectory*.  This module is the
sensor.  A :class:`RangeSensor` sends ``n`` rays spread over its field of view from its mount
on the robot and measures, for each ray, the distance to the first edge of the wall or of a block
it meets, up to ``range_max``; Gaussian noise with ``noise_sd`` is added to every return.  A ray
that meets nothing within ``range_max`` (or starts inside an obstacle's edge closer than
``range_min``) returns no hit.

Casting is exact and vectorised: the world's edges become a segment array once
(:class:`SegmentWorld`); a shapely ``STRtree`` picks the edges within ``range_max`` of the
sensor (the broad phase), and one numpy expression intersects every ray with every picked edge
(the narrow phase).  :func:`cast_reference` does the same with shapely's own line intersection,
one ray at a time: the tests compare the two, and ``bench/bench_sensor.py`` measures both.

Defaults are those of a small indoor lidar (RPLIDAR A1 class): 360° field of view, 1° angular
resolution, 0.15–8 m range, 10 scans/s, 1 cm range noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import shapely

from core.world.model import Pose, World

__all__ = ["RangeSensor", "Scan", "SegmentWorld", "cast_reference"]


@dataclass(frozen=True)
class RangeSensor:
    """A planar range scanner.  Angles in radians, distances in metres, ``rate`` in scans/s."""

    range_max: float = 8.0
    range_min: float = 0.15
    fov: float = 2 * math.pi
    resolution: float = math.radians(1.0)
    rate: float = 10.0
    noise_sd: float = 0.01
    #: the sensor's pose on the robot (robot frame): forward offset, left offset, heading
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        problems = []
        if not (math.isfinite(self.range_max) and self.range_max > 0):
            problems.append(f"range_max must be a positive number of metres, not {self.range_max!r}")
        if not (math.isfinite(self.range_min) and 0 <= self.range_min < self.range_max):
            problems.append(f"range_min must be in [0, range_max), not {self.range_min!r}")
        if not (math.isfinite(self.fov) and 0 < self.fov <= 2 * math.pi):
            problems.append(f"fov must be in (0, 360°], not {self.fov!r} rad")
        if not (math.isfinite(self.resolution) and math.radians(0.01) <= self.resolution <= self.fov):
            problems.append(f"resolution must be in [0.01°, fov], not {self.resolution!r} rad")
        if not (math.isfinite(self.rate) and self.rate > 0):
            problems.append(f"rate must be positive, not {self.rate!r}")
        if not (math.isfinite(self.noise_sd) and self.noise_sd >= 0):
            problems.append(f"noise_sd must be >= 0, not {self.noise_sd!r}")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def ray_count(self) -> int:
        """Rays per scan: the field of view at the resolution (a full circle does not repeat its ends)."""
        full = self.fov >= 2 * math.pi - 1e-12
        n = self.fov / self.resolution
        return max(1, int(round(n)) if full else int(math.floor(n + 1e-9)) + 1)

    def angles(self) -> np.ndarray:
        """The rays' directions relative to the sensor's heading, from -fov/2 counter-clockwise."""
        n = self.ray_count
        if self.fov >= 2 * math.pi - 1e-12:
            return -math.pi + np.arange(n) * (2 * math.pi / n)
        if n == 1:
            return np.zeros(1)
        return np.linspace(-self.fov / 2, self.fov / 2, n)

    def origin(self, pose: Pose) -> tuple[float, float, float]:
        """The sensor's position and heading in the world for a robot at ``pose``."""
        mx, my, mt = self.mount
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        return (pose.x + c * mx - s * my, pose.y + s * mx + c * my, pose.theta + mt)

    def scan(self, world: "World | SegmentWorld", pose: Pose, *, rng: np.random.Generator | None = None,
             time: float = 0.0) -> "Scan":
        """One scan of ``world`` from a robot at ``pose``; ``rng`` draws the noise (none without it)."""
        segs = world if isinstance(world, SegmentWorld) else SegmentWorld.from_world(world)
        ox, oy, ot = self.origin(pose)
        rel = self.angles()
        dist = segs.cast(ox, oy, ot + rel, self.range_max)
        hit = np.isfinite(dist) & (dist >= self.range_min)
        if rng is not None and self.noise_sd > 0:
            dist = np.where(hit, dist + rng.normal(0.0, self.noise_sd, dist.shape), dist)
            dist = np.where(hit, np.clip(dist, self.range_min, self.range_max), dist)
        ranges = np.where(hit, dist, np.inf)
        return Scan(pose=Pose(pose.x, pose.y, pose.theta), origin=(ox, oy, ot), angles=rel, ranges=ranges,
                    hit=hit, range_max=self.range_max, time=time)


@dataclass
class Scan:
    """The result of one scan: ``ranges[i]`` along ``angles[i]`` (relative to the sensor), ``inf`` where
    ``hit[i]`` is False (nothing within range)."""

    pose: Pose
    origin: tuple[float, float, float]
    angles: np.ndarray
    ranges: np.ndarray
    hit: np.ndarray
    range_max: float
    time: float = 0.0

    def directions(self) -> np.ndarray:
        return self.origin[2] + self.angles

    def points(self) -> np.ndarray:
        """The hit points in world coordinates, shape (k, 2)."""
        a = self.directions()[self.hit]
        r = self.ranges[self.hit]
        ox, oy, _ = self.origin
        return np.column_stack([ox + r * np.cos(a), oy + r * np.sin(a)])

    def ray_ends(self) -> np.ndarray:
        """Where each ray ends (its hit, or ``range_max`` away): shape (n, 2), for drawing."""
        a = self.directions()
        r = np.where(self.hit, self.ranges, self.range_max)
        ox, oy, _ = self.origin
        return np.column_stack([ox + r * np.cos(a), oy + r * np.sin(a)])


@dataclass
class SegmentWorld:
    """The edges of a world as one segment array ``(m, 4)`` = x1, y1, x2, y2, with an STRtree over them."""

    segments: np.ndarray
    _tree: shapely.STRtree = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.segments = np.asarray(self.segments, dtype=float).reshape(-1, 4)
        lines = shapely.linestrings(self.segments.reshape(-1, 2, 2)) if len(self.segments) else []
        self._tree = shapely.STRtree(lines)

    @classmethod
    def from_polygons(cls, polygons: Iterable[Sequence[tuple[float, float]]]) -> "SegmentWorld":
        segs = []
        for pts in polygons:
            p = np.asarray(pts, dtype=float).reshape(-1, 2)
            if len(p) >= 2:
                segs.append(np.hstack([p, np.roll(p, -1, axis=0)]))
        return cls(np.vstack(segs) if segs else np.zeros((0, 4)))

    @classmethod
    def from_world(cls, world: World, blocks: Iterable | None = None) -> "SegmentWorld":
        """The wall's edges and the edges of ``blocks`` (default: every block of the world)."""
        chosen = world.blocks if blocks is None else blocks
        return cls.from_polygons([world.wall.points] + [b.points for b in chosen])

    def near(self, x: float, y: float, radius: float) -> np.ndarray:
        """The segments that may lie within ``radius`` of (x, y) (a box query on the STRtree)."""
        if not len(self.segments):
            return self.segments
        idx = self._tree.query(shapely.box(x - radius, y - radius, x + radius, y + radius))
        return self.segments[np.sort(idx)]

    def cast(self, x: float, y: float, directions: np.ndarray, max_range: float) -> np.ndarray:
        """Distance along each direction from (x, y) to the first segment, ``inf`` beyond ``max_range``."""
        directions = np.asarray(directions, dtype=float)
        out = np.full(directions.shape, np.inf)
        segs = self.near(x, y, max_range)
        if not len(segs) or not directions.size:
            return out
        dx, dy = np.cos(directions)[:, None], np.sin(directions)[:, None]  # (n, 1)
        ax, ay = segs[:, 0] - x, segs[:, 1] - y  # (m,)
        ex, ey = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
        # ray p = t*d, segment q = a + u*e:  t*d - u*e = a  (Cramer's rule)
        den = dx * ey - dy * ex  # (n, m)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax * ey - ay * ex) / den
            u = (ax * dy - ay * dx) / den
        ok = (np.abs(den) > 1e-15) & (t >= 0) & (u >= -1e-12) & (u <= 1 + 1e-12)
        t = np.where(ok, t, np.inf).min(axis=1)
        out[:] = np.where(t <= max_range, t, np.inf)
        return out


def cast_reference(world: World, x: float, y: float, directions: Sequence[float], max_range: float,
                   blocks: Iterable | None = None) -> np.ndarray:
    """The same distances as :meth:`SegmentWorld.cast`, by shapely's line intersection, one ray at a
    time (the independent check the tests and the benchmark compare with)."""
    chosen = world.blocks if blocks is None else blocks
    rings = [shapely.LinearRing(world.wall.points)] + [shapely.LinearRing(b.points) for b in chosen]
    edges = shapely.union_all(rings)
    origin = shapely.Point(x, y)
    out = []
    for a in directions:
        ray = shapely.LineString([(x, y), (x + max_range * math.cos(a), y + max_range * math.sin(a))])
        hit = shapely.intersection(ray, edges)
        out.append(math.inf if hit.is_empty else float(shapely.distance(origin, hit)))
    return np.asarray(out)
