"""The main window's *Display* panel: which layers the 3D view draws, a top view and a saved
camera (RViz's Displays panel, OMPL.app's view options).

The toggles and the saved camera live in QSettings (``display/…``), so the studio opens as it
was left.
"""
from __future__ import annotations

import json

from PySide6.QtCore import QSettings, Signal
from PySide6.QtWidgets import QCheckBox, QGridLayout, QGroupBox, QLabel, QPushButton, QVBoxLayout, QWidget

from .view3d import LAYERS, View3D


class DisplayPanel(QWidget):
    """Check boxes ``boxes[name]`` for every layer of ``view`` and the camera buttons."""

    changed = Signal(str, bool)

    def __init__(self, view: View3D, settings: QSettings | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("DisplayPanel")
        self.view = view
        self.settings = settings
        lay = QVBoxLayout(self)
        lay.setContentsMargins(6, 6, 6, 6)
        layers = QGroupBox("Show")
        grid = QGridLayout(layers)
        self.boxes: dict[str, QCheckBox] = {}
        for i, (name, label) in enumerate(LAYERS.items()):
            box = QCheckBox(label, self)
            box.setObjectName(f"show_{name}")
            on = self._stored(name, view.layer_visible(name))
            box.setChecked(on)
            view.set_layer_visible(name, on)
            box.toggled.connect(lambda checked, n=name: self._toggle(n, checked))
            self.boxes[name] = box
            grid.addWidget(box, i // 2, i % 2)
        tips = {"tree": "The RRT tree of the last plan in Build RRT",
                "raw_path": "The last plan's path before RRPC",
                "odometry": "The robot's pose from its drives (after and during a Command editor run)",
                "labels": "The blocks' names",
                "scan": "What the simulated range sensor (360°, 8 m) sees from the robot's pose, "
                        "blocks unknown to the planner included"}
        for name, tip in tips.items():
            self.boxes[name].setToolTip(tip)
        lay.addWidget(layers)

        cam = QGroupBox("Camera")
        cg = QGridLayout(cam)
        self.top_button = QPushButton("Top view")
        self.top_button.setToolTip("Straight down on the whole world, nearly orthographic")
        self.top_button.clicked.connect(view.top_view)
        self.fit_button = QPushButton("Fit (3D)")
        self.fit_button.setToolTip("The perspective view of the whole world (Ctrl+0)")
        self.fit_button.clicked.connect(view.reset_camera)
        self.save_button = QPushButton("Save camera")
        self.save_button.clicked.connect(self.save_camera)
        self.restore_button = QPushButton("Saved camera")
        self.restore_button.clicked.connect(self.restore_camera)
        for i, b in enumerate((self.top_button, self.fit_button, self.save_button, self.restore_button)):
            cg.addWidget(b, i // 2, i % 2)
        self.camera_label = QLabel("")
        self.camera_label.setWordWrap(True)
        self.camera_label.setStyleSheet("color: #555;")
        cg.addWidget(self.camera_label, 2, 0, 1, 2)
        lay.addWidget(cam)
        lay.addStretch(1)
        self.restore_button.setEnabled(self.saved_camera() is not None)

    def _stored(self, name: str, default: bool) -> bool:
        if self.settings is None:
            return default
        v = self.settings.value(f"display/{name}")
        return default if v is None else str(v).lower() in ("1", "true")

    def _toggle(self, name: str, on: bool) -> None:
        self.view.set_layer_visible(name, on)
        if self.settings is not None:
            self.settings.setValue(f"display/{name}", bool(on))
        self.changed.emit(name, on)

    def save_camera(self) -> dict:
        cam = self.view.camera()
        if self.settings is not None:
            self.settings.setValue("display/camera", json.dumps(cam))
            self.settings.sync()
        self._saved = cam
        self.restore_button.setEnabled(True)
        self.camera_label.setText(f"Saved: distance {cam['distance']:.1f} m, elevation {cam['elevation']:.0f}°, "
                                  f"azimuth {cam['azimuth']:.0f}°")
        return cam

    def saved_camera(self) -> dict | None:
        if getattr(self, "_saved", None) is not None:
            return self._saved
        if self.settings is None:
            return None
        raw = self.settings.value("display/camera")
        try:
            cam = json.loads(raw) if raw else None
            if cam is not None:
                cam = {"center": tuple(float(v) for v in cam["center"])[:3], "distance": float(cam["distance"]),
                       "elevation": float(cam["elevation"]), "azimuth": float(cam["azimuth"]),
                       "fov": float(cam.get("fov", 60.0))}
        except (ValueError, TypeError, KeyError):  # a hand-edited settings file: no saved camera
            cam = None
        return cam

    def restore_camera(self) -> bool:
        cam = self.saved_camera()
        if cam is None:
            return False
        self.view.set_camera(cam)
        return True


__all__ = ["DisplayPanel"]
