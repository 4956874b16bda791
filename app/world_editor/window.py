"""``WorldEditor``: the thesis's *World editor* window (its figure 29).

Edit the wall, the blocks, the robot's footprint and its start and goal poses in real-world
coordinates (metres, y up).  The editor works on a copy of the engine's project; *Apply* puts
the edited world and robot into the engine (``engine.set_project``), *Save* also writes the file
(``engine.save``), so the studio's other windows refresh from the engine's events.
"""
from __future__ import annotations

import copy
import math

from PySide6.QtCore import QPointF, QRectF, Qt, QTimer
from PySide6.QtGui import QAction, QColor, QFont, QKeySequence, QTransform, QUndoStack
from PySide6.QtWidgets import (
    QAbstractItemView, QDockWidget, QFileDialog, QGraphicsItem, QGraphicsPolygonItem, QGraphicsScene,
    QGraphicsSimpleTextItem, QGridLayout, QLabel, QListWidget, QMainWindow, QMenu, QMessageBox, QToolBar, QUndoView,
    QWidget,
)

from core.world import geometry as geo
from core.motion.collision import ConfigurationChecker
from core.world.model import Block, Pose, Wall

from ..window_state import fit_to_screen, restore_state, save_state, settings_for
from .. import messages
from ..bridge import bridge_for
from .document import (
    GOAL, ROBOT, START, AddBlockEdit, EditCommand, EditorDocument, PointsEdit, PoseEdit, RemoveBlockEdit,
    frame, pose_transform, transformed,
)
from .panel import ObjectPanel, spin_box
from .items import (
    SELECT_COLOR, cosmetic, qpolygon,
    GOAL_COLOR, START_COLOR, Z_BLOCK, Z_HANDLE, Z_MARKER, Z_WALL, HandleItem, PoseMarker,
    SelectionOverlay, ShapeItem,
)
from .shapes import SHAPES, ShapeDialog
from .view import RULER, EditorView, Ruler

DEFAULT_BLOCK = QColor("#4f7fbf")
#: alpha (0-255) of a block with known="false": drawn see-through, as in the 3D view
UNKNOWN_BLOCK_ALPHA = 90
DEFAULT_WALL = QColor("#6b665c")
DEFAULT_FLOOR = QColor("#e4e2da")


