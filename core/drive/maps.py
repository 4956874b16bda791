"""The maps of the drive loop: the planning map (known map with the safety margin + what was
seen) and the proof that no path exists (the inscribed disc's free space is disconnected)."""
from __future__ import annotations

import shapely

from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World

__all__ = ["planning_world", "inscribed_radius", "free_space_disconnected"]


def _mitred(points, distance: float) -> list[tuple[float, float]]:
    poly = geo.to_shapely(points).buffer(distance, join_style="mitre", mitre_limit=10.0)
    if poly.geom_type != "Polygon":  # a negative offset that split the wall: keep the largest piece
        parts = sorted(shapely.get_parts(poly), key=lambda g: g.area)
        if not parts:
            return []
        poly = parts[-1]
    poly = shapely.geometry.polygon.orient(poly, 1.0)
    return [(float(x), float(y)) for x, y in list(poly.exterior.coords)[:-1]]


def planning_world(known: World, seen: list[list[tuple[float, float]]], margin: float) -> World:
    """The map the loop plans and checks on: the wall shrunk and the known blocks grown by
    ``margin``, plus the seen polygons (already inflated)."""
    wall_pts = _mitred(known.wall.points, -margin) if margin > 0 else list(known.wall.points)
    blocks = [Block(name=b.name, points=_mitred(b.points, margin) if margin > 0 else list(b.points),
                    height=b.height) for b in known.blocks if b.known]
    blocks += [Block(name=f"seen{i + 1}", points=list(p), height=0.3) for i, p in enumerate(seen)]
    return World(wall=Wall(name=known.wall.name, points=wall_pts, height=known.wall.height), blocks=blocks)


def inscribed_radius(robot: Robot) -> float:
    """Radius of the largest disk around the reference point inside the footprint (0 if outside):
    ``core.planning.disc.inscribed_radius`` of the robot's shape (one rule)."""
    from core.planning.disc import inscribed_radius as _radius

    return _radius(robot.shape)


def free_space_disconnected(world: World, robot: Robot, a: Pose, b: Pose) -> bool:
    """True when no path can join ``a`` and ``b``: ``core.planning.disc.prove_unsolvable`` (the
    inscribed disc's free space does not join them; one rule, the planners')."""
    from core.planning.disc import prove_unsolvable

    return prove_unsolvable(world, robot.shape, a, b) is not None
