"""The World editor's canvas kept in step with its document: the ``QGraphicsScene`` with the
wall, the blocks (see-through when ``known="false"``), the start and goal markers with their
rotate knobs and letters, the selection overlay and the outline of a shape being placed.

:class:`WorldScene` only draws: what an edit does is decided in
:mod:`core.session.editor_document`, and the window (``app.world_editor.window``) tells the
scene what changed.
"""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QFont, QTransform
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPolygonItem, QGraphicsScene, QGraphicsSimpleTextItem

from core.world.model import Block

from .document import GOAL, ROBOT, START
from .items import (
    GOAL_COLOR, SELECT_COLOR, START_COLOR, Z_BLOCK, Z_HANDLE, Z_MARKER, Z_WALL, HandleItem, PoseMarker,
    SelectionOverlay, ShapeItem, cosmetic, qpolygon,
)

DEFAULT_BLOCK = QColor("#4f7fbf")
#: alpha (0-255) of a block with known="false": drawn see-through, as in the 3D view
UNKNOWN_BLOCK_ALPHA = 90
DEFAULT_WALL = QColor("#6b665c")
DEFAULT_FLOOR = QColor("#e4e2da")


class WorldScene:
    """The scene of ``doc`` (an :class:`core.session.editor_document.EditorDocument`, set
    before :meth:`build`)."""

    def __init__(self, parent=None):
        self.scene = QGraphicsScene(parent)
        self.scene.setItemIndexMethod(QGraphicsScene.ItemIndexMethod.BspTreeIndex)
        self.overlay = SelectionOverlay(self.scene)
        self.doc = None
        self.wall_item: ShapeItem | None = None
        self.block_items: dict[int, ShapeItem] = {}   # id(block) -> its item
        self.markers: dict[str, PoseMarker] = {}
        self.knobs: dict[str, HandleItem] = {}
        self.labels: dict[str, QGraphicsSimpleTextItem] = {}
        self.ghost: QGraphicsPolygonItem | None = None

    # ------------------------------------------------------------------ colours
    def color(self, kind: str, own: str | None, default: QColor) -> QColor:
        m = self.doc.project.resources.material_for(kind, own)
        if m is None:
            return QColor(default)
        c = QColor(m.color[:7])
        return c if c.isValid() else QColor(default)

    def block_colors(self, b: Block) -> tuple[QColor, QColor]:
        """Fill and outline of a block: its material's colour; see-through when ``known="false"``."""
        c = self.color("block", b.material, DEFAULT_BLOCK)
        outline = c.darker(150)
        if not b.known:
            c = QColor(c)
            c.setAlpha(UNKNOWN_BLOCK_ALPHA)
        return c, outline

    # ------------------------------------------------------------------ building
    def build(self, show_names: bool) -> None:
        """Every item again from the document."""
        self.remove_ghost()
        self.overlay.clear()
        self.scene.clear()
        self.overlay = SelectionOverlay(self.scene)
        self.block_items.clear()
        doc = self.doc
        wall = doc.world.wall
        floor = self.color("floor", None, DEFAULT_FLOOR)
        floor.setAlpha(215)  # the grid shows through
        self.wall_item = ShapeItem(wall, wall.points, floor, self.color("wall", wall.material, DEFAULT_WALL).darker(140),
                                   Z_WALL)
        self.scene.addItem(self.wall_item)
        for b in doc.world.blocks:
            self.add_block(b, show_names)
        self.markers, self.knobs, self.labels = {}, {}, {}
        for which in (START, GOAL):
            m = PoseMarker(which, doc.robot.shape, doc.pose(which))
            self.scene.addItem(m)
            self.markers[which] = m
            k = HandleItem(("pose-rotate", which), m.knob_pos(), round_=True, size=10,
                           color=(START_COLOR if which == START else GOAL_COLOR).lighter(150))
            self.scene.addItem(k)
            self.knobs[which] = k
            lab = QGraphicsSimpleTextItem("S" if which == START else "G")
            lab.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations, True)
            f = QFont()
            f.setBold(True)
            f.setPixelSize(12)
            lab.setFont(f)
            lab.setBrush(START_COLOR if which == START else GOAL_COLOR)
            lab.setZValue(Z_MARKER + 0.5)
            lab.setTransform(QTransform.fromTranslate(-16, -20))
            self.scene.addItem(lab)
            self.labels[which] = lab
        self.place_pose_extras(START)
        self.place_pose_extras(GOAL)

    def add_block(self, b: Block, show_names: bool) -> ShapeItem:
        fill, outline = self.block_colors(b)
        it = ShapeItem(b, b.points, fill, outline, Z_BLOCK)
        self.scene.addItem(it)
        self.block_items[id(b)] = it
        if show_names:
            it.set_label(b.name, b.points)
        return it

    def remove_block(self, b: Block) -> None:
        it = self.block_items.pop(id(b), None)
        if it is not None:
            self.scene.removeItem(it)

    def restyle_block(self, b: Block, selected: bool, show_names: bool) -> None:
        """A block's colours and name again (its attributes changed)."""
        it = self.block_items.get(id(b))
        if it is not None:
            it.fill, it.outline = self.block_colors(b)
            it.set_selected(selected)
            if show_names:
                it.set_label(b.name, b.points)

    def set_names(self, on: bool) -> None:
        for b in self.doc.world.blocks:
            it = self.block_items.get(id(b))
            if it is not None:
                it.set_label(b.name if on else None, b.points)

    # ------------------------------------------------------------------ the robot and its poses
    def place_pose_extras(self, which: str) -> None:
        m = self.markers[which]
        self.knobs[which].setPos(m.knob_pos())
        self.labels[which].setPos(m.mapToScene(QPointF(0, 0)))

    def set_robot_shape(self, local_points) -> None:
        """The footprint (robot frame) on both markers."""
        for m in self.markers.values():
            m.set_shape(local_points)

    def set_pose(self, which: str, pose) -> None:
        self.markers[which].set_pose(pose)
        self.place_pose_extras(which)

    def update_rect(self, fitted: bool, changed=None) -> None:
        """Room around the world and both poses to scroll (grows only once the view was fitted).

        ``changed`` names what an edit changed (a block or the wall: its points; START / GOAL /
        ROBOT: a pose): once fitted the rect only grows, so the world's bounds are the last ones
        united with the changed shape's (not all points again: 40 ms on a 9 000-vertex map)."""
        known = getattr(self, "_bounds", None)
        if fitted and known is not None and changed is not None:
            x0, y0, x1, y1 = known
            pts = [] if changed in (START, GOAL, ROBOT) else list(changed.points)
            if pts:
                xs, ys = [p[0] for p in pts], [p[1] for p in pts]
                x0, y0, x1, y1 = min(x0, min(xs)), min(y0, min(ys)), max(x1, max(xs)), max(y1, max(ys))
        else:
            x0, y0, x1, y1 = self.doc.world.bounds()
        self._bounds = (x0, y0, x1, y1)
        for which in (START, GOAL):
            p = self.doc.pose(which)
            x0, y0, x1, y1 = min(x0, p.x), min(y0, p.y), max(x1, p.x), max(y1, p.y)
        m = max(x1 - x0, y1 - y0, 1.0)
        r = QRectF(x0 - m, y0 - m, (x1 - x0) + 2 * m, (y1 - y0) + 2 * m)
        cur = self.scene.sceneRect()
        if not cur.contains(r):
            self.scene.setSceneRect(r.united(cur) if fitted else r)

    def item_for(self, target):
        """The item that draws ``target`` (the robot's shape: the start marker)."""
        if target is None:
            return None
        if target is self.doc.world.wall:
            return self.wall_item
        if target == ROBOT:
            return self.markers[START]
        if target in (START, GOAL):
            return self.markers[target]
        return self.block_items.get(id(target))

    # ------------------------------------------------------------------ placing a new shape
    def show_ghost(self, points, pos: QPointF) -> None:
        """The dashed outline of a shape waiting for its click."""
        self.remove_ghost()
        ghost = QGraphicsPolygonItem(qpolygon(points))
        ghost.setPen(cosmetic(SELECT_COLOR, 1.5, Qt.PenStyle.DashLine))
        c = QColor(SELECT_COLOR)
        c.setAlpha(50)
        ghost.setBrush(c)
        ghost.setZValue(Z_HANDLE - 1)
        ghost.setPos(pos)
        self.scene.addItem(ghost)
        self.ghost = ghost

    def move_ghost(self, pos: QPointF) -> None:
        if self.ghost is not None:
            self.ghost.setPos(pos)

    def remove_ghost(self) -> None:
        if self.ghost is not None:
            self.scene.removeItem(self.ghost)
        self.ghost = None
