"""The World editor's working copy of a project and the undoable edits on it.

The editor never edits ``engine.project`` in place: it edits a deep copy held by
:class:`EditorDocument` and only hands a copy back to the engine on *Apply* / *Save*.  Every
edit is a ``QUndoCommand`` holding before/after copies of what it changes (a polygon's points,
a pose, an attribute, a whole block), so undo/redo is exact.

Targets of an edit: the :class:`~core.model.Wall` object, a :class:`~core.model.Block` object
(identified by identity, never by equality: two blocks may be equal), :data:`ROBOT` (the
robot footprint, in the robot frame), :data:`START` and :data:`GOAL` (the poses).
"""
from __future__ import annotations

import copy
import math
import re

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QTransform, QUndoCommand

from core.model import Block, Pose, Project, Shape, Wall

ROBOT = "robot"  #: the robot's footprint (points in the robot frame)
START = "start"
GOAL = "goal"


def pose_copy(p: Pose) -> Pose:
    return copy.deepcopy(p)


class EditorDocument(QObject):
    """The working copy.  ``changed(kind, target)``: kind is ``"points"``, ``"attrs"``,
    ``"pose"`` or ``"blocks"`` (a block added or removed; target = the block)."""

    changed = Signal(str, object)

    def __init__(self, project: Project, parent: QObject | None = None):
        super().__init__(parent)
        self.project = project

    # ------------------------------------------------------------------ access
    @property
    def world(self):
        return self.project.world

    @property
    def robot(self):
        return self.project.robot

    def points(self, target) -> list[tuple[float, float]]:
        if target == ROBOT:
            return list(self.robot.shape)
        return list(target.points)

    def set_points(self, target, points) -> None:
        pts = [(float(x), float(y)) for x, y in points]
        if target == ROBOT:
            self.robot.shape = pts
        else:
            target.points = pts
        self.changed.emit("points", target)

    def frame(self, target) -> QTransform:
        """Local (stored) coordinates -> world coordinates for ``target``'s points.

        World shapes are stored in world coordinates; the robot footprint is stored in the
        robot frame and shown placed at the start pose.
        """
        if target == ROBOT:
            s = self.robot.start
            return QTransform().translate(s.x, s.y).rotateRadians(s.theta)
        return QTransform()

    def pose(self, which: str) -> Pose:
        return getattr(self.robot, which)

    def set_pose(self, which: str, pose: Pose) -> None:
        setattr(self.robot, which, pose_copy(pose))
        self.changed.emit("pose", which)

    def set_attr(self, target: Shape, attr: str, value) -> None:
        setattr(target, attr, value)
        self.changed.emit("attrs", target)

    def block_index(self, block) -> int:
        for i, b in enumerate(self.world.blocks):
            if b is block:
                return i
        return -1

    def insert_block(self, block: Block, index: int | None = None) -> None:
        blocks = self.world.blocks
        blocks.insert(len(blocks) if index is None or index < 0 else min(index, len(blocks)), block)
        self.changed.emit("blocks", block)

    def remove_block(self, block: Block) -> int:
        i = self.block_index(block)
        if i >= 0:
            del self.world.blocks[i]
            self.changed.emit("blocks", block)
        return i

    def unique_name(self, base: str = "block") -> str:
        base = re.sub(r"\d+$", "", base) or "block"
        used = {b.name for b in self.world.blocks}
        n = 1
        pattern = re.compile(re.escape(base) + r"(\d+)$")
        for name in used:
            m = pattern.match(name)
            if m:
                n = max(n, int(m.group(1)) + 1)
        while f"{base}{n}" in used:
            n += 1
        return f"{base}{n}"

    def label(self, target) -> str:
        if target == ROBOT:
            return f'robot "{self.robot.name}" shape'
        if target in (START, GOAL):
            return target
        if isinstance(target, Wall):
            return f'wall "{target.name}"' if target.name else "wall"
        return f'block "{target.name}"'

    def contains(self, target) -> bool:
        """Is ``target`` still part of the document (a deleted block is not)?"""
        if target in (ROBOT, START, GOAL) or target is self.world.wall:
            return True
        return self.block_index(target) >= 0


# ====================================================================== commands

class PointsCommand(QUndoCommand):
    """Replace the points of a polygon (wall, block or robot footprint)."""

    def __init__(self, doc: EditorDocument, target, before, after, text: str):
        super().__init__(text)
        self.doc, self.target = doc, target
        self.before = [tuple(p) for p in before]
        self.after = [tuple(p) for p in after]

    def redo(self):
        self.doc.set_points(self.target, self.after)

    def undo(self):
        self.doc.set_points(self.target, self.before)


class PoseCommand(QUndoCommand):
    def __init__(self, doc: EditorDocument, which: str, before: Pose, after: Pose, text: str):
        super().__init__(text)
        self.doc, self.which = doc, which
        self.before, self.after = pose_copy(before), pose_copy(after)

    def redo(self):
        self.doc.set_pose(self.which, self.after)

    def undo(self):
        self.doc.set_pose(self.which, self.before)


class AttrCommand(QUndoCommand):
    """Change ``name``, ``height`` or ``material`` of the wall or a block."""

    def __init__(self, doc: EditorDocument, target: Shape, attr: str, before, after, text: str):
        super().__init__(text)
        self.doc, self.target, self.attr = doc, target, attr
        self.before, self.after = before, after

    def redo(self):
        self.doc.set_attr(self.target, self.attr, self.after)

    def undo(self):
        self.doc.set_attr(self.target, self.attr, self.before)


class AddBlockCommand(QUndoCommand):
    def __init__(self, doc: EditorDocument, block: Block, text: str, index: int | None = None):
        super().__init__(text)
        self.doc, self.block, self.index = doc, block, index

    def redo(self):
        self.doc.insert_block(self.block, self.index)

    def undo(self):
        self.doc.remove_block(self.block)


class RemoveBlockCommand(QUndoCommand):
    def __init__(self, doc: EditorDocument, block: Block, text: str):
        super().__init__(text)
        self.doc, self.block = doc, block
        self.index = doc.block_index(block)

    def redo(self):
        self.index = self.doc.remove_block(self.block)

    def undo(self):
        self.doc.insert_block(self.block, self.index)


# ====================================================================== pure helpers

def transformed(points, t: QTransform) -> list[tuple[float, float]]:
    out = []
    for x, y in points:
        px, py = t.map(float(x), float(y))
        out.append((px, py))
    return out


def about(cx: float, cy: float, rotate: float = 0.0, sx: float = 1.0, sy: float = 1.0) -> QTransform:
    """Rotation by ``rotate`` radians and scale (sx, sy) about the point (cx, cy)."""
    return QTransform().translate(cx, cy).rotateRadians(rotate).scale(sx, sy).translate(-cx, -cy)


def nearest_edge(points, x: float, y: float) -> tuple[int, float, tuple[float, float]]:
    """(index i of the edge points[i]->points[i+1], distance, foot point) nearest to (x, y)."""
    best = (-1, math.inf, (x, y))
    n = len(points)
    for i in range(n):
        ax, ay = points[i]
        bx, by = points[(i + 1) % n]
        dx, dy = bx - ax, by - ay
        ll = dx * dx + dy * dy
        t = 0.0 if ll == 0 else max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / ll))
        fx, fy = ax + t * dx, ay + t * dy
        d = math.hypot(x - fx, y - fy)
        if d < best[1]:
            best = (i, d, (fx, fy))
    return best
