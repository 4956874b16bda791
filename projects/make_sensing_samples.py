"""Build the sample projects with blocks the planner does not know (``known="false"``), for
``mrs drive`` (``docs/sensing.md``).  Run: ``python projects/make_sensing_samples.py``.

- ``corridor-detour.mrp``: two corridors around a long island; the short (south) one is closed
  by an unknown crate, so the robot must see it, stop, and take the north corridor.
- ``corridor-closed.mrp``: a single corridor closed wall to wall by an unknown crate: the run
  must end with "no path" and the drives stopped.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from core.world.geometry import rectangle  # noqa: E402
from core.world.model import Block, Limits, Pose, Project, Robot, Wall, World  # noqa: E402
from core.world.project import save_project  # noqa: E402
from make_samples import omni_drives, resources  # noqa: E402


def robot(start: Pose, goal: Pose) -> Robot:
    return Robot(name="omni3", shape=rectangle(0.6, 0.4), start=start, goal=goal, drives=omni_drives(),
                 limits=Limits())


def box(name: str, x0: float, y0: float, x1: float, y1: float, *, known: bool = True, height: float = 0.4) -> Block:
    return Block(name=name, points=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)], height=height, known=known)


def corridor_detour() -> Project:
    # the crate is 10 m down the corridor: beyond the sensor's 8 m at the start
    world = World(wall=Wall(name="hall", points=rectangle(20, 6, (10, 3)), height=0.6),
                  blocks=[box("island", 2.5, 2.4, 17.5, 3.6),
                          box("crate", 11.0, 0.0, 11.8, 2.4, known=False, height=0.5)])
    return Project(name="Corridor with an unknown crate",
                   description="The short south corridor is closed by a crate the map does not show: "
                               "the robot sees it, stops and takes the north corridor",
                   world=world, robot=robot(Pose(1.0, 1.2, 0.0), Pose(19.0, 1.2, 0.0)), resources=resources())


def corridor_closed() -> Project:
    world = World(wall=Wall(name="corridor", points=rectangle(20, 2.4, (10, 1.2)), height=0.6),
                  blocks=[box("door", 11.0, 0.0, 11.8, 2.4, known=False, height=0.6)])
    return Project(name="Corridor closed by an unknown door",
                   description="The only corridor is closed wall to wall by a door the map does not show: "
                               "the run must end with no path",
                   world=world, robot=robot(Pose(1.0, 1.2, 0.0), Pose(19.0, 1.2, math.radians(90))),
                   resources=resources())


def main() -> None:
    for name, make in (("corridor-detour", corridor_detour), ("corridor-closed", corridor_closed)):
        save_project(make(), HERE / f"{name}.mrp")
        print("written:", f"{name}.mrp")


if __name__ == "__main__":
    main()
