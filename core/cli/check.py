"""``mrs check PROJECT`` and ``mrs info PROJECT [--json]``."""
from __future__ import annotations

import json
import math
import sys

from typing import TYPE_CHECKING

from core.world.text import clean, quote
from core.cli import fail

if TYPE_CHECKING:  # imported when a project is read, not when mrs starts
    from core.world.model import Project
    from core.world.project import ProjectIssue


def register(sub) -> None:
    p = sub.add_parser("check", help="check a project: format and meaning (exit 0 valid, 2 invalid)")
    p.add_argument("project", metavar="PROJECT", help=".mrp file or unpacked project folder")
    p.set_defaults(func=run_check)
    p = sub.add_parser("info", help="what a project holds: world, robot, resources")
    p.add_argument("project", metavar="PROJECT")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_info)


def load_or_report(location: str, *, check: bool = True) -> Project | None:
    """The project, or None after printing every problem to stderr."""
    from core.world.project import ProjectError, read_project

    try:
        return read_project(location, check=check)
    except ProjectError as e:
        for issue in e.issues:
            print(issue, file=sys.stderr)
        return None


def path_problems(project: Project) -> list[ProjectIssue]:
    """What is wrong with the stored path (``docs/spec/project-format.md``, "valid path"): it
    must start at the start, end at the goal, and every motion must be free on the known map
    (blocks ``known="false"`` left out) and, for a differential robot, every turn but the last
    within max-turn.  One linear pass of the one validity rule
    (``core.motion.validator.MotionValidator.check_path``); the first failing motion is named with the
    line of the configuration it ends at."""
    path = project.path
    if path is None:
        return []
    from core.world.project import ProjectIssue
    from core.motion.validator import MotionValidator

    entry = project.hrefs.get("path", "path.xml")
    c = path.configurations
    r = project.robot
    check = MotionValidator(project.world.known_world(), r).check_path(path, start=r.start, goal=r.goal)
    return [ProjectIssue(entry, (c[p.index].line if p.index < len(c) else path.line) or path.line or None, p.message)
            for p in check.problems]


def resource_file_problems(project: Project) -> list[ProjectIssue]:
    """Textures and models that resources.xml (or robot.xml's model) names but the project does
    not hold: the studio would warn and fall back to a colour or the footprint."""
    from core.world.project import ProjectIssue

    res = project.resources
    entry = project.hrefs.get("resources", "resources.xml")
    out: list[ProjectIssue] = []
    for kind, items in (("texture", res.textures), ("model", res.models)):
        for item in items:
            if item.href and item.href not in project.files:
                out.append(ProjectIssue(entry, item.line or None,
                                        f"{kind} {quote(item.name)}: file {quote(item.href)} is not in the project"))
    model = project.robot.model
    if model and model not in project.files and not any(m.name == model or m.href == model for m in res.models):
        out.append(ProjectIssue(project.hrefs.get("robot", "robot.xml"), project.robot.line or None,
                                f"robot model {quote(model)} is not in the project"))
    return out


def run_check(args) -> int:
    project = load_or_report(args.project)
    if project is None:
        return 2
    problems = resource_file_problems(project) + path_problems(project)
    for issue in problems:
        print(issue, file=sys.stderr)
    if problems:
        return 2
    print(f"{clean(args.project)}: ok ({clean(project.name)}: {len(project.world.blocks)} blocks, "
          f"{project.world.vertex_count()} vertices" + (f", a valid {len(project.path)}-configuration path"
                                                       if project.path else "") + ")")
    return 0


def describe(project: Project) -> dict:
    from core.world.geometry import EPS, area

    w, r, res = project.world, project.robot, project.resources

    def poly_area(points):  # `info` reads without the checks (and without shapely): a shape may
        a = area(points)    # have 0 or 2 points or no area; `check` says whether it is simple
        return round(a, 6) if a >= EPS else None

    def pose(p):
        return {"x": p.x, "y": p.y, "theta": round(math.degrees(p.theta), 9)}

    return {
        "name": project.name,
        "description": project.description,
        "wall": {"name": w.wall.name, "area_m2": poly_area(w.wall.points), "vertices": len(w.wall.points),
                 "height": w.wall.height, "bounds": list(w.bounds()) if w.wall.points else None},
        "blocks": [{"name": b.name, "vertices": len(b.points), "area_m2": poly_area(b.points),
                    "height": b.height} for b in w.blocks],
        "robot": {"name": r.name, "vertices": len(r.shape), "kinematics": r.kinematics.type,
                  "max_turn_deg": None if r.kinematics.max_turn is None else round(math.degrees(r.kinematics.max_turn), 9),
                  "turn_in_place": r.kinematics.is_differential and r.kinematics.turn_in_place,
                  "drives": [d.node for d in r.drives], "model": r.model},
        "start": pose(r.start),
        "goal": pose(r.goal),
        "path": None if project.path is None else {"configurations": len(project.path),
                                                   "length_m": round(project.path.length(), 6),
                                                   "planner": project.path.planner},
        "resources": {"materials": [m.name for m in res.materials], "textures": [t.name for t in res.textures],
                      "models": [m.name for m in res.models],
                      "mappings": {m.object: (m.model or m.material or m.texture) for m in res.mappings}},
        "scripts": project.scripts,
        "files": sorted(project.files),
    }


def run_info(args) -> int:
    project = load_or_report(args.project, check=False)
    if project is None:
        return 2
    info = describe(project)
    if args.json:
        try:
            text = json.dumps(info, allow_nan=False)
        except ValueError:  # a number that JSON cannot hold: the reader's range should make this impossible
            return fail(f"{clean(args.project)}: the project holds a number that is not finite; refused")
        print(text)
        return 0
    def m2(a):
        return "no area (not a polygon)" if a is None else f"{a:g} m²"

    print(f"Project   {clean(info['name'])}" + (f" - {clean(info['description'])}" if info["description"] else ""))
    wall = info["wall"]
    print(f"Wall      {clean(wall['name'])}: {wall['vertices']} vertices, {m2(wall['area_m2'])}, height {wall['height']:g} m")
    print(f"Blocks    {len(info['blocks'])}" + "".join(
        f"\n          {clean(b['name'])}: {b['vertices']} vertices, {m2(b['area_m2'])}, height {b['height']:g} m"
        for b in info["blocks"]))
    rb = info["robot"]
    kin = rb["kinematics"] + (" (turns in place)" if rb.get("turn_in_place") else
                              f" (max turn {rb['max_turn_deg']:g}°)" if rb["max_turn_deg"] else "")
    print(f"Robot     {clean(rb['name'])}: {rb['vertices']}-vertex footprint, {kin}"
          + (f", drives {rb['drives']}" if rb["drives"] else ""))
    for tag in ("start", "goal"):
        p = info[tag]
        print(f"{tag.capitalize():<9} x={p['x']:g} y={p['y']:g} theta={p['theta']:g}°")
    if info["path"]:
        print(f"Path      {info['path']['configurations']} configurations, {info['path']['length_m']:.3f} m")
    res = info["resources"]
    print(f"Resources {len(res['materials'])} materials, {len(res['textures'])} textures, {len(res['models'])} models;"
          f" mappings {clean(res['mappings'] or '-')}")
    return 0
