"""The 3D scene of a big world is built off the GUI thread, with a progress bar and Cancel
(issue 24, item 4).  No clock: what is pinned is where the work runs, that the view answers while
it runs (a Cancel click is handled), and that the result is the same scene."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from PySide6.QtCore import Qt

from app import scene
from app.view3d import View3D
from core.session.engine import MobileRobotEngine
from core.world import geometry as geo
from core.world.model import Block, new_project

pytestmark = pytest.mark.gl
T = 300_000  # generous: a loaded machine


def big_project(n: int = 3000):
    p = new_project()
    side = int(np.ceil(np.sqrt(n)))
    p.world.wall.points = geo.rectangle(side * 0.5 + 1, side * 0.5 + 1, (side * 0.25 + 0.5, side * 0.25 + 0.5))
    p.world.blocks = [Block(name=f"b{i}", points=geo.regular_polygon(3 + i % 5, 0.15, (0.75 + (i % side) * 0.5,
                                                                                    0.75 + (i // side) * 0.5)),
                            height=0.2 + 0.1 * (i % 3), known=i % 7 != 0) for i in range(n)]
    return p


def make_view(qtbot, project, **kw):
    v = View3D(MobileRobotEngine(project), auto_rotate=False, **kw)
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    return v


def test_a_big_world_builds_in_a_worker_thread_and_gives_the_same_scene(qtbot):
    p = big_project()
    v = make_view(qtbot, p)
    assert v.building()  # rebuild returned before the meshes were made
    assert v.progress.isVisible() and v.progress.cancel_button.isVisible()
    assert v.start_item is not None and v.robot_item is not None  # drawn at once
    qtbot.waitUntil(lambda: not v.building(), timeout=T)
    assert v.last_build.thread_id not in (None, threading.main_thread().ident)
    assert not v.progress.isVisible() and v.build_count == 1
    assert v.merged_blocks_item is not None and v.merged_blocks_item in v.gl.items
    # the same meshes as built at once, block by block
    expect = scene.world_meshes(p.world, wall_rgba=(1, 1, 1, 1), block_rgbas=[v._block_color(b) for b in p.world.blocks],
                                merge=True)
    flat = v.merged_blocks_item.flat  # the shared-vertex mesh: its full tiles are the same triangles
    assert sum(t.full[1] for t in flat.tiles) == len(expect.merged.faces)
    assert len(v.block_items) == len(p.world.blocks)
    for i in (0, 7, len(p.world.blocks) - 1):
        item = v.block_items[i]
        assert item is v.block_item(p.world.blocks[i].name) and not item.visible()
        np.testing.assert_allclose(item.opts["meshdata"].vertexes(), expect.blocks[i].vertices.astype(np.float32))


def test_cancel_stops_the_build_and_a_late_result_is_dropped(qtbot):
    v = make_view(qtbot, big_project(6000))
    assert v.building()
    job = v.last_build
    with qtbot.waitSignal(v.buildCancelled, timeout=T):
        qtbot.mouseClick(v.progress.cancel_button, Qt.MouseButton.LeftButton)
    assert not v.building() and job.cancelled and not v.progress.isVisible()
    assert any("cancelled" in p for p in v.problems)
    assert job.wait(300)  # the worker stops at its next check
    for _ in range(20):
        from PySide6.QtCore import QCoreApplication

        QCoreApplication.processEvents()
    assert v.build_count == 0 and v.merged_blocks_item is None and v.wall_item is None
    # built again on request
    v.rebuild()
    qtbot.waitUntil(lambda: v.build_count == 1, timeout=T)
    assert v.merged_blocks_item is not None


def test_a_newer_rebuild_replaces_a_running_one(qtbot):
    v = make_view(qtbot, big_project())
    first = v.last_build
    v.engine.project.world.blocks = v.engine.project.world.blocks[:2500]
    v.rebuild()
    second = v.last_build
    assert first.cancelled and second is not first
    qtbot.waitUntil(lambda: not v.building(), timeout=T)
    first.wait(300)
    assert v.build_count == 1 and len(v.block_items) == 2500


def test_small_worlds_are_still_built_at_once(qtbot):
    v = make_view(qtbot, new_project())
    assert not v.building() and v.build_count == 1 and v.wall_item is not None


def test_a_huge_wall_is_drawn_off_the_gui_thread(qtbot):
    """A noisy scanned wall of 30 000 vertices (the kind that froze the studio): built in the
    worker; its floor, triangulated the fast way, covers the wall's polygon."""
    import math

    import shapely

    n = 30000
    pts = [(20 + 15 * math.cos(2 * math.pi * i / n) * (1 + 0.03 * math.sin(41 * 2 * math.pi * i / n)),
            20 + 15 * math.sin(2 * math.pi * i / n) * (1 + 0.03 * math.sin(41 * 2 * math.pi * i / n))) for i in range(n)]
    p = new_project()
    p.world.wall.points = pts
    p.world.blocks = []
    p.robot.start.x = p.robot.start.y = p.robot.goal.x = p.robot.goal.y = 20
    v = make_view(qtbot, p)
    assert v.building()
    qtbot.waitUntil(lambda: not v.building(), timeout=T)
    assert v.wall_item is not None and v.floor_item is not None
    tri = v.floor_item.opts["meshdata"].vertexes()[:, :2].reshape(-1, 3, 2).astype(float)
    area = 0.5 * np.abs((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                        - (tri[:, 1, 1] - tri[:, 0, 1]) * (tri[:, 2, 0] - tri[:, 0, 0])).sum()
    assert area == pytest.approx(shapely.Polygon(pts).area, rel=1e-3)
