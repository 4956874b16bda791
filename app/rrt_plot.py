"""The 2D picture of the *Build RRT* window: world, start/goal, tree, path, robot footprint.

Drawn with pyqtgraph in a ``PlotWidget`` with equal aspect.  The tree is ONE
``PlotCurveItem`` per tree (``connect="pairs"``) fed from a growing numpy array, so ten
thousand edges cost one item and one ``QPainterPath`` rebuild per refresh, never one
graphics item per edge.  Blocks are ``QGraphicsPathItem`` polygons, which fill non-convex
shapes correctly.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QPainterPath, QPen, QPolygonF
from PySide6.QtWidgets import QGraphicsItem, QGraphicsPathItem

from core.world.model import Path, Pose, Robot, World

TREE_COLORS = ("#3b78c2", "#2e9e5b")  # tree from the start, tree from the goal
PATH_COLOR = "#d62728"
OPTIMISED_COLOR = "#e07b00"
RAW_FAINT_COLOR = "#d6272866"
START_COLOR = "#1f9d3a"
GOAL_COLOR = "#b8269a"
ROBOT_COLOR = "#111111"
SCAN_RAY_COLOR = (255, 110, 20, 70)   # the simulated range sensor's rays
SCAN_HIT_COLOR = (230, 70, 0, 255)     # where they meet the real world
NOT_FREE_COLOR = "#e00000"  # a start or goal that is not free
GRAB_PIXELS = 12            # how near (in pixels) a press must be to grab a marker or its arrow


def point_in_polygon(points: Sequence[tuple[float, float]], x: float, y: float) -> bool:
    """Is (x, y) inside the polygon?"""
    return polygon_path(points).contains(QPointF(x, y))


def polygon_path(points: Sequence[tuple[float, float]]) -> QPainterPath:
    path = QPainterPath()
    path.addPolygon(QPolygonF([QPointF(float(x), float(y)) for x, y in points]))
    path.closeSubpath()
    return path


def closed_xy(points: Sequence[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """x and y of a polygon with the first point repeated at the end (for an outline curve)."""
    pts = np.asarray(list(points) + [points[0]], dtype=float).reshape(-1, 2)
    return pts[:, 0].copy(), pts[:, 1].copy()


def _cosmetic_pen(color: str, width: float = 1.0) -> QPen:
    pen = QPen(QColor(color))
    pen.setWidthF(width)
    pen.setCosmetic(True)
    return pen


class TreeItem(pg.PlotCurveItem):
    """All edges of one tree in one item, appended from numpy arrays.

    ``paint_count`` counts the repaints (the benchmark's frame rate of the tree drawing).
    """

    def __init__(self, color: str):
        super().__init__(pen=pg.mkPen(color, width=1), connect="pairs", antialias=False)
        # QPainter.drawLines on a flat segment array: ~2x faster than stroking one big QPainterPath
        self.setSegmentedLineMode("on")
        self._x = np.zeros(2048)
        self._y = np.zeros(2048)
        self._n = 0  # points in use (two per edge)
        self.paint_count = 0
        self.setZValue(1)

    @property
    def edge_count(self) -> int:
        return self._n // 2

    def clear_edges(self) -> None:
        self._n = 0
        self.setData(np.zeros(0), np.zeros(0))

    def append_edges(self, edges: np.ndarray) -> None:
        pts = np.asarray(edges, dtype=float).reshape(-1, 2)
        if not len(pts):
            return
        need = self._n + len(pts)
        if need > len(self._x):
            cap = max(need, 2 * len(self._x))
            self._x = np.resize(self._x, cap)
            self._y = np.resize(self._y, cap)
        self._x[self._n:need] = pts[:, 0]
        self._y[self._n:need] = pts[:, 1]
        self._n = need
        self._refresh()

    def set_edges(self, edges: np.ndarray) -> None:
        self._n = 0
        pts = np.asarray(edges, dtype=float).reshape(-1, 2)
        if len(pts):
            self.append_edges(edges)
        else:
            self.clear_edges()

    def _refresh(self) -> None:
        self.setData(self._x[:self._n], self._y[:self._n], connect="pairs", skipFiniteCheck=True)

    def edges(self) -> np.ndarray:
        return np.stack([self._x[:self._n], self._y[:self._n]], axis=1).reshape(-1, 2, 2)

    def paint(self, p, opt, widget):  # noqa: D401 - Qt override
        self.paint_count += 1
        super().paint(p, opt, widget)


class PoseViewBox(pg.ViewBox):
    """A ViewBox whose left drags go to ``pose_drag(ev)`` first (the start / goal markers);
    a drag that grabs nothing pans as usual."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.pose_drag = None

    def mouseDragEvent(self, ev, axis=None):  # noqa: N802 - pyqtgraph override
        if (self.pose_drag is not None and axis is None and ev.button() == Qt.MouseButton.LeftButton
                and self.pose_drag(ev)):
            ev.accept()
            return
        super().mouseDragEvent(ev, axis)


class WorldPlot(pg.PlotWidget):
    """One picture of the world with the planning overlays.

    ``show_tree``: the left picture shows the RRT tree and the raw path; the right one shows
    the raw path faintly and the optimised path boldly.
    """

    #: while a start / goal marker is dragged: (which, Pose); ``which`` is "start" or "goal"
    poseDragged = Signal(str, object)
    #: at the end of that drag: (which, Pose)
    poseEdited = Signal(str, object)

    def __init__(self, title: str = "", parent=None, *, show_tree: bool = True):
        super().__init__(parent=parent, background="w", viewBox=PoseViewBox())
        self.getViewBox().pose_drag = self._pose_drag
        #: the start / goal can be dragged (off while the planner runs)
        self.poses_editable = True
        self._robot: Robot | None = None
        self._endpoints: dict[str, Pose] = {}
        self._grab: tuple[str, str, float, float] | None = None  # (which, "move"/"turn", dx, dy)
        self.setAspectLocked(True)
        self.showGrid(x=True, y=True, alpha=0.15)
        self.setMenuEnabled(False)
        self.getPlotItem().hideButtons()
        for ax in ("left", "bottom"):
            self.getAxis(ax).setTextPen("#333")
            self.getAxis(ax).setPen("#888")
        self.setLabel("bottom", "x [m]")
        self.setLabel("left", "y [m]")
        # The axes draw the grid across the whole picture (alpha-blended lines): replaying that
        # QPicture was ~80 % of every frame's paint while the tree grows, because each tree
        # update repaints the area the grid covers.  A device-coordinate cache renders an axis
        # (with its grid) once per range / size change and blits it otherwise.
        for ax in ("left", "bottom", "top", "right"):
            self.getAxis(ax).setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        if title:
            self.setTitle(title, color="#222", size="10pt")
        self._world_items: list = []
        self.trees = [TreeItem(TREE_COLORS[0]), TreeItem(TREE_COLORS[1])]
        for t in self.trees:
            t.setVisible(show_tree)
            self.addItem(t)
        self.raw_path_item = pg.PlotDataItem(
            pen=pg.mkPen(PATH_COLOR if show_tree else RAW_FAINT_COLOR, width=2.5 if show_tree else 1.5,
                         style=Qt.PenStyle.SolidLine if show_tree else Qt.PenStyle.DashLine),
            symbol="o", symbolSize=5 if show_tree else 4, symbolPen=None,
            symbolBrush=PATH_COLOR if show_tree else RAW_FAINT_COLOR)
        self.raw_path_item.setZValue(5)
        self.addItem(self.raw_path_item)
        self.optimised_item = pg.PlotDataItem(pen=pg.mkPen(OPTIMISED_COLOR, width=3), symbol="s",
                                              symbolSize=8, symbolPen=pg.mkPen("#000"),
                                              symbolBrush=OPTIMISED_COLOR)
        self.optimised_item.setZValue(6)
        self.addItem(self.optimised_item)
        self.start_item = pg.PlotCurveItem(pen=pg.mkPen(START_COLOR, width=2))
        self.goal_item = pg.PlotCurveItem(pen=pg.mkPen(GOAL_COLOR, width=2))
        self.start_heading = pg.PlotCurveItem(pen=pg.mkPen(START_COLOR, width=2))
        self.goal_heading = pg.PlotCurveItem(pen=pg.mkPen(GOAL_COLOR, width=2))
        for it in (self.start_item, self.goal_item, self.start_heading, self.goal_heading):
            it.setZValue(7)
            self.addItem(it)
        #: the robot footprint at the selected / simulated configuration
        self.robot_item = pg.PlotCurveItem(pen=pg.mkPen(ROBOT_COLOR, width=2.5))
        self.robot_heading = pg.PlotCurveItem(pen=pg.mkPen(ROBOT_COLOR, width=2.5))
        self.robot_fill = QGraphicsPathItem()
        self.robot_fill.setBrush(QBrush(QColor(255, 215, 0, 150)))
        self.robot_fill.setPen(QPen(Qt.PenStyle.NoPen))
        for z, it in ((8, self.robot_fill), (9, self.robot_item), (9, self.robot_heading)):
            it.setZValue(z)
            self.addItem(it)
        self.robot_pose: Pose | None = None
        #: the simulated range sensor's rays and hits at the robot's pose (``show_scan``)
        self.scan_rays = pg.PlotCurveItem(pen=pg.mkPen(SCAN_RAY_COLOR, width=1), connect="pairs")
        self.scan_hits = pg.ScatterPlotItem(size=4, pen=None, brush=pg.mkBrush(SCAN_HIT_COLOR))
        for it in (self.scan_rays, self.scan_hits):
            it.setZValue(4)
            it.setVisible(False)
            self.addItem(it)
        self.hide_robot()

    # ------------------------------------------------------------------ world
    def set_world(self, world: World) -> None:
        for it in self._world_items:
            self.removeItem(it)
        self._world_items = []
        if world.wall.points:
            wall = QGraphicsPathItem(polygon_path(world.wall.points))
            wall.setBrush(QBrush(QColor("#fbfaf5")))
            wall.setPen(_cosmetic_pen("#202020", 2.5))
            wall.setZValue(-10)
            self.addItem(wall)
            self._world_items.append(wall)
        for b in world.blocks:
            if len(b.points) < 3:
                continue
            item = QGraphicsPathItem(polygon_path(b.points))
            if b.known:
                item.setBrush(QBrush(QColor("#8d8d8d")))
                item.setPen(_cosmetic_pen("#3a3a3a", 1.2))
                item.setToolTip(b.name)
            else:  # in the real world, not on the planner's map: the planner ignores it
                item.setBrush(QBrush(QColor(141, 141, 141, 50)))
                pen = _cosmetic_pen("#a02020", 1.2)
                pen.setStyle(Qt.PenStyle.DashLine)
                item.setPen(pen)
                item.setToolTip(f'{b.name} (known="false": not on the planner\'s map)')
            item.block_known = b.known  # type: ignore[attr-defined]
            item.setZValue(-5)
            self.addItem(item)
            self._world_items.append(item)
        self.fit(world)

    def world_items(self) -> list:
        """The plot items of the world: the wall first, then one per block."""
        return list(self._world_items)

    def fit(self, world: World) -> None:
        try:
            x0, y0, x1, y1 = world.bounds()
        except Exception:  # an empty world: keep the view
            return
        pad = 0.03 * max(x1 - x0, y1 - y0, 1e-6)
        self.setRange(xRange=(x0 - pad, x1 + pad), yRange=(y0 - pad, y1 + pad), padding=0)

    # ------------------------------------------------------------------ start / goal / robot
    @staticmethod
    def _heading_xy(robot: Robot, pose: Pose) -> tuple[list[float], list[float]]:
        r = max(robot.radius, 1e-3) if robot.shape else 0.3
        return [pose.x, pose.x + r * math.cos(pose.theta)], [pose.y, pose.y + r * math.sin(pose.theta)]

    def set_endpoints(self, robot: Robot, start: Pose, goal: Pose, *, start_free: bool = True,
                      goal_free: bool = True) -> None:
        """Draw the start and goal footprints with their heading arrows; one that is not free
        is drawn red."""
        self._robot = robot
        self._endpoints = {"start": start, "goal": goal}
        for item, head, pose, color, free in ((self.start_item, self.start_heading, start, START_COLOR, start_free),
                                              (self.goal_item, self.goal_heading, goal, GOAL_COLOR, goal_free)):
            pen = pg.mkPen(color if free else NOT_FREE_COLOR, width=2 if free else 3)
            item.setPen(pen)
            head.setPen(pen)
            if robot.shape:
                item.setData(*closed_xy(robot.footprint_at(pose)))
                head.setData(*self._heading_xy(robot, pose))

    def endpoint_color(self, which: str) -> str:
        """The colour the start or goal marker is drawn in (``#rrggbb``)."""
        item = self.start_item if which == "start" else self.goal_item
        return item.opts["pen"].color().name()

    def arrow_tip(self, which: str) -> tuple[float, float]:
        """Where the heading arrow of the start / goal ends (grab it there to turn)."""
        xs, ys = self._heading_xy(self._robot or Robot(), self._endpoints[which])
        return xs[1], ys[1]

    # ------------------------------------------------------------------ dragging start / goal
    def _grab_at(self, x: float, y: float) -> tuple[str, str, float, float] | None:
        if not self.poses_editable or self._robot is None or not self._endpoints:
            return None
        px, py = self.getViewBox().viewPixelSize()
        tol = GRAB_PIXELS * max(px, py)
        for which in ("goal", "start"):  # the arrows first: they lie over the footprints
            tx, ty = self.arrow_tip(which)
            if math.hypot(x - tx, y - ty) <= tol:
                return which, "turn", 0.0, 0.0
        for which in ("goal", "start"):
            p = self._endpoints[which]
            inside = bool(self._robot.shape) and point_in_polygon(self._robot.footprint_at(p), x, y)
            if inside or math.hypot(x - p.x, y - p.y) <= tol:
                return which, "move", p.x - x, p.y - y
        return None

    def _pose_drag(self, ev) -> bool:
        vb = self.getViewBox()
        if ev.isStart():
            q = vb.mapSceneToView(ev.buttonDownScenePos())
            self._grab = self._grab_at(q.x(), q.y())
        if self._grab is None:
            return False
        which, how, dx, dy = self._grab
        q = vb.mapSceneToView(ev.scenePos())
        old = self._endpoints[which]
        if how == "move":
            pose = Pose(q.x() + dx, q.y() + dy, old.theta)
        else:
            pose = Pose(old.x, old.y, math.atan2(q.y() - old.y, q.x() - old.x))
        self.poseDragged.emit(which, pose)
        if ev.isFinish():
            self._grab = None
            self.poseEdited.emit(which, pose)
        return True

    def show_robot(self, robot: Robot, pose: Pose) -> None:
        fp = robot.footprint_at(pose)
        self.robot_item.setData(*closed_xy(fp))
        self.robot_heading.setData(*self._heading_xy(robot, pose))
        self.robot_fill.setPath(polygon_path(fp))
        for it in (self.robot_item, self.robot_heading, self.robot_fill):
            it.setVisible(True)
        self.robot_pose = pose

    def show_scan(self, scan) -> None:
        """Draw a ``core.drive.sensing.Scan``: a ray from the sensor to each return (or to its range) and
        the hits."""
        ends = scan.ray_ends()
        ox, oy, _ = scan.origin
        xy = np.empty((2 * len(ends), 2))
        xy[0::2] = (ox, oy)
        xy[1::2] = ends
        self.scan_rays.setData(xy[:, 0], xy[:, 1])
        hits = scan.points()
        self.scan_hits.setData(hits[:, 0], hits[:, 1])
        self.scan_rays.setVisible(True)
        self.scan_hits.setVisible(True)

    def hide_scan(self) -> None:
        self.scan_rays.setVisible(False)
        self.scan_hits.setVisible(False)

    def hide_robot(self) -> None:
        for it in (self.robot_item, self.robot_heading, self.robot_fill):
            it.setVisible(False)
        self.robot_pose = None

    # ------------------------------------------------------------------ tree and paths
    def clear_tree(self) -> None:
        for t in self.trees:
            t.clear_edges()

    def edge_count(self) -> int:
        return sum(t.edge_count for t in self.trees)

    @staticmethod
    def _path_xy(path: Path | None) -> tuple[np.ndarray, np.ndarray]:
        if path is None or not path.configurations:
            return np.zeros(0), np.zeros(0)
        a = path.as_array()
        return a[:, 0].copy(), a[:, 1].copy()

    def set_raw_path(self, path: Path | None) -> None:
        self.raw_path_item.setData(*self._path_xy(path))

    def set_optimised_path(self, path: Path | None) -> None:
        self.optimised_item.setData(*self._path_xy(path))
