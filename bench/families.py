"""World families for the planner benchmark: every world is generated from a seed, so nothing in
the planner can be tuned to it.  ``make(family, seed) -> Project``.

Families (``FAMILIES``): forests of 25 / 100 / 400 / 800 random rotated blocks, a bug trap (a
U-shaped non-convex block around the start, open away from the goal), a door that forces a turn
(a wall with a door narrower than the robot is long; start and goal headings across it), thin
walls (1 cm thick, staggered gaps), a long maze (a random depth-first maze of thin walls), random
non-convex blocks (stars and L shapes), and differential robots (the door and a forest with a
turn-limited differential robot).
"""
from __future__ import annotations

import math

import numpy as np

from core.world import geometry as geo
from core.world.model import Block, Kinematics, Pose, Project, Robot, Wall, World
from core.motion.validator import MotionValidator

ROBOT_SHAPE = geo.rectangle(0.6, 0.4)


def _project(name, size, blocks, start, goal, shape=ROBOT_SHAPE, kinematics=None):
    w, h = size
    world = World(wall=Wall(name="wall", points=geo.rectangle(w, h, (w / 2, h / 2))),
                  blocks=[Block(name=f"b{i}", points=[(float(x), float(y)) for x, y in b]) for i, b in enumerate(blocks)])
    robot = Robot(name="robot", shape=shape, start=Pose(*start), goal=Pose(*goal),
                  kinematics=kinematics or Kinematics())
    return Project(name=name, world=world, robot=robot)


def _keep_free(project: Project, clearance: float = 0.0) -> Project:
    """Drop the blocks that make the start or the goal (grown by ``clearance``) not free."""
    r = project.robot
    keep = []
    for b in project.world.blocks:
        poly = geo.to_shapely(b.points)
        ok = True
        for p in (r.start, r.goal):
            fp = geo.to_shapely(r.footprint_at(p)).buffer(clearance)
            if poly.intersects(fp):
                ok = False
        if ok:
            keep.append(b)
    project.world.blocks = keep
    return project


def forest(n: int, seed: int) -> Project:
    rng = np.random.default_rng([n, seed])
    # 20 m square up to 200 blocks, then growing (one block per 2 m^2); blocks shrink as they
    # get more, covering 12 % of the floor up to 100 blocks, 6 % beyond, so that the gaps
    # between small blocks still let the 0.6 x 0.4 m robot through
    size = max(20.0, math.sqrt(2.0 * n))
    cover = 0.12 if n <= 100 else 0.06
    side = math.sqrt(cover * size * size / n)
    blocks = []
    for _ in range(n):
        cx, cy = rng.uniform(0, size, 2)
        a, b = side * rng.uniform(0.6, 1.4), side * rng.uniform(0.6, 1.4)
        blocks.append(geo.place(geo.rectangle(a, b), cx, cy, rng.uniform(-math.pi, math.pi)))
    p = _project(f"forest{n}", (size, size), blocks, (1.0, 1.0, 0.0), (size - 1.0, size - 1.0, math.pi / 2))
    # blocks must lie inside the wall
    p.world.blocks = [b for b in p.world.blocks if all(0.01 < x < size - 0.01 and 0.01 < y < size - 0.01
                                                       for x, y in b.points)]
    return _keep_free(p, 0.3)


def bug_trap(seed: int) -> Project:
    rng = np.random.default_rng([101, seed])
    w, h = 14.0, 10.0
    cx, cy = rng.uniform(4.0, 5.0), rng.uniform(4.0, 6.0)
    r_out, t = rng.uniform(1.6, 2.0), 0.25
    # a U open to the left (away from the goal on the right): outer box minus inner box minus the mouth
    outer = geo.rectangle(2 * r_out, 2 * r_out, (cx, cy))
    inner = geo.to_shapely(geo.rectangle(2 * (r_out - t), 2 * (r_out - t), (cx, cy)))
    mouth = geo.to_shapely(geo.rectangle(r_out, rng.uniform(0.9, 1.2), (cx - r_out, cy)))
    u = geo.to_shapely(outer).difference(inner).difference(mouth)
    u = u.simplify(0.0)
    blocks = [geo.from_shapely(u)]
    return _project("bug-trap", (w, h), blocks, (cx, cy, rng.uniform(-math.pi, math.pi)),
                    (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0))


def door(seed: int, kinematics=None) -> Project:
    """A wall across the room with one door 0.55 m wide; the 0.9 x 0.3 m robot fits through only
    turned across it, and starts and ends heading along the wall."""
    rng = np.random.default_rng([202, seed])
    w, h = 12.0, 8.0
    x = rng.uniform(5.0, 7.0)
    t = rng.uniform(0.1, 0.4)
    gap = 0.55
    y = rng.uniform(1.5, h - 1.5)
    blocks = [geo.rectangle(t, y - gap / 2, (x, (y - gap / 2) / 2)),
              geo.rectangle(t, h - y - gap / 2, (x, (h + y + gap / 2) / 2))]
    shape = geo.rectangle(0.9, 0.3)
    return _project("door" if kinematics is None else "door-differential", (w, h), blocks,
                    (rng.uniform(1.0, 3.0), rng.uniform(1.5, h - 1.5), math.pi / 2),
                    (rng.uniform(9.0, 11.0), rng.uniform(1.5, h - 1.5), math.pi / 2), shape=shape, kinematics=kinematics)


