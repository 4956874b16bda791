"""The pseudo-3D view of the open project (pyqtgraph's OpenGL ``GLViewWidget``).

What it shows, all built from the model in ``engine.project``:

- the floor: the wall polygon, textured where ``resources.xml`` maps a texture to ``floor``,
  else in the floor material's colour;
- the wall: a band extruded to the wall's height along the wall polygon's boundary;
- every block extruded from its polygon to its height: ONE ``GLMeshItem`` per block
  (``view.block_items[i]`` belongs to ``world.blocks[i]``); for big worlds the blocks are also
  drawn as one merged mesh (``merge_threshold``) and the per-block items stay addressable, hidden
  (made when asked for), and the blocks get no labels;
- the robot: its footprint extruded to ``robot.height`` (with a heading arrow on top) or the
  mesh model mapped to it (OBJ/STL via trimesh);
- start and goal markers, the planned path as a red curve;
- an overlay with the project's name, the robot's position and heading and the simulation
  frame ``i/N`` and percent.

A world of more than ``sync_vertices`` vertices is built off the GUI thread with a progress bar
and Cancel (``app/scene_build.py``): the window never waits for the triangulations.  The camera
and display modes are in ``app/view3d_camera.py``, the robot's pose, live track, scan and overlay
in ``app/view3d_live.py``, the GL widget in ``app/gl_view.py``.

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
from PySide6.QtGui import QFont, QImage
from PySide6.QtWidgets import QVBoxLayout, QWidget

from core.session.engine import MobileRobotEngine
from core.world.model import Path, Pose, Project
from core.drive.sensing import RangeSensor, Scan, SegmentWorld

from . import messages, scene
from .scene_build import BuildProgress, SceneBuild
from .view3d_camera import CameraMixin
from .view3d_live import LiveMixin
from .gl_view import FlatMeshItem, GLView, LabelsItem, floor_line as _floor_line, image_to_array, mesh_item as _mesh_item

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
#: the layers the display panel switches: name -> label
LAYERS = {"path": "Path", "raw_path": "Raw path", "tree": "RRT tree", "odometry": "Odometry track",
          "labels": "Labels", "grid": "Grid", "wall": "Wall", "scan": "Sensor scan"}
BACKGROUND = (38, 42, 50)

MAX_TEXTURE = 1024


class _LazyBlockItems(list):
    """``View3D.block_items`` of a merged world: item i (hidden, not in the scene) is made from
    block i's mesh the first time it is asked for."""

    def __init__(self, blocks, meshes):
        super().__init__([None] * len(meshes))
        self._blocks, self._meshes = blocks, meshes

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        item = super().__getitem__(i)
        if item is None:
            b = self._blocks[i]
            item = _mesh_item(self._meshes[i], visible=False, translucent=not b.known)
            item.block_name = b.name  # type: ignore[attr-defined]
            item.block_known = b.known  # type: ignore[attr-defined]
            super().__setitem__(i, item)
        return item

    def __iter__(self):
        return (self[i] for i in range(len(self)))


