"""Project information (the thesis's figure 24) and hardware information dialogs."""
from __future__ import annotations

import math
import platform
import sys
from dataclasses import dataclass, field

from PySide6.QtWidgets import (QApplication, QDialog, QDialogButtonBox, QHeaderView, QTreeWidget, QTreeWidgetItem,
                               QVBoxLayout, QWidget)

from core.world.model import Pose, Project


@dataclass
class Node:
    """One row of an information tree: a label, a value and child rows."""

    label: str
    value: str = ""
    children: list["Node"] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.value = "" if self.value is None else str(self.value)

    def add(self, label: str, value: object = "", children: list["Node"] | None = None) -> "Node":
        n = Node(label, "" if value is None else str(value), children or [])
        self.children.append(n)
        return n

    def find(self, label: str) -> "Node | None":
        return next((c for c in self.children if c.label == label), None)


def _pose(p: Pose) -> str:
    return f"x = {p.x:g} m, y = {p.y:g} m, \u03b8 = {math.degrees(p.theta):g}\u00b0"


def _polygon(parent: Node, label: str, points) -> Node:
    n = parent.add(label, f"{len(points)} vertices")
    for i, (x, y) in enumerate(points):
        n.add(f"[{i}]", f"x = {x:g}, y = {y:g}")
    return n


def project_info(project: Project, location: str | None = None) -> list[Node]:
    """The entities of a project as a tree, in the order of the thesis's figure 24: scene
    parameters, resources, mappings of wall and blocks, wall polygon, block polygons, file path,
    robot mapping, robot polygon, start, goal, model (and the path and scripts)."""
    w, r, res = project.world, project.robot, project.resources
    roots: list[Node] = []

    scene = Node("Scene")
    scene.add("Name", project.name)
    if project.description:
        scene.add("Description", project.description)
    scene.add("Units", w.units)
    if w.wall.points:
        x0, y0, x1, y1 = w.bounds()
        scene.add("Bounds", f"x {x0:g} .. {x1:g} m, y {y0:g} .. {y1:g} m")
    scene.add("Blocks", len(w.blocks))
    scene.add("Vertices", w.vertex_count())
    roots.append(scene)

    resources = Node("Resources")
    mats = resources.add("Materials", len(res.materials))
    for m in res.materials:
        mats.add(m.name, m.color + (f", texture {m.texture}" if m.texture else ""))
    texs = resources.add("Textures", len(res.textures))
    for t in res.textures:
        state = "loaded" if t.href in project.files else "MISSING"
        texs.add(t.name, f"{t.href} ({state})")
    mods = resources.add("Models", len(res.models))
    for m in res.models:
        state = "loaded" if m.href in project.files else "MISSING"
        mods.add(m.name, f"{m.href}, scale {m.scale:g} ({state})")
    roots.append(resources)

    def mapping_text(obj: str) -> str:
        mp = res.mapping(obj)
        if mp is None:
            return "(none)"
        parts = [f"{k} {v}" for k, v in (("material", mp.material), ("texture", mp.texture), ("model", mp.model)) if v]
        return ", ".join(parts) or "(empty)"

    mappings = Node("Mappings")
    for obj in ("wall", "block", "floor"):
        mappings.add(obj, mapping_text(obj))
    roots.append(mappings)

    wall = Node("Wall", w.wall.name)
    wall.add("Height", f"{w.wall.height:g} m")
    if w.wall.material:
        wall.add("Material", w.wall.material)
    _polygon(wall, "Polygon", w.wall.points)
    roots.append(wall)

    blocks = Node("Blocks", len(w.blocks))
    for b in w.blocks:
        bn = blocks.add(b.name or "(unnamed)", f"height {b.height:g} m" + (f", material {b.material}" if b.material else ""))
        _polygon(bn, "Polygon", b.points)
    roots.append(blocks)

    roots.append(Node("File", location or project.source or "(not saved yet)"))

    robot = Node("Robot", r.name)
    robot.add("Mapping", mapping_text("robot"))
    _polygon(robot, "Polygon", r.shape)
    robot.add("Start", _pose(r.start))
    robot.add("Goal", _pose(r.goal))
    kin = r.kinematics.type
    if r.kinematics.is_differential and r.kinematics.turn_in_place:
        kin += ", turns in place"
    elif r.kinematics.max_turn is not None:
        kin += f", max turn {math.degrees(r.kinematics.max_turn):g}\u00b0"
    robot.add("Kinematics", kin)
    robot.add("Height", f"{r.height:g} m")
    mp = res.mapping("robot")
    robot.add("Model", r.model or (mp.model if mp and mp.model else "(footprint)"))
    if r.drives:
        drives = robot.add("Drives", len(r.drives))
        for d in r.drives:
            drives.add(d.name or f"node {d.node}", f"node {d.node}, angle {math.degrees(d.angle):g}\u00b0, "
                                                  f"distance {d.distance:g} m, wheel radius {d.radius:g} m")
    roots.append(robot)

    if project.path is not None:
        p = project.path
        pn = Node("Path", f"{len(p.configurations)} configurations")
        pn.add("Length", f"{p.length():.3f} m")
        if p.planner:
            pn.add("Planner", p.planner)
        if p.seed is not None:
            pn.add("Seed", p.seed)
        for i, c in enumerate(p.configurations[:200]):
            pn.add(f"[{i}]", _pose(c))
        if len(p.configurations) > 200:
            pn.add("...", f"{len(p.configurations) - 200} more")
        roots.append(pn)
    if project.scripts:
        sn = Node("Scripts", len(project.scripts))
        for i, s in enumerate(project.scripts):
            sn.add(f"[{i}]", s)  # the entry name in the value column: it has the room
        roots.append(sn)
    return roots


