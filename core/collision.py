"""Is a configuration of the robot free?  (The exact *motion* checks live in ``core.planning``.)

A configuration is free when the footprint placed at it lies inside the wall polygon (touching
the wall's boundary is allowed) and shares no point with any block (touching is a collision),
as ``shared/spec/project-format.md`` defines.
"""
from __future__ import annotations

import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from . import geometry as geo
from .model import Pose, Robot, World


class ConfigurationChecker:
    """Answers ``is_free(pose)`` for one world and one robot, with prepared geometries and an
    STRtree over the blocks so that many blocks stay cheap."""

    def __init__(self, world: World, robot: Robot):
        self.world = world
        self.robot = robot
        self.wall = geo.to_shapely(world.wall.points)
        shapely.prepare(self.wall)
        self.blocks = [geo.to_shapely(b.points) for b in world.blocks]
        for b in self.blocks:
            shapely.prepare(b)
        self.tree = shapely.STRtree(self.blocks) if self.blocks else None

    def footprint(self, pose: Pose) -> ShapelyPolygon:
        return geo.to_shapely(self.robot.footprint_at(pose))

    def inside_wall(self, pose: Pose) -> bool:
        return bool(self.wall.covers(self.footprint(pose)))

    def colliding_blocks(self, pose: Pose) -> list[int]:
        """Indices of the blocks the footprint at ``pose`` touches or overlaps."""
        if self.tree is None:
            return []
        fp = self.footprint(pose)
        return [int(i) for i in self.tree.query(fp, predicate="intersects")]

    def is_free(self, pose: Pose) -> bool:
        return self.inside_wall(pose) and not self.colliding_blocks(pose)
