"""*World → Import map…* in the World editor: a ROS occupancy map or a DXF floor plan as the world.

The dialog previews the imported world as the settings change: for a ROS map the occupied and
free thresholds, the simplification and the speck area (and whether specks are kept and unknown
cells blocked); for a DXF plan the layers to import, the layer that is the wall, the wall
thickness of lines and the units.  The import itself is :mod:`core.world.maps` (the same as
``mrs import``); it runs in a worker thread, so the dialog never waits for it, and the file is
read once (a slider only traces again).  *Import* replaces the editor's wall and blocks (and the
start and goal, when the robot fits) as one undoable step.
"""
from __future__ import annotations

import os
import threading

from PySide6.QtCore import QObject, QPointF, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QPainter, QPainterPath, QPen
from PySide6.QtWidgets import (
    QCheckBox, QComboBox, QDialog, QDialogButtonBox, QDoubleSpinBox, QFileDialog, QFormLayout, QGroupBox,
    QHBoxLayout, QLabel, QLineEdit, QListWidget, QListWidgetItem, QPushButton, QSlider, QVBoxLayout, QWidget,
)

from core.session.editor_document import AddBlockEdit, AttrEdit, GOAL, PointsEdit, PoseEdit, RemoveBlockEdit, START
from core.world.maps import MapError
from core.world.maps.build import ImportOptions, MapImport, import_dxf_cached, import_ros_cached, pick_start_goal

FILTER = "Maps (*.yaml *.yml *.dxf);;ROS occupancy maps (*.yaml *.yml);;DXF floor plans (*.dxf);;All files (*)"


