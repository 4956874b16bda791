"""The shapes the World editor can insert, and the small dialog asking for their sizes."""
from __future__ import annotations

from dataclasses import dataclass

from PySide6.QtWidgets import QDialog, QDialogButtonBox, QDoubleSpinBox, QFormLayout, QSpinBox

from core.world import geometry as geo


@dataclass(frozen=True)
class Field:
    key: str
    label: str
    default: float
    minimum: float
    maximum: float
    integer: bool = False


@dataclass(frozen=True)
class ShapeKind:
    key: str
    title: str
    fields: tuple[Field, ...]

    def build(self, center, **sizes):
        """The polygon for ``sizes`` (missing sizes take their defaults); ``ValueError`` on bad sizes."""
        v = {f.key: sizes.get(f.key, f.default) for f in self.fields}
        unknown = set(sizes) - set(v)
        if unknown:
            raise ValueError(f"{self.title}: unknown size {', '.join(sorted(unknown))}")
        for f in self.fields:
            x = v[f.key]
            if not f.minimum <= x <= f.maximum:
                raise ValueError(f"{self.title}: {f.label.lower()} must be between {f.minimum:g} and {f.maximum:g}")
        c = (float(center[0]), float(center[1]))
        if self.key == "triangle":
            return geo.triangle(v["size"], c)
        if self.key == "square":
            return geo.square(v["size"], c)
        if self.key == "ngon":
            return geo.regular_polygon(int(v["sides"]), v["radius"], c)
        if self.key == "circle":
            return geo.circle(v["radius"], c, int(v["segments"]))
        if self.key == "star":
            if not v["inner"] < v["outer"]:
                raise ValueError("star: the inner radius must be smaller than the outer radius")
            return geo.star(int(v["tips"]), v["outer"], v["inner"], c)
        raise ValueError(f"unknown shape {self.key!r}")


SHAPES: dict[str, ShapeKind] = {
    k.key: k
    for k in (
        ShapeKind("triangle", "Triangle", (Field("size", "Side", 0.8, 0.01, 1000),)),
        ShapeKind("square", "Square", (Field("size", "Side", 0.8, 0.01, 1000),)),
        ShapeKind("ngon", "Regular n-gon", (Field("sides", "Sides", 6, 3, 64, True),
                                            Field("radius", "Radius", 0.5, 0.01, 1000))),
        ShapeKind("circle", "Circle", (Field("radius", "Radius", 0.4, 0.01, 1000),
                                       Field("segments", "Segments", 32, 8, 256, True))),
        ShapeKind("star", "Star", (Field("tips", "Tips", 5, 3, 64, True),
                                   Field("outer", "Outer radius", 0.6, 0.02, 1000),
                                   Field("inner", "Inner radius", 0.25, 0.01, 1000))),
    )
}


class ShapeDialog(QDialog):
    """Asks the sizes of a new shape and its height.  ``values()`` -> (sizes, height)."""

    def __init__(self, kind: str, parent=None, height: float = 0.4):
        super().__init__(parent)
        self.kind = SHAPES[kind]
        self.setWindowTitle(f"Insert {self.kind.title.lower()}")
        form = QFormLayout(self)
        self.inputs = {}
        for f in self.kind.fields:
            if f.integer:
                w = QSpinBox()
                w.setRange(int(f.minimum), int(f.maximum))
                w.setValue(int(f.default))
            else:
                w = QDoubleSpinBox()
                w.setDecimals(3)
                w.setRange(f.minimum, f.maximum)
                w.setSingleStep(0.05)
                w.setValue(f.default)
                w.setSuffix(" m")
            self.inputs[f.key] = w
            form.addRow(f.label, w)
        self.height_input = QDoubleSpinBox()
        self.height_input.setDecimals(3)
        self.height_input.setRange(0.001, 100)
        self.height_input.setValue(height)
        self.height_input.setSuffix(" m")
        form.addRow("Height", self.height_input)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def values(self):
        sizes = {k: (w.value()) for k, w in self.inputs.items()}
        return sizes, self.height_input.value()
