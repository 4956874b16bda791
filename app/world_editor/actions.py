"""The World editor's actions, toolbars, menus, context menu and keys.

Functions of the window (``ed``, an :class:`app.world_editor.window.WorldEditor`): they build
its widgets and route the user's commands to its public methods; what an edit does stays in the
window and in :mod:`core.session.editor_document`.
"""
from __future__ import annotations

import math

from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import (QAbstractItemView, QDockWidget, QGridLayout, QLabel, QListWidget, QMenu, QToolBar,
                               QUndoView, QWidget)

from core.world import geometry as geo
from core.world.model import Block

from .document import GOAL, ROBOT, START
from .panel import ObjectPanel, spin_box
from .shapes import SHAPES
from .view import RULER, Ruler


def action(ed, text, slot, shortcut=None, tip=None, checkable=False) -> QAction:
    a = QAction(text, ed)
    if shortcut:
        a.setShortcut(QKeySequence(shortcut))
    a.setToolTip(tip or text)
    a.setStatusTip(tip or text)
    a.setCheckable(checkable)
    if checkable:
        a.toggled.connect(slot)
    else:
        a.triggered.connect(slot)
    ed.addAction(a)
    return a


def build_layout(ed) -> None:
    """The rulers around the view, the docks (object panel, objects list, history) and the
    status bar's labels."""
    ed.hruler = Ruler(ed.view, Qt.Orientation.Horizontal)
    ed.vruler = Ruler(ed.view, Qt.Orientation.Vertical)
    corner = QLabel("m")
    corner.setAlignment(Qt.AlignmentFlag.AlignCenter)
    corner.setFixedSize(RULER, RULER)
    corner.setStyleSheet("background: #e4e1d8; color: #5a5850; font-size: 9px")
    central = QWidget()
    grid = QGridLayout(central)
    grid.setContentsMargins(0, 0, 0, 0)
    grid.setSpacing(0)
    grid.addWidget(corner, 0, 0)
    grid.addWidget(ed.hruler, 0, 1)
    grid.addWidget(ed.vruler, 1, 0)
    grid.addWidget(ed.view, 1, 1)
    ed.setCentralWidget(central)
    ed.view.cursorMoved.connect(ed._cursor_moved)
    ed.view.viewChanged.connect(ed._view_changed)

    ed.panel = ObjectPanel(ed)
    dock = QDockWidget("Object", ed)
    dock.setObjectName("object-panel")
    ed.panel.setMaximumWidth(330)
    dock.setWidget(ed.panel)
    dock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
    ed.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
    ed.objects = QListWidget()
    ed.objects.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
    ed.objects.currentRowChanged.connect(ed._list_selected)
    ed.objects.setUniformItemSizes(True)
    ldock = QDockWidget("Objects", ed)
    ldock.setObjectName("object-list")
    ldock.setWidget(ed.objects)
    ldock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
    ed.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, ldock)
    ed.history = QUndoView(ed.stack)
    ed.history.setEmptyLabel("(opened)")
    hdock = QDockWidget("History", ed)
    hdock.setObjectName("history")
    hdock.setWidget(ed.history)
    hdock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable | QDockWidget.DockWidgetFeature.DockWidgetFloatable)
    ed.addDockWidget(Qt.DockWidgetArea.LeftDockWidgetArea, hdock)
    ed.splitDockWidget(ldock, hdock, Qt.Orientation.Vertical)
    ed.resizeDocks([ldock], [170], Qt.Orientation.Horizontal)
    ed.resizeDocks([ldock, hdock], [500, 200], Qt.Orientation.Vertical)

    ed.cursor_label = QLabel()
    ed.cursor_label.setMinimumWidth(190)
    ed.dims_label = QLabel()
    ed.zoom_label = QLabel()
    sb = ed.statusBar()
    sb.addPermanentWidget(ed.dims_label)
    sb.addPermanentWidget(ed.cursor_label)
    sb.addPermanentWidget(ed.zoom_label)


