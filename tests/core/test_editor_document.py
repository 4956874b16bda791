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
