"""Semantic checks of a project: what a well-formed file can still get wrong."""
from __future__ import annotations

import math

from core.world import geometry as geo
from core.motion.collision import ConfigurationChecker
from core.motion.validator import keep
from core.world.model import Project
from core.world.issues import ProjectIssue
from core.world.text import quote


def validate(project: Project) -> list[ProjectIssue]:
    """Every semantic problem of ``project`` (empty when it is fine to plan on)."""
    issues: list[ProjectIssue] = []
    world_entry = project.hrefs.get("world", "world.xml")
    robot_entry = project.hrefs.get("robot", "robot.xml")
    polygons_ok = True

    def shape_issue(entry: str, line: int, label: str, problem: str | None) -> None:
        nonlocal polygons_ok
        if problem:
            polygons_ok = False
            issues.append(ProjectIssue(entry, line or None, f"{label}: {problem}"))

    wall = project.world.wall
    shape_issue(world_entry, wall.line, f"wall {quote(wall.name)}" if wall.name else "wall", geo.polygon_problem(wall.points))
    names: set[str] = set()
    for b in project.world.blocks:
        shape_issue(world_entry, b.line, f"block {quote(b.name)}", geo.polygon_problem(b.points))
        if b.name and b.name in names:
            issues.append(ProjectIssue(world_entry, b.line or None, f"block {quote(b.name)}: another block has this name"))
        names.add(b.name)
    robot = project.robot
    shape_issue(robot_entry, robot.shape_extras.line, f"robot {quote(robot.name)} shape", geo.polygon_problem(robot.shape))
    kin = robot.kinematics
    if kin.max_turn is not None and not 0 < kin.max_turn <= math.pi:
        issues.append(ProjectIssue(robot_entry, kin.line or None, "kinematics: max-turn must be in (0, 180] degrees"))
    if not polygons_ok:
        return issues

    checker = ConfigurationChecker(project.world, robot)  # the pose rule the planners use
    keep(checker.validator)  # a plan on the project just read reuses its prepared world
    who = "the robot" if not robot.clearance > 0 else f"the robot (with its clearance of {robot.clearance:g} m)"
    for tag in ("start", "goal"):
        pose = getattr(robot, tag)
        where = f"x={pose.x:g} y={pose.y:g} theta={math.degrees(pose.theta):g}"
        contacts = checker.contacts(pose)
        if not contacts.inside_wall:
            issues.append(ProjectIssue(robot_entry, pose.line or None,
                                       f"{tag} ({where}): {who} is not inside the wall"))
        if contacts.blocks:
            blocks = ", ".join(quote(project.world.blocks[i].name)
                               + ("" if project.world.blocks[i].known else ' (known="false")') for i in contacts.blocks)
            issues.append(ProjectIssue(robot_entry, pose.line or None,
                                       f"{tag} ({where}): {who} collides with block {blocks}"))
    return issues