def build_actions(ed) -> None:
    ed.act_save = action(ed, "Save", ed.save, QKeySequence.StandardKey.Save,
                              "Put the edits into the project and write the file (Ctrl+S)")
    ed.act_apply = action(ed, "Apply", ed.apply, "Ctrl+Return",
                               "Put the edits into the studio's project without writing the file")
    # fixed texts (the toolbar does not jump); the tool tip names the edit
    ed.act_undo = action(ed, "Undo", ed.stack.undo, QKeySequence.StandardKey.Undo)
    ed.act_redo = action(ed, "Redo", ed.stack.redo, QKeySequence.StandardKey.Redo)
    ed.act_redo.setShortcuts([QKeySequence.StandardKey.Redo, QKeySequence("Ctrl+Y")])
    ed.act_undo.setEnabled(False)
    ed.act_redo.setEnabled(False)
    ed.stack.canUndoChanged.connect(ed.act_undo.setEnabled)
    ed.stack.canRedoChanged.connect(ed.act_redo.setEnabled)
    ed.stack.undoTextChanged.connect(lambda t: ed.act_undo.setToolTip(f"Undo {t} (Ctrl+Z)" if t else "Undo"))
    ed.stack.redoTextChanged.connect(lambda t: ed.act_redo.setToolTip(f"Redo {t} (Ctrl+Shift+Z)" if t else "Redo"))
    ed.act_delete = action(ed, "Delete", ed.delete_pressed, None,
                                "Delete the selected block (or the selected point in point mode) (Del)")
    ed.act_duplicate = action(ed, "Duplicate", ed.duplicate, "Ctrl+D", "Duplicate the selected block (Ctrl+D)")
    ed.act_points = action(ed, "Edit points", ed.set_vertex_mode, None,
                                "Edit the selected polygon's points: drag a point, double-click an edge to add one, "
                                "Del or right-click to remove one (V)", checkable=True)
    ed.act_robot = action(ed, "Robot shape", lambda: (ed.select(ROBOT), ed.set_vertex_mode(True)), None,
                               "Edit the robot's footprint (shown at the start pose)")
    ed.act_snap = action(ed, "Snap to grid", ed.set_snap, None, "Snap positions to the grid, angles to 15°",
                              checkable=True)
    ed.act_zoom_in = action(ed, "Zoom in", lambda: ed.view.zoom(1.25), QKeySequence.StandardKey.ZoomIn)
    ed.act_zoom_out = action(ed, "Zoom out", lambda: ed.view.zoom(0.8), QKeySequence.StandardKey.ZoomOut)
    ed.act_fit = action(ed, "Fit", ed.fit_world, "Ctrl+0", "Show the whole world (0)")
    ed.act_names = action(ed, "Block names", ed.set_show_names, None, "Show the blocks' names on the canvas",
                               checkable=True)
    ed.act_revert = action(ed, "Revert", ed.revert, None, "Drop the edits and reload the studio's project")
    ed.act_close = action(ed, "Close", ed.close, QKeySequence.StandardKey.Close)
    ed.act_import = action(ed, "Import map\u2026", lambda: ed.import_map(), None,
                           "The world from a ROS occupancy map (.yaml) or a DXF floor plan (.dxf)")

    tb = QToolBar("Main tools", ed)
    tb.setObjectName("main-tools")
    tb.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
    for a in (ed.act_save, ed.act_apply, None, ed.act_undo, ed.act_redo, None, ed.act_zoom_in,
              ed.act_zoom_out, ed.act_fit, None, ed.act_snap):
        tb.addSeparator() if a is None else tb.addAction(a)
    ed.grid_input = spin_box(0.001, 100, 3, " m", 0.05)
    ed.grid_input.setValue(ed.grid_step)
    ed.grid_input.setToolTip("Grid step")
    ed.grid_input.valueChanged.connect(ed.set_grid_step)
    tb.addWidget(ed.grid_input)
    ed.addToolBar(tb)

    tb2 = QToolBar("Transform", ed)
    tb2.setObjectName("transform")
    tb2.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
    for a in (ed.act_points, ed.act_robot, ed.act_duplicate, ed.act_delete):
        tb2.addAction(a)
    ed.addToolBar(tb2)

    ed.addToolBarBreak()
    tb3 = QToolBar("Insert", ed)
    tb3.setObjectName("insert")
    tb3.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
    tb3.addWidget(QLabel(" Insert: "))
    ed.insert_actions = {}
    for key, kind in SHAPES.items():
        a = action(ed, kind.title, lambda checked=False, k=key: ed.ask_and_insert(k), None,
                      f"Insert a {kind.title.lower()} at the cursor (sizes asked)")
        tb3.addAction(a)
        ed.insert_actions[key] = a
    ed.addToolBar(tb3)

    m = ed.menuBar().addMenu("&World")
    for a in (ed.act_apply, ed.act_save, ed.act_revert, None, ed.act_import, None, ed.act_close):
        m.addSeparator() if a is None else m.addAction(a)
    m = ed.menuBar().addMenu("&Edit")
    for a in (ed.act_undo, ed.act_redo, None, ed.act_points, ed.act_robot, ed.act_duplicate,
              ed.act_delete, None, ed.act_snap):
        m.addSeparator() if a is None else m.addAction(a)
    m = ed.menuBar().addMenu("&Insert")
    for a in ed.insert_actions.values():
        m.addAction(a)
    m = ed.menuBar().addMenu("&View")
    for a in (ed.act_zoom_in, ed.act_zoom_out, ed.act_fit, None, ed.act_names):
        m.addSeparator() if a is None else m.addAction(a)


