"""The World editor's working copy of a project and the undoable edits on it -- without Qt.

The editor never edits ``engine.project`` in place: it edits a deep copy held by
:class:`EditorDocument` and only hands a copy back to the engine on *Apply* / *Save*.  Every
edit is an :class:`Edit` holding before/after copies of what it changes (a polygon's points,
a pose, an attribute, a whole block), so undo/redo is exact.  The World editor
(``app.world_editor``) is a view: it subscribes to the document's changes and wraps each edit
in a ``QUndoCommand`` (``app/world_editor/document.py``); what an edit does is decided here and
tested headless (tests/core/test_editor_document.py).

Targets of an edit: the :class:`~core.world.model.Wall` object, a :class:`~core.world.model.Block` object
(identified by identity, never by equality: two blocks may be equal), :data:`ROBOT` (the
robot footprint, in the robot frame), :data:`START` and :data:`GOAL` (the poses).
"""
from __future__ import annotations

import copy
import math
import re
from typing import Callable

from core.world.model import Block, Pose, Project, Shape, Wall

ROBOT = "robot"  #: the robot's footprint (points in the robot frame)
START = "start"
GOAL = "goal"


def pose_copy(p: Pose) -> Pose:
    return copy.deepcopy(p)


class EditorDocument:
    """The working copy.  Every change calls each observer ``fn(kind, target)`` in
    :meth:`subscribe` order: kind is ``"points"``, ``"attrs"``, ``"pose"`` or ``"blocks"`` (a
    block added or removed; target = the block)."""

    def __init__(self, project: Project):
        self.project = project
        self._observers: list[Callable[[str, object], None]] = []

    def subscribe(self, fn: Callable[[str, object], None]) -> Callable[[], None]:
        """Call ``fn(kind, target)`` after every change; returns the function that unsubscribes."""
        self._observers.append(fn)
        return lambda: self._observers.remove(fn) if fn in self._observers else None

    def _changed(self, kind: str, target) -> None:
        for fn in list(self._observers):
            fn(kind, target)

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
        self._changed("points", target)

    def frame(self, target) -> Pose | None:
        """Where ``target``'s stored (local) coordinates sit in the world: the pose of its frame,
        or None when they are world coordinates.

        World shapes are stored in world coordinates; the robot footprint is stored in the
        robot frame and shown placed at the start pose.
        """
        return pose_copy(self.robot.start) if target == ROBOT else None

    def pose(self, which: str) -> Pose:
        return getattr(self.robot, which)

    def set_pose(self, which: str, pose: Pose) -> None:
        setattr(self.robot, which, pose_copy(pose))
        self._changed("pose", which)

    def set_attr(self, target: Shape, attr: str, value) -> None:
        setattr(target, attr, value)
        self._changed("attrs", target)

    def block_index(self, block) -> int:
        for i, b in enumerate(self.world.blocks):
            if b is block:
                return i
        return -1

    def insert_block(self, block: Block, index: int | None = None) -> None:
        blocks = self.world.blocks
        blocks.insert(len(blocks) if index is None or index < 0 else min(index, len(blocks)), block)
        self._changed("blocks", block)

    def remove_block(self, block: Block) -> int:
        i = self.block_index(block)
        if i >= 0:
            del self.world.blocks[i]
            self._changed("blocks", block)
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


# ====================================================================== edits

class Edit:
    """One undoable change of the document: ``redo()`` applies it, ``undo()`` takes it back."""

    def __init__(self, doc: EditorDocument, text: str):
        self.doc, self.text = doc, text

    def redo(self) -> None:  # pragma: no cover - every edit overrides it
        raise NotImplementedError

    def undo(self) -> None:  # pragma: no cover
        raise NotImplementedError


class PointsEdit(Edit):
    """Replace the points of a polygon (wall, block or robot footprint)."""

    def __init__(self, doc: EditorDocument, target, before, after, text: str):
        super().__init__(doc, text)
        self.target = target
        self.before = [tuple(p) for p in before]
        self.after = [tuple(p) for p in after]

    def redo(self):
        self.doc.set_points(self.target, self.after)

    def undo(self):
        self.doc.set_points(self.target, self.before)


class PoseEdit(Edit):
    def __init__(self, doc: EditorDocument, which: str, before: Pose, after: Pose, text: str):
        super().__init__(doc, text)
        self.which = which
        self.before, self.after = pose_copy(before), pose_copy(after)

    def redo(self):
        self.doc.set_pose(self.which, self.after)

    def undo(self):
        self.doc.set_pose(self.which, self.before)


class AttrEdit(Edit):
    """Change ``name``, ``height``, ``material`` or ``known`` of the wall or a block."""

    def __init__(self, doc: EditorDocument, target: Shape, attr: str, before, after, text: str):
        super().__init__(doc, text)
        self.target, self.attr = target, attr
        self.before, self.after = before, after

    def redo(self):
        self.doc.set_attr(self.target, self.attr, self.after)

    def undo(self):
        self.doc.set_attr(self.target, self.attr, self.before)


class AddBlockEdit(Edit):
    def __init__(self, doc: EditorDocument, block: Block, text: str, index: int | None = None):
        super().__init__(doc, text)
        self.block, self.index = block, index

    def redo(self):
        self.doc.insert_block(self.block, self.index)

    def undo(self):
        self.doc.remove_block(self.block)


