"""Blocks unknown to the planner (``known="false"`` on ``<block>``): read, written, validated,
refused under a start or goal, left out of planning."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from core.cli import main as mrs
from core.world.model import Block, Pose, new_project
from core.planning import PlanningProblem, path_is_valid, plan
from core.world.project import ProjectError, read_project, save_project

PROJECT = b'<project format="mrp" version="1" name="T">\n  <world href="world.xml"/>\n  <robot href="robot.xml"/>\n</project>\n'
ROBOT = b"""<robot version="1" name="r">
  <shape><point x="-0.3" y="-0.2"/><point x="0.3" y="-0.2"/><point x="0.3" y="0.2"/><point x="-0.3" y="0.2"/></shape>
  <start x="1" y="1" theta="0"/>
  <goal x="%s" y="%s" theta="0"/>
  <kinematics type="omnidirectional"/>
</robot>
"""


def world(known: str | None) -> bytes:
    attr = "" if known is None else f' known="{known}"'
    return (b'<world version="1" units="m">\n'
            b'  <wall name="room" height="0.6"><point x="0" y="0"/><point x="10" y="0"/><point x="10" y="8"/>'
            b'<point x="0" y="8"/></wall>\n'
            + f'  <block name="crate" height="0.4"{attr}>\n'.encode()
            + b'    <point x="4" y="0"/><point x="5" y="0"/><point x="5" y="8"/><point x="4" y="8"/>\n'
            b'  </block>\n</world>\n')


def make(tmp_path: Path, known: str | None, goal=(9, 7)) -> Path:
    target = tmp_path / "t.mrp"
    with zipfile.ZipFile(target, "w") as zf:
        zf.writestr("project.xml", PROJECT)
        zf.writestr("world.xml", world(known))
        zf.writestr("robot.xml", ROBOT % (str(goal[0]).encode(), str(goal[1]).encode()))
    return target


@pytest.mark.parametrize("known, expected", [(None, True), ("true", True), ("false", False)])
def test_the_attribute_reads_absent_means_known(tmp_path, known, expected):
    assert read_project(make(tmp_path, known)).world.blocks[0].known is expected


@pytest.mark.parametrize("raw", ["no", "False", "0", "", "yes"])
def test_anything_but_true_or_false_is_refused_with_the_line(tmp_path, raw):
    with pytest.raises(ProjectError) as e:
        read_project(make(tmp_path, raw))
    messages = [str(i) for i in e.value.issues]
    assert messages == [f'world.xml:3: block "crate": known={raw!r} must be true or false']


def test_written_only_when_unknown_and_survives_a_round_trip(tmp_path):
    p = new_project()
    p.world.blocks.append(Block(name="hidden", points=[(7, 1), (8, 1), (8, 2), (7, 2)], known=False))
    save_project(p, tmp_path / "a.mrp")
    with zipfile.ZipFile(tmp_path / "a.mrp") as zf:
        text = zf.read("world.xml").decode()
    assert text.count('known="false"') == 1 and 'known="true"' not in text
    q = read_project(tmp_path / "a.mrp")
    assert [b.known for b in q.world.blocks] == [True, False]
    assert q.world == p.world


def test_mrs_check_refuses_a_goal_inside_an_unknown_block(tmp_path, capsys):
    code = mrs(["check", str(make(tmp_path, "false", goal=(4.5, 4)))])
    err = capsys.readouterr().err
    assert code == 2
    assert 'goal (x=4.5 y=4 theta=0): the robot collides with block "crate" (known="false")' in err


def test_the_planner_plans_on_the_known_blocks_only(tmp_path):
    # the crate closes the room from wall to wall: with it known there is no way, unknown the planner goes through
    p = read_project(make(tmp_path, "false"))
    problem = PlanningProblem.from_project(p, seed=1, max_iterations=3000, timeout=60)
    assert [b.name for b in problem.world.blocks] == []
    result = plan(problem, "rrt-connect")
    assert result.found
    assert path_is_valid(problem.world, p.robot, result.path)
    assert not path_is_valid(p.world, p.robot, result.path)      # it crosses the real crate
    assert p.world.known_world().blocks == [] and len(p.world.blocks) == 1


def test_a_stored_path_is_checked_on_the_known_map(tmp_path, capsys):
    p = read_project(make(tmp_path, "false"))
    from core.world.model import Path as MPath
    p.path = MPath([p.robot.start, Pose(9, 7, 0)])
    save_project(p, tmp_path / "with-path.mrp")
    assert mrs(["check", str(tmp_path / "with-path.mrp")]) == 0, capsys.readouterr().err
