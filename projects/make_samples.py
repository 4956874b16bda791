"""Build the sample projects in this folder from the benchmark worlds (``bench/worlds``) plus what the studio adds
(resources, drives, limits, a drive script) and a planned path.  Run: ``python projects/make_samples.py``.

The path is planned reproducibly: the default planner and RRPC as ``mrs plan`` runs them, with a fixed seed
and an iteration limit instead of a time limit (``timeout`` out of reach), so every machine writes the same
samples; the path is checked by the validator before it is stored."""
from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from core.world.geometry import rectangle  # noqa: E402
from core.world.model import Block, Drive, Kinematics, Limits, Mapping, Material, Pose, Resources  # noqa: E402
from core.world.project import read_project, save_project  # noqa: E402

WORLDS = HERE.parent / "bench" / "worlds"  # the thesis's benchmark worlds, stored in the repo
SEED = 7                 # the samples' planning seed
MAX_ITERATIONS = 50_000  # the planner stops here at the latest (no time limit: the same path everywhere)

SCRIPT = """# bring drive 1 to Operation enabled and move in profile velocity mode
Open virtual:robot
Init 500k
StartRemoteNode 1
SdoWrite 1 0x6060 0 i8 3          // modes of operation: profile velocity
SdoWrite 1 0x6040 0 u16 0x06      // shutdown
SdoWrite 1 0x6040 0 u16 0x07      // switch on
SdoWrite 1 0x6040 0 u16 0x0F      // enable operation
SdoRead  1 0x6041 0 u16 expect 0x0237
SdoWrite 1 0x60FF 0 i32 1000      // target velocity
Sync
Sleep 100
Close
"""


def resources() -> Resources:
    return Resources(
        materials=[Material(name="wall", color="#b8b0a0"), Material(name="block", color="#4f7fbf"),
                   Material(name="robot", color="#e0a020"), Material(name="floor", color="#d8d8d0")],
        mappings=[Mapping(object="wall", material="wall"), Mapping(object="block", material="block"),
                  Mapping(object="robot", material="robot"), Mapping(object="floor", material="floor")],
    )


def omni_drives() -> list[Drive]:
    # three omni wheels 120 degrees apart, 0.2 m from the centre
    return [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05, name=f"wheel{i + 1}")
            for i in range(3)]


def diff_drives() -> list[Drive]:
    return [Drive(node=1, angle=math.radians(90), distance=0.25, radius=0.06, name="left"),
            Drive(node=2, angle=math.radians(-90), distance=0.25, radius=0.06, name="right")]


def planned_path(p):
    """The sample's path: DEFAULT_PLANNER then RRPC (with SHORTEN), seed SEED, iteration-bounded."""
    from core.motion.validator import MotionValidator
    from core.planning import DEFAULT_PLANNER, PlanningProblem, optimise, plan

    problem = PlanningProblem.from_project(p, seed=SEED, max_iterations=MAX_ITERATIONS, timeout=1e9)
    result = plan(problem, DEFAULT_PLANNER)
    if not result.found:
        raise SystemExit(f"{p.name}: {DEFAULT_PLANNER} found no path in {MAX_ITERATIONS} iterations "
                         f"({result.stop_reason}); a sample must ship with one")
    path = optimise(problem, result.path, seed=SEED).path
    path.planner, path.seed = result.planner, SEED
    r = p.robot
    check = MotionValidator(p.world.known_world(), r).check_path(path, start=r.start, goal=r.goal)
    if not check.ok:
        raise SystemExit(f"{p.name}: the planned path is not valid: {check.problems[0].message}")
    return path


def main(out: Path = HERE) -> None:
    """Write the samples into ``out`` (default: this folder)."""
    for name, desc in (("room", "Room with three walls for the omnidirectional robot"),
                       ("maze", "Maze of four long blocks"),
                       ("narrow", "Narrow passage between two blocks")):
        p = read_project(WORLDS / f"{name}.mrp")
        p.description = desc
        p.resources = resources()
        p.robot.drives = omni_drives()
        p.robot.limits = Limits()
        p.scripts = ["scripts/drives.cos"]
        p.files["scripts/drives.cos"] = SCRIPT.encode()
        if name == "narrow":
            # start and goal in opposite corners, off the gap's line: the only way leads through
            # the 0.8 m gap (the robot is 0.6 m wide), as the name promises; the shared world's
            # own start and goal face the gap on one line, so its straight motion is free
            p.robot.start = Pose(1.5, 1.5, 0.0)
            p.robot.goal = Pose(8.5, 8.5, 0.0)
        p.path = planned_path(p)
        save_project(p, out / f"{name}.mrp")

    # a differential robot in a room with a non-convex (L-shaped) block
    p = read_project(WORLDS / "room.mrp")
    p.name = "Differential robot"
    p.description = "Room with an L-shaped block; forward motion and turns of at most 30 degrees"
    p.world.blocks.append(Block(name="L", height=0.5,
                                points=[(6.2, 5.6), (7.4, 5.6), (7.4, 6.0), (6.6, 6.0), (6.6, 7.2), (6.2, 7.2)]))
    p.robot.kinematics = Kinematics(type="differential", max_turn=math.radians(30), turn_in_place=False)
    p.robot.drives = diff_drives()
    p.robot.limits = Limits()
    p.robot.goal = Pose(9, 4, math.radians(90))
    p.resources = resources()
    p.path = planned_path(p)
    save_project(p, out / "differential.mrp")
    print("written:", ", ".join(sorted(x.name for x in out.glob("*.mrp"))))


if __name__ == "__main__":
    main()
