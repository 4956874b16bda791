"""The World editor's object panel: the exact numbers of the selection (name, height, material,
known, centroid, size, rotation, vertices) and of the start and goal poses.  Every change is an
undoable edit pushed through the editor (``WorldEditor.push``)."""
from __future__ import annotations

import copy
import math

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QGridLayout, QGroupBox, QHBoxLayout,
                               QHeaderView, QLabel, QLineEdit, QPushButton, QTableWidget, QTableWidgetItem, QVBoxLayout,
                               QWidget)

from core.world import geometry as geo
from core.world.model import Block

from .. import messages
from .document import GOAL, ROBOT, START, AttrEdit
from .items import BAD_COLOR, GOAL_COLOR, START_COLOR


def spin_box(lo=-1e6, hi=1e6, decimals=3, suffix=" m", step=0.1) -> QDoubleSpinBox:
    """A number box as the editor uses them (no keyboard tracking: a value counts when typed)."""
    s = QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    s.setSingleStep(step)
    s.setSuffix(suffix)
    s.setKeyboardTracking(False)
    s.setAccelerated(True)
    return s


class ObjectPanel(QWidget):
    """Exact numbers of the selected object (name, height, material, centroid, size, rotate,
    scale, points) and of the start and goal poses."""

    def __init__(self, editor: "WorldEditor"):
        super().__init__()
        self.ed = editor
        self._shown: dict[object, float] = {}
        lay = QVBoxLayout(self)
        lay.setContentsMargins(6, 6, 6, 6)

        self.group = QGroupBox("Selected object")
        form = QFormLayout(self.group)
        self.title = QLabel("nothing selected")
        self.title.setWordWrap(True)
        f = self.title.font()
        f.setBold(True)
        self.title.setFont(f)
        form.addRow(self.title)
        self.name = QLineEdit()
        self.name.editingFinished.connect(self._name)
        form.addRow("Name", self.name)
        self.height = spin_box(0.001, 1000)
        self.height.editingFinished.connect(self._height)
        form.addRow("Height", self.height)
        self.material = QComboBox()
        self.material.setEditable(False)
        self.material.activated.connect(self._material)
        self.known = QCheckBox("Known")
        self.known.setToolTip('Known to the planner. Off: the block is in the real world but not on the '
                              'planner\'s map (known="false"); the robot discovers it with its sensor '
                              '(mrs drive)')
        self.known.toggled.connect(self._known)
        material_row = QHBoxLayout()  # one row with the material: the panel must fit a 768-pixel screen
        material_row.addWidget(self.material, 1)
        material_row.addWidget(self.known)
        form.addRow("Material", material_row)
        self.cx, self.cy = spin_box(), spin_box()
        for s in (self.cx, self.cy):
            s.editingFinished.connect(self._position)
        form.addRow("Centroid x", self.cx)
        form.addRow("Centroid y", self.cy)
        self.w, self.h = spin_box(0.001, 1e6), spin_box(0.001, 1e6)
        for s in (self.w, self.h):
            s.editingFinished.connect(self._size)
        form.addRow("Width", self.w)
        form.addRow("Depth", self.h)
        self.rot = spin_box(-360, 360, 2, " °", 15)
        self.rot.setValue(15)
        rot_btn = QPushButton("Rotate")
        rot_btn.clicked.connect(self.rotate)
        row = QHBoxLayout()
        row.addWidget(self.rot, 1)
        row.addWidget(rot_btn)
        form.addRow("Rotate by", row)
        self.sx = spin_box(1, 100000, 1, " %", 10)
        self.sx.setValue(150)
        self.sy = spin_box(1, 100000, 1, " %", 10)
        self.sy.setValue(150)
        sc_btn = QPushButton("Scale")
        sc_btn.clicked.connect(self._scale)
        row = QHBoxLayout()
        row.addWidget(self.sx, 1)
        row.addWidget(self.sy, 1)
        row.addWidget(sc_btn)
        form.addRow("Scale x, y", row)
        self.points = QTableWidget(0, 2)
        self.points.setHorizontalHeaderLabels(["x [m]", "y [m]"])
        self.points.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.points.verticalHeader().setDefaultSectionSize(20)
        self.points.setMinimumHeight(110)
        self.points.setMaximumHeight(190)
        self.points.itemChanged.connect(self._point_edited)
        self.points.itemSelectionChanged.connect(self._point_selected)
        form.addRow(self.points)
        lay.addWidget(self.group)

        poses = QGroupBox("Robot start and goal")
        grid = QGridLayout(poses)
        grid.addWidget(QLabel("x [m]"), 0, 1)
        grid.addWidget(QLabel("y [m]"), 0, 2)
        grid.addWidget(QLabel("θ [°]"), 0, 3)
        self.pose_inputs = {}
        for r, which in enumerate((START, GOAL), start=1):
            lab = QLabel(which.capitalize())
            lab.setStyleSheet(f"color: {(START_COLOR if which == START else GOAL_COLOR).name()}; font-weight: bold")
            grid.addWidget(lab, r, 0)
            boxes = (spin_box(suffix=""), spin_box(suffix=""), spin_box(-360, 360, 2, "", 15))
            for c, b in enumerate(boxes, start=1):
                b.editingFinished.connect(lambda w=which: self._pose(w))
                grid.addWidget(b, r, c)
            self.pose_inputs[which] = boxes
        self.pose_state = messages.plain_label("")  # block names are the user's text
        self.pose_state.setWordWrap(True)
        grid.addWidget(self.pose_state, 3, 0, 1, 4)
        lay.addWidget(poses)
        lay.addStretch(1)

    # ----------------------------------------------------------------- refresh
    def _set(self, spin: QDoubleSpinBox, value: float) -> None:
        spin.blockSignals(True)
        spin.setSpecialValueText("")
        spin.setValue(value)
        spin.blockSignals(False)
        self._shown[spin] = spin.value()

    def _blank(self, spin: QDoubleSpinBox) -> None:
        """Show no number (nothing, or a pose, is selected: the last block's numbers would lie)."""
        spin.blockSignals(True)
        spin.setSpecialValueText("\u2014")
        spin.setValue(spin.minimum())
        spin.blockSignals(False)
        self._shown.pop(spin, None)

    def _changed(self, spin: QDoubleSpinBox) -> bool:
        return abs(spin.value() - self._shown.get(spin, math.nan)) > 0 or spin not in self._shown

    def refresh(self) -> None:
        ed = self.ed
        t = ed.selected
        shape_target = t is not None and t not in (START, GOAL)
        for w in (self.name, self.height, self.material, self.cx, self.cy, self.w, self.h, self.rot,
                  self.sx, self.sy, self.points):
            w.setEnabled(shape_target)
        self.points.blockSignals(True)
        if not shape_target:
            self.title.setText("nothing selected" if t is None else f"the robot's {t} (drag it, or type below)")
            self.name.setText("")
            for spin in (self.height, self.cx, self.cy, self.w, self.h):
                self._blank(spin)
            self.material.blockSignals(True)
            self.material.clear()
            self.material.blockSignals(False)
            self._show_known(None)
            self.points.setRowCount(0)
        else:
            doc = ed.doc
            pts = doc.points(t)
            self.title.setText(doc.label(t) + (" (robot frame)" if t == ROBOT else ""))
            obj = doc.robot if t == ROBOT else t
            self.name.setText(obj.name)
            self._set(self.height, obj.height)
            self.material.blockSignals(True)
            self.material.clear()
            if t == ROBOT:
                self.material.setEnabled(False)
            else:
                self.material.addItem("(default)", None)
                for m in doc.project.resources.materials:
                    self.material.addItem(m.name, m.name)
                if t.material and self.material.findData(t.material) < 0:
                    self.material.addItem(t.material, t.material)
                self.material.setCurrentIndex(max(0, self.material.findData(t.material)) if t.material else 0)
            self.material.blockSignals(False)
            self._show_known(t if isinstance(t, Block) else None)
            if len(pts) >= 3 and geo.polygon_problem(pts) is None:
                cx, cy = geo.centroid(pts)
            else:
                cx, cy = (sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts))
            x0, y0, x1, y1 = geo.bounds(pts)
            self._set(self.cx, cx)
            self._set(self.cy, cy)
            self._set(self.w, x1 - x0)
            self._set(self.h, y1 - y0)
            self.points.setRowCount(len(pts))
            for i, (x, y) in enumerate(pts):
                for c, v in enumerate((x, y)):
                    item = QTableWidgetItem(f"{v:.4f}")
                    item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                    self.points.setItem(i, c, item)
            if ed.selected_vertex is not None and ed.selected_vertex < len(pts):
                self.points.selectRow(ed.selected_vertex)
        self.points.blockSignals(False)
        self.refresh_poses()

    def refresh_poses(self) -> None:
        ed = self.ed
        for which, boxes in self.pose_inputs.items():
            p = ed.doc.pose(which)
            for b, v in zip(boxes, (p.x, p.y, math.degrees(p.theta))):
                self._set(b, v)
        text, bad = ed.pose_problems_text()
        self.pose_state.setStyleSheet(f"color: {BAD_COLOR.name()};" if bad else "")
        self.pose_state.setText(text)

    # ----------------------------------------------------------------- edits
    def _obj(self):
        t = self.ed.selected
        return self.ed.doc.robot if t == ROBOT else t

    def _name(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL):
            return
        obj = self._obj()
        new = self.name.text().strip()
        if new == obj.name:
            return
        if not new:
            self.ed.refuse("A name cannot be empty.")
            self.name.setText(obj.name)
            return
        if isinstance(obj, Block) and any(b.name == new and b is not obj for b in self.ed.doc.world.blocks):
            self.ed.refuse(f'Another block is already named "{new}".')
            self.name.setText(obj.name)
            return
        self.ed.push(AttrEdit(self.ed.doc, obj, "name", obj.name, new, f'Rename "{obj.name}" to "{new}"'))

    def _height(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL) or not self._changed(self.height):
            return
        obj = self._obj()
        self.ed.push(AttrEdit(self.ed.doc, obj, "height", obj.height, self.height.value(),
                                 f"Set the height of {self.ed.doc.label(t)} to {self.height.value():g} m"))

    def _material(self, index: int) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL, ROBOT):
            return
        new = self.material.itemData(index)
        if new != t.material:
            self.ed.push(AttrEdit(self.ed.doc, t, "material", t.material, new,
                                     f"Set the material of {self.ed.doc.label(t)} to {new or 'the default'}"))

    def _show_known(self, block: Block | None) -> None:
        self.known.blockSignals(True)
        self.known.setEnabled(block is not None)
        self.known.setChecked(True if block is None else block.known)
        self.known.blockSignals(False)

    def _known(self, checked: bool) -> None:
        t = self.ed.selected
        if not isinstance(t, Block) or t.known == checked:
            return
        what = "known to the planner" if checked else "unknown to the planner"
        self.ed.push(AttrEdit(self.ed.doc, t, "known", t.known, checked, f"Make {self.ed.doc.label(t)} {what}"))

    def _position(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL) or not (self._changed(self.cx) or self._changed(self.cy)):
            return
        dx = self.cx.value() - self._shown[self.cx]
        dy = self.cy.value() - self._shown[self.cy]
        pts = geo.translate(self.ed.doc.points(t), dx, dy)
        self.ed.commit_points(t, pts, f"Move {self.ed.doc.label(t)} to ({self.cx.value():g}, {self.cy.value():g})")

    def _size(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL) or not (self._changed(self.w) or self._changed(self.h)):
            return
        sx = self.w.value() / self._shown[self.w] if self._shown[self.w] > 0 else 1.0
        sy = self.h.value() / self._shown[self.h] if self._shown[self.h] > 0 else 1.0
        pts = self.ed.doc.points(t)
        x0, y0, x1, y1 = geo.bounds(pts)
        new = geo.scale(pts, sx, sy, ((x0 + x1) / 2, (y0 + y1) / 2))
        self.ed.commit_points(t, new, f"Resize {self.ed.doc.label(t)} to {self.w.value():g} × {self.h.value():g} m")

    def rotate(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL):
            return
        a = math.radians(self.rot.value())
        self.ed.commit_points(t, geo.rotate(self.ed.doc.points(t), a),
                              f"Rotate {self.ed.doc.label(t)} by {self.rot.value():g}°")

    def _scale(self) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL):
            return
        sx, sy = self.sx.value() / 100, self.sy.value() / 100
        self.ed.commit_points(t, geo.scale(self.ed.doc.points(t), sx, sy),
                              f"Scale {self.ed.doc.label(t)} by {sx:g} × {sy:g}")

    def _point_edited(self, item: QTableWidgetItem) -> None:
        t = self.ed.selected
        if t is None or t in (START, GOAL):
            return
        pts = self.ed.doc.points(t)
        r, c = item.row(), item.column()
        try:
            v = float(item.text().replace(",", "."))
            if not math.isfinite(v):
                raise ValueError
        except ValueError:
            self.ed.refuse(f"Point {r + 1}: {item.text()!r} is not a number.")
            self.refresh()
            return
        x, y = pts[r]
        pts[r] = (v, y) if c == 0 else (x, v)
        if not self.ed.commit_points(t, pts, f"Set point {r + 1} of {self.ed.doc.label(t)}"):
            self.refresh()

    def _point_selected(self) -> None:
        rows = {i.row() for i in self.points.selectedIndexes()}
        if len(rows) == 1:
            self.ed.set_selected_vertex(rows.pop(), from_panel=True)

    def _pose(self, which: str) -> None:
        boxes = self.pose_inputs[which]
        if not any(self._changed(b) for b in boxes):
            return
        old = self.ed.doc.pose(which)
        new = copy.deepcopy(old)
        new.x, new.y, new.theta = boxes[0].value(), boxes[1].value(), math.radians(boxes[2].value())
        self.ed.commit_pose(which, new, f"Set the {which} to ({new.x:g}, {new.y:g}, {boxes[2].value():g}°)")
