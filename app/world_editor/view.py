"""The World editor's canvas: a QGraphicsView in metres with y up, rulers, crosshair, grid,
zoom and pan, and the mouse tools (select, move, rotate, scale, vertex edit, pose drag)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from PySide6.QtCore import QPoint, QPointF, QRect, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QPainter, QPen, QTransform
from PySide6.QtWidgets import QGraphicsView, QWidget

from .document import ROBOT, about, frame, nearest_edge
from .items import HandleItem, PoseMarker, ShapeItem, cosmetic

RULER = 26  # ruler thickness in pixels
MIN_PPM, MAX_PPM = 2.0, 20000.0  # pixels per metre


def nice_step(min_step: float) -> float:
    """The smallest 1, 2 or 5 times a power of ten that is at least ``min_step``."""
    if min_step <= 0 or not math.isfinite(min_step):
        return 1.0
    e = math.floor(math.log10(min_step))
    for m in (1, 2, 5, 10):
        s = m * 10 ** e
        if s >= min_step * (1 - 1e-9):
            return s
    return 10 ** (e + 1)


def fmt_metres(v: float, step: float) -> str:
    digits = max(0, -int(math.floor(math.log10(step))) if step < 1 else 0)
    s = f"{v:.{digits}f}"
    return "0" if s in ("-0", "-0.0", "-0.00", "-0.000") else s


@dataclass
class Drag:
    kind: str  # "move", "rotate", "scale", "vertex", "pose", "pose-rotate", "pan"
    target: object = None
    press_scene: QPointF = field(default_factory=QPointF)
    press_view: QPoint = field(default_factory=QPoint)
    data: dict = field(default_factory=dict)
    moved: bool = False
    button: Qt.MouseButton = Qt.MouseButton.LeftButton


class EditorView(QGraphicsView):
    """``cursorMoved(x, y)`` in metres (``nan`` when the cursor leaves); ``viewChanged()``
    after a zoom, pan or resize."""

    cursorMoved = Signal(float, float)
    viewChanged = Signal()

    def __init__(self, scene, editor, parent=None):
        super().__init__(scene, parent)
        self.ed = editor
        self.drag: Drag | None = None
        self.cross: QPointF | None = None  # crosshair position (scene)
        self.show_grid = True
        self.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.MinimalViewportUpdate)
        self.setOptimizationFlag(QGraphicsView.OptimizationFlag.DontSavePainterState, True)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setResizeAnchor(QGraphicsView.ViewportAnchor.AnchorViewCenter)
        self.setMouseTracking(True)
        self.viewport().setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setContextMenuPolicy(Qt.ContextMenuPolicy.DefaultContextMenu)
        self.setBackgroundBrush(QColor("#9a9a9a"))
        self.scale(50.0, -50.0)
        self.horizontalScrollBar().valueChanged.connect(self.viewChanged)
        self.verticalScrollBar().valueChanged.connect(self.viewChanged)

    # ------------------------------------------------------------------ scale
    def ppm(self) -> float:
        """Pixels per metre."""
        return abs(self.transform().m11())

    def pixel(self) -> float:
        """One pixel in metres."""
        return 1.0 / self.ppm()

    def zoom(self, factor: float, anchor: QPoint | None = None) -> None:
        new = self.ppm() * factor
        if not MIN_PPM <= new <= MAX_PPM:
            factor = max(MIN_PPM, min(MAX_PPM, new)) / self.ppm()
        old = self.transformationAnchor()
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.NoAnchor)
        keep = self.mapToScene(anchor if anchor is not None else self.viewport().rect().center())
        self.scale(factor, factor)
        self.setTransformationAnchor(old)
        # scroll so that the anchor's scene point stays under the anchor
        target = anchor if anchor is not None else self.viewport().rect().center()
        d = self.mapFromScene(keep) - target
        self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() + d.x())
        self.verticalScrollBar().setValue(self.verticalScrollBar().value() + d.y())
        self.viewChanged.emit()

    def fit(self, rect: QRectF, margin: float = 0.06) -> None:
        vw, vh = max(50, self.viewport().width()), max(50, self.viewport().height())
        w, h = max(rect.width(), 1e-3), max(rect.height(), 1e-3)
        s = min(vw / (w * (1 + 2 * margin)), vh / (h * (1 + 2 * margin)))
        s = max(MIN_PPM, min(MAX_PPM, s))
        self.setTransform(QTransform.fromScale(s, -s))
        self.centerOn(rect.center())
        self.viewChanged.emit()

    # ------------------------------------------------------------------ painting
    def drawBackground(self, painter: QPainter, rect: QRectF) -> None:
        super().drawBackground(painter, rect)
        if not self.show_grid:
            return
        step = self.ed.grid_step
        while step * self.ppm() < 12:
            step *= 5
        major = step * 5
        x0 = math.floor(rect.left() / step) * step
        y0 = math.floor(rect.top() / step) * step
        minor_pen = cosmetic(QColor(255, 255, 255, 45), 1.0)
        major_pen = cosmetic(QColor(255, 255, 255, 90), 1.0)
        lines_minor, lines_major = [], []
        x = x0
        while x <= rect.right():
            k = round(x / major, 6)
            (lines_major if abs(k - round(k)) < 1e-6 else lines_minor).append(
                (QPointF(x, rect.top()), QPointF(x, rect.bottom())))
            x += step
        y = y0
        while y <= rect.bottom():
            k = round(y / major, 6)
            (lines_major if abs(k - round(k)) < 1e-6 else lines_minor).append(
                (QPointF(rect.left(), y), QPointF(rect.right(), y)))
            y += step
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, False)
        painter.setPen(minor_pen)
        for a, b in lines_minor:
            painter.drawLine(a, b)
        painter.setPen(major_pen)
        for a, b in lines_major:
            painter.drawLine(a, b)
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)

    def drawForeground(self, painter: QPainter, rect: QRectF) -> None:
        if self.cross is None:
            return
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, False)
        pen = cosmetic(QColor(20, 20, 20, 170), 1.0, Qt.PenStyle.DashLine)
        painter.setPen(pen)
        c = self.cross
        painter.drawLine(QPointF(rect.left(), c.y()), QPointF(rect.right(), c.y()))
        painter.drawLine(QPointF(c.x(), rect.top()), QPointF(c.x(), rect.bottom()))
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)

    def _cross_rects(self, scene_pt: QPointF | None) -> list[QRect]:
        if scene_pt is None:
            return []
        p = self.mapFromScene(scene_pt)
        w, h = self.viewport().width(), self.viewport().height()
        return [QRect(0, p.y() - 2, w, 5), QRect(p.x() - 2, 0, 5, h)]

    def set_cross(self, scene_pt: QPointF | None) -> None:
        old = self._cross_rects(self.cross)
        self.cross = QPointF(scene_pt) if scene_pt is not None else None
        for r in old + self._cross_rects(self.cross):
            self.viewport().update(r)

    # ------------------------------------------------------------------ hit tests
    def hit(self, pos: QPoint):
        """What is under the viewport point ``pos``: ("handle", item), ("marker", item),
        ("block", item), ("wall", item) or (None, None)."""
        items = self.items(pos)
        handles = [it for it in items if isinstance(it, HandleItem)]
        if handles:  # overlapping handles: the one nearest to the cursor
            def dist(h):
                p = self.mapFromScene(h.scenePos())
                return (p.x() - pos.x()) ** 2 + (p.y() - pos.y()) ** 2
            return "handle", min(handles, key=dist)
        for it in items:
            if isinstance(it, PoseMarker):
                return "marker", it
        for it in items:
            if isinstance(it, ShapeItem) and it.target is not self.ed.doc.world.wall:
                return "block", it
        wall_item = self.ed.item_for(self.ed.doc.world.wall)
        if wall_item is not None:
            sp = self.mapToScene(pos)
            _, d, _ = nearest_edge(self.ed.doc.world.wall.points, sp.x(), sp.y())
            if d * self.ppm() <= 6:
                return "wall", wall_item
        return None, None

    def edge_at(self, target, pos: QPoint, tol_px: float = 7.0):
        """(edge index, foot point in local coordinates) of ``target``'s edge under ``pos``."""
        if target is None:
            return None
        pts = self.ed.doc.points(target)
        if len(pts) < 2:
            return None
        inv, _ = frame(self.ed.doc, target).inverted()
        local = inv.map(self.mapToScene(pos))
        scale = math.sqrt(abs(frame(self.ed.doc, target).determinant())) or 1.0
        i, d, foot = nearest_edge(pts, local.x(), local.y())
        if d * scale * self.ppm() <= tol_px:
            return i, foot
        return None

    # ------------------------------------------------------------------ mouse
    def mousePressEvent(self, event) -> None:
        if self.drag is not None:
            return  # a second button during a drag: ignored
        pos = event.position().toPoint()
        sp = self.mapToScene(pos)
        self.setFocus()
        if event.button() == Qt.MouseButton.MiddleButton:
            self.drag = Drag("pan", press_scene=sp, press_view=pos, button=Qt.MouseButton.MiddleButton)
            self.viewport().setCursor(Qt.CursorShape.ClosedHandCursor)
            return
        ed = self.ed
        if ed.placing is not None:
            if event.button() == Qt.MouseButton.LeftButton:
                ed.finish_placing(sp)
            else:
                ed.cancel_placing()
                self._swallow_menu = True
            self._hover(pos)
            return
        if event.button() != Qt.MouseButton.LeftButton:
            return super().mousePressEvent(event)
        kind, item = self.hit(pos)
        if kind == "handle":
            role = item.role
            if role[0] == "vertex":
                ed.set_selected_vertex(role[1])
                self.drag = Drag("vertex", ed.selected, sp, pos, {"index": role[1], "points": ed.doc.points(ed.selected)})
            elif role[0] == "scale":
                self.drag = Drag("scale", ed.selected, sp, pos, {"hx": role[1], "hy": role[2]})
                self._init_box(self.drag)
            elif role[0] == "rotate":
                self.drag = Drag("rotate", ed.selected, sp, pos)
                self._init_box(self.drag)
            elif role[0] == "pose-rotate":
                self.drag = Drag("pose-rotate", role[1], sp, pos, {"pose": ed.doc.pose(role[1])})
            return
        if kind == "marker":
            which = item.which
            if ed.selected != ROBOT:
                ed.select(which)
            self.drag = Drag("pose", which, sp, pos, {"pose": ed.doc.pose(which)})
            return
        if kind in ("block", "wall"):
            if ed.selected is not item.target:
                ed.select(item.target)
            self.drag = Drag("move", item.target, sp, pos)
            return
        ed.select(None)
        self.drag = Drag("pan", press_scene=sp, press_view=pos)

    def _init_box(self, drag: Drag) -> None:
        pts = self.ed.world_points(drag.target)
        xs, ys = [p[0] for p in pts], [p[1] for p in pts]
        drag.data["center"] = QPointF((min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2)

    def mouseMoveEvent(self, event) -> None:
        pos = event.position().toPoint()
        sp = self.mapToScene(pos)
        self.set_cross(sp)
        self.cursorMoved.emit(sp.x(), sp.y())
        d = self.drag
        if d is None:
            if self.ed.placing is not None:
                self.ed.move_placing(sp)
            else:
                self._hover(pos)
            return
        if not event.buttons() & d.button:
            return  # a move without the dragging button (e.g. a stray pointer event): not part of the drag
        if d.kind == "pan":
            delta = pos - d.press_view
            d.press_view = pos
            self.horizontalScrollBar().setValue(self.horizontalScrollBar().value() - delta.x())
            self.verticalScrollBar().setValue(self.verticalScrollBar().value() - delta.y())
            d.moved = True
            return
        self._drag_to(d, pos, sp, bool(event.modifiers() & Qt.KeyboardModifier.ShiftModifier))

    def _drag_to(self, d: Drag, pos: QPoint, sp: QPointF, shift: bool) -> None:
        """Preview the drag ``d`` with the cursor at ``pos`` (viewport) / ``sp`` (scene)."""
        if (pos - d.press_view).manhattanLength() < 2 and not d.moved:
            return
        d.moved = True
        ed = self.ed
        if d.kind == "move":
            a, b = ed.snap(d.press_scene), ed.snap(sp)
            d.data["t"] = QTransform.fromTranslate(b.x() - a.x(), b.y() - a.y())
            ed.preview_transform(d.target, d.data["t"])
        elif d.kind == "rotate":
            c = d.data["center"]
            a0 = math.atan2(d.press_scene.y() - c.y(), d.press_scene.x() - c.x())
            a1 = math.atan2(sp.y() - c.y(), sp.x() - c.x())
            ang = ed.snap_angle(a1 - a0, force=shift)
            d.data["angle"] = ang
            d.data["t"] = about(c.x(), c.y(), rotate=ang)
            ed.preview_transform(d.target, d.data["t"])
        elif d.kind == "scale":
            c = d.data["center"]
            hx, hy = d.data["hx"], d.data["hy"]
            p0, p1 = d.press_scene - c, sp - c
            if hx and hy and not shift:  # corner: uniform
                r0 = math.hypot(p0.x(), p0.y())
                f = math.hypot(p1.x(), p1.y()) / r0 if r0 > 0 else 1.0
                sx = sy = f
            else:
                sx = p1.x() / p0.x() if hx and abs(p0.x()) > 1e-12 else 1.0
                sy = p1.y() / p0.y() if hy and abs(p0.y()) > 1e-12 else 1.0
            sx, sy = ed.snap_scale(sx), ed.snap_scale(sy)
            d.data["sx"], d.data["sy"] = sx, sy
            d.data["t"] = about(c.x(), c.y(), sx=sx, sy=sy)
            ed.preview_transform(d.target, d.data["t"])
        elif d.kind == "vertex":
            p = ed.snap(sp)
            inv, _ = frame(ed.doc, d.target).inverted()
            local = inv.map(p)
            pts = list(d.data["points"])
            pts[d.data["index"]] = (local.x(), local.y())
            d.data["new"] = pts
            ed.preview_points(d.target, pts, d.data["index"])
        elif d.kind == "pose":
            p0 = d.data["pose"]
            a, b = ed.snap(d.press_scene), ed.snap(sp)
            new = type(p0)(p0.x + b.x() - a.x(), p0.y + b.y() - a.y(), p0.theta)
            if ed.snap_on:
                s = ed.snap(QPointF(new.x, new.y))
                new.x, new.y = s.x(), s.y()
            d.data["new"] = new
            ed.preview_pose(d.target, new)
        elif d.kind == "pose-rotate":
            p0 = d.data["pose"]
            ang = math.atan2(sp.y() - p0.y, sp.x() - p0.x)
            ang = ed.snap_angle(ang, force=shift)
            new = type(p0)(p0.x, p0.y, ang)
            d.data["new"] = new
            ed.preview_pose(d.target, new)

    def mouseReleaseEvent(self, event) -> None:
        d = self.drag
        if d is None:
            return super().mouseReleaseEvent(event)
        if event.button() != d.button:
            return  # another button: the drag goes on
        self.drag = None
        self.viewport().unsetCursor()
        if d.kind == "pan":
            return
        ed = self.ed
        pos = event.position().toPoint()  # the release point is the final one
        self._drag_to(d, pos, self.mapToScene(pos), bool(event.modifiers() & Qt.KeyboardModifier.ShiftModifier))
        if not d.moved:
            ed.cancel_preview(d.target)
            return
        if d.kind == "move" and "t" in d.data:
            t = d.data["t"]
            ed.commit_transform(d.target, t, f"Move {ed.doc.label(d.target)} by ({t.dx():.3f}, {t.dy():.3f}) m")
        elif d.kind == "rotate" and "t" in d.data:
            ed.commit_transform(d.target, d.data["t"],
                                f"Rotate {ed.doc.label(d.target)} by {math.degrees(d.data['angle']):.1f}°")
        elif d.kind == "scale" and "t" in d.data:
            ed.commit_transform(d.target, d.data["t"],
                                f"Scale {ed.doc.label(d.target)} by {d.data['sx']:.3f} × {d.data['sy']:.3f}")
        elif d.kind == "vertex" and "new" in d.data:
            ed.commit_points(d.target, d.data["new"], f"Move point {d.data['index'] + 1} of {ed.doc.label(d.target)}")
        elif d.kind in ("pose", "pose-rotate") and "new" in d.data:
            verb = "Move" if d.kind == "pose" else "Rotate"
            ed.commit_pose(d.target, d.data["new"], f"{verb} the {d.target}")
        else:
            ed.cancel_preview(d.target)

    def mouseDoubleClickEvent(self, event) -> None:
        if event.button() != Qt.MouseButton.LeftButton:
            return
        pos = event.position().toPoint()
        ed = self.ed
        self.drag = None
        if ed.vertex_mode and ed.selected is not None and ed.selected not in ("start", "goal"):
            kind, item = self.hit(pos)
            if kind == "handle":
                return
            e = self.edge_at(ed.selected, pos)
            if e is not None:
                ed.insert_vertex(ed.selected, e[0], e[1])
                return
        kind, item = self.hit(pos)
        if kind in ("block", "wall"):
            ed.select(item.target)
            ed.set_vertex_mode(True)
        elif kind is None:
            ed.set_vertex_mode(False)

    def leaveEvent(self, event) -> None:
        self.set_cross(None)
        self.cursorMoved.emit(math.nan, math.nan)
        super().leaveEvent(event)

    def _hover(self, pos: QPoint) -> None:
        kind, item = self.hit(pos)
        vp = self.viewport()
        if kind == "handle":
            role = item.role
            if role[0] == "scale":
                hx, hy = role[1], role[2]
                shape = (Qt.CursorShape.SizeHorCursor if hy == 0 else Qt.CursorShape.SizeVerCursor if hx == 0
                         else Qt.CursorShape.SizeBDiagCursor if hx == hy else Qt.CursorShape.SizeFDiagCursor)
            elif role[0] in ("rotate", "pose-rotate"):
                shape = Qt.CursorShape.CrossCursor
            else:
                shape = Qt.CursorShape.PointingHandCursor
            vp.setCursor(shape)
        elif self.ed.vertex_mode and self.edge_at(self.ed.selected, pos) is not None:
            vp.setCursor(Qt.CursorShape.CrossCursor)  # double-click adds a point here
        elif kind in ("block", "wall", "marker"):
            vp.setCursor(Qt.CursorShape.SizeAllCursor)
        else:
            vp.setCursor(Qt.CursorShape.ArrowCursor)

    def wheelEvent(self, event) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom(1.2 ** steps, event.position().toPoint())

    def contextMenuEvent(self, event) -> None:
        if self.ed.placing is not None or getattr(self, "_swallow_menu", False):
            self._swallow_menu = False
            return
        self.ed.context_menu(event.pos(), event.globalPos())

    def keyPressEvent(self, event) -> None:
        if not self.ed.handle_key(event):
            super().keyPressEvent(event)

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self.viewChanged.emit()

    def scrollContentsBy(self, dx: int, dy: int) -> None:
        old = self._cross_rects(self.cross)
        super().scrollContentsBy(dx, dy)
        for r in [r.translated(dx, dy) for r in old] + self._cross_rects(self.cross):
            self.viewport().update(r)  # the scrolled pixels carried the old crosshair along
        self.viewChanged.emit()


class Ruler(QWidget):
    """A ruler in metres along the top (``Qt.Horizontal``) or the left of the view, with ticks
    matching the view's transform and a mark at the cursor."""

    def __init__(self, view: EditorView, orientation: Qt.Orientation, parent=None):
        super().__init__(parent)
        self.view = view
        self.orientation = orientation
        self.cursor_value: float | None = None
        if orientation == Qt.Orientation.Horizontal:
            self.setFixedHeight(RULER)
        else:
            self.setFixedWidth(RULER)
        view.viewChanged.connect(self.update)
        self.setFont(QFont(self.font().family(), 7))

    def set_cursor_value(self, v: float | None) -> None:
        self.cursor_value = v
        self.update()

    def to_px(self, v: float) -> float:
        """Ruler pixel of the world coordinate ``v``."""
        vp = self.view.viewport()
        off = self.mapFromGlobal(vp.mapToGlobal(QPoint(0, 0)))
        t = self.view.viewportTransform()
        if self.orientation == Qt.Orientation.Horizontal:
            return t.map(QPointF(v, 0.0)).x() + off.x()
        return t.map(QPointF(0.0, v)).y() + off.y()

    def paintEvent(self, event) -> None:
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#f1efe8"))
        horizontal = self.orientation == Qt.Orientation.Horizontal
        length = self.width() if horizontal else self.height()
        ppm = self.view.ppm()
        # world range shown along the ruler
        v0 = self._from_px(0)
        v1 = self._from_px(length)
        lo, hi = min(v0, v1), max(v0, v1)
        step = nice_step(70.0 / ppm)
        mantissa = round(step / 10 ** math.floor(math.log10(step) + 1e-9))
        minor = step / (4 if mantissa == 2 else 10)
        p.setPen(QPen(QColor("#5a5850"), 1))
        k0 = math.floor(lo / minor)
        k1 = math.ceil(hi / minor)
        fm = p.fontMetrics()
        for k in range(k0, k1 + 1):
            v = k * minor
            px = round(self.to_px(v))
            major = abs(v / step - round(v / step)) < 1e-6
            half = not major and abs(2 * v / step - round(2 * v / step)) < 1e-6
            tick = RULER - 4 if major else (9 if half else 5)
            if horizontal:
                p.drawLine(px, RULER - 1, px, RULER - tick)
                if major:
                    p.drawText(px + 3, fm.ascent() + 2, fmt_metres(v, step))
            else:
                p.drawLine(RULER - 1, px, RULER - tick, px)
                if major:
                    p.save()
                    p.translate(fm.ascent() + 2, px - 3)
                    p.rotate(-90)
                    p.drawText(0, 0, fmt_metres(v, step))
                    p.restore()
        p.setPen(QPen(QColor("#8a877c"), 1))
        if horizontal:
            p.drawLine(0, RULER - 1, length, RULER - 1)
        else:
            p.drawLine(RULER - 1, 0, RULER - 1, length)
        if self.cursor_value is not None and math.isfinite(self.cursor_value):
            c = round(self.to_px(self.cursor_value))
            p.setPen(QPen(QColor("#d0301c"), 1))
            if horizontal:
                p.drawLine(c, 0, c, RULER)
            else:
                p.drawLine(0, c, RULER, c)
        p.end()

    def _from_px(self, px: float) -> float:
        a, b = self.to_px(0.0), self.to_px(1.0)
        if b == a:
            return 0.0
        return (px - a) / (b - a)