def hardware_info(view=None) -> list[tuple[str, str]]:
    """OpenGL facts from the view's context (when given) and the versions of the libraries."""
    import numpy
    import OpenGL
    import pyqtgraph
    import PySide6
    import shapely
    from PySide6.QtCore import qVersion

    out: list[tuple[str, str]] = []
    if view is not None:
        out.extend(view.gl_info().items())
    app = QApplication.instance()
    if app is not None:
        out.append(("Qt platform", QApplication.platformName()))
        scr = QApplication.primaryScreen()
        if scr is not None:
            g = scr.geometry()
            out.append(("Screen", f"{g.width()} x {g.height()}, {scr.logicalDotsPerInch():.0f} dpi"))
    out.append(("Qt", qVersion()))
    out.append(("PySide6", PySide6.__version__))
    out.append(("pyqtgraph", pyqtgraph.__version__))
    out.append(("PyOpenGL", OpenGL.__version__))
    out.append(("shapely", shapely.__version__))
    out.append(("numpy", numpy.__version__))
    try:
        import can

        out.append(("python-can", can.__version__))
    except Exception as e:  # pragma: no cover
        out.append(("python-can", f"not available ({e})"))
    try:
        import trimesh

        out.append(("trimesh", trimesh.__version__))
    except Exception:  # pragma: no cover
        pass
    out.append(("Python", sys.version.split()[0]))
    out.append(("System", f"{platform.system()} {platform.release()} ({platform.machine()})"))
    return out


def _fill(tree: QTreeWidget, nodes: list[Node], parent: QTreeWidgetItem | None = None) -> None:
    for n in nodes:
        item = QTreeWidgetItem([n.label, n.value])
        if parent is None:
            tree.addTopLevelItem(item)
        else:
            parent.addChild(item)
        _fill(tree, n.children, item)


class _TreeDialog(QDialog):
    def __init__(self, title: str, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle(title)
        self.tree = QTreeWidget(self)
        self.tree.setColumnCount(2)
        self.tree.setHeaderLabels(["Entity", "Value"])
        self.tree.setAlternatingRowColors(True)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Close, self)
        buttons.rejected.connect(self.reject)
        buttons.accepted.connect(self.accept)
        lay = QVBoxLayout(self)
        lay.addWidget(self.tree)
        lay.addWidget(buttons)
        self.resize(560, 620)

    def top_labels(self) -> list[str]:
        return [self.tree.topLevelItem(i).text(0) for i in range(self.tree.topLevelItemCount())]


class ProjectInfoDialog(_TreeDialog):
    """A tree of the open project's entities."""

    def __init__(self, project: Project, location: str | None = None, parent: QWidget | None = None):
        super().__init__(f"Project information: {project.name}", parent)
        self.nodes = project_info(project, location)
        _fill(self.tree, self.nodes)
        for i in range(self.tree.topLevelItemCount()):
            it = self.tree.topLevelItem(i)
            if it.text(0) in ("Scene", "Mappings", "Wall", "File", "Robot"):
                it.setExpanded(True)
        # the entity column follows what is shown (also after expanding a collapsed branch)
        self.tree.header().setSectionResizeMode(0, QHeaderView.ResizeMode.ResizeToContents)


class HardwareInfoDialog(_TreeDialog):
    """OpenGL vendor / renderer / version of the 3D view and library versions."""

    def __init__(self, view=None, parent: QWidget | None = None):
        super().__init__("Hardware information", parent)
        self.tree.setHeaderLabels(["Property", "Value"])
        self.rows = hardware_info(view)
        for k, v in self.rows:
            self.tree.addTopLevelItem(QTreeWidgetItem([k, v]))
        self.tree.setRootIsDecorated(False)
        self.tree.resizeColumnToContents(0)
        self.resize(620, 420)

    def value(self, key: str) -> str | None:
        return dict(self.rows).get(key)


__all__ = ["Node", "project_info", "hardware_info", "ProjectInfoDialog", "HardwareInfoDialog"]
