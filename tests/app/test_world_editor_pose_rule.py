"""The World editor's pose rule on big worlds: built off the GUI thread after an edit, the answer the
same as the rule built at once, an older build's answer never shown after a newer edit."""
from __future__ import annotations

import random
import threading

import pytest

from app.world_editor.document import AddBlockEdit, PointsEdit
from app.world_editor.pose_rule import SYNC_VERTICES
from core.session.editor_document import pose_checker, pose_problems
from core.session.engine import MobileRobotEngine
from core.world import geometry as geo
from core.world.model import Block, Pose, new_project


def big_world(seed: int, n: int = 700):
    """Random stars and polygons in a hall: more vertices than the editor checks at once."""
    rnd = random.Random(seed)
    p = new_project(f"big{seed}")
    p.world.wall.points = geo.rectangle(120, 120, (60, 60))
    p.world.blocks = [Block(name=f"b{i}", points=geo.star(rnd.randint(4, 8), rnd.uniform(0.5, 1.2), 0.3,
                                                             (rnd.uniform(5, 115), rnd.uniform(5, 115))))
                      for i in range(n)]
    p.robot.start, p.robot.goal = Pose(2.0, 2.0, 0.0), Pose(118.0, 118.0, 0.0)
    assert p.world.vertex_count() > SYNC_VERTICES
    return p


def answers(doc):
    c = pose_checker(doc)  # the rule built at once, the reference
    return [pose_problems(doc, c, doc.pose(w)) for w in ("start", "goal")]


@pytest.mark.parametrize("seed", [1, 2])
def test_edit_builds_the_rule_off_the_gui_thread(qtbot, open_world_editor, seed):
    ed = open_world_editor(MobileRobotEngine(big_world(seed)))
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    before = ed.pose_rule.builds_off_thread
    # put a block right on the start: the answer must change to "collides"
    s = ed.doc.robot.start
    ed.push(AddBlockEdit(ed.doc, Block(name="onstart", points=geo.rectangle(1.0, 1.0, (s.x, s.y))), "add"))
    assert ed.pose_checking()  # the GUI thread did not build it
    text, bad = ed.pose_problems_text()
    assert "Checking" in text and not bad
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    assert ed.pose_rule.builds_off_thread == before + 1
    assert threading.main_thread().ident not in ed.pose_rule.thread_ids
    got = [ed.pose_problems(ed.doc.pose(w)) for w in ("start", "goal")]
    assert got == answers(ed.doc)
    assert any('"onstart"' in p for p in got[0])
    assert "onstart" in ed.panel.pose_state.text()  # the panel was refreshed when the answer came
    assert ed.markers["start"].ok is False


def test_newer_edit_wins_over_an_older_build(qtbot, open_world_editor):
    ed = open_world_editor(MobileRobotEngine(big_world(3)))
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    s = ed.doc.robot.start
    blocker = Block(name="blocker", points=geo.rectangle(1.0, 1.0, (s.x, s.y)))
    ed.push(AddBlockEdit(ed.doc, blocker, "add"))        # build 1: the start collides
    ed.push(PointsEdit(ed.doc, blocker, list(blocker.points),
                       [(x + 20.0, y + 20.0) for x, y in blocker.points], "move"))  # build 2: free again
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    ed.pose_rule.wait(60)
    qtbot.wait(50)  # any late result of build 1 delivered
    assert not ed.pose_checking()
    assert ed.pose_problems(ed.doc.robot.start) == answers(ed.doc)[0] == []


def test_small_world_is_checked_at_once(qtbot, open_world_editor):
    p = new_project("small")
    p.world.wall.points = geo.rectangle(10, 10, (5, 5))
    p.robot.start = Pose(2, 2, 0)
    ed = open_world_editor(MobileRobotEngine(p))
    ed.push(AddBlockEdit(ed.doc, Block(name="x", points=geo.rectangle(1, 1, (2, 2))), "add"))
    assert not ed.pose_checking()
    assert ed.pose_problems(ed.doc.robot.start) == answers(ed.doc)[0] != []