class RemoveBlockEdit(Edit):
    def __init__(self, doc: EditorDocument, block: Block, text: str):
        super().__init__(doc, text)
        self.block = block
        self.index = doc.block_index(block)

    def redo(self):
        self.index = self.doc.remove_block(self.block)

    def undo(self):
        self.doc.insert_block(self.block, self.index)


# ====================================================================== pure helpers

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


# ====================================================================== the editor's rules
# What the World editor decides, Qt-free (the window only shows the answers).

def list_targets(doc: EditorDocument) -> list:
    """The editor's object list, in its order: the wall, the robot's shape, start, goal, the blocks."""
    return [doc.world.wall, ROBOT, START, GOAL, *doc.world.blocks]


def row_of(doc: EditorDocument, target) -> int:
    """``target``'s row in :func:`list_targets` (-1: none, or a deleted block)."""
    if target is None:
        return -1
    if target is doc.world.wall:
        return 0
    if target in (ROBOT, START, GOAL):
        return {ROBOT: 1, START: 2, GOAL: 3}[target]
    i = doc.block_index(target)
    return 4 + i if i >= 0 else -1


def target_at_row(doc: EditorDocument, row: int):
    """The target in row ``row`` of :func:`list_targets` (None outside it)."""
    return list_targets(doc)[row] if 0 <= row < 4 + len(doc.world.blocks) else None


def pose_checker(doc: EditorDocument):
    """The shapely ``ConfigurationChecker`` of the document's world and robot, or None when an
    invalid polygon (mid-edit) makes the poses uncheckable."""
    from core.motion.collision import ConfigurationChecker

    try:
        return ConfigurationChecker(doc.world, doc.robot)
    except Exception:  # an invalid polygon cannot be checked; shown as not free
        return None


def pose_problems(doc: EditorDocument, checker, pose: Pose) -> list[str]:
    """Why ``pose`` is not free (empty: it is): outside the wall, the blocks it collides with
    (three named), or that it cannot be checked."""
    if checker is None:
        return ["cannot be checked"]
    out = []
    try:
        if not checker.inside_wall(pose):
            out.append("not inside the wall")
        hits = checker.colliding_blocks(pose)
    except Exception:
        return ["cannot be checked"]
    if hits:
        names = ", ".join(f'"{doc.world.blocks[i].name}"' for i in hits[:3])
        out.append(f"collides with {names}" + (" …" if len(hits) > 3 else ""))
    return out


def pose_problems_text(doc: EditorDocument, checker) -> tuple[str, bool]:
    """(plain text, is_bad): one line per pose that is not free, or that both are."""
    parts = []
    for which in (START, GOAL):
        probs = pose_problems(doc, checker, doc.pose(which))
        if probs:
            parts.append(f"{which.capitalize()}: {'; '.join(probs)}")
    return ("\n".join(parts), True) if parts else ("Start and goal are inside the wall and free.", False)


def outside_wall_warning(doc: EditorDocument, block: Block) -> str:
    """The warning when ``block`` sticks out of the wall ("" when it does not, or when an
    invalid wall cannot tell): the block is kept, but the planner never sees that part."""
    from core.world import geometry as geo

    wall = doc.world.wall.points
    if len(wall) < 3 or len(block.points) < 3:
        return ""
    try:
        inside = geo.to_shapely(wall).buffer(1e-9).covers(geo.to_shapely(block.points))
    except Exception:  # an invalid wall polygon is reported elsewhere
        return ""
    if inside:
        return ""
    return f"Warning: {doc.label(block)} lies partly outside the wall (move it back in or make it smaller)."


def dimensions_text(doc: EditorDocument, target) -> str:
    """One line about ``target``: a pose's coordinates, a polygon's size, area, points, convexity."""
    from core.world import geometry as geo

    if target is None:
        return ""
    if target in (START, GOAL):
        p = doc.pose(target)
        return f"{target}: x {p.x:.3f} m, y {p.y:.3f} m, θ {math.degrees(p.theta):.1f}°"
    pts = doc.points(target)
    x0, y0, x1, y1 = geo.bounds(pts)
    a = geo.area(pts) if len(pts) >= 3 else 0.0
    convex = "convex" if len(pts) >= 3 and geo.is_convex(pts) else "non-convex"
    return (f"{doc.label(target)}: {x1 - x0:.3f} × {y1 - y0:.3f} m, area {a:.3f} m², "
            f"{len(pts)} points, {convex}")


def moved_pose(before: Pose, x: float, y: float, theta: float) -> Pose | None:
    """``before`` (a copy, keeping its other fields) at (x, y, theta) with the angle wrapped;
    None when a value is not finite (the edit is refused)."""
    from core.world.geometry import wrap_angle

    if not all(math.isfinite(v) for v in (x, y, theta)):
        return None
    new = pose_copy(before)
    new.x, new.y, new.theta = float(x), float(y), wrap_angle(float(theta))
    return new


def drop_invalid_path(project: Project) -> bool:
    """Remove a stored path that the edited world, footprint, start or goal makes invalid (the
    project format says a path runs from the start to the goal through free space); True if
    it was removed."""
    path = project.path
    if path is None or not path.configurations:
        return False
    from core.motion.validator import MotionValidator

    r = project.robot
    try:
        ok = MotionValidator(project.world, r).check_path(path, start=r.start, goal=r.goal).ok
    except Exception:  # an invalid polygon mid-edit: the path cannot be trusted either
        ok = False
    if not ok:
        project.path = None
    return not ok
