"""Graphics items of the World editor: polygons, handles and the start/goal pose markers.

Scene coordinates are world metres; the view flips y so that y points up.  Handles ignore the
view transform (they stay a few pixels large at any zoom).  Pens are cosmetic (one pixel wide
at any zoom).
"""
from __future__ import annotations

import math

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QPainterPath, QPainterPathStroker, QPen, QPolygonF, QTransform
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPathItem, QGraphicsPolygonItem, QGraphicsSimpleTextItem

from core.world.geometry import to_shapely

Z_WALL, Z_BLOCK, Z_SELECTED, Z_MARKER, Z_OVERLAY, Z_HANDLE = 0, 1, 2, 3, 5, 10

SELECT_COLOR = QColor("#ff7a00")
START_COLOR = QColor("#1f9d3a")
GOAL_COLOR = QColor("#2a62d6")
BAD_COLOR = QColor("#e01b24")


def cosmetic(color: QColor | str, width: float = 1.0, style=Qt.PenStyle.SolidLine) -> QPen:
    pen = QPen(QColor(color), width, style)
    pen.setCosmetic(True)
    pen.setJoinStyle(Qt.PenJoinStyle.MiterJoin)
    return pen


def qpolygon(points) -> QPolygonF:
    return QPolygonF([QPointF(float(x), float(y)) for x, y in points])


class ShapeItem(QGraphicsPolygonItem):
    """The wall or one block.  ``target`` is the model object it shows."""

    def __init__(self, target, points, fill: QColor, outline: QColor, z: float):
        super().__init__(qpolygon(points))
        self.target = target
        self.fill, self.outline = QColor(fill), QColor(outline)
        self.setZValue(z)
        self.base_z = z
        self.set_selected(False)

    label: "QGraphicsSimpleTextItem | None" = None

    def sync(self, points) -> None:
        self.resetTransform()
        self.setPolygon(qpolygon(points))
        if self.label is not None:
            self._place_label(points)

    def set_label(self, text: str | None, points=None) -> None:
        """Show ``text`` (the block's name) inside the polygon, a fixed size at any zoom; None hides it."""
        if text is None:
            if self.label is not None:
                self.label.setParentItem(None)
                if self.scene() is not None:
                    self.scene().removeItem(self.label)
                self.label = None
            return
        if self.label is None:
            self.label = QGraphicsSimpleTextItem(self)
            self.label.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations, True)
            f = QFont()
            f.setPixelSize(11)
            f.setBold(True)
            self.label.setFont(f)
        self.label.setBrush(QBrush(QColor("#ffffff" if self.fill.lightness() < 150 else "#101820")))
        self.label.setText(text)
        r = self.label.boundingRect()
        self.label.setTransform(QTransform.fromTranslate(-r.width() / 2, -r.height() / 2))
        self._place_label(points if points is not None else
                          [(p.x(), p.y()) for p in self.polygon()])

    def _place_label(self, points) -> None:
        try:
            p = to_shapely(points).representative_point()
            self.label.setPos(float(p.x), float(p.y))
        except Exception:  # an invalid polygon: its box centre
            self.label.setPos(self.polygon().boundingRect().center())

    def set_selected(self, on: bool) -> None:
        if on:
            self.setPen(cosmetic(SELECT_COLOR, 2.0))
            fill = QColor(self.fill)
            fill = fill.lighter(115)
            self.setBrush(QBrush(fill))
            self.setZValue(Z_SELECTED if self.base_z != Z_WALL else Z_WALL)
        else:
            self.setPen(cosmetic(self.outline, 1.2))
            self.setBrush(QBrush(self.fill))
            self.setZValue(self.base_z)


class HandleItem(QGraphicsPathItem):
    """A drag handle of a fixed size in pixels.  ``role`` says what dragging it does:
    ``("vertex", i)``, ``("scale", hx, hy)`` with hx, hy in {-1, 0, 1}, ``("rotate",)`` or
    ``("pose-rotate", which)``."""

    def __init__(self, role: tuple, pos: QPointF, *, round_: bool = False, size: float = 9.0,
                 color: QColor | str = "#ffffff", border: QColor | str = "#202020"):
        path = QPainterPath()
        h = size / 2
        if round_:
            path.addEllipse(QRectF(-h, -h, size, size))
        else:
            path.addRect(QRectF(-h, -h, size, size))
        super().__init__(path)
        self.role = role
        self.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations, True)
        self.setZValue(Z_HANDLE)
        self.setPen(cosmetic(border, 1.0))
        self.setBrush(QBrush(QColor(color)))
        self.setPos(pos)

    def shape(self) -> QPainterPath:  # a slightly larger grab area than the drawn square
        p = QPainterPath()
        r = self.path().boundingRect().adjusted(-3, -3, 3, 3)
        p.addRect(r)
        return p

    def boundingRect(self) -> QRectF:
        return self.path().boundingRect().adjusted(-4, -4, 4, 4)

    def set_highlight(self, on: bool) -> None:
        self.setBrush(QBrush(QColor(SELECT_COLOR if on else "#ffffff")))


