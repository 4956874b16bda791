"""The pose rule: is the robot free at a pose, and if not, why (outside the wall, which blocks).

A pose is free when the footprint placed at it lies inside the wall polygon (touching the wall's
boundary is allowed) and shares no point with any block (touching is a collision), as
``docs/spec/project-format.md`` defines.  One implementation answers it everywhere: the exact
checks of ``core.motion.checker`` (a motion that does not move), with their tolerance
``MOTION_EPS``, on the footprint grown by the robot's ``clearance`` (``MotionValidator.shape``).
``ConfigurationChecker`` is how the World editor, Build RRT, the pose tool and ``mrs check`` ask;
the planners ask the same ``MotionValidator.is_valid`` it delegates to.

The convex pieces and tolerances are in ``core.motion.pieces``; their names, ``MotionChecker``
and ``motion_free_reference`` are importable from here too.
"""
from __future__ import annotations

from core.motion.checker import MotionChecker, PoseContacts, ShapelyPoseReference, motion_free_reference  # noqa: F401
from core.motion.validator import MotionValidator
from core.motion.pieces import (_PIECES_CACHE, DEFAULT_ROTATION_TOLERANCE, MAX_PIECE_VERTICES,  # noqa: F401
                                MOTION_EPS, convex_pieces)
from core.world import geometry as geo
from core.world.model import Pose, Robot, World


class ConfigurationChecker:
    """The pose rule for one world and one robot: ``is_free(pose)``, and for messages
    ``inside_wall(pose)`` and ``colliding_blocks(pose)`` (``is_free`` is exactly "inside and no
    block"), all with the robot's clearance.  ``validator`` shares a ``MotionValidator`` already
    made for the same world and robot."""

    def __init__(self, world: World, robot: Robot, *, validator: MotionValidator | None = None):
        self.world = world
        self.robot = robot
        self.validator = validator if validator is not None else MotionValidator(world, robot)

    def footprint(self, pose: Pose):
        """The footprint at ``pose`` as a shapely polygon (for drawing and reports)."""
        return geo.to_shapely(self.robot.footprint_at(pose))

    def contacts(self, pose) -> PoseContacts:
        return self.validator.pose_contacts(pose)

    def inside_wall(self, pose) -> bool:
        return self.contacts(pose).inside_wall

    def colliding_blocks(self, pose) -> list[int]:
        """Indices of the blocks the footprint at ``pose`` touches or overlaps."""
        return list(self.contacts(pose).blocks)

    def is_free(self, pose) -> bool:
        return self.validator.is_valid(pose)
