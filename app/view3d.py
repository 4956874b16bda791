"""The pseudo-3D view of the open project (pyqtgraph's OpenGL ``GLViewWidget``).

What it shows, all built from the model in ``engine.project``:

- the floor: the wall polygon, textured where ``resources.xml`` maps a texture to ``floor``,
  else in the floor material's colour;
- the wall: a band extruded to the wall's height along the wall polygon's boundary;
- every block extruded from its polygon to its height: ONE ``GLMeshItem`` per block
  (``view.block_items[i]`` belongs to ``world.blocks[i]``); for big worlds the blocks are also
  drawn as one merged mesh (``merge_threshold``) and the per-block items stay addressable, hidden;
- the robot: its footprint extruded to ``robot.height`` (with a heading arrow on top) or the
  mesh model mapped to it (OBJ/STL via trimesh);
- start and goal markers, the planned path as a red curve;
- an overlay with the project's name, the robot's position and heading and the simulation
  frame ``i/N`` and percent.

The camera auto-rotates around the world after a project opens (as in the thesis); any mouse
or key input on the view switches to the manual camera (orbit: left drag or arrow keys; pan:
middle drag, Ctrl+left drag or W/A/S/D; zoom: wheel or +/-; Home: reset).
"""
from __future__ import annotations

import math

import numpy as np
import pyqtgraph.opengl as gl
import shapely
from PySide6.QtCore import QPoint, Qt, QTimer, Signal
from PySide6.QtGui import QFont, QImage, QVector3D
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from core.session.engine import MobileRobotEngine
from core.world.model import Path, Pose, Project
from core.drive.sensing import RangeSensor, Scan, SegmentWorld

from . import messages, scene

FLOOR_DEFAULT = (0.85, 0.85, 0.82, 1.0)
WALL_DEFAULT = (0.72, 0.69, 0.63, 1.0)
BLOCK_DEFAULT = (0.31, 0.5, 0.75, 1.0)
#: a block the planner does not know (``known="false"``): drawn see-through, in its colour
UNKNOWN_BLOCK_ALPHA = 0.4
ROBOT_DEFAULT = (0.88, 0.63, 0.13, 1.0)
START_COLOR = (0.1, 0.7, 0.2, 1.0)
GOAL_COLOR = (0.85, 0.1, 0.55, 1.0)
PATH_COLOR = (1.0, 0.0, 0.0, 1.0)
ODOMETRY_COLOR = (0.0, 0.75, 1.0, 1.0)  # the pose recovered from the drives
TREE_COLOR = (0.35, 0.6, 1.0, 0.7)      # the RRT tree of the last plan (from Build RRT)
RAW_PATH_COLOR = (1.0, 0.55, 0.55, 1.0)  # the raw (not optimised) path of the last plan
LIVE_COLOR = (0.0, 1.0, 0.6, 1.0)       # the robot's pose from the drives during a run
#: the layers the display panel switches: name -> label
LAYERS = {"path": "Path", "raw_path": "Raw path", "tree": "RRT tree", "odometry": "Odometry track",
          "labels": "Labels", "grid": "Grid", "wall": "Wall", "scan": "Sensor scan"}
SCAN_RAY_COLOR = (1.0, 0.45, 0.1, 0.35)   # the simulated lidar's rays from the robot's pose
SCAN_HIT_COLOR = (1.0, 0.3, 0.0, 1.0)     # where they meet the real world (unknown blocks too)
SCAN_HEIGHT = 0.15                         # drawn a little above the floor
DEFAULT_FOV = 60.0
TOP_VIEW_FOV = 5.0  # nearly parallel rays: the top view looks like a plan (orthographic); narrower
#                     puts the camera so far that the depth buffer cannot tell 1 cm apart
BACKGROUND = (38, 42, 50)
EDGE_COLOR = (0.1, 0.1, 0.1, 1.0)

MAX_TEXTURE = 1024


def _mesh_item(mesh: scene.Mesh, *, visible: bool = True, translucent: bool = False) -> gl.GLMeshItem:
    item = gl.GLMeshItem(
        vertexes=mesh.vertices.astype(np.float32),
        faces=mesh.faces.astype(np.int32),
        faceColors=mesh.colors.astype(np.float32),
        smooth=False,
        computeNormals=False,
        drawEdges=False,
        edgeColor=EDGE_COLOR,
        glOptions="translucent" if translucent else "opaque",
    )
    item.setVisible(visible)
    return item


