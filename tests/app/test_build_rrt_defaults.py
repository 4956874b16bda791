"""Build RRT starts from the core's measured defaults (docs/planning.md, "Defaults")."""
from __future__ import annotations

import math
from pathlib import Path as FsPath

from app.build_rrt import BuildRRTWindow
from core.session.engine import MobileRobotEngine
from core.planning import DEFAULT_PLANNER
from core.planning.base import STEP_SHARE

ROOT = FsPath(__file__).resolve().parents[2]


def test_build_rrt_defaults_are_the_cores(qtbot):
    engine = MobileRobotEngine()
    engine.open(ROOT / "projects" / "room.mrp")
    w = BuildRRTWindow(engine)
    qtbot.addWidget(w)
    assert w.planner_combo.currentText() == DEFAULT_PLANNER
    assert w.step_spin.value() == 0.0 and w.step_spin.text() == w.step_spin.specialValueText()
    pr = w.problem()
    assert pr.step is None
    xs = [p[0] for p in engine.world.wall.points]
    ys = [p[1] for p in engine.world.wall.points]
    assert pr.step_m() == STEP_SHARE * math.hypot(max(xs) - min(xs), max(ys) - min(ys))
    w.step_spin.setValue(0.4)  # a step of one's own still wins
    assert w.problem().step == 0.4
    assert w.shutdown(timeout=60.0)  # a generous bound on the wait for the worker thread