class View3D(CameraMixin, LiveMixin, QWidget):
    """The 3D scene of ``engine.project``; call :meth:`rebuild` after the project changed."""

    #: the camera went manual (mouse or key input, or :meth:`set_auto_rotate(False)`)
    autoRotateChanged = Signal(bool)
    #: the scene was (re)built from the model
    built = Signal()
    #: a build off the GUI thread was cancelled (or failed): see ``problems``
    buildCancelled = Signal()

    def __init__(self, engine: MobileRobotEngine | None = None, parent: QWidget | None = None, *,
                 merge_threshold: int = 40, auto_rotate: bool = True, sync_vertices: int = 6000,
                 legacy_draw: bool = False, flat_blocks: bool = True):
        super().__init__(parent)
        self.engine = engine or MobileRobotEngine()
        self.merge_threshold = merge_threshold
        #: draw as before the frame-rate work (kept for ``bench/bench_view_fps.py``'s side-by-side run):
        #: a GLTextItem per label, every outline edge, no back-face culling
        self.legacy_draw = legacy_draw
        #: merged blocks as one shared-vertex mesh whose faces facing away are left out of a frame
        #: (``app.scene.FlatMesh``, ``app.gl_view.FlatMeshItem``); False: one colour per face, three
        #: vertices each, all drawn (the drawing before, kept for the side-by-side benchmark)
        self.flat_blocks = flat_blocks and not legacy_draw
        #: worlds of at most this many vertices are built at once; bigger ones off the GUI thread
        self.sync_vertices = sync_vertices
        self._build: SceneBuild | None = None
        self.last_build: SceneBuild | None = None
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
        self.progress = BuildProgress(self.gl)
        self.progress.move(QPoint(10, 90))
        self.progress.cancel_button.clicked.connect(self.cancel_build)

        # scene items (None until built)
        self.floor_item: gl.GLGraphicsItem | None = None
        self.grid_item: gl.GLGridItem | None = None
        self.wall_item: gl.GLMeshItem | None = None
        self.block_items: list[gl.GLMeshItem] = []
        self.merged_blocks_item: gl.GLMeshItem | None = None
        self.outline_kind = "all"  # which block edges are drawn (app.scene.OUTLINE_BUDGET)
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
        problems met, e.g. a texture or model named in resources.xml but not in the project.

        A world of more than ``sync_vertices`` vertices is built off the GUI thread: this
        returns at once with the floor, robot, markers and path drawn, a progress bar and
        Cancel over the view, and the wall and blocks come (``built``) when their meshes are
        ready; ``building()`` says whether that is under way."""
        self.cancel_build(quiet=True)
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
        world = self.project.world
        textured = self._build_floor()
        args = dict(wall_rgba=self._color("wall", world.wall.material, WALL_DEFAULT),
                    block_rgbas=[self._block_color(b) for b in world.blocks],
                    floor_rgba=None if textured else self._color("floor", None, FLOOR_DEFAULT),
                    merge=len(world.blocks) > self.merge_threshold,
                    outline_budget=None if self.legacy_draw else scene.OUTLINE_BUDGET,
                    flat_blocks=self.flat_blocks)
        self._build_markers()
        self._build_robot()
        self.update_path()
        self.set_odometry_path(self._odometry)
        self.set_plan(self._tree_edges, self._raw_path)
        self._draw_live()
        self._draw_scan()
        if reset_camera:
            self.reset_camera()
        if world.vertex_count() <= self.sync_vertices:
            self._install(scene.world_meshes(world, **args))
            return self.problems
        job = self._build = self.last_build = SceneBuild(world, self, **args)
        job.progress.connect(lambda done, total, job=job: self._on_progress(job, done, total))
        job.finished.connect(lambda result, job=job: self._on_built(job, result))
        self.progress.show_progress(0, 1, len(world.blocks))
        job.start()
        return self.problems

    def building(self) -> bool:
        """Is a scene build running off the GUI thread?"""
        return self._build is not None

    def cancel_build(self, *, quiet: bool = False) -> None:
        """Stop the running build (the Cancel button): the wall and the blocks are not drawn
        until the next rebuild (View → Refresh scene)."""
        job, self._build = self._build, None
        if job is None:
            return
        job.cancel()
        self.progress.hide()
        if not quiet:
            self.problems.append("the scene's build was cancelled: the wall and the blocks are not drawn "
                                 "(View → Refresh scene builds them again)")
            self.buildCancelled.emit()

    def _on_progress(self, job: SceneBuild, done: int, total: int) -> None:
        if job is self._build:
            self.progress.show_progress(done, total, len(self.project.world.blocks))

    def _on_built(self, job: SceneBuild, result) -> None:
        if job is not self._build:
            return  # cancelled or replaced by a newer build
        self._build = None
        self.progress.hide()
        if isinstance(result, Exception):
            self.problems.append(f"the scene cannot be drawn: {result}")
            self.buildCancelled.emit()
            return
        self._install(result)

    def _block_color(self, b) -> tuple:
        rgba = self._color("block", b.material, BLOCK_DEFAULT)
        return (*rgba[:3], UNKNOWN_BLOCK_ALPHA) if not b.known else rgba

    def _install(self, m: scene.WorldMeshes) -> None:
        """The GL items of the finished meshes (GUI thread)."""
        world = self.project.world
        self.problems.extend(m.problems)
        if m.floor is not None:
            self.floor_item = _mesh_item(m.floor)
            self.gl.addItem(self.floor_item)
        cull = not self.legacy_draw
        self.outline_kind = m.outline_kind
        if m.wall is not None:
            self.wall_item = _mesh_item(m.wall, cull=cull)
            self.gl.addItem(self.wall_item)
        if m.merged is not None or m.flat is not None:
            # the per-block items stay addressable but are made only when asked for (hidden):
            # tens of thousands of GL items would cost seconds here and every frame
            self.block_items = _LazyBlockItems(world.blocks, m.blocks)
            self.merged_blocks_item = (FlatMeshItem(m.flat, cull=cull) if m.flat is not None
                                       else _mesh_item(m.merged, cull=cull))
            self.gl.addItem(self.merged_blocks_item)
        else:
            for b, mesh in zip(world.blocks, m.blocks):
                item = _mesh_item(mesh, translucent=not b.known, cull=cull)
                item.block_name = b.name  # type: ignore[attr-defined]
                item.block_known = b.known  # type: ignore[attr-defined]
                self.block_items.append(item)
                self.gl.addItem(item)
            self._build_labels()  # a label per block: only for worlds small enough to read them
        if len(m.outline):
            self.outline_item = gl.GLLinePlotItem(pos=m.outline.astype(np.float32), mode="lines",
                                                  color=(0.08, 0.1, 0.15, 1.0), width=1.0, antialias=False,
                                                  glOptions="opaque")
            self.gl.addItem(self.outline_item)
        self.set_wireframe(self._wireframe)
        self._apply_layers()
        self.build_count += 1
        self.built.emit()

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

    def _build_floor(self) -> bool:
        """The floor's texture (when one is mapped and readable) and the grid; True when the
        floor is textured (else its flat mesh comes with the world's meshes)."""
        p = self.project
        pts = p.world.wall.points
        if len(pts) < 3:
            return False
        xs, ys = [q[0] for q in pts], [q[1] for q in pts]
        x0, y0, x1, y1 = min(xs), min(ys), max(xs), max(ys)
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
                self.floor_item = self._texture_item(img, scene._as_polygon(pts))
                self.gl.addItem(self.floor_item)
        grid = gl.GLGridItem(color=(0, 0, 0, 40))
        grid.setSize(x=math.ceil(x1 - x0), y=math.ceil(y1 - y0))
        grid.setSpacing(1, 1)
        grid.translate(x0 + math.ceil(x1 - x0) / 2, y0 + math.ceil(y1 - y0) / 2, 0.002)
        self.grid_item = grid
        self.gl.addItem(grid)
        return self.floor_item is not None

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
        """The blocks' names over their roofs: one :class:`LabelsItem` for all of them."""
        points, texts = [], []
        for b in self.project.world.blocks:
            if len(b.points) < 3:
                continue
            cx = sum(p[0] for p in b.points) / len(b.points)
            cy = sum(p[1] for p in b.points) / len(b.points)
            if self.legacy_draw:
                item = gl.GLTextItem(pos=(cx, cy, b.height + 0.05), text=b.name, color=(255, 240, 120, 255),
                                     font=QFont("Sans", 10, QFont.Weight.Bold))
                self.label_items.append(item)
                self.gl.addItem(item)
                continue
            points.append((cx, cy, b.height + 0.05))
            texts.append(b.name)
        if texts:
            item = LabelsItem(points, texts)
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