def build_context_menu(ed, pos) -> QMenu:
    """The context menu for viewport point ``pos`` (built separately so tests can inspect it)."""
    menu = QMenu(ed)
    view = ed.view
    sp = view.mapToScene(pos)
    kind, item = view.hit(pos)
    t = ed.selected
    if kind == "handle" and item.role[0] == "vertex" and t is not None:
        i = item.role[1]
        menu.addAction(f"Remove point {i + 1}", lambda: ed.remove_vertex(t, i))
        return menu
    if ed.vertex_mode and t is not None:
        e = view.edge_at(t, pos)
        if e is not None:
            menu.addAction("Insert point here", lambda: ed.insert_vertex(t, e[0], e[1]))
    if kind in ("block", "wall"):
        target = item.target
        if target is not t:
            ed.select(target)
        menu.addAction("Edit points", lambda: ed.set_vertex_mode(True))
        if isinstance(target, Block):
            menu.addAction(ed.act_duplicate)
            menu.addAction(ed.act_delete)
        menu.addAction("Rotate 90° left", lambda: ed.commit_points(
            target, geo.rotate(ed.doc.points(target), math.pi / 2), f"Rotate {ed.doc.label(target)} by 90°"))
        menu.addAction("Rotate 90° right", lambda: ed.commit_points(
            target, geo.rotate(ed.doc.points(target), -math.pi / 2), f"Rotate {ed.doc.label(target)} by -90°"))
        menu.addSeparator()
    ins = menu.addMenu("Insert here")
    for key, k in SHAPES.items():
        ins.addAction(k.title + "…", lambda kk=key: ed.ask_and_insert(kk, QPointF(ed.snap(sp))))
    menu.addAction("Place the start here", lambda: ed.place_pose(START, ed.snap(sp).x(), ed.snap(sp).y()))
    menu.addAction("Place the goal here", lambda: ed.place_pose(GOAL, ed.snap(sp).x(), ed.snap(sp).y()))
    return menu


def handle_key(ed, event) -> bool:
    k = event.key()
    mods = event.modifiers()
    ctrl = bool(mods & Qt.KeyboardModifier.ControlModifier)
    shift = bool(mods & Qt.KeyboardModifier.ShiftModifier)
    if ctrl and k == Qt.Key.Key_Z:
        ed.stack.redo() if shift else ed.stack.undo()
    elif ctrl and k == Qt.Key.Key_Y:
        ed.stack.redo()
    elif ctrl and k == Qt.Key.Key_D:
        ed.duplicate()
    elif ctrl and k == Qt.Key.Key_S:
        ed.save()
    elif ctrl:
        return False
    elif k in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
        ed.delete_pressed()
    elif k == Qt.Key.Key_Escape:
        if ed.placing is not None:
            ed.cancel_placing()
        elif ed.vertex_mode:
            ed.set_vertex_mode(False)
        else:
            ed.select(None)
    elif k == Qt.Key.Key_V:
        ed.set_vertex_mode(not ed.vertex_mode)
    elif k == Qt.Key.Key_G:
        ed.act_snap.toggle()
    elif k in (Qt.Key.Key_Plus, Qt.Key.Key_Equal):
        ed.view.zoom(1.25)
    elif k == Qt.Key.Key_Minus:
        ed.view.zoom(0.8)
    elif k in (Qt.Key.Key_0, Qt.Key.Key_Home):
        ed.fit_world()
    elif k in (Qt.Key.Key_Left, Qt.Key.Key_Right, Qt.Key.Key_Up, Qt.Key.Key_Down):
        step = ed.grid_step * (10 if shift else 1)
        dx = {Qt.Key.Key_Left: -step, Qt.Key.Key_Right: step}.get(k, 0.0)
        dy = {Qt.Key.Key_Down: -step, Qt.Key.Key_Up: step}.get(k, 0.0)
        if ed.selected is not None and not ed.vertex_mode:
            ed.nudge(dx, dy)
        else:
            return False
    elif k in (Qt.Key.Key_BracketLeft, Qt.Key.Key_BracketRight) and ed.selected not in (None, START, GOAL):
        a = math.radians(15 if k == Qt.Key.Key_BracketLeft else -15)
        t = ed.selected
        ed.commit_points(t, geo.rotate(ed.doc.points(t), a), f"Rotate {ed.doc.label(t)} by {math.degrees(a):g}°")
    else:
        return False
    return True