def thin_walls(seed: int) -> Project:
    rng = np.random.default_rng([303, seed])
    w, h = 16.0, 8.0
    blocks = []
    xs = np.linspace(3.0, 13.0, 4) + rng.uniform(-0.5, 0.5, 4)
    for i, x in enumerate(xs):
        gap_w = rng.uniform(0.8, 1.2)
        gy = rng.uniform(1.0, h - 1.0 - gap_w)
        if gy > 0.05:
            blocks.append(geo.rectangle(0.01, gy, (x, gy / 2)))
        top = gy + gap_w
        if h - top > 0.05:
            blocks.append(geo.rectangle(0.01, h - top, (x, (h + top) / 2)))
    return _project("thin-walls", (w, h), blocks, (1.0, rng.uniform(1, h - 1), 0.0),
                    (w - 1.0, rng.uniform(1, h - 1), math.pi))


def maze(seed: int, cols: int = 5, rows: int = 4, cell: float = 2.0) -> Project:
    """A random depth-first maze of 5 cm walls; start in one corner cell, goal in the opposite."""
    rng = np.random.default_rng([404, seed])
    seen = np.zeros((cols, rows), bool)
    open_e = set()  # (i, j, 'E'/'N') removed walls
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        i, j = stack[-1]
        nb = [(i + di, j + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))
              if 0 <= i + di < cols and 0 <= j + dj < rows and not seen[i + di, j + dj]]
        if not nb:
            stack.pop()
            continue
        ni, nj = nb[int(rng.integers(len(nb)))]
        seen[ni, nj] = True
        if ni != i:
            open_e.add((min(i, ni), j, "E"))
        else:
            open_e.add((i, min(j, nj), "N"))
        stack.append((ni, nj))
    t = 0.05
    blocks = []
    for i in range(cols):
        for j in range(rows):
            if i < cols - 1 and (i, j, "E") not in open_e:
                blocks.append(geo.rectangle(t, cell + t, ((i + 1) * cell, (j + 0.5) * cell)))
            if j < rows - 1 and (i, j, "N") not in open_e:
                blocks.append(geo.rectangle(cell + t, t, ((i + 0.5) * cell, (j + 1) * cell)))
    w, h = cols * cell, rows * cell
    # walls touching the outer wall stay inside it
    clipped = []
    box = geo.to_shapely(geo.rectangle(w - 0.02, h - 0.02, (w / 2, h / 2)))
    for b in blocks:
        g = geo.to_shapely(b).intersection(box)
        if g.area > 1e-6:
            clipped.append(geo.from_shapely(g))
    return _project("maze", (w, h), clipped, (cell / 2, cell / 2, 0.0), (w - cell / 2, h - cell / 2, 0.0))


def nonconvex(seed: int, n: int = 14) -> Project:
    rng = np.random.default_rng([505, seed])
    size = 16.0
    blocks = []
    for _ in range(n):
        cx, cy = rng.uniform(1.5, size - 1.5, 2)
        if rng.random() < 0.5:  # a star
            k = int(rng.integers(5, 9))
            r1, r2 = rng.uniform(0.6, 1.1), rng.uniform(0.2, 0.4)
            ang = np.linspace(0, 2 * math.pi, 2 * k, endpoint=False) + rng.uniform(0, math.pi)
            pts = [(cx + (r1 if i % 2 == 0 else r2) * math.cos(a), cy + (r1 if i % 2 == 0 else r2) * math.sin(a))
                   for i, a in enumerate(ang)]
        else:  # an L
            a, b, t = rng.uniform(1.0, 2.0), rng.uniform(1.0, 2.0), rng.uniform(0.2, 0.4)
            L = [(0, 0), (a, 0), (a, t), (t, t), (t, b), (0, b)]
            pts = geo.place(L, cx, cy, rng.uniform(-math.pi, math.pi))
        blocks.append(pts)
    p = _project("nonconvex", (size, size), blocks, (1.0, 1.0, 0.0), (size - 1.0, size - 1.0, 0.0))
    # no two blocks overlapping (the format wants simple, separate blocks) and inside the wall
    keep, polys = [], []
    for b in p.world.blocks:
        g = geo.to_shapely(b.points)
        if not g.is_valid or any(g.intersects(o) for o in polys) or not all(0.05 < x < size - 0.05 and 0.05 < y < size - 0.05 for x, y in b.points):
            continue
        keep.append(b)
        polys.append(g)
    p.world.blocks = keep
    return _keep_free(p, 0.3)


def forest_differential(seed: int) -> Project:
    p = forest(100, seed)
    p.name = "forest100-differential"
    p.robot.kinematics = Kinematics("differential", math.radians(45))
    return p


def sample(name: str):
    """One of the sample projects in ``projects/`` (the same world for every seed: only the
    planner's seed changes)."""
    from pathlib import Path

    from core.world.project import read_project

    location = Path(__file__).resolve().parents[1] / "projects" / f"{name}.mrp"
    return lambda seed: read_project(location)


FAMILIES = {
    "room": sample("room"),
    "sample-maze": sample("maze"),
    "narrow": sample("narrow"),
    "forest25": lambda s: forest(25, s),
    "forest100": lambda s: forest(100, s),
    "forest400": lambda s: forest(400, s),
    "forest800": lambda s: forest(800, s),
    "bug-trap": bug_trap,
    "door": door,
    "thin-walls": thin_walls,
    "maze": maze,
    "nonconvex": nonconvex,
    "door-differential": lambda s: door(s, Kinematics("differential", math.radians(60))),
    "forest100-differential": forest_differential,
}


def make(family: str, seed: int) -> Project:
    p = FAMILIES[family](seed)
    v = MotionValidator(p.world, p.robot)
    assert v.is_valid(p.robot.start) and v.is_valid(p.robot.goal), (family, seed)
    return p
