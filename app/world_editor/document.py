"""The Qt side of the World editor's document: undo commands and transforms.

The document itself, its change notifications and the undoable edits are plain Python in
:mod:`core.session.editor_document`; this module only wraps each edit in a ``QUndoCommand`` (so it goes
on the window's ``QUndoStack``) and gives the views ``QTransform`` s of the document's frames.
"""
from __future__ import annotations

from PySide6.QtGui import QTransform, QUndoCommand

from core.session.editor_document import (GOAL, ROBOT, START, AddBlockEdit, AttrEdit, Edit, EditorDocument,  # noqa: F401
                                  PointsEdit, PoseEdit, RemoveBlockEdit, nearest_edge, pose_copy)
from core.world.model import Pose


class EditCommand(QUndoCommand):
    """A :class:`core.session.editor_document.Edit` on the undo stack."""

    def __init__(self, edit: Edit):
        super().__init__(edit.text)
        self.edit = edit

    def redo(self):
        self.edit.redo()

    def undo(self):
        self.edit.undo()


def pose_transform(pose: Pose | None) -> QTransform:
    """A pose as the transform of its frame (None: the identity)."""
    if pose is None:
        return QTransform()
    return QTransform().translate(pose.x, pose.y).rotateRadians(pose.theta)


def frame(doc: EditorDocument, target) -> QTransform:
    """Local (stored) coordinates -> world coordinates for ``target``'s points."""
    return pose_transform(doc.frame(target))


def transformed(points, t: QTransform) -> list[tuple[float, float]]:
    out = []
    for x, y in points:
        px, py = t.map(float(x), float(y))
        out.append((px, py))
    return out


def about(cx: float, cy: float, rotate: float = 0.0, sx: float = 1.0, sy: float = 1.0) -> QTransform:
    """Rotation by ``rotate`` radians and scale (sx, sy) about the point (cx, cy)."""
    return QTransform().translate(cx, cy).rotateRadians(rotate).scale(sx, sy).translate(-cx, -cy)