def _floor_pos(xy, z: float) -> np.ndarray:
    """The (n, 2) points ``xy`` at height ``z``: an (n, 3) float32 array for a GL line."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    pos = np.zeros((len(xy), 3), dtype=np.float32)
    pos[:, :2] = xy
    pos[:, 2] = z
    return pos


def _floor_line(xy, z: float, color, width: float, *, mode: str = "line_strip",
                antialias: bool = True) -> gl.GLLinePlotItem:
    """A line over the floor at height ``z`` through the (n, 2) points ``xy``."""
    return gl.GLLinePlotItem(pos=_floor_pos(xy, z), color=color, width=width, antialias=antialias, mode=mode,
                             glOptions="translucent")


def image_to_array(img: QImage) -> np.ndarray:
    """A QImage as a (height, width, 4) RGBA uint8 array (row 0 = top of the image)."""
    img = img.convertToFormat(QImage.Format.Format_RGBA8888)
    w, h = img.width(), img.height()
    buf = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    return buf.reshape(h, img.bytesPerLine())[:, : w * 4].reshape(h, w, 4).copy()


class GLView(gl.GLViewWidget):
    """``GLViewWidget`` with extra keys (zoom, pan, reset), a signal on manual input, and the
    pose tool: while ``pose_tool`` is "start" or "goal", a left press on the floor places that
    pose and the drag gives its heading (RViz's 2D Pose Estimate / 2D Nav Goal)."""

    userInput = Signal()
    zoomRequested = Signal(float)
    resetRequested = Signal()
    #: (which, Pose) while the pose tool drags, and poseSet(which, Pose) on release
    posePreview = Signal(str, object)
    poseSet = Signal(str, object)

    pose_tool: str | None = None
    _pose_press: tuple[float, float] | None = None

    def floor_point(self, x: float, y: float) -> tuple[float, float] | None:
        """Where the ray through the widget pixel (x, y) meets the floor (z = 0), or None."""
        from PySide6.QtGui import QVector4D

        w, h = max(1, self.width()), max(1, self.height())
        vp = self.getViewport()
        m = self.projectionMatrix(vp, vp) * self.viewMatrix()
        inv, ok = m.inverted()
        if not ok:
            return None
        nx, ny = 2.0 * x / w - 1.0, 1.0 - 2.0 * y / h
        a, b = inv.map(QVector4D(nx, ny, -1.0, 1.0)), inv.map(QVector4D(nx, ny, 1.0, 1.0))
        if a.w() == 0 or b.w() == 0:
            return None
        p0 = np.array([a.x(), a.y(), a.z()]) / a.w()
        p1 = np.array([b.x(), b.y(), b.z()]) / b.w()
        dz = p1[2] - p0[2]
        if abs(dz) < 1e-12:
            return None
        t = -p0[2] / dz
        if t < 0:
            return None
        q = p0 + t * (p1 - p0)
        return float(q[0]), float(q[1])

    def _tool_pose(self, ev) -> Pose | None:
        here = self.floor_point(ev.position().x(), ev.position().y())
        if here is None or self._pose_press is None:
            return None
        (x0, y0), (x1, y1) = self._pose_press, here
        theta = math.atan2(y1 - y0, x1 - x0) if math.hypot(x1 - x0, y1 - y0) > 1e-6 else 0.0
        return Pose(x0, y0, theta)

    def mousePressEvent(self, ev):
        if self.pose_tool and ev.button() == Qt.MouseButton.LeftButton:
            self._pose_press = self.floor_point(ev.position().x(), ev.position().y())
            if self._pose_press is not None:
                self.posePreview.emit(self.pose_tool, Pose(*self._pose_press, 0.0))
            ev.accept()
            return
        self.userInput.emit()
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev):
        if self.pose_tool and self._pose_press is not None:
            pose = self._tool_pose(ev)
            if pose is not None:
                self.posePreview.emit(self.pose_tool, pose)
            ev.accept()
            return
        super().mouseMoveEvent(ev)

    def mouseReleaseEvent(self, ev):
        if self.pose_tool and self._pose_press is not None and ev.button() == Qt.MouseButton.LeftButton:
            pose = self._tool_pose(ev)
            which = self.pose_tool
            self._pose_press = None
            if pose is not None:
                self.poseSet.emit(which, pose)
            ev.accept()
            return
        super().mouseReleaseEvent(ev)

    def wheelEvent(self, ev):
        self.userInput.emit()
        super().wheelEvent(ev)

    def keyPressEvent(self, ev):
        key = ev.key()
        step = 0.05 * self.opts["distance"]
        if key in (Qt.Key.Key_Plus, Qt.Key.Key_Equal):
            self.zoomRequested.emit(1 / 1.2)
        elif key == Qt.Key.Key_Minus:
            self.zoomRequested.emit(1.2)
        elif key == Qt.Key.Key_Home:
            self.resetRequested.emit()
        elif key in (Qt.Key.Key_W, Qt.Key.Key_S, Qt.Key.Key_A, Qt.Key.Key_D):
            self.userInput.emit()
            dx = {Qt.Key.Key_A: -step, Qt.Key.Key_D: step}.get(key, 0.0)
            dy = {Qt.Key.Key_W: step, Qt.Key.Key_S: -step}.get(key, 0.0)
            self.pan(dx, dy, 0, relative="view-upright")
        else:
            if key in self.noRepeatKeys:
                self.userInput.emit()
            super().keyPressEvent(ev)
            return
        ev.accept()


