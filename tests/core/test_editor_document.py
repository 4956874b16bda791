"""The World editor's document and its undoable edits (core.session.editor_document), without Qt.

Random sequences of edits on generated worlds (seeded): undoing them all gives back the
original project exactly, redoing them all gives the edited one, and every change reaches the
observers with the right kind and target.
"""
from __future__ import annotations

import copy
import random

import pytest
from test_sensing import random_world

from core.session.editor_document import (GOAL, ROBOT, START, AddBlockEdit, AttrEdit, EditorDocument, PointsEdit, PoseEdit,
                                  RemoveBlockEdit, nearest_edge)
from core.world.model import Block, Pose, Project, Robot


def _project(seed: int) -> Project:
    robot = Robot(name="r", shape=[(-0.3, -0.2), (0.3, -0.2), (0.3, 0.2), (-0.3, 0.2)], start=Pose(1, 1, 0),
                  goal=Pose(11, 8, 1.0))
    return Project(name=f"gen{seed}", world=random_world(seed), robot=robot)


def _snapshot(doc: EditorDocument):
    w, r = doc.world, doc.robot
    return (list(w.wall.points), [(b.name, list(b.points), b.height, b.material, b.known) for b in w.blocks],
            list(r.shape), r.start.as_tuple(), r.goal.as_tuple())


def _random_edit(doc: EditorDocument, rng: random.Random):
    blocks = doc.world.blocks
    kind = rng.randrange(6)
    if kind == 0 and blocks:
        b = rng.choice(blocks)
        dx, dy = rng.uniform(-1, 1), rng.uniform(-1, 1)
        return PointsEdit(doc, b, b.points, [(x + dx, y + dy) for x, y in b.points], "move"), ("points", b)
    if kind == 1:
        which = rng.choice((START, GOAL))
        new = Pose(rng.uniform(0, 12), rng.uniform(0, 9), rng.uniform(-3, 3))
        return PoseEdit(doc, which, doc.pose(which), new, "pose"), ("pose", which)
    if kind == 2 and blocks:
        b = rng.choice(blocks)
        attr, value = rng.choice((("name", doc.unique_name()), ("height", rng.uniform(0.1, 3)),
                                  ("known", not b.known)))
        return AttrEdit(doc, b, attr, getattr(b, attr), value, "attr"), ("attrs", b)
    if kind == 3:
        b = Block(name=doc.unique_name(), points=[(1, 1), (2, 1), (2, 2)])
        return AddBlockEdit(doc, b, "add", rng.randrange(len(blocks) + 1)), ("blocks", b)
    if kind == 4 and blocks:
        b = rng.choice(blocks)
        return RemoveBlockEdit(doc, b, "remove"), ("blocks", b)
    s = 1 + rng.uniform(-0.2, 0.2)
    return PointsEdit(doc, ROBOT, doc.robot.shape, [(x * s, y * s) for x, y in doc.robot.shape], "scale"), \
        ("points", ROBOT)


@pytest.mark.parametrize("seed", range(8))
def test_random_edits_undo_to_the_original_and_redo_to_the_edited_project(seed):
    doc = EditorDocument(_project(seed))
    seen = []
    doc.subscribe(lambda kind, target: seen.append((kind, target)))
    original = _snapshot(doc)
    rng = random.Random(seed)
    done, states = [], [original]
    for _ in range(40):
        edit, expected = _random_edit(doc, rng)
        seen.clear()
        edit.redo()
        assert seen == [expected]  # one notification, with the target itself (identity)
        assert seen[0][1] is expected[1]
        done.append(edit)
        states.append(_snapshot(doc))
    for i, edit in enumerate(reversed(done)):
        edit.undo()
        assert _snapshot(doc) == states[-2 - i]
    assert _snapshot(doc) == original
    for edit in done:
        edit.redo()
    assert _snapshot(doc) == states[-1]


def test_edits_keep_their_own_copies_of_poses_and_points():
    doc = EditorDocument(_project(1))
    before = copy.deepcopy(doc.pose(START))
    new = Pose(3, 4, 0.5)
    edit = PoseEdit(doc, START, doc.pose(START), new, "p")
    new.x = 99  # changing the caller's object afterwards changes nothing
    edit.redo()
    assert doc.pose(START).as_tuple() == (3, 4, 0.5)
    doc.pose(START).x = 7  # nor does changing the document's pose change the edit's copy
    edit.undo()
    assert doc.pose(START).as_tuple() == before.as_tuple()


def test_blocks_are_told_apart_by_identity_not_equality():
    doc = EditorDocument(_project(2))
    twin = copy.deepcopy(doc.world.blocks[0])
    AddBlockEdit(doc, twin, "add twin", 0).redo()
    assert doc.world.blocks[0] is twin and doc.block_index(doc.world.blocks[1]) == 1
    edit = RemoveBlockEdit(doc, doc.world.blocks[1], "remove the original")
    edit.redo()
    assert doc.world.blocks[0] is twin and doc.contains(twin) and not doc.contains(edit.block)
    edit.undo()
    assert doc.world.blocks[1] is edit.block