class MapPreview(QWidget):
    """The imported world drawn to fit: the wall light, the blocks (outlines with holes) dark."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMinimumSize(360, 300)
        self.imp: MapImport | None = None
        self.message = "Choose a map"

    def set_import(self, imp: MapImport | None, message: str = "") -> None:
        self.imp, self.message = imp, message
        self.update()

    def paintEvent(self, event) -> None:  # noqa: N802 (Qt)
        p = QPainter(self)
        p.fillRect(self.rect(), QColor("#2a2e36"))
        imp = self.imp
        if imp is None:
            p.setPen(QColor("#e0e0e0"))
            p.drawText(self.rect().adjusted(10, 10, -10, -10), Qt.AlignmentFlag.AlignCenter | Qt.TextFlag.TextWordWrap,
                       self.message)
            return
        wall = imp.world.wall.points
        xs, ys = [q[0] for q in wall], [q[1] for q in wall]
        x0, y0, x1, y1 = min(xs), min(ys), max(xs), max(ys)
        m = 8
        s = min((self.width() - 2 * m) / max(x1 - x0, 1e-9), (self.height() - 2 * m) / max(y1 - y0, 1e-9))
        ox = m + (self.width() - 2 * m - s * (x1 - x0)) / 2
        oy = m + (self.height() - 2 * m - s * (y1 - y0)) / 2

        def pt(x, y):
            return QPointF(ox + (x - x0) * s, oy + (y1 - y) * s)

        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        path = QPainterPath()
        path.moveTo(pt(*wall[0]))
        for q in wall[1:]:
            path.lineTo(pt(*q))
        path.closeSubpath()
        p.setPen(QPen(QColor("#6b665c"), 2))
        p.setBrush(QBrush(QColor("#e4e2da")))
        p.drawPath(path)
        blocks = QPainterPath()
        blocks.setFillRule(Qt.FillRule.OddEvenFill)
        for poly in imp.outlines:
            for ring in [poly.exterior, *poly.interiors]:
                c = list(ring.coords)
                if len(c) < 3:
                    continue
                blocks.moveTo(pt(*c[0]))
                for q in c[1:]:
                    blocks.lineTo(pt(*q))
                blocks.closeSubpath()
        p.setPen(QPen(QColor("#1d3557"), 1))
        p.setBrush(QBrush(QColor("#4f7fbf")))
        p.drawPath(blocks)
        r = getattr(self, "poses", None)
        if r:
            for pose, color in zip(r, ("#20b040", "#d81b8c")):
                p.setPen(QPen(QColor(color), 2))
                p.setBrush(QBrush(QColor(color)))
                p.drawEllipse(pt(pose.x, pose.y), 4, 4)


class _Relay(QObject):
    done = Signal(int, object)  # generation, MapImport | Exception


class ImportMapDialog(QDialog):
    """Choose a map, tune the import with a preview, and get :attr:`result_import`."""

    def __init__(self, parent=None, *, robot=None, path: str | None = None):
        super().__init__(parent)
        self.setWindowTitle("Import map")
        self.robot = robot
        self.result_import: MapImport | None = None
        self.poses = None
        self._generation = 0
        self._running = 0
        self._cache: dict = {}
        self._relay = _Relay(self)
        self._relay.done.connect(self._on_done)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(150)
        self._timer.timeout.connect(self._start)

        self.path_edit = QLineEdit()
        self.path_edit.setPlaceholderText("a ROS map .yaml or a DXF floor plan .dxf")
        self.path_edit.editingFinished.connect(self._path_changed)
        browse = QPushButton("Browse\u2026")
        browse.clicked.connect(self.browse)
        top = QHBoxLayout()
        top.addWidget(QLabel("Map:"))
        top.addWidget(self.path_edit, 1)
        top.addWidget(browse)

        # ROS occupancy map
        self.ros_box = QGroupBox("Occupancy map")
        f = QFormLayout(self.ros_box)
        self.occ_slider, self.occ_label = self._slider(0, 1000, 650, f, "Occupied above")
        self.free_slider, self.free_label = self._slider(0, 1000, 196, f, "Free below")
        self.simplify_slider, self.simplify_label = self._slider(0, 200, round(ImportOptions.simplify * 100), f, "Simplify within")
        self.speck_slider, self.speck_label = self._slider(0, 50, round(ImportOptions.speck_area), f, "Specks under")
        self.keep_specks = QCheckBox("Keep specks")
        self.keep_specks.toggled.connect(self.schedule)
        f.addRow("", self.keep_specks)
        self.unknown = QComboBox()
        self.unknown.addItems(["blocks", "free"])
        self.unknown.currentIndexChanged.connect(self.schedule)
        f.addRow("Unknown cells", self.unknown)

        # DXF floor plan
        self.dxf_box = QGroupBox("Floor plan")
        g = QFormLayout(self.dxf_box)
        self.layers = QListWidget()
        self.layers.setMaximumHeight(140)
        self.layers.itemChanged.connect(self.schedule)
        g.addRow("Layers", self.layers)
        self.wall_layer = QComboBox()
        self.wall_layer.addItem("outer boundary")
        self.wall_layer.currentIndexChanged.connect(self.schedule)
        g.addRow("Wall", self.wall_layer)
        self.thickness = QDoubleSpinBox()
        self.thickness.setRange(0.005, 2.0)
        self.thickness.setDecimals(3)
        self.thickness.setSingleStep(0.05)
        self.thickness.setValue(0.1)
        self.thickness.setSuffix(" m")
        self.thickness.valueChanged.connect(self.schedule)
        g.addRow("Line walls", self.thickness)
        self.units = QComboBox()
        self.units.addItems(["from the drawing", "m", "cm", "mm", "in", "ft"])
        self.units.currentIndexChanged.connect(self._units_changed)
        g.addRow("Units", self.units)

        self.preview = MapPreview()
        self.stats = QLabel(" ")
        self.stats.setWordWrap(True)
        self.stats.setTextFormat(Qt.TextFormat.PlainText)
        self.buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Import")
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)

        side = QVBoxLayout()
        side.addWidget(self.ros_box)
        side.addWidget(self.dxf_box)
        side.addStretch(1)
        body = QHBoxLayout()
        body.addLayout(side)
        right = QVBoxLayout()
        right.addWidget(self.preview, 1)
        right.addWidget(self.stats)
        body.addLayout(right, 1)
        lay = QVBoxLayout(self)
        lay.addLayout(top)
        lay.addLayout(body, 1)
        lay.addWidget(self.buttons)
        self.resize(900, 560)
        self._show_kind(None)
        self._update_labels()
        if path:
            self.set_path(path)

    # ------------------------------------------------------------------ controls
    def _slider(self, lo: int, hi: int, value: int, form: QFormLayout, text: str):
        s = QSlider(Qt.Orientation.Horizontal)
        s.setRange(lo, hi)
        s.setValue(value)
        label = QLabel()
        label.setMinimumWidth(70)
        s.valueChanged.connect(self._update_labels)
        s.valueChanged.connect(self.schedule)
        row = QHBoxLayout()
        row.addWidget(s, 1)
        row.addWidget(label)
        form.addRow(text, row)
        return s, label

    def _update_labels(self) -> None:
        self.occ_label.setText(f"{self.occ_slider.value() / 1000:.3f}")
        self.free_label.setText(f"{self.free_slider.value() / 1000:.3f}")
        self.simplify_label.setText(f"{self.simplify_slider.value() / 100:.2f} cell")
        self.speck_label.setText(f"{self.speck_slider.value()} cells")

    def kind(self) -> str | None:
        p = self.path_edit.text().strip()
        if not p:
            return None
        return "dxf" if p.lower().endswith(".dxf") else "ros"

    def _show_kind(self, kind) -> None:
        self.ros_box.setVisible(kind != "dxf")
        self.dxf_box.setVisible(kind == "dxf")
        self.ros_box.setEnabled(kind == "ros")

    def options(self) -> ImportOptions:
        """The import options the controls say."""
        layers = None
        if self.layers.count():
            layers = [self.layers.item(i).text() for i in range(self.layers.count())
                      if self.layers.item(i).checkState() == Qt.CheckState.Checked]
        wall = self.wall_layer.currentText() if self.wall_layer.currentIndex() > 0 else None
        units = self.units.currentText() if self.units.currentIndex() > 0 else None
        # thresholds in thousandths: nav2's 0.196 must stay 0.196 (its unknown shade, 205, is 0.1961)
        return ImportOptions(occupied_thresh=self.occ_slider.value() / 1000, free_thresh=min(
            self.free_slider.value(), self.occ_slider.value()) / 1000, simplify=self.simplify_slider.value() / 100,
            speck_area=float(self.speck_slider.value()), keep_specks=self.keep_specks.isChecked(),
            unknown="free" if self.unknown.currentIndex() == 1 else "block", layers=layers, wall_layer=wall,
            thickness=self.thickness.value(), units=units)

    def browse(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import map", os.path.dirname(self.path_edit.text()), FILTER)
        if path:
            self.set_path(path)

    def set_path(self, path: str) -> None:
        self.path_edit.setText(path)
        self._path_changed()

    def _path_changed(self) -> None:
        self._cache.clear()
        kind = self.kind()
        self._show_kind(kind)
        self.layers.blockSignals(True)
        self.layers.clear()
        self.layers.blockSignals(False)
        self.wall_layer.blockSignals(True)
        while self.wall_layer.count() > 1:
            self.wall_layer.removeItem(1)
        self.wall_layer.blockSignals(False)
        if kind == "ros":
            self._thresholds_from_yaml()
        self.schedule()

    def _thresholds_from_yaml(self) -> None:
        from core.world.maps.rosmap import read_yaml

        try:
            info = read_yaml(self.path_edit.text().strip())
        except MapError:
            return  # the preview says why
        for s, v in ((self.occ_slider, info.occupied_thresh), (self.free_slider, info.free_thresh)):
            s.blockSignals(True)
            s.setValue(round(v * 1000))
            s.blockSignals(False)
        self._update_labels()

    def _units_changed(self) -> None:
        self._cache.pop("dxf", None)
        self.schedule()

    def _fill_layers(self, imp: MapImport) -> None:
        if self.layers.count() or imp.kind != "dxf":
            return
        self.layers.blockSignals(True)
        self.wall_layer.blockSignals(True)
        for name, count in imp.stats["layers"].items():
            it = QListWidgetItem(name)
            it.setFlags(it.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            it.setCheckState(Qt.CheckState.Checked)
            it.setToolTip(f"{count} usable shapes")
            self.layers.addItem(it)
            self.wall_layer.addItem(name)
        self.layers.blockSignals(False)
        self.wall_layer.blockSignals(False)

    # ------------------------------------------------------------------ the import, off the GUI thread
    def schedule(self, *_) -> None:
        """Import again soon (the controls moved): one import per pause of the sliders."""
        self._timer.start()

    def busy(self) -> bool:
        return self._running > 0 or self._timer.isActive()

    def _start(self) -> None:
        path = self.path_edit.text().strip()
        self._generation += 1
        gen = self._generation
        if not path:
            self.preview.set_import(None, "Choose a map")
            return
        self.preview.set_import(self.preview.imp, "")
        self.stats.setText("Importing\u2026")
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(False)
        opt, kind, cache = self.options(), self.kind(), self._cache
        self._running += 1
        threading.Thread(target=self._work, args=(gen, path, kind, opt, cache), daemon=True, name="map-import").start()

    def _work(self, gen, path, kind, opt, cache) -> None:
        try:
            imp = import_dxf_cached(path, opt, cache) if kind == "dxf" else import_ros_cached(path, opt, cache)
            poses = pick_start_goal(imp.world, self.robot) if self.robot is not None else None
            result = (imp, poses)
        except MapError as e:
            result = e
        except Exception as e:  # shown, never lost in the thread
            result = MapError(path, f"{type(e).__name__}: {e}")
        try:
            self._relay.done.emit(gen, result)
        except RuntimeError:  # the dialog was closed meanwhile
            pass

    def _on_done(self, gen: int, result) -> None:
        self._running -= 1
        if gen != self._generation:
            return  # a newer import is under way
        ok = self.buttons.button(QDialogButtonBox.StandardButton.Ok)
        if isinstance(result, Exception):
            self.result_import = None
            self.preview.set_import(None, str(result))
            self.stats.setText(str(result))
            ok.setEnabled(False)
            return
        imp, poses = result
        self.result_import, self.poses = imp, poses
        self.preview.poses = poses
        self._fill_layers(imp)
        self.preview.set_import(imp)
        s = imp.stats
        text = (f"{s['blocks']} blocks, {s['vertices']} vertices; simplification error "
                f"{s['simplification_error_m'] * 100:.1f} cm; area kept {100 * s['area_kept']:.1f} %")
        if imp.kind == "ros":
            w, h = s["cells"]
            text += f"; {w} x {h} cells of {s['resolution_m'] * 100:g} cm, {s['specks_dropped']} specks dropped"
        else:
            text += f"; units {s['units']}, wall: {s['wall']}"
        if poses is None and self.robot is not None:
            text += "; the robot fits nowhere: start and goal stay"
        self.stats.setText(text)
        ok.setEnabled(True)


def apply_import(editor, imp: MapImport, poses=None) -> None:
    """Replace the editor's wall and blocks by the imported ones (and the start and goal by
    ``poses``) as one step of its undo stack."""
    doc = editor.doc
    stack = editor.stack
    stack.beginMacro(f"Import {os.path.basename(imp.source)}")
    try:
        wall = doc.world.wall
        editor.push(PointsEdit(doc, wall, wall.points, imp.world.wall.points, "wall"))
        for b in list(doc.world.blocks):
            editor.push(RemoveBlockEdit(doc, b, f"remove {b.name}"))
        for b in imp.world.blocks:
            editor.push(AddBlockEdit(doc, b, f"add {b.name}"))
        if wall.height != imp.world.wall.height:
            editor.push(AttrEdit(doc, wall, "height", wall.height, imp.world.wall.height, "wall height"))
        if poses is not None:
            for which, pose in zip((START, GOAL), poses):
                editor.push(PoseEdit(doc, which, doc.pose(which), pose, which))
    finally:
        stack.endMacro()
    editor.fit_world()


def open_import_dialog(editor, path: str | None = None) -> bool:
    """*World → Import map…*: True when a map was imported into ``editor``."""
    dlg = ImportMapDialog(editor, robot=editor.doc.robot, path=path)
    if dlg.exec() != QDialog.DialogCode.Accepted or dlg.result_import is None:
        return False
    apply_import(editor, dlg.result_import, dlg.poses)
    return True

