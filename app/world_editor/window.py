"""``WorldEditor``: the thesis's *World editor* window (its figure 29).

Edit the wall, the blocks, the robot's footprint and its start and goal poses in real-world
coordinates (metres, y up).  The editor works on a copy of the engine's project; *Apply* puts
the edited world and robot into the engine (``engine.set_project``), *Save* also writes the file
(``engine.save``), so the studio's other windows refresh from the engine's events.
"""
from __future__ import annotations

import copy
import math

from PySide6.QtCore import QPointF, QRectF, QTimer
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import QFileDialog, QMainWindow, QMenu, QMessageBox

from core.world import geometry as geo
from core.motion.collision import ConfigurationChecker
from core.world.model import Block, Pose, Wall

from ..window_state import fit_to_screen, restore_state, save_state, settings_for
from .. import messages
from ..bridge import bridge_for
from core.session.editor_document import (
    dimensions_text, drop_invalid_path, list_targets, moved_pose, outside_wall_warning, pose_checker, pose_problems,
    pose_problems_text, row_of, target_at_row,
)
from .document import (
    GOAL, ROBOT, START, EditCommand, EditorDocument, PointsEdit, PoseEdit,
    frame, transformed,
)
from . import actions, operations
from .items import ShapeItem
from .pose_rule import PENDING, PoseRule
from .shapes import ShapeDialog
from .view import EditorView

