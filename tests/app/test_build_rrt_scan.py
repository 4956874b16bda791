"""Build RRT shows what the simulated range sensor sees from the shown configuration, and which
blocks the planner does not know (known="false")."""
from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from core.session.engine import MobileRobotEngine
from core.world.model import Pose
from core.drive.sensing import SegmentWorld

ROOT = FsPath(__file__).resolve().parents[2]


@pytest.fixture
def window(open_build_rrt):
    e = MobileRobotEngine()
    e.open(ROOT / "projects" / "corridor-detour.mrp")
    return open_build_rrt(e)


def test_unknown_blocks_are_drawn_dashed_and_see_through(window):
    items = [i for i in window.tree_plot.world_items() if hasattr(i, "block_known")]
    known = {b.name: b.known for b in window.engine.world.blocks}
    assert sorted(i.block_known for i in items) == sorted(known.values()) and not all(known.values())
    for i in items:
        dashed = i.pen().style().name == "DashLine"
        assert dashed == (not i.block_known)
        assert (i.brush().color().alpha() < 255) == (not i.block_known)


def test_the_scan_follows_the_shown_configuration_and_sees_the_unknown_crate(window):
    w = window
    w.show_robot(Pose(9.0, 1.2, 0.0))  # the unknown crate (x 11 ... 11.8) is 2 m ahead
    assert not w.tree_plot.scan_hits.isVisible()  # off until asked for
    w.scan_box.setChecked(True)
    xs, ys = w.tree_plot.scan_hits.getData()
    expect = SegmentWorld.from_world(w.engine.world).cast(9.0, 1.2, w.sensor.angles(), w.sensor.range_max)
    assert len(xs) == int(np.isfinite(expect).sum()) > 0
    ahead = int(np.argmin(np.abs(w.sensor.angles())))
    assert min(np.hypot(xs - 9.0, ys - 1.2)) == pytest.approx(min(expect))
    assert any(abs(x - 11.0) < 1e-9 and abs(y - 1.2) < 1e-9 for x, y in zip(xs, ys)) and expect[ahead] == pytest.approx(2.0)
    for p in w.plots:
        assert p.scan_rays.isVisible() and p.scan_hits.isVisible()
    w.show_robot(Pose(5.0, 1.2, 0.0))
    xs2, _ = w.tree_plot.scan_hits.getData()
    assert not np.array_equal(xs, xs2)  # cast again from the new configuration
    w.scan_box.setChecked(False)
    assert not any(p.scan_hits.isVisible() or p.scan_rays.isVisible() for p in w.plots)