def test_unsubscribe_labels_frames_and_names():
    doc = EditorDocument(_project(3))
    seen = []
    stop = doc.subscribe(lambda *a: seen.append(a))
    doc.set_attr(doc.world.wall, "name", "outer")
    stop()
    doc.set_attr(doc.world.wall, "name", "other")
    assert seen == [("attrs", doc.world.wall)]
    assert doc.label(doc.world.wall) == 'wall "other"' and doc.label(ROBOT) == 'robot "r" shape'
    assert doc.label(START) == "start" and doc.label(doc.world.blocks[0]).startswith('block "')
    assert doc.frame(ROBOT).as_tuple() == doc.robot.start.as_tuple() and doc.frame(doc.world.wall) is None
    doc.world.blocks[0].name = "block7"
    assert doc.unique_name() == "block8" and doc.unique_name("pillar3") == "pillar1"


def test_nearest_edge_finds_the_foot_point():
    i, d, foot = nearest_edge([(0, 0), (4, 0), (4, 3), (0, 3)], 2.0, -1.0)
    assert (i, d, foot) == (0, 1.0, (2.0, 0.0))
    i, d, foot = nearest_edge([(0, 0), (4, 0), (4, 3), (0, 3)], 5.0, 1.5)
    assert i == 1 and d == 1.0 and foot == (4.0, 1.5)


# ---------------------------------------------------------------------- the editor's rules (Qt-free)

@pytest.mark.parametrize("seed", range(5))
def test_the_object_list_rows_and_targets_agree(seed):
    from core.session.editor_document import list_targets, row_of, target_at_row

    doc = EditorDocument(_project(seed))
    targets = list_targets(doc)
    assert targets[:4] == [doc.world.wall, ROBOT, START, GOAL] and len(targets) == 4 + len(doc.world.blocks)
    for row, t in enumerate(targets):
        assert row_of(doc, t) == row and target_at_row(doc, row) is t
    assert target_at_row(doc, len(targets)) is None and target_at_row(doc, -1) is None and row_of(doc, None) == -1
    if doc.world.blocks:
        gone = doc.world.blocks[0]
        doc.remove_block(gone)
        assert row_of(doc, gone) == -1


@pytest.mark.parametrize("seed", range(8))
def test_pose_problems_name_what_is_wrong_as_the_checker_sees_it(seed):
    from core.motion.collision import ConfigurationChecker
    from core.session.editor_document import pose_checker, pose_problems, pose_problems_text

    doc = EditorDocument(_project(seed))
    checker = pose_checker(doc)
    rng = random.Random(seed)
    reference = ConfigurationChecker(doc.world, doc.robot)
    for _ in range(30):
        pose = Pose(rng.uniform(-1, 13), rng.uniform(-1, 10), rng.uniform(-3, 3))
        probs = pose_problems(doc, checker, pose)
        hits = reference.colliding_blocks(pose)
        assert ("not inside the wall" in probs) == (not reference.inside_wall(pose))
        assert any(p.startswith("collides with") for p in probs) == bool(hits)
        if hits:
            assert f'"{doc.world.blocks[hits[0]].name}"' in probs[-1]
        assert (probs == []) == reference.is_free(pose)
    text, bad = pose_problems_text(doc, checker)
    assert bad == bool(pose_problems(doc, checker, doc.pose(START)) or pose_problems(doc, checker, doc.pose(GOAL)))
    assert pose_problems(doc, None, Pose(1, 1, 0)) == ["cannot be checked"]


def test_outside_wall_warning_moved_pose_and_dimensions():
    import math

    from core.session.editor_document import dimensions_text, moved_pose, outside_wall_warning

    doc = EditorDocument(_project(3))
    inside = Block(name="in", points=[(1, 1), (2, 1), (2, 2), (1, 2)])
    out = Block(name="out", points=[(-1, 1), (2, 1), (2, 2), (-1, 2)])
    assert outside_wall_warning(doc, inside) == ""
    assert 'block "out" lies partly outside the wall' in outside_wall_warning(doc, out)
    before = Pose(1, 2, 0.5)
    p = moved_pose(before, 3.0, 4.0, 2 * math.pi + 0.25)
    assert (p.x, p.y) == (3.0, 4.0) and p.theta == pytest.approx(0.25) and p is not before
    assert before.as_tuple() == (1, 2, 0.5)
    assert moved_pose(before, float("nan"), 0, 0) is None and moved_pose(before, 0, 0, float("inf")) is None
    assert dimensions_text(doc, inside) == 'block "in": 1.000 × 1.000 m, area 1.000 m², 4 points, convex'
    assert dimensions_text(doc, START).startswith("start: x 1.000 m, y 1.000 m") and dimensions_text(doc, None) == ""