class View3D(QWidget):
    """The 3D scene of ``engine.project``; call :meth:`rebuild` after the project changed."""

    #: the camera went manual (mouse or key input, or :meth:`set_auto_rotate(False)`)
    autoRotateChanged = Signal(bool)
    #: the scene was (re)built from the model
    built = Signal()

    def __init__(self, engine: MobileRobotEngine | None = None, parent: QWidget | None = None, *,
                 merge_threshold: int = 150, auto_rotate: bool = True):
        super().__init__(parent)
        self.engine = engine or MobileRobotEngine()
        self.merge_threshold = merge_threshold
        self.gl = GLView(self)
        self.gl.setBackgroundColor(BACKGROUND)
        self.gl.setMinimumSize(320, 240)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.gl)

        self.overlay = messages.plain_label("", self.gl)  # the project's name
        self.overlay.setObjectName("overlay")
        self.overlay.setAttribute(Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.overlay.setStyleSheet(
            "QLabel#overlay { color: #f4f4f4; background: rgba(0, 0, 0, 150); border-radius: 4px;"
            " padding: 6px 9px; font-family: monospace; font-size: 12px; }")
        self.overlay.move(QPoint(10, 10))

        # scene items (None until built)
        self.floor_item: gl.GLGraphicsItem | None = None
        self.grid_item: gl.GLGridItem | None = None
        self.wall_item: gl.GLMeshItem | None = None
        self.block_items: list[gl.GLMeshItem] = []
        self.merged_blocks_item: gl.GLMeshItem | None = None
        self.outline_item: gl.GLLinePlotItem | None = None
        self.robot_item: gl.GLMeshItem | None = None
        self.robot_uses_model = False
        self.start_item: gl.GLMeshItem | None = None
        self.goal_item: gl.GLMeshItem | None = None
        self.path_item: gl.GLLinePlotItem | None = None
        self.odometry_item: gl.GLLinePlotItem | None = None
        self._odometry: Path | None = None
        self.tree_item: gl.GLLinePlotItem | None = None
        self.raw_path_item: gl.GLLinePlotItem | None = None
        self.label_items: list = []
        self.live_item: gl.GLLinePlotItem | None = None
        self.scan_item: gl.GLLinePlotItem | None = None
        self.scan_hits_item: gl.GLScatterPlotItem | None = None
        #: the simulated range sensor drawn by the "scan" layer (core.drive.sensing's small-lidar defaults)
        self.sensor = RangeSensor(noise_sd=0.0)
        self._scan_world: SegmentWorld | None = None
        self.last_scan: Scan | None = None
        self._tree_edges: np.ndarray | None = None
        self._raw_path: Path | None = None
        self._layers: dict[str, bool] = {name: True for name in LAYERS}
        self._layers["raw_path"] = self._layers["tree"] = False  # the 3D view shows the plan's result
        self._layers["scan"] = False
        self.problems: list[str] = []  # problems met by the last rebuild (missing texture, model ...)
        self.build_count = 0

        self._wireframe = False
        self._pose = Pose()
        self._frame: tuple[int, int, float] | None = None
        self._rotate_timer = QTimer(self)
        self._rotate_timer.setInterval(40)
        self._rotate_timer.timeout.connect(self._rotate_step)
        self._auto_rotate = False
        self.gl.userInput.connect(lambda: self.set_auto_rotate(False))
        self.gl.zoomRequested.connect(self.zoom)
        self.gl.resetRequested.connect(self.reset_camera)
        self.rebuild()
        self.set_auto_rotate(auto_rotate)

    # ------------------------------------------------------------------ building
    @property
    def project(self) -> Project:
        return self.engine.project

    def block_item(self, name: str) -> gl.GLMeshItem:
        """The mesh item of the block called ``name`` (KeyError when there is none)."""
        for item in self.block_items:
            if getattr(item, "block_name", None) == name:
                return item
        raise KeyError(name)

    def scene_items(self) -> list:
        return list(self.gl.items)

    def rebuild(self, *, reset_camera: bool = True) -> list[str]:
        """Build the whole scene from the model; returns (and keeps in ``problems``) the
        problems met, e.g. a texture or model named in resources.xml but not in the project."""
        self.problems = []
        for it in list(self.gl.items):
            self.gl.removeItem(it)
        self.floor_item = self.grid_item = self.wall_item = self.merged_blocks_item = None
        self.outline_item = self.robot_item = self.start_item = self.goal_item = self.path_item = None
        self.odometry_item = self.tree_item = self.raw_path_item = self.live_item = None
        self.scan_item = self.scan_hits_item = None
        self._scan_world = None
        self.label_items = []
        self.block_items = []
        p = self.project
        res = p.resources
        world = p.world

        self._build_floor()
        wall = world.wall
        wall_rgba = self._color("wall", wall.material, WALL_DEFAULT)
        try:
            if len(wall.points) >= 3:
                band = scene.wall_band(wall.points, scene.wall_thickness(wall.points))
                self.wall_item = _mesh_item(scene.solid(band, wall.height, wall_rgba))
                self.gl.addItem(self.wall_item)
        except Exception as e:  # a broken polygon must not break the view
            self.problems.append(f'wall "{wall.name}": cannot be drawn: {e}')

        meshes = []
        for b in world.blocks:
            rgba = self._color("block", b.material, BLOCK_DEFAULT)
            if not b.known:  # in the real world, not on the planner's map
                rgba = (*rgba[:3], UNKNOWN_BLOCK_ALPHA)
            try:
                m = scene.solid(b.points, b.height, rgba) if len(b.points) >= 3 else scene.merge([])
            except Exception as e:
                self.problems.append(f'block "{b.name}": cannot be drawn: {e}')
                m = scene.merge([])
            meshes.append(m)
        merged = len(meshes) > self.merge_threshold
        for b, m in zip(world.blocks, meshes):
            item = _mesh_item(m, visible=not merged, translucent=not b.known)
            item.block_name = b.name  # type: ignore[attr-defined]
            item.block_known = b.known  # type: ignore[attr-defined]
            self.block_items.append(item)
            self.gl.addItem(item)
        if merged:
            self.merged_blocks_item = _mesh_item(scene.merge(meshes))
            self.gl.addItem(self.merged_blocks_item)
        segs = scene.outline_segments([(s.points, s.height) for s in world.blocks if len(s.points) >= 2])
        if len(segs):
            self.outline_item = gl.GLLinePlotItem(pos=segs.astype(np.float32), mode="lines",
                                                  color=(0.08, 0.1, 0.15, 1.0), width=1.0, antialias=False,
                                                  glOptions="opaque")
            self.gl.addItem(self.outline_item)

        self._build_markers()
        self._build_robot()
        self.update_path()
        self.set_odometry_path(self._odometry)
        self._build_labels()
        self.set_plan(self._tree_edges, self._raw_path)
        self._draw_live()
        self._draw_scan()
        self.set_wireframe(self._wireframe)
        self._apply_layers()
        if reset_camera:
            self.reset_camera()
        del res
        self.build_count += 1
        self.built.emit()
        return self.problems

    def _color(self, obj: str, own: str | None, default) -> tuple:
        m = self.project.resources.material_for(obj, own)
        return scene.parse_color(m.color, default) if m else default

    def _floor_texture(self) -> tuple[str, str] | None:
        """(texture name, href) mapped to the floor, if any."""
        res = self.project.resources
        mp = res.mapping("floor")
        name = mp.texture if mp and mp.texture else None
        if name is None:
            m = res.material_for("floor")
            name = m.texture if m else None
        if name is None:
            return None
        t = res.texture(name)
        if t is None:
            self.problems.append(f'resources.xml: floor: texture "{name}" is not defined')
            return None
        return name, t.href

    def _build_floor(self) -> None:
        p = self.project
        pts = p.world.wall.points
        if len(pts) < 3:
            return
        poly = scene._as_polygon(pts)
        tex = self._floor_texture()
        if tex is not None:
            name, href = tex
            data = p.files.get(href)
            img = QImage.fromData(data) if data is not None else QImage()
            if data is None:
                self.problems.append(f'resources.xml: texture "{name}": file {href} is not in the project')
            elif img.isNull():
                self.problems.append(f'resources.xml: texture "{name}": {href} is not a readable image')
            else:
                self.floor_item = self._texture_item(img, poly)
                self.gl.addItem(self.floor_item)
        if self.floor_item is None:
            rgba = self._color("floor", None, FLOOR_DEFAULT)
            v, f = scene.flat(poly, 0.0)
            self.floor_item = _mesh_item(scene.Mesh(v, f, np.tile(np.asarray(rgba), (len(f), 1))))
            self.gl.addItem(self.floor_item)
        x0, y0, x1, y1 = poly.bounds
        grid = gl.GLGridItem(color=(0, 0, 0, 40))
        grid.setSize(x=math.ceil(x1 - x0), y=math.ceil(y1 - y0))
        grid.setSpacing(1, 1)
        grid.translate(x0 + math.ceil(x1 - x0) / 2, y0 + math.ceil(y1 - y0) / 2, 0.002)
        self.grid_item = grid
        self.gl.addItem(grid)

    def _texture_item(self, img: QImage, poly) -> gl.GLImageItem:
        if max(img.width(), img.height()) > MAX_TEXTURE:
            img = img.scaled(MAX_TEXTURE, MAX_TEXTURE, Qt.AspectRatioMode.KeepAspectRatio,
                             Qt.TransformationMode.SmoothTransformation)
        arr = image_to_array(img)  # (h, w, 4), row 0 on top
        h, w = arr.shape[:2]
        data = np.ascontiguousarray(arr[::-1].transpose(1, 0, 2))  # (x, y, 4), y up
        x0, y0, x1, y1 = poly.bounds
        sx, sy = (x1 - x0) / w, (y1 - y0) / h
        # clear the pixels outside the wall polygon
        xs = x0 + (np.arange(w) + 0.5) * sx
        ys = y0 + (np.arange(h) + 0.5) * sy
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        inside = shapely.contains_xy(poly, X, Y)
        data[~inside, 3] = 0
        item = gl.GLImageItem(data, smooth=True, glOptions="translucent")
        item.scale(sx, sy, 1)
        item.translate(x0, y0, 0.0)
        return item

    def _build_markers(self) -> None:
        r = self.project.robot
        size = max(0.15, r.radius * 0.9) if r.shape else 0.3
        self.start_item = _mesh_item(scene.marker((r.start.x, r.start.y, r.start.theta), size, START_COLOR))
        self.goal_item = _mesh_item(scene.marker((r.goal.x, r.goal.y, r.goal.theta), size, GOAL_COLOR))
        self.gl.addItem(self.start_item)
        self.gl.addItem(self.goal_item)

    def _robot_model(self):
        """(href, scale) of the robot's mesh model: the robot mapping's model, else robot.model."""
        res = self.project.resources
        mp = res.mapping("robot")
        if mp and mp.model:
            m = res.model(mp.model)
            if m is None:
                self.problems.append(f'resources.xml: robot mapping: model "{mp.model}" is not defined')
            else:
                return m.href, m.scale
        if self.project.robot.model:
            href = self.project.robot.model
            m = next((m for m in res.models if m.href == href or m.name == href), None)
            return (m.href, m.scale) if m else (href, 1.0)
        return None

    def _build_robot(self) -> None:
        r = self.project.robot
        rgba = self._color("robot", None, ROBOT_DEFAULT)
        mesh = None
        self.robot_uses_model = False
        model = self._robot_model()
        if model is not None:
            href, sc = model
            data = self.project.files.get(href)
            if data is None:
                self.problems.append(f"robot model {href} is not in the project; showing the footprint")
            else:
                try:
                    mesh = scene.mesh_from_trimesh(scene.load_model(data, href), rgba, sc)
                    self.robot_uses_model = True
                except ValueError as e:
                    self.problems.append(f"robot model {e}; showing the footprint")
        if mesh is None and len(r.shape) >= 3:
            try:
                mesh = scene.robot_mesh(r.shape, r.height, rgba)
            except Exception as e:
                self.problems.append(f'robot "{r.name}": cannot be drawn: {e}')
        if mesh is None:
            return
        self.robot_item = _mesh_item(mesh)
        self.gl.addItem(self.robot_item)
        self.set_robot_pose(self._pose if self._frame else r.start)

    def update_path(self) -> None:
        """Show (or remove) the red curve of ``project.path``."""
        if self.path_item is not None:
            self.gl.removeItem(self.path_item)
            self.path_item = None
        path = self.project.path
        if path is None or len(path.configurations) < 1:
            return
        self.path_item = _floor_line(path.as_array()[:, :2], 0.03, PATH_COLOR, 3.0)
        self.gl.addItem(self.path_item)

    def set_odometry_path(self, path: Path | None) -> None:
        """Show (or, with None, remove) the robot's pose as recovered from its drives' actual
        positions (forward kinematics after a script run), a cyan curve beside the red plan."""
        if self.odometry_item is not None:
            self.gl.removeItem(self.odometry_item)
            self.odometry_item = None
        self._odometry = path
        if path is None or len(path.configurations) < 2:
            return
        self.odometry_item = _floor_line(path.as_array()[:, :2], 0.05, ODOMETRY_COLOR, 2.0)
        self.gl.addItem(self.odometry_item)

    def _build_labels(self) -> None:
        for b in self.project.world.blocks:
            if len(b.points) < 3:
                continue
            cx = sum(p[0] for p in b.points) / len(b.points)
            cy = sum(p[1] for p in b.points) / len(b.points)
            item = gl.GLTextItem(pos=(cx, cy, b.height + 0.05), text=b.name, color=(255, 240, 120, 255),
                                 font=QFont("Sans", 10, QFont.Weight.Bold))
            self.label_items.append(item)
            self.gl.addItem(item)

    def set_plan(self, edges, raw_path: Path | None) -> None:
        """The last plan's tree (an (n, 2, 2) array of edges, or None) and raw path, drawn
        when their layers are on (Build RRT hands them over)."""
        for attr in ("tree_item", "raw_path_item"):
            item = getattr(self, attr)
            if item is not None:
                self.gl.removeItem(item)
                setattr(self, attr, None)
        self._tree_edges = None if edges is None else np.asarray(edges, dtype=float).reshape(-1, 2, 2)
        self._raw_path = raw_path
        if self._tree_edges is not None and len(self._tree_edges):
            self.tree_item = _floor_line(self._tree_edges.reshape(-1, 2), 0.015, TREE_COLOR, 1.0, mode="lines",
                                         antialias=False)
            self.gl.addItem(self.tree_item)
        if raw_path is not None and len(raw_path.configurations) >= 2:
            self.raw_path_item = _floor_line(raw_path.as_array()[:, :2], 0.025, RAW_PATH_COLOR, 1.5)
            self.gl.addItem(self.raw_path_item)
        self._apply_layers()

    # ------------------------------------------------------------------ layers and views
    def layer_items(self, name: str) -> list:
        """The scene items of one display layer (see LAYERS)."""
        one = {"path": self.path_item, "raw_path": self.raw_path_item, "tree": self.tree_item,
               "odometry": self.odometry_item, "grid": self.grid_item, "wall": self.wall_item}
        if name == "labels":
            return list(self.label_items)
        if name == "odometry":
            return [i for i in (self.odometry_item, self.live_item) if i is not None]
        if name == "scan":
            return [i for i in (self.scan_item, self.scan_hits_item) if i is not None]
        item = one[name]
        return [item] if item is not None else []

    def layer_visible(self, name: str) -> bool:
        return self._layers[name]

    def set_layer_visible(self, name: str, on: bool) -> None:
        if name not in LAYERS:
            raise KeyError(name)
        self._layers[name] = bool(on)
        if name == "scan":
            self._draw_scan()
        self._apply_layers()

    def _apply_layers(self) -> None:
        for name, on in self._layers.items():
            for item in self.layer_items(name):
                item.setVisible(on)
        self.gl.update()

    def top_view(self) -> None:
        """Look straight down on the whole world with nearly parallel rays (a plan view)."""
        pts = list(self.project.world.wall.points) or [(0.0, 0.0), (10.0, 8.0)]
        xs, ys = [q[0] for q in pts], [q[1] for q in pts]
        cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
        aspect = self.gl.width() / max(1, self.gl.height())
        # the field of view is horizontal: the picture's height is the width over the aspect
        fit = 1.06 * max(max(xs) - min(xs), (max(ys) - min(ys)) * aspect, 1.0)
        distance = fit / (2 * math.tan(math.radians(TOP_VIEW_FOV) / 2))
        self.set_auto_rotate(False)
        self.gl.setCameraParams(center=QVector3D(cx, cy, 0.0), distance=distance, elevation=90, azimuth=-90,
                                fov=TOP_VIEW_FOV)

    def set_camera(self, cam: dict) -> None:
        """Put the camera where :meth:`camera` said it was (e.g. a saved camera)."""
        c = cam["center"]
        self.set_auto_rotate(False)
        self.gl.setCameraParams(center=QVector3D(*c), distance=float(cam["distance"]),
                                elevation=float(cam["elevation"]), azimuth=float(cam["azimuth"]),
                                fov=float(cam.get("fov", DEFAULT_FOV)))

    # ------------------------------------------------------------------ live pose from the drives
    def clear_live(self) -> None:
        """Forget the live track (a new run starts)."""
        if self.live_item is not None:
            self.gl.removeItem(self.live_item)
            self.live_item = None
        self._live: list[tuple[float, float]] = []
        self._live_deviation: float | None = None
        self._update_overlay()

    def add_live_pose(self, pose: Pose, deviation: float = float("nan")) -> None:
        """The robot where its drives say it is now: move it and extend the live track (drawn
        beside the planned path; ``deviation`` [m] from it goes into the overlay)."""
        live = getattr(self, "_live", None)
        if live is None:
            self._live = live = []
        live.append((pose.x, pose.y))
        self._live_deviation = deviation if deviation == deviation else None
        self.live_updates = getattr(self, "live_updates", 0) + 1
        self._draw_live()
        self.set_robot_pose(pose)

    def _draw_live(self) -> None:
        live = getattr(self, "_live", None) or []
        if len(live) < 2:
            return
        if self.live_item is None:
            self.live_item = _floor_line(live, 0.06, LIVE_COLOR, 3.0)
            self.live_item.setVisible(self._layers["odometry"])
            self.gl.addItem(self.live_item)
        else:
            self.live_item.setData(pos=_floor_pos(live, 0.06))

    def preview_marker(self, which: str, pose: Pose) -> None:
        """Show the start / goal marker at ``pose`` while the pose tool drags (the model keeps
        its pose until the release)."""
        item = self.start_item if which == "start" else self.goal_item
        if item is None:
            return
        o = getattr(self.project.robot, which)
        item.resetTransform()
        item.translate(-o.x, -o.y, 0.0)
        item.rotate(math.degrees(pose.theta - o.theta), 0, 0, 1)
        item.translate(pose.x, pose.y, 0.0)

    def live_track(self) -> list[tuple[float, float]]:
        return list(getattr(self, "_live", []))

    # ------------------------------------------------------------------ robot and overlay
    def robot_pose(self) -> Pose:
        return self._pose

    def set_robot_pose(self, pose: Pose) -> None:
        self._pose = Pose(pose.x, pose.y, pose.theta)
        if self.robot_item is not None:
            self.robot_item.resetTransform()
            self.robot_item.rotate(math.degrees(pose.theta), 0, 0, 1)
            self.robot_item.translate(pose.x, pose.y, 0.0)
        self._draw_scan()
        self._update_overlay()

    def _draw_scan(self) -> None:
        """The "scan" layer: what the simulated range sensor sees from the robot's pose in the real
        world (every block, ``known="false"`` ones too); cast only while the layer is shown."""
        if not self._layers.get("scan") or len(self.project.world.wall.points) < 3:
            return
        if self._scan_world is None:
            self._scan_world = SegmentWorld.from_world(self.project.world)
        scan = self.last_scan = self.sensor.scan(self._scan_world, self._pose)
        ox, oy, _ = scan.origin
        ends = scan.ray_ends()
        rays = np.empty((2 * len(ends), 3), dtype=np.float32)
        rays[0::2] = (ox, oy, SCAN_HEIGHT)
        rays[1::2, :2] = ends
        rays[1::2, 2] = SCAN_HEIGHT
        hits = scan.points()
        hits3 = np.column_stack([hits, np.full(len(hits), SCAN_HEIGHT)]).astype(np.float32) if len(hits) else np.zeros((0, 3), np.float32)
        if self.scan_item is None:
            self.scan_item = gl.GLLinePlotItem(pos=rays, mode="lines", color=SCAN_RAY_COLOR, width=1.0,
                                               antialias=False, glOptions="translucent")
            self.scan_hits_item = gl.GLScatterPlotItem(pos=hits3, color=SCAN_HIT_COLOR, size=4.0, pxMode=True)
            self.gl.addItem(self.scan_item)
            self.gl.addItem(self.scan_hits_item)
        else:
            self.scan_item.setData(pos=rays)
            self.scan_hits_item.setData(pos=hits3)

    def set_frame(self, index: int | None, count: int = 0, percent: float = 0.0, pose: Pose | None = None) -> None:
        """The simulation's current frame for the overlay (``None``: no simulation)."""
        self._frame = None if index is None else (index, count, percent)
        if pose is not None:
            self.set_robot_pose(pose)
        else:
            self._update_overlay()

    def overlay_text(self) -> str:
        p = self._pose
        lines = [f"Project: {self.project.name}",
                 f"Robot:   x = {p.x:7.3f} m   y = {p.y:7.3f} m   \u03b8 = {math.degrees(p.theta):7.2f}\u00b0"]
        dev = getattr(self, "_live_deviation", None)
        if getattr(self, "_live", None):
            lines.append("Drives:  live" + (f", {dev * 100:5.1f} cm off the plan" if dev is not None else ""))
        if self._frame is None:
            lines.append("Frame:   no path")
        else:
            i, n, pct = self._frame
            lines.append(f"Frame:   {i}/{max(n - 1, 0)}   ({pct:5.1f} %)")
        return "\n".join(lines)

    def _update_overlay(self) -> None:
        self.overlay.setText(self.overlay_text())
        self.overlay.adjustSize()

    # ------------------------------------------------------------------ display modes
    def mesh_items(self) -> list[gl.GLMeshItem]:
        return [i for i in self.gl.items if isinstance(i, gl.GLMeshItem)]

    def wireframe(self) -> bool:
        return self._wireframe

    def set_wireframe(self, on: bool) -> None:
        self._wireframe = bool(on)
        for item in self.mesh_items():
            if item.opts["drawEdges"] != self._wireframe:
                item.opts["drawEdges"] = self._wireframe
                item.opts["drawFaces"] = not self._wireframe
                item.opts["edgeColor"] = (0.9, 0.9, 0.9, 1.0) if self._wireframe else EDGE_COLOR
                item.meshDataChanged()
        if self.floor_item is not None:
            # hidden: its triangulation's corner-to-corner diagonal is no edge of the world and
            # looks like a path; the grid and the wall's edges show the floor
            self.floor_item.setVisible(not self._wireframe)
        self.gl.update()

    def auto_rotate(self) -> bool:
        return self._auto_rotate

    def set_auto_rotate(self, on: bool) -> None:
        on = bool(on)
        if on:
            self._rotate_timer.start()
        else:
            self._rotate_timer.stop()
        if on != self._auto_rotate:
            self._auto_rotate = on
            self.autoRotateChanged.emit(on)

    def _rotate_step(self) -> None:
        self.gl.orbit(0.4, 0)

    def camera(self) -> dict:
        o = self.gl.opts
        c = o["center"]
        return {"center": (c.x(), c.y(), c.z()), "distance": o["distance"], "elevation": o["elevation"],
                "azimuth": o["azimuth"], "fov": o["fov"]}

    def _world_extent(self) -> tuple[float, float, float]:
        pts = list(self.project.world.wall.points) or [(0.0, 0.0), (10.0, 8.0)]
        xs = [q[0] for q in pts]
        ys = [q[1] for q in pts]
        return (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2, max(max(xs) - min(xs), max(ys) - min(ys), 1.0)

    def reset_camera(self) -> None:
        cx, cy, extent = self._world_extent()
        self.gl.opts["fov"] = DEFAULT_FOV
        # pyqtgraph's field of view is horizontal: a wide view needs more distance to fit the height
        aspect = self.gl.width() / max(1, self.gl.height())
        distance = extent * max(1.35, 0.88 * aspect)
        self.gl.setCameraPosition(pos=QVector3D(cx, cy, 0.0), distance=distance, elevation=38, azimuth=-75)

    def zoom(self, factor: float) -> None:
        self.gl.opts["distance"] = max(0.2, self.gl.opts["distance"] * factor)
        self.gl.update()

    def zoom_in(self) -> None:
        self.zoom(1 / 1.2)

    def zoom_out(self) -> None:
        self.zoom(1.2)

    # ------------------------------------------------------------------ OpenGL facts
    def gl_info(self) -> dict[str, str]:
        """OpenGL vendor, renderer, version and shading language of the view's context."""
        from OpenGL import GL

        if self.gl.context() is None or not self.gl.isValid():
            return {"OpenGL": "no context yet (the view has not been shown)"}
        self.gl.makeCurrent()
        try:
            out = {}
            for key, enum in (("OpenGL vendor", GL.GL_VENDOR), ("OpenGL renderer", GL.GL_RENDERER),
                              ("OpenGL version", GL.GL_VERSION),
                              ("GLSL version", GL.GL_SHADING_LANGUAGE_VERSION)):
                try:
                    v = GL.glGetString(enum)
                    out[key] = v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
                except Exception as e:  # pragma: no cover - driver specific
                    out[key] = f"unavailable ({e})"
            fmt = self.gl.format()
            out["Context profile"] = f"{fmt.majorVersion()}.{fmt.minorVersion()} {fmt.profile().name}"
            return out
        finally:
            self.gl.doneCurrent()
