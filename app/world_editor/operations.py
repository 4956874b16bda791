"""The World editor's editing commands: points, blocks (insert, duplicate, delete), placing a
new shape with a click, poses, nudging.

Functions of the window (``ed``, an :class:`app.world_editor.window.WorldEditor`, whose methods
of the same names call them): each checks its input, refuses what it must (``ed.refuse``) and
pushes one undoable :mod:`core.session.editor_document` edit.
"""
from __future__ import annotations

import copy

from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QTransform

from core.world import geometry as geo
from core.world.model import Block

from .document import GOAL, START, AddBlockEdit, RemoveBlockEdit
from .shapes import SHAPES


def insert_vertex(ed, target, edge: int, local_point) -> bool:
    pts = ed.doc.points(target)
    pts.insert(edge + 1, (float(local_point[0]), float(local_point[1])))
    ok = ed.commit_points(target, pts, f"Add a point to {ed.doc.label(target)}")
    if ok:
        ed.set_selected_vertex(edge + 1)
    return ok


def remove_vertex(ed, target, index: int) -> bool:
    pts = ed.doc.points(target)
    if not 0 <= index < len(pts):
        return False
    del pts[index]
    ok = ed.commit_points(target, pts, f"Remove point {index + 1} of {ed.doc.label(target)}")
    if ok:
        ed.set_selected_vertex(None)
    return ok


def delete_pressed(ed) -> None:
    t = ed.selected
    if t is None:
        return
    if ed.vertex_mode and ed.selected_vertex is not None:
        ed.remove_vertex(t, ed.selected_vertex)
    else:
        ed.delete_selected()


def delete_selected(ed) -> bool:
    t = ed.selected
    if isinstance(t, Block):
        ed.select(None)
        ed.push(RemoveBlockEdit(ed.doc, t, f"Delete {ed.doc.label(t)}"))
        return True
    if t is not None:
        ed.refuse(f"{ed.doc.label(t).capitalize()} cannot be deleted; edit its points instead."
                    if t not in (START, GOAL) else f"The {t} cannot be deleted; drag it instead.")
    return False


def duplicate(ed) -> Block | None:
    t = ed.selected
    if not isinstance(t, Block):
        if t is not None:
            ed.refuse("Only blocks can be duplicated.")
        return None
    b = copy.deepcopy(t)
    b.name = ed.doc.unique_name(t.name)
    d = max(ed.grid_step, 0.25)
    b.points = geo.translate(t.points, d, -d)
    b.line = 0
    i = ed.doc.block_index(t) + 1
    ed.push(AddBlockEdit(ed.doc, b, f"Duplicate {ed.doc.label(t)} as \"{b.name}\"", i))
    ed.select(b)
    return b


def insert_shape(ed, kind: str, center=None, *, height: float = 0.4, name: str | None = None,
                     **sizes) -> Block | None:
    """Insert a new block of shape ``kind`` (``triangle``, ``square``, ``ngon``, ``circle``,
    ``star``; sizes as :data:`SHAPES` names them) centred at ``center`` (default: the cursor)."""
    if center is None:
        c = ed.insert_point()
        center = (c.x(), c.y())
    if isinstance(center, QPointF):
        center = (center.x(), center.y())
    if kind not in SHAPES:
        ed.refuse(f"Unknown shape {kind!r}.")
        return None
    try:
        pts = SHAPES[kind].build(center, **sizes)
    except ValueError as e:
        ed.refuse(str(e))
        return None
    problem = geo.polygon_problem(pts)
    if problem:
        ed.refuse(f"{SHAPES[kind].title}: {problem}.")
        return None
    b = Block(name=name or ed.doc.unique_name("block"), points=pts, height=float(height))
    ed.push(AddBlockEdit(ed.doc, b, f"Insert {SHAPES[kind].title.lower()} \"{b.name}\""))
    ed.select(b)
    return b


def insert_point(ed) -> QPointF:
    """Where a new shape goes: the cursor when it is over the view, else the view's centre."""
    vp = ed.view.viewport()
    if ed.last_cursor is not None and vp.rect().contains(ed.view.mapFromScene(ed.last_cursor)):
        return ed.snap(ed.last_cursor)
    return ed.snap(ed.view.mapToScene(vp.rect().center()))


def ask_and_insert(ed, kind: str, center=None):
    """Ask the sizes, then insert at ``center`` or, without one, where the user clicks next
    (a dashed outline follows the cursor until then; Esc cancels)."""
    answer = ed.ask_shape(kind)
    if answer is None:
        return None
    sizes, height = answer
    if center is not None:
        return ed.insert_shape(kind, center, height=height, **sizes)
    ed.start_placing(kind, sizes, height)
    return None


def start_placing(ed, kind: str, sizes: dict, height: float = 0.4) -> bool:
    ed.cancel_placing()
    try:
        pts = SHAPES[kind].build((0.0, 0.0), **sizes)
    except (KeyError, ValueError) as e:
        ed.refuse(str(e))
        return False
    ed.placing = (kind, dict(sizes), float(height))
    ed.world_scene.show_ghost(pts, ed.insert_point())
    ed.view.viewport().setCursor(Qt.CursorShape.CrossCursor)
    ed.statusBar().showMessage(f"Click where the {SHAPES[kind].title.lower()} goes (Esc cancels)")
    return True


def finish_placing(ed, scene_pt: QPointF):
    if ed.placing is None:
        return None
    kind, sizes, height = ed.placing
    ed.cancel_placing()
    p = ed.snap(scene_pt)
    return ed.insert_shape(kind, (p.x(), p.y()), height=height, **sizes)


def place_pose(ed, which: str, x: float, y: float) -> bool:
    new = copy.deepcopy(ed.doc.pose(which))
    new.x, new.y = x, y
    return ed.commit_pose(which, new, f"Place the {which} at ({x:.3f}, {y:.3f})")


def nudge(ed, dx: float, dy: float) -> None:
    t = ed.selected
    if t in (START, GOAL):
        p = ed.doc.pose(t)
        ed.place_pose(t, p.x + dx, p.y + dy)
    elif t is not None:
        ed.commit_transform(t, QTransform.fromTranslate(dx, dy), f"Nudge {ed.doc.label(t)}")
