"""The World editor's pose rule on big worlds: after an edit the whole world's rule is never built
(on no thread: it held the GIL and paused the window), the answer is the MotionValidator's of the
blocks near the poses -- the same as the whole world's rule built at once -- and where even that
local world is big (a huge wall) it is built off the GUI thread, an older build's answer never
shown after a newer edit."""
from __future__ import annotations

import math
import random
import threading

import pytest
from PySide6.QtCore import QCoreApplication

from app.world_editor.document import AddBlockEdit, PointsEdit, PoseEdit
from app.world_editor.pose_rule import SYNC_VERTICES, LocalPoseChecker
from core.motion import validator as vmod
from core.motion.pieces import DEFAULT_ROTATION_TOLERANCE
from core.motion.validator import footprint_reach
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


def huge_wall_world(seed: int):
    """A hall whose wall alone has more vertices than the editor checks at once (a ring of 1 800
    teeth), a few blocks: even the rule local to a pose is big."""
    rnd = random.Random(seed)
    p = new_project(f"wall{seed}")
    p.world.wall.points = geo.star(1800, 60.0, 59.5, (60, 60))
    p.world.blocks = [Block(name=f"b{i}", points=geo.rectangle(1.0, 1.0, (rnd.uniform(40, 80), rnd.uniform(40, 80))))
                      for i in range(20)]
    p.robot.start, p.robot.goal = Pose(30.0, 60.0, 0.0), Pose(90.0, 60.0, 0.0)
    assert len(p.world.wall.points) > SYNC_VERTICES
    return p


def answers(doc):
    c = pose_checker(doc)  # the whole world's rule built at once, the reference
    return [pose_problems(doc, c, doc.pose(w)) for w in ("start", "goal")]


@pytest.fixture
def validators_made(monkeypatch):
    """(blocks, thread) of every MotionValidator made from now on."""
    made = []
    init = vmod.MotionValidator.__init__

    def spy(self, world, robot, **kw):
        made.append((len(world.blocks), threading.get_ident()))
        init(self, world, robot, **kw)

    monkeypatch.setattr(vmod.MotionValidator, "__init__", spy)
    return made