class PoseMarker(QGraphicsItem):
    """The robot at its start or goal pose: the footprint, a heading arrow, a reference cross.

    Drawn red when the pose is not inside the wall or not free.  The item's position and
    rotation are the pose (rotation in degrees; with the flipped view it turns counter-clockwise).
    """

    def __init__(self, which: str, shape_points, pose):
        super().__init__()
        self.which = which
        self.color = START_COLOR if which == "start" else GOAL_COLOR
        self.ok = True
        self.highlight = False
        self.setZValue(Z_MARKER)
        self.set_shape(shape_points)
        self.set_pose(pose)

    # geometry ---------------------------------------------------------------
    def set_shape(self, shape_points) -> None:
        self.prepareGeometryChange()
        self.poly = qpolygon(shape_points)
        r = max((math.hypot(x, y) for x, y in shape_points), default=0.3)
        self.arrow = max(r * 1.35, r + 0.15)
        self._bounds = self.poly.boundingRect().united(QRectF(-r, -r, 2 * r, 2 * r)).united(
            QRectF(0, -0.1 * r, self.arrow, 0.2 * r)).adjusted(-0.05, -0.05, 0.05, 0.05)
        self.update()

    def set_pose(self, pose) -> None:
        self.setPos(pose.x, pose.y)
        self.setRotation(math.degrees(pose.theta))

    def knob_pos(self) -> QPointF:
        """Where the rotation handle sits (scene coordinates): the tip of the heading arrow."""
        return self.mapToScene(QPointF(self.arrow, 0.0))

    def set_ok(self, ok: bool) -> None:
        if ok != self.ok:
            self.ok = ok
            self.update()

    def set_highlight(self, on: bool) -> None:
        if on != self.highlight:
            self.highlight = on
            self.update()

    # QGraphicsItem ------------------------------------------------------------
    def boundingRect(self) -> QRectF:
        return self._bounds

    def shape(self) -> QPainterPath:
        p = QPainterPath()
        p.addPolygon(self.poly)
        p.closeSubpath()
        line = QPainterPath(QPointF(0, 0))
        line.lineTo(self.arrow, 0)
        stroker = QPainterPathStroker()
        stroker.setWidth(0.06)
        return p.united(stroker.createStroke(line))

    def paint(self, painter, option, widget=None) -> None:
        color = self.color if self.ok else BAD_COLOR
        fill = QColor(color)
        fill.setAlpha(90 if self.ok else 130)
        painter.setPen(cosmetic(SELECT_COLOR if self.highlight else color, 2.0))
        painter.setBrush(QBrush(fill))
        painter.drawPolygon(self.poly)
        painter.setPen(cosmetic(color, 2.0))
        painter.drawLine(QPointF(0, 0), QPointF(self.arrow, 0))
        head = 0.12 * self.arrow
        painter.drawLine(QPointF(self.arrow, 0), QPointF(self.arrow - head, head * 0.6))
        painter.drawLine(QPointF(self.arrow, 0), QPointF(self.arrow - head, -head * 0.6))
        c = 0.06
        painter.drawLine(QPointF(-c, 0), QPointF(c, 0))
        painter.drawLine(QPointF(0, -c), QPointF(0, c))


class SelectionOverlay:
    """The selected object's bounding box with scale and rotate handles (object mode) or its
    vertex handles (vertex mode).  ``preview(t)`` moves everything by a transform while a drag
    is in progress without rebuilding anything."""

    def __init__(self, scene):
        self.scene = scene
        self.items: list[QGraphicsItem] = []
        self.base: list[tuple[QGraphicsItem, object]] = []  # (item, base geometry)
        self.vertex_handles: list[HandleItem] = []
        self.highlighted: int | None = None

    def clear(self) -> None:
        for it in self.items:
            self.scene.removeItem(it)
        self.items.clear()
        self.base.clear()
        self.vertex_handles.clear()
        self.highlighted = None

    def _add(self, item, base) -> None:
        self.scene.addItem(item)
        self.items.append(item)
        self.base.append((item, base))

    def show(self, world_points, *, vertex_mode: bool, box: bool, pixel: float) -> None:
        """``pixel``: the size of one screen pixel in metres (to place the rotate handle)."""
        self.clear()
        if not world_points:
            return
        if box and not vertex_mode:
            xs = [p[0] for p in world_points]
            ys = [p[1] for p in world_points]
            x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
            rect = QPolygonF([QPointF(x0, y0), QPointF(x1, y0), QPointF(x1, y1), QPointF(x0, y1)])
            frame = QGraphicsPolygonItem(rect)
            frame.setPen(cosmetic(SELECT_COLOR, 1.0, Qt.PenStyle.DashLine))
            frame.setZValue(Z_OVERLAY)
            self._add(frame, QPolygonF(rect))
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            top = QPointF(cx, y1 + 28 * pixel)
            stem = QGraphicsPolygonItem(QPolygonF([QPointF(cx, y1), top]))
            stem.setPen(cosmetic(SELECT_COLOR, 1.0))
            stem.setZValue(Z_OVERLAY)
            self._add(stem, QPolygonF(stem.polygon()))
            for hx in (-1, 0, 1):
                for hy in (-1, 0, 1):
                    if hx == 0 and hy == 0:
                        continue
                    p = QPointF((x0, cx, x1)[hx + 1], (y0, cy, y1)[hy + 1])
                    h = HandleItem(("scale", hx, hy), p, size=8.0)
                    self._add(h, QPointF(p))
            r = HandleItem(("rotate",), top, round_=True, size=11.0, color="#ffd27a")
            self._add(r, QPointF(top))
        if vertex_mode:
            for i, (x, y) in enumerate(world_points):
                p = QPointF(x, y)
                h = HandleItem(("vertex", i), p, size=9.0)
                self._add(h, QPointF(p))
                self.vertex_handles.append(h)

    def preview(self, t) -> None:
        for item, base in self.base:
            if isinstance(base, QPointF):
                item.setPos(t.map(base))
            else:
                item.setPolygon(t.map(base))

    def move_vertex(self, i: int, p: QPointF) -> None:
        if 0 <= i < len(self.vertex_handles):
            self.vertex_handles[i].setPos(p)

    def highlight(self, i: int | None) -> None:
        self.highlighted = i
        for k, h in enumerate(self.vertex_handles):
            h.set_highlight(k == i)