from .scene_sync import UNKNOWN_BLOCK_ALPHA, WorldScene  # noqa: F401 (the alpha: for tests and docs)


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
        #: the pose rule, built off the GUI thread for big worlds (``app/world_editor/pose_rule.py``)
        self.pose_rule = PoseRule(lambda: self.doc, self)
        self.pose_rule.ready.connect(self._pose_rule_ready)
        self._fitted = False
        self._applied = None
        self.placing = None  # (kind, sizes, height) while a new shape waits for its click

        self.stack = QUndoStack(self)
        self.stack.cleanChanged.connect(self._update_title)
        self.world_scene = WorldScene(self)   # the canvas's items, in step with the document
        self.scene = self.world_scene.scene
        self.view = EditorView(self.scene, self)
        actions.build_layout(self)   # rulers, docks (object panel, list, history), status bar
        actions.build_actions(self)
        self.show_names = len(engine.world.blocks) <= 300
        self.act_names.blockSignals(True)
        self.act_names.setChecked(self.show_names)
        self.act_names.blockSignals(False)
        self.doc = EditorDocument(engine.project.copy())
        self.doc.subscribe(self._doc_changed)
        self.world_scene.doc = self.doc
        self._base = engine.project
        self._build_scene()
        self.bridge = bridge_for(engine)
        self.bridge.changed.connect(self._engine_event)
        self._update_title()
        restore_state(self, "world_editor", self.settings)

    # ================================================================== actions

    # ================================================================== scene
    # the canvas's items (app.world_editor.scene_sync.WorldScene)
    @property
    def overlay(self):
        return self.world_scene.overlay

    @property
    def wall_item(self):
        return self.world_scene.wall_item

    @property
    def markers(self) -> dict:
        return self.world_scene.markers

    @property
    def knobs(self) -> dict:
        return self.world_scene.knobs

    @property
    def ghost(self):
        """The dashed outline of a shape waiting for its click (None: none)."""
        return self.world_scene.ghost

    def block_item(self, block):
        """The canvas item of ``block`` (None: not on the canvas, e.g. deleted)."""
        return self.world_scene.block_items.get(id(block))

    def block_item_count(self) -> int:
        return len(self.world_scene.block_items)

    def is_fitted(self) -> bool:
        """Has the view been fitted to the world (once it was shown)?"""
        return self._fitted

    def _build_scene(self) -> None:
        self.cancel_placing()
        self.selected = None
        self.selected_vertex = None
        self.pose_rule.invalidate()
        self.world_scene.build(self.show_names)
        self._update_validity()
        self._update_scene_rect()
        self._rebuild_list()
        self.panel.refresh()
        self._update_status()





    def set_show_names(self, on: bool) -> None:
        """Show the blocks' names on the canvas (off by default for big worlds)."""
        self.show_names = bool(on)
        if self.act_names.isChecked() != self.show_names:
            self.act_names.setChecked(self.show_names)
        self.world_scene.set_names(self.show_names)

    def import_map(self, path: str | None = None) -> bool:
        """World \u2192 Import map\u2026 (``app/world_editor/import_dialog.py``)."""
        from .import_dialog import open_import_dialog

        return open_import_dialog(self, path)

    def revert(self) -> None:
        """Drop the edits and start again from the studio's project."""
        if self.modified and not self.confirm("Revert", "Drop every edit not applied and reload the studio's project?"):
            return
        self.reload()



    def _update_scene_rect(self, changed=None) -> None:
        self.world_scene.update_rect(self._fitted, changed)

    def item_for(self, target):
        return self.world_scene.item_for(target)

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
        self.objects.addItems([self._list_text(t, i - 4) for i, t in enumerate(list_targets(self.doc))])
        self.objects.blockSignals(False)
        self._sync_list()

    def _list_text(self, target, block_index: int) -> str:
        if target is self.doc.world.wall:
            return "Wall" + (f" ({target.name})" if target.name else "")
        if target in (ROBOT, START, GOAL):
            return {ROBOT: "Robot shape", START: "Start", GOAL: "Goal"}[target]
        return target.name or f"(block {block_index + 1})"

    def row_of(self, target) -> int:
        """``target``'s row in the objects list (-1: none)."""
        return row_of(self.doc, target)

    def _sync_list(self) -> None:
        self.objects.blockSignals(True)
        row = self.row_of(self.selected)
        self.objects.setCurrentRow(row)
        if row >= 0:
            self.objects.scrollToItem(self.objects.item(row))
        self.objects.blockSignals(False)

    def _list_selected(self, row: int) -> None:
        target = target_at_row(self.doc, row)
        self.select(target)
        if target is not None and target not in (START, GOAL):
            self._ensure_visible(target)

    def _ensure_visible(self, target) -> None:
        pts = self.world_points(target)
        x0, y0, x1, y1 = geo.bounds(pts)
        self.view.ensureVisible(QRectF(x0, y0, x1 - x0, y1 - y0), 20, 20)

    # ================================================================== snapping
    def set_snap(self, on: bool) -> None:
        self.snap_on = bool(on)
        self.statusBar().showMessage("Snapping to the grid" if on else "Snapping off", 3000)

    def set_grid_step(self, v: float) -> None:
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
        return operations.preview_transform(self, target, t)
    def preview_points(self, target, local_points, index: int) -> None:
        return operations.preview_points(self, target, local_points, index)
    def preview_pose(self, which: str, pose: Pose) -> None:
        return operations.preview_pose(self, which, pose)
    def cancel_preview(self, target) -> None:
        return operations.cancel_preview(self, target)
    def _world_to_local(self, target, world_points):
        return operations.world_to_local(self, target, world_points)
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
        self.last_warning = outside_wall_warning(self.doc, block)
        if self.last_warning:
            self.statusBar().showMessage(self.last_warning, 10000)
        return bool(self.last_warning)

    def commit_pose(self, which: str, pose: Pose, text: str) -> bool:
        before = self.doc.pose(which)
        if (pose.x, pose.y, pose.theta) == (before.x, before.y, before.theta):
            self.cancel_preview(which)
            return False
        new = moved_pose(before, pose.x, pose.y, pose.theta)
        if new is None:
            self.cancel_preview(which)
            self.refuse(f"{text} refused: not a finite number.")
            return False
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
        return operations.insert_vertex(self, target, edge, local_point)
    def remove_vertex(self, target, index: int) -> bool:
        return operations.remove_vertex(self, target, index)
    def delete_pressed(self) -> None:
        return operations.delete_pressed(self)
    def delete_selected(self) -> bool:
        return operations.delete_selected(self)
    def duplicate(self) -> Block | None:
        return operations.duplicate(self)
    def insert_shape(self, kind: str, center=None, *, height: float = 0.4, name: str | None = None,
                     **sizes) -> Block | None:
        """Insert a new block of shape ``kind`` (``triangle``, ``square``, ``ngon``, ``circle``,
        ``star``; sizes as :data:`SHAPES` names them) centred at ``center`` (default: the cursor)."""
        return operations.insert_shape(self, kind, center, height=height, name=name, **sizes)
    def insert_point(self) -> QPointF:
        """Where a new shape goes: the cursor when it is over the view, else the view's centre."""
        return operations.insert_point(self)
    def ask_shape(self, kind: str):
        """The sizes and height for a new shape from a small dialog, or ``None`` when cancelled."""
        dlg = ShapeDialog(kind, self)
        if dlg.exec() != ShapeDialog.DialogCode.Accepted:
            return None
        return dlg.values()

    def ask_and_insert(self, kind: str, center=None):
        """Ask the sizes, then insert at ``center`` or, without one, where the user clicks next
        (a dashed outline follows the cursor until then; Esc cancels)."""
        return operations.ask_and_insert(self, kind, center)
    def start_placing(self, kind: str, sizes: dict, height: float = 0.4) -> bool:
        return operations.start_placing(self, kind, sizes, height)
    def move_placing(self, scene_pt: QPointF) -> None:
        self.world_scene.move_ghost(self.snap(scene_pt))

    def finish_placing(self, scene_pt: QPointF):
        return operations.finish_placing(self, scene_pt)
    def cancel_placing(self) -> None:
        self.world_scene.remove_ghost()
        if self.placing is not None:
            self.statusBar().clearMessage()
        self.placing = None

    def place_pose(self, which: str, x: float, y: float) -> bool:
        return operations.place_pose(self, which, x, y)
    def nudge(self, dx: float, dy: float) -> None:
        return operations.nudge(self, dx, dy)
    # ================================================================== context menu and keys
    def context_menu(self, pos, global_pos) -> None:
        menu = self.build_context_menu(pos)
        if menu is not None and not menu.isEmpty():
            menu.exec(global_pos)

    def build_context_menu(self, pos) -> QMenu:
        """The context menu for viewport point ``pos`` (built separately so tests can inspect it)."""
        return actions.build_context_menu(self, pos)

    def handle_key(self, event) -> bool:
        """The editor's keys (``app.world_editor.actions.handle_key``); False: not one of them."""
        return actions.handle_key(self, event)

    # ================================================================== model events
    def _doc_changed(self, kind: str, target) -> None:
        doc = self.doc
        if kind == "points":
            if target == ROBOT:
                self.world_scene.set_robot_shape(doc.robot.shape)
                for w in (START, GOAL):
                    self.world_scene.place_pose_extras(w)
                self.pose_rule.invalidate()  # the footprint the rule checks changed
            else:
                it = self.item_for(target)
                if it is not None:
                    it.sync(target.points)
                self.pose_rule.invalidate()
            self._update_validity()
            self._update_scene_rect(target)
        elif kind == "attrs":
            if isinstance(target, Block):
                self.world_scene.restyle_block(target, target is self.selected, self.show_names)
                row = self.row_of(target)
                if row >= 0:
                    self.objects.item(row).setText(target.name)
            elif isinstance(target, Wall):
                self.objects.item(0).setText("Wall" + (f" ({target.name})" if target.name else ""))
            elif target is doc.robot:
                self.pose_rule.invalidate()  # e.g. the clearance the rule keeps
                self._update_validity()
        elif kind == "pose":
            self.world_scene.set_pose(target, doc.pose(target))
            self.pose_rule.invalidate(poses_only=True)  # the rule is local to the poses
            self._update_validity()
            self._update_scene_rect(target)
        elif kind == "blocks":
            if doc.contains(target):
                self.world_scene.add_block(target, self.show_names)
            else:
                self.world_scene.remove_block(target)
                if self.selected is target:
                    self.select(None)
            self.pose_rule.invalidate()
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
        """The pose rule's checker; waits for a build off the GUI thread if one runs (tests and
        scripts: the editor itself never waits, see :meth:`pose_problems`)."""
        from PySide6.QtCore import QCoreApplication

        for _ in range(1000):
            if not self.pose_rule.pending():
                break
            self.pose_rule.wait(0.2)
            QCoreApplication.sendPostedEvents(self.pose_rule)
        c = self.pose_rule.checker()
        return None if c is PENDING else c

    def pose_checking(self) -> bool:
        """Is the pose rule being built off the GUI thread (after an edit of a big world)?"""
        return self.pose_rule.pending()

    def _pose_ok(self, pose: Pose) -> bool:
        return not self.pose_rule.answers_at_once(pose) or not self.pose_problems(pose)

    def pose_problems(self, pose: Pose) -> list[str]:
        if not self.pose_rule.answers_at_once(pose):
            return ["being checked\u2026"]
        return pose_problems(self.doc, self.pose_rule.checker(), pose)

    def pose_problems_text(self) -> tuple[str, bool]:
        """(plain text, is_bad): one line per pose that is not free, or that both are."""
        if self.pose_checking():
            return "Checking the start and the goal\u2026", False
        return pose_problems_text(self.doc, self.pose_rule.checker())

    def _pose_rule_ready(self) -> None:
        """The checker built off the GUI thread is there: the markers and the panel show it."""
        self._update_validity()
        self.panel.refresh_poses()

    def _update_validity(self) -> None:
        if self.pose_checking():
            for which, m in self.markers.items():
                m.setToolTip(f"{which}: being checked\u2026")  # the colour stays until the answer
            return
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
        return dimensions_text(self.doc, self.selected if target is None else target)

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
        dropped = drop_invalid_path(project)
        self._applied = project
        self.engine.set_project(project, dirty=True)
        self.stack.setClean()
        self.statusBar().showMessage("Applied to the studio's project" + (
            "; the path no longer fits and was removed"
            if dropped else ""), 8000 if dropped else 4000)
        return True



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