@pytest.mark.parametrize("seed", [1, 2])
def test_an_edit_of_a_big_world_never_builds_the_whole_worlds_rule(qtbot, open_world_editor, validators_made, seed):
    ed = open_world_editor(MobileRobotEngine(big_world(seed)))
    n = len(ed.doc.world.blocks)
    # put a block right on the start, move a block elsewhere: the start's answer changes to "collides"
    s = ed.doc.robot.start
    ed.push(AddBlockEdit(ed.doc, Block(name="onstart", points=geo.rectangle(1.0, 1.0, (s.x, s.y))), "add"))
    far = ed.doc.world.blocks[n // 2]
    ed.push(PointsEdit(ed.doc, far, list(far.points), [(x + 0.05, y) for x, y in far.points], "move"))
    assert not ed.pose_checking()  # answered at once ...
    got = [ed.pose_problems(ed.doc.pose(w)) for w in ("start", "goal")]
    assert validators_made and max(b for b, _ in validators_made) < 30  # ... by validators of a few blocks
    assert ed.pose_rule.builds_off_thread == 0
    assert got == answers(ed.doc)  # the whole world's answer
    assert any('"onstart"' in p for p in got[0])
    assert "onstart" in ed.panel.pose_state.text()
    assert ed.markers["start"].ok is False


def test_a_pose_moved_onto_a_block_is_checked_where_it_lands(qtbot, open_world_editor):
    ed = open_world_editor(MobileRobotEngine(big_world(4)))
    target = ed.doc.world.blocks[123]
    cx, cy = geo.centroid(target.points)  # a star's centre: inside it
    before = ed.doc.robot.goal
    ed.push(PoseEdit(ed.doc, "goal", before, Pose(cx, cy, 0.4), "move goal"))
    got = ed.pose_problems(ed.doc.robot.goal)
    assert got == answers(ed.doc)[1] and f'"{target.name}"' in got[0]
    assert ed.markers["goal"].ok is False
    ed.stack.undo()
    assert ed.pose_problems(ed.doc.robot.goal) == answers(ed.doc)[1]


def test_random_poses_answer_as_the_whole_world(qtbot, open_world_editor):
    """The editor's checker (what scripts and the tests ask) at random poses: the whole world's."""
    ed = open_world_editor(MobileRobotEngine(big_world(5)))
    local = ed.checker()
    assert isinstance(local, LocalPoseChecker)
    full = pose_checker(ed.doc)
    rnd = random.Random(5)
    hits = 0
    for _ in range(150):
        p = Pose(rnd.uniform(-1, 121), rnd.uniform(-1, 121), rnd.uniform(-math.pi, math.pi))
        assert pose_problems(ed.doc, local, p) == pose_problems(ed.doc, full, p), p
        assert local.is_free(p) == full.is_free(p)
        hits += bool(full.colliding_blocks(p))
    assert 5 < hits < 145


def _shift_wall(ed, dx: float):
    wall = ed.doc.world.wall
    ed.push(PointsEdit(ed.doc, wall, list(wall.points), [(x + dx, y) for x, y in wall.points], "move wall"))


def test_a_huge_local_world_is_built_off_the_gui_thread(qtbot, open_world_editor):
    ed = open_world_editor(MobileRobotEngine(huge_wall_world(1)))
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    before = ed.pose_rule.builds_off_thread
    s = ed.doc.robot.start
    ed.push(AddBlockEdit(ed.doc, Block(name="onstart", points=geo.rectangle(1.0, 1.0, (s.x, s.y))), "add"))
    assert not ed.pose_checking()  # the huge wall's validator is kept: a block edit is answered at once
    assert any('"onstart"' in p for p in ed.pose_problems(s))
    _shift_wall(ed, 0.01)  # the wall's validator must be made again: off the GUI thread
    assert ed.pose_checking()
    text, bad = ed.pose_problems_text()
    assert "Checking" in text and not bad
    assert ed._pose_ok(Pose(50.0, 50.0, 0.0))  # a drag's preview meanwhile: no verdict, not red
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    assert ed.pose_rule.builds_off_thread == before + 1
    assert threading.main_thread().ident not in ed.pose_rule.thread_ids
    got = [ed.pose_problems(ed.doc.pose(w)) for w in ("start", "goal")]
    assert got == answers(ed.doc)
    assert any('"onstart"' in p for p in got[0])
    assert "onstart" in ed.panel.pose_state.text()  # the panel was refreshed when the answer came
    assert ed.markers["start"].ok is False


def test_newer_edit_wins_over_an_older_build(qtbot, open_world_editor):
    ed = open_world_editor(MobileRobotEngine(huge_wall_world(3)))
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    s = ed.doc.robot.start
    blocker = Block(name="blocker", points=geo.rectangle(1.0, 1.0, (s.x, s.y)))
    ed.push(AddBlockEdit(ed.doc, blocker, "add"))
    _shift_wall(ed, 0.01)  # build 1: the start collides
    assert ed.pose_checking()
    ed.push(PointsEdit(ed.doc, blocker, list(blocker.points),
                       [(x + 20.0, y + 20.0) for x, y in blocker.points], "move"))  # build 2: free again
    qtbot.waitUntil(lambda: not ed.pose_checking(), timeout=120_000)
    assert ed.pose_rule.wait(60)  # the worker is idle: every result it made is posted ...
    QCoreApplication.sendPostedEvents(ed.pose_rule)  # ... and now delivered (a late build 1 too)
    assert not ed.pose_checking()
    assert ed.pose_problems(ed.doc.robot.start) == answers(ed.doc)[0] == []


def test_an_edit_makes_only_the_edited_blocks_validator_again(qtbot, open_world_editor):
    """The validators of the blocks near the poses are kept between edits: moving a block far
    from both poses makes none, moving one near the start makes that one (and the start's answer
    follows it)."""
    ed = open_world_editor(MobileRobotEngine(big_world(6)))
    ed.pose_problems_text()
    cache = ed.pose_rule.validators
    made = cache.made
    far = ed.doc.world.blocks[350]
    ed.push(PointsEdit(ed.doc, far, list(far.points), [(x + 0.05, y) for x, y in far.points], "move"))
    ed.pose_problems_text()
    assert cache.made == made
    s = ed.doc.robot.start
    R = footprint_reach(ed.doc.robot) - DEFAULT_ROTATION_TOLERANCE - vmod.NEAR_SLACK  # the footprint's radius
    near = Block(name="near", points=geo.rectangle(0.4, 0.4, (s.x + R + 0.205, s.y)))  # within reach, not touching
    ed.push(AddBlockEdit(ed.doc, near, "add"))
    assert cache.made == made + 1 and ed.pose_problems(s) == answers(ed.doc)[0] == []
    ed.push(PointsEdit(ed.doc, near, list(near.points), [(x - R - 0.205, y) for x, y in near.points], "move"))
    assert cache.made == made + 2
    assert ed.pose_problems(s) == answers(ed.doc)[0] and '"near"' in ed.pose_problems(s)[0]


def test_small_world_is_checked_at_once(qtbot, open_world_editor):
    p = new_project("small")
    p.world.wall.points = geo.rectangle(10, 10, (5, 5))
    p.robot.start = Pose(2, 2, 0)
    ed = open_world_editor(MobileRobotEngine(p))
    ed.push(AddBlockEdit(ed.doc, Block(name="x", points=geo.rectangle(1, 1, (2, 2))), "add"))
    assert not ed.pose_checking()
    assert ed.pose_problems(ed.doc.robot.start) == answers(ed.doc)[0] != []


def _generated():
    """The generated worlds and poses of ``tests/core/test_near_validator.py`` (crowded halls,
    L-shaped walls, huge simplified blocks, clearances, non-convex footprints, near-edge poses)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "core" / "test_near_validator.py"
    spec = importlib.util.spec_from_file_location("near_validator_cases", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_editors_local_checker_is_the_whole_validator_on_generated_worlds():
    from app.world_editor.pose_rule import ValidatorCache
    from core.motion.validator import MotionValidator, block_boxes
    from core.world.model import Robot

    gen = _generated()
    cache = ValidatorCache()  # shared, as between edits: entries of one world never answer another's
    seen = free = 0
    for seed, rng, world, robot in gen._cases(16):
        full = MotionValidator(world, robot)
        local = LocalPoseChecker(world, robot, block_boxes(world), cache)
        for pose in gen._poses(world, Robot(shape=full.shape), rng, 40):
            q = pose.as_tuple()
            want = full.pose_contacts(q)
            assert local.contacts(q) == want, (seed, q)
            assert local.is_free(q) == full.is_valid(q) == want.free, (seed, q)
            assert local.inside_wall(q) == want.inside_wall and local.colliding_blocks(q) == list(want.blocks)
            seen, free = seen + 1, free + want.free
    assert seen == 16 * 40 and 0.1 * seen < free < 0.9 * seen
