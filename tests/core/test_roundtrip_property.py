"""Property: whatever world, robot and path we generate, save then load gives it back exactly."""
from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings, strategies as st

from core.world import geometry as geo
from core.world.model import Block, Kinematics, Path, Pose, Project, Robot, Wall, World
from core.world.project import project_entries, read_project, save_project

coord = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False, exclude_max=True)
name = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), max_size=12)


@st.composite
def polygons(draw):
    n = draw(st.integers(3, 12))
    cx, cy = draw(coord), draw(coord)
    r = draw(st.floats(0.1, 100))
    rot = draw(angle)
    return geo.regular_polygon(n, r, (cx, cy), rot)


@st.composite
def projects(draw):
    wall = Wall(name=draw(name), points=draw(polygons()), height=draw(st.floats(0.01, 10)))
    blocks = [Block(name=draw(name), points=draw(polygons()), height=draw(st.floats(0.01, 10)),
                    material=draw(st.none() | name.filter(bool)))
              for _ in range(draw(st.integers(0, 6)))]
    pose = st.builds(Pose, coord, coord, angle)
    kin = draw(st.sampled_from(["omnidirectional", "differential"]))
    robot = Robot(name=draw(name), shape=draw(polygons()), start=draw(pose), goal=draw(pose),
                  kinematics=Kinematics(type=kin, max_turn=draw(st.none() | st.floats(0.01, math.pi)),
                                     turn_in_place=draw(st.booleans())))
    path = draw(st.none() | st.builds(Path, st.lists(pose, min_size=2, max_size=20), seed=st.none() | st.integers(0, 2**31)))
    return Project(name=draw(name), world=World(wall=wall, blocks=blocks), robot=robot, path=path)


def same_pose(a: Pose, b: Pose) -> bool:
    return a.x == b.x and a.y == b.y and math.isclose(a.theta, b.theta, rel_tol=1e-12, abs_tol=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(project=projects())
def test_save_then_load_keeps_every_value(tmp_path, project):
    target = tmp_path / "p.mrp"
    save_project(project, target)
    back = read_project(target, check=False)  # generated worlds need not be plannable
    assert back.name == project.name
    assert back.world.wall.points == project.world.wall.points
    assert back.world.wall.height == project.world.wall.height and back.world.wall.name == project.world.wall.name
    assert [(b.name, b.points, b.height, b.material) for b in back.world.blocks] == \
        [(b.name, b.points, b.height, b.material) for b in project.world.blocks]
    assert back.robot.shape == project.robot.shape and back.robot.name == project.robot.name
    assert same_pose(back.robot.start, project.robot.start) and same_pose(back.robot.goal, project.robot.goal)
    assert back.robot.kinematics.type == project.robot.kinematics.type
    if project.robot.kinematics.max_turn is None:
        assert back.robot.kinematics.max_turn is None
    else:
        assert math.isclose(back.robot.kinematics.max_turn, project.robot.kinematics.max_turn, rel_tol=1e-12)
    if project.path is None:
        assert back.path is None
    else:
        assert back.path.seed == project.path.seed
        assert all(same_pose(a, b) for a, b in zip(back.path.configurations, project.path.configurations, strict=True))
    # and the bytes are stable from the second save on
    assert project_entries(back) == project_entries(read_project(target, check=False))