class WorldEditor(QMainWindow):
    """The World editor window over ``engine`` (a :class:`core.session.engine.MobileRobotEngine`)."""

    def __init__(self, engine, parent=None):
        super().__init__(parent)
        self.engine = engine
        self.setWindowTitle("World editor")
        self.setObjectName("WorldEditor")
        self.settings = settings_for(parent)
        fit_to_screen(self, 1280, 820)
        self.grid_step = 0.1
        self.snap_on = False
        self.selected = None
        self.vertex_mode = False
        self.selected_vertex: int | None = None
        self.last_message = ""
        self.last_warning = ""  # the last "outside the wall" warning (empty: none)
        self.last_cursor: QPointF | None = None
        self._checker = None
        self._fitted = False
        self._applied = None
        self._block_items: dict[int, ShapeItem] = {}
        self.placing = None  # (kind, sizes, height) while a new shape waits for its click
        self.ghost = None

        self.stack = QUndoStack(self)
        self.stack.cleanChanged.connect(self._update_title)
        self.scene = QGraphicsScene(self)
        self.scene.setItemIndexMethod(QGraphicsScene.ItemIndexMethod.BspTreeIndex)
        self.view = EditorView(self.scene, self)
        self.overlay = SelectionOverlay(self.scene)
        self.hruler = Ruler(self.view, Qt.Orientation.Horizontal)
        self.vruler = Ruler(self.view, Qt.Orientation.Vertical)
        corner = QLabel("m")
        corner.setAlignment(Qt.AlignmentFlag.AlignCenter)
        corner.setFixedSize(RULER, RULER)
        corner.setStyleSheet("background: #e4e1d8; color: #5a5850; font-size: 9px")
        central = QWidget()
        grid = QGridLayout(central)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.setSpacing(0)
        grid.addWidget(corner, 0, 0)
        grid.addWidget(self.hruler, 0, 1)
        grid.addWidget(self.vruler, 1, 0)
        grid.addWidget(self.view, 1, 1)
        self.setCentralWidget(central)
        self.view.cursorMoved.connect(self._cursor_moved)
        self.view.viewChanged.connect(self._view_changed)

        self.panel = ObjectPanel(self)
        dock = QDockWidget("Object", self)
        dock.setObjectName("object-panel")
        self.panel.setMaximumWidth(330)
        dock.setWidget(self.panel)
        dock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        self.objects = QListWidget()
        self.objects.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.objects.currentRowChanged.connect(self._list_selected)
        self.objects.setUniformItemSizes(True)
        ldock = QDockWidget("Objects", self)
        ldock.setObjectName("object-list")
        ldock.setWidget(self.objects)
        ldock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, ldock)
        self.history = QUndoView(self.stack)
        self.history.setEmptyLabel("(opened)")
        hdock = QDockWidget("History", self)
        hdock.setObjectName("history")
        hdock.setWidget(self.history)
        hdock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
        self.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, hdock)
        self.splitDockWidget(ldock, hdock, Qt.Orientation.Vertical)
        self.resizeDocks([ldock], [170], Qt.Orientation.Horizontal)
        self.resizeDocks([ldock, hdock], [500, 200], Qt.Orientation.Vertical)

        self.cursor_label = QLabel()
        self.cursor_label.setMinimumWidth(190)
        self.dims_label = QLabel()
        self.zoom_label = QLabel()
        sb = self.statusBar()
        sb.addPermanentWidget(self.dims_label)
        sb.addPermanentWidget(self.cursor_label)
        sb.addPermanentWidget(self.zoom_label)

        self._build_actions()
        self.show_names = len(engine.world.blocks) <= 300
        self.act_names.blockSignals(True)
        self.act_names.setChecked(self.show_names)
        self.act_names.blockSignals(False)
        self.doc = EditorDocument(engine.project.copy())
        self.doc.subscribe(self._doc_changed)
        self._base = engine.project
        self._build_scene()
        self.bridge = bridge_for(engine)
        self.bridge.changed.connect(self._engine_event)
        self._update_title()
        restore_state(self, "world_editor", self.settings)

    # ================================================================== actions
    def _act(self, text, slot, shortcut=None, tip=None, checkable=False) -> QAction:
        a = QAction(text, self)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setToolTip(tip or text)
        a.setStatusTip(tip or text)
        a.setCheckable(checkable)
        if checkable:
            a.toggled.connect(slot)
        else:
            a.triggered.connect(slot)
        self.addAction(a)
        return a

    def _build_actions(self) -> None:
        self.act_save = self._act("Save", self.save, QKeySequence.StandardKey.Save,
                                  "Put the edits into the project and write the file (Ctrl+S)")
        self.act_apply = self._act("Apply", self.apply, "Ctrl+Return",
                                   "Put the edits into the studio's project without writing the file")
        # fixed texts (the toolbar does not jump); the tool tip names the edit
        self.act_undo = self._act("Undo", self.stack.undo, QKeySequence.StandardKey.Undo)
        self.act_redo = self._act("Redo", self.stack.redo, QKeySequence.StandardKey.Redo)
        self.act_redo.setShortcuts([QKeySequence.StandardKey.Redo, QKeySequence("Ctrl+Y")])
        self.act_undo.setEnabled(False)
        self.act_redo.setEnabled(False)
        self.stack.canUndoChanged.connect(self.act_undo.setEnabled)
        self.stack.canRedoChanged.connect(self.act_redo.setEnabled)
        self.stack.undoTextChanged.connect(lambda t: self.act_undo.setToolTip(f"Undo {t} (Ctrl+Z)" if t else "Undo"))
        self.stack.redoTextChanged.connect(lambda t: self.act_redo.setToolTip(f"Redo {t} (Ctrl+Shift+Z)" if t else "Redo"))
        self.act_delete = self._act("Delete", self.delete_pressed, None,
                                    "Delete the selected block (or the selected point in point mode) (Del)")
        self.act_duplicate = self._act("Duplicate", self.duplicate, "Ctrl+D", "Duplicate the selected block (Ctrl+D)")
        self.act_points = self._act("Edit points", self.set_vertex_mode, None,
                                    "Edit the selected polygon's points: drag a point, double-click an edge to add one, "
                                    "Del or right-click to remove one (V)", checkable=True)
        self.act_robot = self._act("Robot shape", lambda: (self.select(ROBOT), self.set_vertex_mode(True)), None,
                                   "Edit the robot's footprint (shown at the start pose)")
        self.act_snap = self._act("Snap to grid", self._set_snap, None, "Snap positions to the grid, angles to 15°",
                                  checkable=True)
        self.act_zoom_in = self._act("Zoom in", lambda: self.view.zoom(1.25), QKeySequence.StandardKey.ZoomIn)
        self.act_zoom_out = self._act("Zoom out", lambda: self.view.zoom(0.8), QKeySequence.StandardKey.ZoomOut)
        self.act_fit = self._act("Fit", self.fit_world, "Ctrl+0", "Show the whole world (0)")
        self.act_names = self._act("Block names", self.set_show_names, None, "Show the blocks' names on the canvas",
                                   checkable=True)
        self.act_revert = self._act("Revert", self.revert, None, "Drop the edits and reload the studio's project")
        self.act_close = self._act("Close", self.close, QKeySequence.StandardKey.Close)
        self.act_import = self._act("Import map\u2026", self.import_map, None,
                                    "The world from a ROS occupancy map (.yaml) or a DXF floor plan (.dxf)")

        tb = QToolBar("Main tools", self)
        tb.setObjectName("main-tools")
        tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        for a in (self.act_save, self.act_apply, None, self.act_undo, self.act_redo, None, self.act_zoom_in,
                  self.act_zoom_out, self.act_fit, None, self.act_snap):
            tb.addSeparator() if a is None else tb.addAction(a)
        self.grid_input = spin_box(0.001, 100, 3, " m", 0.05)
        self.grid_input.setValue(self.grid_step)
        self.grid_input.setToolTip("Grid step")
        self.grid_input.valueChanged.connect(self._set_grid)
        tb.addWidget(self.grid_input)
        self.addToolBar(tb)

        tb2 = QToolBar("Transform", self)
        tb2.setObjectName("transform")
        tb2.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        for a in (self.act_points, self.act_robot, self.act_duplicate, self.act_delete):
            tb2.addAction(a)
        self.addToolBar(tb2)

        self.addToolBarBreak()
        tb3 = QToolBar("Insert", self)
        tb3.setObjectName("insert")
        tb3.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        tb3.addWidget(QLabel(" Insert: "))
        self.insert_actions = {}
        for key, kind in SHAPES.items():
            a = self._act(kind.title, lambda checked=False, k=key: self.ask_and_insert(k), None,
                          f"Insert a {kind.title.lower()} at the cursor (sizes asked)")
            tb3.addAction(a)
            self.insert_actions[key] = a
        self.addToolBar(tb3)

        m = self.menuBar().addMenu("&World")
        for a in (self.act_apply, self.act_save, self.act_revert, None, self.act_import, None, self.act_close):
            m.addSeparator() if a is None else m.addAction(a)
        m = self.menuBar().addMenu("&Edit")
        for a in (self.act_undo, self.act_redo, None, self.act_points, self.act_robot, self.act_duplicate,
                  self.act_delete, None, self.act_snap):
            m.addSeparator() if a is None else m.addAction(a)
        m = self.menuBar().addMenu("&Insert")
        for a in self.insert_actions.values():
            m.addAction(a)
        m = self.menuBar().addMenu("&View")
        for a in (self.act_zoom_in, self.act_zoom_out, self.act_fit, None, self.act_names):
            m.addSeparator() if a is None else m.addAction(a)

    # ================================================================== scene
    def _colors(self, kind: str, own: str | None, default: QColor) -> QColor:
        m = self.doc.project.resources.material_for(kind, own)
        if m is None:
            return QColor(default)
        c = QColor(m.color[:7])
        return c if c.isValid() else QColor(default)

    def _build_scene(self) -> None:
        self.cancel_placing()
        self.overlay.clear()
        self.scene.clear()
        self.overlay = SelectionOverlay(self.scene)
        self._block_items.clear()
        self.selected = None
        self.selected_vertex = None
        self._checker = None
        doc = self.doc
        wall = doc.world.wall
        floor = self._colors("floor", None, DEFAULT_FLOOR)
        floor.setAlpha(215)  # the grid shows through
        self.wall_item = ShapeItem(wall, wall.points, floor, self._colors("wall", wall.material, DEFAULT_WALL).darker(140),
                                   Z_WALL)
        self.scene.addItem(self.wall_item)
        for b in doc.world.blocks:
            self._add_block_item(b)
        self.markers = {}
        self.knobs = {}
        self.labels = {}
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
        self._place_pose_extras(START)
        self._place_pose_extras(GOAL)
        self._update_validity()
        self._update_scene_rect()
        self._rebuild_list()
        self.panel.refresh()
        self._update_status()

    def _block_colors(self, b: Block) -> tuple[QColor, QColor]:
        """Fill and outline of a block: its material's colour; see-through when ``known="false"``."""
        c = self._colors("block", b.material, DEFAULT_BLOCK)
        outline = c.darker(150)
        if not b.known:
            c = QColor(c)
            c.setAlpha(UNKNOWN_BLOCK_ALPHA)
        return c, outline

    def _add_block_item(self, b: Block) -> ShapeItem:
        fill, outline = self._block_colors(b)
        it = ShapeItem(b, b.points, fill, outline, Z_BLOCK)
        self.scene.addItem(it)
        self._block_items[id(b)] = it
        if self.show_names:
            it.set_label(b.name, b.points)
        return it

    def set_show_names(self, on: bool) -> None:
        """Show the blocks' names on the canvas (off by default for big worlds)."""
        self.show_names = bool(on)
        if self.act_names.isChecked() != self.show_names:
            self.act_names.setChecked(self.show_names)
        for b in self.doc.world.blocks:
            it = self._block_items.get(id(b))
            if it is not None:
                it.set_label(b.name if on else None, b.points)

    def import_map(self, path: str | None = None) -> bool:
        """World \u2192 Import map\u2026 (``app/world_editor/import_dialog.py``)."""
        from .import_dialog import open_import_dialog

        return open_import_dialog(self, path)

    def revert(self) -> None:
        """Drop the edits and start again from the studio's project."""
        if self.modified and not self.confirm("Revert", "Drop every edit not applied and reload the studio's project?"):
            return
        self.reload()

    def _place_pose_extras(self, which: str) -> None:
        m = self.markers[which]
        self.knobs[which].setPos(m.knob_pos())
        self.labels[which].setPos(m.mapToScene(QPointF(0, 0)))

    def _update_scene_rect(self) -> None:
        x0, y0, x1, y1 = self.doc.world.bounds()
        for which in (START, GOAL):
            p = self.doc.pose(which)
            x0, y0, x1, y1 = min(x0, p.x), min(y0, p.y), max(x1, p.x), max(y1, p.y)
        m = max(x1 - x0, y1 - y0, 1.0)
        r = QRectF(x0 - m, y0 - m, (x1 - x0) + 2 * m, (y1 - y0) + 2 * m)
        cur = self.scene.sceneRect()
        if not cur.contains(r):
            self.scene.setSceneRect(r.united(cur) if self._fitted else r)

    def item_for(self, target):
        if target is None:
            return None
        if target is self.doc.world.wall:
            return self.wall_item
        if target == ROBOT:
            return self.markers[START]
        if target in (START, GOAL):
            return self.markers[target]
        return self._block_items.get(id(target))

    def world_points(self, target):
        pts = self.doc.points(target)
        if target == ROBOT:
            return transformed(pts, frame(self.doc, ROBOT))
        return pts

    def fit_world(self) -> None:
        x0, y0, x1, y1 = geo.bounds(self.doc.world.wall.points)
        self.view.fit(QRectF(x0, y0, x1 - x0, y1 - y0))
        self._fitted = True

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if not self._fitted:
            QTimer.singleShot(0, self.fit_world)
            self.fit_world()

    # ================================================================== selection
    def select(self, target) -> None:
        if target is not None and not self.doc.contains(target):
            target = None
        old = self.selected
        if old is not target or target is None:
            it = self.item_for(old) if old is not None and self.doc.contains(old) else None
            if isinstance(it, ShapeItem):
                it.set_selected(False)
            for m in self.markers.values():
                m.set_highlight(False)
        self.selected = target
        if old is not target:
            self.selected_vertex = None
        it = self.item_for(target)
        if isinstance(it, ShapeItem):
            it.set_selected(True)
        elif target in (START, GOAL, ROBOT):
            self.markers[START if target == ROBOT else target].set_highlight(True)
        if target is None or target in (START, GOAL):
            if self.vertex_mode:
                self.set_vertex_mode(False)
        self.refresh_overlay()
        self._sync_list()
        self.panel.refresh()
        self._update_status()

    def set_vertex_mode(self, on: bool) -> None:
        on = bool(on) and self.selected is not None and self.selected not in (START, GOAL)
        self.vertex_mode = on
        if self.act_points.isChecked() != on:
            self.act_points.blockSignals(True)
            self.act_points.setChecked(on)
            self.act_points.blockSignals(False)
        if not on:
            self.selected_vertex = None
        self.refresh_overlay()
        self._update_status()

    def set_selected_vertex(self, i: int | None, from_panel: bool = False) -> None:
        self.selected_vertex = i
        self.overlay.highlight(i)
        if not from_panel:
            self.panel.refresh()

    def refresh_overlay(self) -> None:
        t = self.selected
        if t is None or t in (START, GOAL) or not self.doc.contains(t):
            self.overlay.clear()
            return
        self.overlay.show(self.world_points(t), vertex_mode=self.vertex_mode, box=True, pixel=self.view.pixel())
        if self.selected_vertex is not None:
            self.overlay.highlight(self.selected_vertex)

    def _rebuild_list(self) -> None:
        self.objects.blockSignals(True)
        self.objects.clear()
        self.objects.addItem("Wall" + (f" ({self.doc.world.wall.name})" if self.doc.world.wall.name else ""))
        self.objects.addItem("Robot shape")
        self.objects.addItem("Start")
        self.objects.addItem("Goal")
        self.objects.addItems([b.name or f"(block {i + 1})" for i, b in enumerate(self.doc.world.blocks)])
        self.objects.blockSignals(False)
        self._sync_list()

    def _row_of(self, target) -> int:
        if target is None:
            return -1
        if target is self.doc.world.wall:
            return 0
        if target == ROBOT:
            return 1
        if target == START:
            return 2
        if target == GOAL:
            return 3
        i = self.doc.block_index(target)
        return 4 + i if i >= 0 else -1

    def _sync_list(self) -> None:
        self.objects.blockSignals(True)
        row = self._row_of(self.selected)
        self.objects.setCurrentRow(row)
        if row >= 0:
            self.objects.scrollToItem(self.objects.item(row))
        self.objects.blockSignals(False)

    def _list_selected(self, row: int) -> None:
        target = None
        if row == 0:
            target = self.doc.world.wall
        elif row == 1:
            target = ROBOT
        elif row == 2:
            target = START
        elif row == 3:
            target = GOAL
        elif row >= 4 and row - 4 < len(self.doc.world.blocks):
            target = self.doc.world.blocks[row - 4]
        self.select(target)
        if target is not None and target not in (START, GOAL):
            self._ensure_visible(target)

    def _ensure_visible(self, target) -> None:
        pts = self.world_points(target)
        x0, y0, x1, y1 = geo.bounds(pts)
        self.view.ensureVisible(QRectF(x0, y0, x1 - x0, y1 - y0), 20, 20)

    # ================================================================== snapping
    def _set_snap(self, on: bool) -> None:
        self.snap_on = bool(on)
        self.statusBar().showMessage("Snapping to the grid" if on else "Snapping off", 3000)

    def _set_grid(self, v: float) -> None:
        self.grid_step = float(v)
        self.view.viewport().update()

    def snap(self, p: QPointF) -> QPointF:
        if not self.snap_on:
            return QPointF(p)
        g = self.grid_step
        return QPointF(round(p.x() / g) * g, round(p.y() / g) * g)

    def snap_angle(self, a: float, force: bool = False) -> float:
        if self.snap_on or force:
            step = math.radians(15)
            return round(a / step) * step
        return a

    def snap_scale(self, s: float) -> float:
        return round(s / 0.05) * 0.05 if self.snap_on and abs(s) >= 0.05 else s

    # ================================================================== previews (during drags)
    def preview_transform(self, target, t) -> None:
        if target == ROBOT:
            local = self._world_to_local(ROBOT, transformed(self.world_points(ROBOT), t))
            for m in self.markers.values():
                m.set_shape(local)
        else:
            it = self.item_for(target)
            if it is not None:
                it.setTransform(t)
        self.overlay.preview(t)

    def preview_points(self, target, local_points, index: int) -> None:
        if target == ROBOT:
            for m in self.markers.values():
                m.set_shape(local_points)
        else:
            it = self.item_for(target)
            if it is not None:
                it.sync(local_points)
        p = frame(self.doc, target).map(QPointF(*local_points[index]))
        self.overlay.move_vertex(index, p)
        problem = geo.polygon_problem(local_points)
        if problem:
            self.statusBar().showMessage(f"{self.doc.label(target)}: {problem} (will be refused)", 2000)

    def preview_pose(self, which: str, pose: Pose) -> None:
        m = self.markers[which]
        old_frame = frame(self.doc, ROBOT) if which == START else None
        m.set_pose(pose)
        self._place_pose_extras(which)
        m.set_ok(self._pose_ok(pose))
        if which == START and self.selected == ROBOT and old_frame is not None:
            new_frame = pose_transform(pose)
            self.overlay.preview(old_frame.inverted()[0] * new_frame)
        self._update_status(pose_preview=(which, pose))

    def cancel_preview(self, target) -> None:
        if target is None:
            return
        if target in (START, GOAL):
            self.markers[target].set_pose(self.doc.pose(target))
            self._place_pose_extras(target)
            self._update_validity()
        elif target == ROBOT:
            for m in self.markers.values():
                m.set_shape(self.doc.robot.shape)
        elif self.doc.contains(target):
            self.item_for(target).sync(self.doc.points(target))
        self.refresh_overlay()

    def _world_to_local(self, target, world_points):
        inv, _ = frame(self.doc, target).inverted()
        return transformed(world_points, inv)

    # ================================================================== commits
    def push(self, edit) -> None:
        """Do ``edit`` (a :class:`core.session.editor_document.Edit`) as a step of the undo stack."""
        self.stack.push(EditCommand(edit))

    def commit_transform(self, target, t, text: str) -> bool:
        world = transformed(self.world_points(target), t)
        return self.commit_points(target, self._world_to_local(target, world), text)

    def commit_points(self, target, points, text: str) -> bool:
        """Check and push a new polygon for ``target``; refuse (and restore) an invalid one."""
        points = [(float(x), float(y)) for x, y in points]
        before = self.doc.points(target)
        if points == before:
            self.cancel_preview(target)
            return False
        problem = geo.polygon_problem(points)
        if problem:
            self.cancel_preview(target)
            self.refuse(f"{text} refused: {self.doc.label(target)}: {problem}.")
            return False
        self.push(PointsEdit(self.doc, target, before, points, text))
        if isinstance(target, Block):
            self.warn_if_outside_wall(target)
        return True

    def warn_if_outside_wall(self, block: Block) -> bool:
        """Say so (status bar, ``last_warning``) when ``block`` sticks out of the wall: it is
        kept, since it may be on its way back, but the planner never sees that part."""
        wall = self.doc.world.wall.points
        self.last_warning = ""
        if len(wall) < 3 or len(block.points) < 3:
            return False
        try:
            inside = geo.to_shapely(wall).buffer(1e-9).covers(geo.to_shapely(block.points))
        except Exception:  # an invalid wall polygon is reported elsewhere
            return False
        if inside:
            return False
        self.last_warning = (f"Warning: {self.doc.label(block)} lies partly outside the wall "
                             "(move it back in or make it smaller).")
        self.statusBar().showMessage(self.last_warning, 10000)
        return True

    def commit_pose(self, which: str, pose: Pose, text: str) -> bool:
        before = self.doc.pose(which)
        if (pose.x, pose.y, pose.theta) == (before.x, before.y, before.theta):
            self.cancel_preview(which)
            return False
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            self.cancel_preview(which)
            self.refuse(f"{text} refused: not a finite number.")
            return False
        new = copy.deepcopy(before)
        new.x, new.y, new.theta = float(pose.x), float(pose.y), geo.wrap_angle(float(pose.theta))
        self.push(PoseEdit(self.doc, which, before, new, text))
        return True

    def refuse(self, message: str) -> None:
        """Tell the user an edit was refused: the status bar and :meth:`notify`."""
        self.last_message = message
        self.statusBar().showMessage(message, 10000)
        self.notify(message)

    def notify(self, message: str) -> None:
        """A message box (tests replace this or ``messages.warning``)."""
        messages.warning(self, "World editor", message)

    # ================================================================== editing operations
    def insert_vertex(self, target, edge: int, local_point) -> bool:
        pts = self.doc.points(target)
        pts.insert(edge + 1, (float(local_point[0]), float(local_point[1])))
        ok = self.commit_points(target, pts, f"Add a point to {self.doc.label(target)}")
        if ok:
            self.set_selected_vertex(edge + 1)
        return ok

    def remove_vertex(self, target, index: int) -> bool:
        pts = self.doc.points(target)
        if not 0 <= index < len(pts):
            return False
        del pts[index]
        ok = self.commit_points(target, pts, f"Remove point {index + 1} of {self.doc.label(target)}")
        if ok:
            self.set_selected_vertex(None)
        return ok

    def delete_pressed(self) -> None:
        t = self.selected
        if t is None:
            return
        if self.vertex_mode and self.selected_vertex is not None:
            self.remove_vertex(t, self.selected_vertex)
        else:
            self.delete_selected()

    def delete_selected(self) -> bool:
        t = self.selected
        if isinstance(t, Block):
            self.select(None)
            self.push(RemoveBlockEdit(self.doc, t, f"Delete {self.doc.label(t)}"))
            return True
        if t is not None:
            self.refuse(f"{self.doc.label(t).capitalize()} cannot be deleted; edit its points instead."
                        if t not in (START, GOAL) else f"The {t} cannot be deleted; drag it instead.")
        return False

    def duplicate(self) -> Block | None:
        t = self.selected
        if not isinstance(t, Block):
            if t is not None:
                self.refuse("Only blocks can be duplicated.")
            return None
        b = copy.deepcopy(t)
        b.name = self.doc.unique_name(t.name)
        d = max(self.grid_step, 0.25)
        b.points = geo.translate(t.points, d, -d)
        b.line = 0
        i = self.doc.block_index(t) + 1
        self.push(AddBlockEdit(self.doc, b, f"Duplicate {self.doc.label(t)} as \"{b.name}\"", i))
        self.select(b)
        return b

    def insert_shape(self, kind: str, center=None, *, height: float = 0.4, name: str | None = None,
                     **sizes) -> Block | None:
        """Insert a new block of shape ``kind`` (``triangle``, ``square``, ``ngon``, ``circle``,
        ``star``; sizes as :data:`SHAPES` names them) centred at ``center`` (default: the cursor)."""
        if center is None:
            c = self.insert_point()
            center = (c.x(), c.y())
        if isinstance(center, QPointF):
            center = (center.x(), center.y())
        if kind not in SHAPES:
            self.refuse(f"Unknown shape {kind!r}.")
            return None
        try:
            pts = SHAPES[kind].build(center, **sizes)
        except ValueError as e:
            self.refuse(str(e))
            return None
        problem = geo.polygon_problem(pts)
        if problem:
            self.refuse(f"{SHAPES[kind].title}: {problem}.")
            return None
        b = Block(name=name or self.doc.unique_name("block"), points=pts, height=float(height))
        self.push(AddBlockEdit(self.doc, b, f"Insert {SHAPES[kind].title.lower()} \"{b.name}\""))
        self.select(b)
        return b

    def insert_point(self) -> QPointF:
        """Where a new shape goes: the cursor when it is over the view, else the view's centre."""
        vp = self.view.viewport()
        if self.last_cursor is not None and vp.rect().contains(self.view.mapFromScene(self.last_cursor)):
            return self.snap(self.last_cursor)
        return self.snap(self.view.mapToScene(vp.rect().center()))

    def ask_shape(self, kind: str):
        """The sizes and height for a new shape from a small dialog, or ``None`` when cancelled."""
        dlg = ShapeDialog(kind, self)
        if dlg.exec() != ShapeDialog.DialogCode.Accepted:
            return None
        return dlg.values()

    def ask_and_insert(self, kind: str, center=None):
        """Ask the sizes, then insert at ``center`` or, without one, where the user clicks next
        (a dashed outline follows the cursor until then; Esc cancels)."""
        answer = self.ask_shape(kind)
        if answer is None:
            return None
        sizes, height = answer
        if center is not None:
            return self.insert_shape(kind, center, height=height, **sizes)
        self.start_placing(kind, sizes, height)
        return None

    def start_placing(self, kind: str, sizes: dict, height: float = 0.4) -> bool:
        self.cancel_placing()
        try:
            pts = SHAPES[kind].build((0.0, 0.0), **sizes)
        except (KeyError, ValueError) as e:
            self.refuse(str(e))
            return False
        self.placing = (kind, dict(sizes), float(height))
        ghost = QGraphicsPolygonItem(qpolygon(pts))
        ghost.setPen(cosmetic(SELECT_COLOR, 1.5, Qt.PenStyle.DashLine))
        c = QColor(SELECT_COLOR)
        c.setAlpha(50)
        ghost.setBrush(c)
        ghost.setZValue(Z_HANDLE - 1)
        ghost.setPos(self.insert_point())
        self.scene.addItem(ghost)
        self.ghost = ghost
        self.view.viewport().setCursor(Qt.CursorShape.CrossCursor)
        self.statusBar().showMessage(f"Click where the {SHAPES[kind].title.lower()} goes (Esc cancels)")
        return True

    def move_placing(self, scene_pt: QPointF) -> None:
        if self.ghost is not None:
            self.ghost.setPos(self.snap(scene_pt))

    def finish_placing(self, scene_pt: QPointF):
        if self.placing is None:
            return None
        kind, sizes, height = self.placing
        self.cancel_placing()
        p = self.snap(scene_pt)
        return self.insert_shape(kind, (p.x(), p.y()), height=height, **sizes)

    def cancel_placing(self) -> None:
        if self.ghost is not None:
            self.scene.removeItem(self.ghost)
        self.ghost = None
        if self.placing is not None:
            self.statusBar().clearMessage()
        self.placing = None

    def place_pose(self, which: str, x: float, y: float) -> bool:
        new = copy.deepcopy(self.doc.pose(which))
        new.x, new.y = x, y
        return self.commit_pose(which, new, f"Place the {which} at ({x:.3f}, {y:.3f})")

    def nudge(self, dx: float, dy: float) -> None:
        t = self.selected
        if t in (START, GOAL):
            p = self.doc.pose(t)
            self.place_pose(t, p.x + dx, p.y + dy)
        elif t is not None:
            self.commit_transform(t, QTransform.fromTranslate(dx, dy), f"Nudge {self.doc.label(t)}")

    # ================================================================== context menu and keys
    def context_menu(self, pos, global_pos) -> None:
        menu = self.build_context_menu(pos)
        if menu is not None and not menu.isEmpty():
            menu.exec(global_pos)

    def build_context_menu(self, pos) -> QMenu:
        """The context menu for viewport point ``pos`` (built separately so tests can inspect it)."""
        menu = QMenu(self)
        view = self.view
        sp = view.mapToScene(pos)
        kind, item = view.hit(pos)
        t = self.selected
        if kind == "handle" and item.role[0] == "vertex" and t is not None:
            i = item.role[1]
            menu.addAction(f"Remove point {i + 1}", lambda: self.remove_vertex(t, i))
            return menu
        if self.vertex_mode and t is not None:
            e = view.edge_at(t, pos)
            if e is not None:
                menu.addAction("Insert point here", lambda: self.insert_vertex(t, e[0], e[1]))
        if kind in ("block", "wall"):
            target = item.target
            if target is not t:
                self.select(target)
            menu.addAction("Edit points", lambda: self.set_vertex_mode(True))
            if isinstance(target, Block):
                menu.addAction(self.act_duplicate)
                menu.addAction(self.act_delete)
            menu.addAction("Rotate 90° left", lambda: self.commit_points(
                target, geo.rotate(self.doc.points(target), math.pi / 2), f"Rotate {self.doc.label(target)} by 90°"))
            menu.addAction("Rotate 90° right", lambda: self.commit_points(
                target, geo.rotate(self.doc.points(target), -math.pi / 2), f"Rotate {self.doc.label(target)} by -90°"))
            menu.addSeparator()
        ins = menu.addMenu("Insert here")
        for key, k in SHAPES.items():
            ins.addAction(k.title + "…", lambda kk=key: self.ask_and_insert(kk, QPointF(self.snap(sp))))
        menu.addAction("Place the start here", lambda: self.place_pose(START, self.snap(sp).x(), self.snap(sp).y()))
        menu.addAction("Place the goal here", lambda: self.place_pose(GOAL, self.snap(sp).x(), self.snap(sp).y()))
        return menu

    def handle_key(self, event) -> bool:
        k = event.key()
        mods = event.modifiers()
        ctrl = bool(mods & Qt.KeyboardModifier.ControlModifier)
        shift = bool(mods & Qt.KeyboardModifier.ShiftModifier)
        if ctrl and k == Qt.Key.Key_Z:
            self.stack.redo() if shift else self.stack.undo()
        elif ctrl and k == Qt.Key.Key_Y:
            self.stack.redo()
        elif ctrl and k == Qt.Key.Key_D:
            self.duplicate()
        elif ctrl and k == Qt.Key.Key_S:
            self.save()
        elif ctrl:
            return False
        elif k in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
            self.delete_pressed()
        elif k == Qt.Key.Key_Escape:
            if self.placing is not None:
                self.cancel_placing()
            elif self.vertex_mode:
                self.set_vertex_mode(False)
            else:
                self.select(None)
        elif k == Qt.Key.Key_V:
            self.set_vertex_mode(not self.vertex_mode)
        elif k == Qt.Key.Key_G:
            self.act_snap.toggle()
        elif k in (Qt.Key.Key_Plus, Qt.Key.Key_Equal):
            self.view.zoom(1.25)
        elif k == Qt.Key.Key_Minus:
            self.view.zoom(0.8)
        elif k in (Qt.Key.Key_0, Qt.Key.Key_Home):
            self.fit_world()
        elif k in (Qt.Key.Key_Left, Qt.Key.Key_Right, Qt.Key.Key_Up, Qt.Key.Key_Down):
            step = self.grid_step * (10 if shift else 1)
            dx = {Qt.Key.Key_Left: -step, Qt.Key.Key_Right: step}.get(k, 0.0)
            dy = {Qt.Key.Key_Down: -step, Qt.Key.Key_Up: step}.get(k, 0.0)
            if self.selected is not None and not self.vertex_mode:
                self.nudge(dx, dy)
            else:
                return False
        elif k in (Qt.Key.Key_BracketLeft, Qt.Key.Key_BracketRight) and self.selected not in (None, START, GOAL):
            a = math.radians(15 if k == Qt.Key.Key_BracketLeft else -15)
            t = self.selected
            self.commit_points(t, geo.rotate(self.doc.points(t), a), f"Rotate {self.doc.label(t)} by {math.degrees(a):g}°")
        else:
            return False
        return True

    # ================================================================== model events
    def _doc_changed(self, kind: str, target) -> None:
        doc = self.doc
        if kind == "points":
            if target == ROBOT:
                for m in self.markers.values():
                    m.set_shape(doc.robot.shape)
                for w in (START, GOAL):
                    self._place_pose_extras(w)
            else:
                it = self.item_for(target)
                if it is not None:
                    it.sync(target.points)
                self._checker = None
            self._update_validity()
            self._update_scene_rect()
        elif kind == "attrs":
            if isinstance(target, Block):
                it = self.item_for(target)
                if it is not None:
                    it.fill, it.outline = self._block_colors(target)
                    it.set_selected(target is self.selected)
                    if self.show_names:
                        it.set_label(target.name, target.points)
                row = self._row_of(target)
                if row >= 0:
                    self.objects.item(row).setText(target.name)
            elif isinstance(target, Wall):
                self.objects.item(0).setText("Wall" + (f" ({target.name})" if target.name else ""))
        elif kind == "pose":
            m = self.markers[target]
            m.set_pose(doc.pose(target))
            self._place_pose_extras(target)
            self._update_validity()
            self._update_scene_rect()
        elif kind == "blocks":
            if doc.contains(target):
                self._add_block_item(target)
            else:
                it = self._block_items.pop(id(target), None)
                if it is not None:
                    self.scene.removeItem(it)
                if self.selected is target:
                    self.select(None)
            self._checker = None
            self._update_validity()
            self._rebuild_list()
        if self.selected is not None and (target is self.selected or kind == "blocks" or (
                self.selected == ROBOT and (target == START or target is doc.robot))):
            self.refresh_overlay()
            self.panel.refresh()
        else:
            self.panel.refresh_poses()
        self._update_status()

    # ================================================================== validity
    def checker(self) -> ConfigurationChecker | None:
        if self._checker is None:
            try:
                self._checker = ConfigurationChecker(self.doc.world, self.doc.robot)
            except Exception:  # an invalid polygon cannot be checked; shown as not free
                self._checker = None
        return self._checker

    def _pose_ok(self, pose: Pose) -> bool:
        return not self.pose_problems(pose)

    def pose_problems(self, pose: Pose) -> list[str]:
        ch = self.checker()
        if ch is None:
            return ["cannot be checked"]
        out = []
        try:
            if not ch.inside_wall(pose):
                out.append("not inside the wall")
            hits = ch.colliding_blocks(pose)
        except Exception:
            return ["cannot be checked"]
        if hits:
            names = ", ".join(f'"{self.doc.world.blocks[i].name}"' for i in hits[:3])
            out.append(f"collides with {names}" + (" …" if len(hits) > 3 else ""))
        return out

    def pose_problems_text(self) -> tuple[str, bool]:
        """(plain text, is_bad): one line per pose that is not free, or that both are."""
        parts = []
        for which in (START, GOAL):
            probs = self.pose_problems(self.doc.pose(which))
            if probs:
                parts.append(f"{which.capitalize()}: {'; '.join(probs)}")
        return ("\n".join(parts), True) if parts else ("Start and goal are inside the wall and free.", False)

    def _update_validity(self) -> None:
        for which, m in self.markers.items():
            probs = self.pose_problems(self.doc.pose(which))
            m.set_ok(not probs)
            m.setToolTip(f"{which}: " + ("; ".join(probs) if probs else "free"))

    # ================================================================== status bar
    def _cursor_moved(self, x: float, y: float) -> None:
        if math.isnan(x):
            self.cursor_label.setText("")
            self.hruler.set_cursor_value(None)
            self.vruler.set_cursor_value(None)
            return
        self.last_cursor = QPointF(x, y)
        self.cursor_label.setText(f"x = {x:8.3f} m   y = {y:8.3f} m")
        self.hruler.set_cursor_value(x)
        self.vruler.set_cursor_value(y)

    def _view_changed(self) -> None:
        self.zoom_label.setText(f"{self.view.ppm():.0f} px/m")
        if self.selected is not None and not self.view.drag and self.overlay.items and not self.vertex_mode:
            self.refresh_overlay()  # the rotate handle's distance is in pixels

    def dimensions_text(self, target=None) -> str:
        t = self.selected if target is None else target
        if t is None:
            return ""
        if t in (START, GOAL):
            p = self.doc.pose(t)
            return f"{t}: x {p.x:.3f} m, y {p.y:.3f} m, θ {math.degrees(p.theta):.1f}°"
        pts = self.doc.points(t)
        x0, y0, x1, y1 = geo.bounds(pts)
        a = geo.area(pts) if len(pts) >= 3 else 0.0
        convex = "convex" if len(pts) >= 3 and geo.is_convex(pts) else "non-convex"
        return (f"{self.doc.label(t)}: {x1 - x0:.3f} × {y1 - y0:.3f} m, area {a:.3f} m², "
                f"{len(pts)} points, {convex}")

    def _update_status(self, pose_preview=None) -> None:
        if pose_preview is not None:
            which, p = pose_preview
            self.dims_label.setText(f"{which}: x {p.x:.3f} m, y {p.y:.3f} m, θ {math.degrees(p.theta):.1f}°")
            return
        text = self.dimensions_text()
        if self.vertex_mode:
            text += "   [points: drag, double-click an edge to add, Del to remove]"
        self.dims_label.setText(text)

    def _update_title(self, *_):
        name = self.doc.project.name if hasattr(self, "doc") else ""
        self.setWindowTitle(f"World editor — {name}" + ("" if self.stack.isClean() else " *"))

    # ================================================================== apply, save, close
    @property
    def modified(self) -> bool:
        """Edits not yet put into the engine."""
        return not self.stack.isClean()

    def edited_project(self):
        """The engine's current project with the edited world and robot (a new object)."""
        base = self.engine.project.copy()
        base.world = copy.deepcopy(self.doc.world)
        base.robot = copy.deepcopy(self.doc.robot)
        return base

    def apply(self) -> bool:
        """Put the edits into the engine (the studio's 3D scene refreshes from its event)."""
        project = self.edited_project()
        dropped = self._drop_invalid_path(project)
        self._applied = project
        self.engine.set_project(project, dirty=True)
        self.stack.setClean()
        self.statusBar().showMessage("Applied to the studio's project" + (
            "; the path no longer fits and was removed"
            if dropped else ""), 8000 if dropped else 4000)
        return True

    @staticmethod
    def _drop_invalid_path(project) -> bool:
        """A stored path that the edited world, footprint, start or goal makes invalid is removed
        (the project format says a path runs from the start to the goal through free space)."""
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

    def save(self) -> bool:
        """Apply and write the project file; returns whether it was saved."""
        from core.motion.validate import validate

        location = self.engine.location or self.ask_save_location()
        if not location:
            return False
        problems = validate(self.edited_project())
        if problems:
            text = "\n".join(str(p) for p in problems[:8])
            if not self.confirm("Save with problems?",
                                f"The project has problems:\n\n{text}\n\n"
                                "The studio will not open the file until they are fixed. Save anyway?"):
                self.statusBar().showMessage("Not saved", 4000)
                return False
        self.apply()
        try:
            where = self.engine.save(location)
        except Exception as e:  # ProjectError, OSError: tell, never a traceback
            self.refuse(f"Could not save {location}: {e}")
            return False
        self.statusBar().showMessage(f"Saved {where}", 6000)
        return True

    def ask_save_location(self) -> str | None:
        path, _ = QFileDialog.getSaveFileName(self, "Save project", "", "Mobile robot project (*.mrp)")
        return path or None

    def confirm(self, title: str, text: str) -> bool:
        return messages.question(self, title, text) == QMessageBox.StandardButton.Yes

    def ask_unsaved(self) -> str:
        """``"save"``, ``"discard"`` or ``"cancel"`` for closing with edits (tests replace this)."""
        b = messages.question(
            self, "World editor", "The world has edits that are not saved. Save them?",
            QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard | QMessageBox.StandardButton.Cancel,
            QMessageBox.StandardButton.Save)
        return {QMessageBox.StandardButton.Save: "save", QMessageBox.StandardButton.Discard: "discard"}.get(b, "cancel")

    def closeEvent(self, event) -> None:
        self.cancel_placing()
        if self.modified:
            answer = self.ask_unsaved()
            if answer == "cancel" or (answer == "save" and not self.save()):
                event.ignore()
                return
            if answer == "discard":
                # the studio keeps this window and shows it again: start from its project then
                self.reload()
        save_state(self, "world_editor", self.settings)
        event.accept()
        super().closeEvent(event)

    def reload(self) -> None:
        """Start over from the engine's project (drops the undo history)."""
        self.doc.project = self.engine.project.copy()
        self._base = self.engine.project
        self.stack.clear()
        self._build_scene()
        self._update_title()

    def _engine_event(self, event: str) -> None:
        if event == "world" and not self.modified:
            self.reload()  # edited in place by another window
            return
        if event != "project" or self.engine.project is self._applied or self.engine.project is self._base:
            return
        if not self.modified:
            self.reload()
            self.statusBar().showMessage("Reloaded the studio's project", 4000)
        else:
            self.statusBar().showMessage("The studio's project changed; your edits are kept (Apply replaces it)", 8000)
