"""Generated worlds for the sense-plan drive loop (``mrs drive``): blocks the map does not show
(``known=False``), drawn from a seed, so nothing in the loop can be tuned to one world.
``make(family, seed) -> Project``; ``FAMILIES`` maps a name to (builder, solvable).

The robot is the samples' 0.6 x 0.4 m base with its drives and motion limits: three omni wheels,
or (``*-diff``) two wheels of a differential base.  Families (every block named ``u*`` is unknown):

- ``thin-wall``: a 5 cm unknown wall across the room with one 1.1-1.5 m gap at a random height;
- ``gap``: two unknown blocks across the room leaving a 1.0 m gap (0.4 m robot) at a random height;
- ``near-start``: an unknown block 3, 8 or 15 cm (seed % 3) in front of, beside or behind the start
  footprint, a second one further on;
- ``sliver``: an unknown block overlapping a known one, sticking out 10-25 cm into the way;
- ``maze``: a random depth-first maze of 5 cm walls (2 m cells), every other wall unknown;
- ``pillars``: 20 unknown pillars (0.2-0.4 m) in a room;
- ``u-trap`` / ``u-trap-diff``: an unknown U open towards the start, across the straight way,
  beyond the sensor's range at the start;
- ``detour`` / ``detour-diff``: an unknown wall across the room leaving one opening at one end,
  beyond the sensor's range at the start;
- ``enclosed``: the goal enclosed by unknown blocks (unsolvable: "no path" expected);
- ``door-closed``: the only door of a long wall closed by an unknown block far from the start
  (unsolvable).
"""
from __future__ import annotations

import math

import numpy as np

from core.world import geometry as geo
from core.world.model import Block, Drive, Kinematics, Limits, Pose, Project, Robot, Wall, World
from families import ROBOT_SHAPE, maze_openings  # noqa: F401  (bench/families.py: the shared generators)


def omni_drives() -> list[Drive]:
    return [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05, name=f"wheel{i + 1}")
            for i in range(3)]


def diff_drives() -> list[Drive]:
    return [Drive(node=1, angle=math.radians(90), distance=0.25, radius=0.06, name="left"),
            Drive(node=2, angle=math.radians(-90), distance=0.25, radius=0.06, name="right")]


def _box(name, x0, y0, x1, y1, known=False):
    return Block(name=name, points=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)], height=0.5, known=known)


def _project(name, w, h, blocks, start, goal, differential=False) -> Project:
    kin = Kinematics(type="differential") if differential else Kinematics()
    robot = Robot(name="base", shape=ROBOT_SHAPE, start=Pose(*start), goal=Pose(*goal), kinematics=kin,
                  drives=diff_drives() if differential else omni_drives(), limits=Limits())
    return Project(name=name, world=World(wall=Wall(name="wall", points=geo.rectangle(w, h, (w / 2, h / 2)), height=0.6),
                                          blocks=list(blocks)), robot=robot)


def thin_wall(seed: int) -> Project:
    rng = np.random.default_rng([11, seed])
    w, h = 10.0, 6.0
    x = rng.uniform(4.0, 6.0)
    gap = rng.uniform(1.1, 1.5)
    gy = rng.uniform(0.3, h - 0.3 - gap)
    blocks = []
    if gy > 0.05:
        blocks.append(_box("u1", x, 0.01, x + 0.05, gy))
    if h - gy - gap > 0.05:
        blocks.append(_box("u2", x, gy + gap, x + 0.05, h - 0.01))
    return _project("thin-wall", w, h, blocks, (1.0, rng.uniform(1.0, h - 1.0), 0.0),
                    (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0))


def gap(seed: int) -> Project:
    rng = np.random.default_rng([12, seed])
    w, h = 10.0, 6.0
    x = rng.uniform(4.0, 6.0)
    gy = rng.uniform(0.8, h - 1.8)
    t = rng.uniform(0.2, 0.6)
    blocks = [_box("u1", x, 0.01, x + t, gy), _box("u2", x, gy + 1.0, x + t, h - 0.01)]
    return _project("gap", w, h, blocks, (1.0, rng.uniform(1.0, h - 1.0), 0.0),
                    (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0))


def near_start(seed: int) -> Project:
    rng = np.random.default_rng([13, seed])
    w, h = 10.0, 6.0
    d = (0.03, 0.08, 0.15)[seed % 3]
    sx, sy = 2.0, rng.uniform(2.0, h - 2.0)
    side = int(rng.integers(3))          # 0 in front, 1 beside (left), 2 behind
    size = rng.uniform(0.3, 0.8)
    if side == 0:
        b = _box("u1", sx + 0.3 + d, sy - size / 2, sx + 0.3 + d + 0.3, sy + size / 2)
    elif side == 1:
        b = _box("u1", sx - size / 2, sy + 0.2 + d, sx + size / 2, sy + 0.2 + d + 0.3)
    else:
        b = _box("u1", sx - 0.3 - d - 0.3, sy - size / 2, sx - 0.3 - d, sy + size / 2)
    ox = rng.uniform(4.5, 6.0)
    other = _box("u2", ox, sy - 0.5, ox + 0.4, sy + 0.5)
    return _project("near-start", w, h, [b, other], (sx, sy, 0.0), (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0))


def sliver(seed: int) -> Project:
    rng = np.random.default_rng([14, seed])
    w, h = 10.0, 6.0
    x = rng.uniform(4.0, 5.5)
    ky = rng.uniform(2.2, 3.0)              # a known block from the floor up to ky
    known = _box("k1", x, 0.01, x + 0.8, ky, known=True)
    out = rng.uniform(0.10, 0.25)
    unknown = _box("u1", x + 0.1, ky - 0.3, x + 0.7, ky + out)
    return _project("sliver", w, h, [known, unknown], (1.0, rng.uniform(1.0, ky), 0.0),
                    (w - 1.0, rng.uniform(1.0, ky), 0.0))


def maze(seed: int, cols: int = 5, rows: int = 3, cell: float = 2.0) -> Project:
    rng = np.random.default_rng([15, seed])
    open_e = maze_openings(rng, cols, rows)
    # a few more openings: mazes with loops, so the hidden walls force detours, not dead ends only
    for _ in range(3):
        i, j = int(rng.integers(cols - 1)), int(rng.integers(rows))
        open_e.add((i, j, "E"))
    t = 0.05
    w, h = cols * cell, rows * cell
    blocks = []
    k = 0
    for i in range(cols):
        for j in range(rows):
            walls = []
            if i < cols - 1 and (i, j, "E") not in open_e:
                walls.append(((i + 1) * cell - t / 2, max(j * cell, 0.01), (i + 1) * cell + t / 2,
                              min((j + 1) * cell, h - 0.01)))
            if j < rows - 1 and (i, j, "N") not in open_e:
                walls.append((max(i * cell, 0.01), (j + 1) * cell - t / 2, min((i + 1) * cell + t / 2, w - 0.01),
                              (j + 1) * cell + t / 2))
            for x0, y0, x1, y1 in walls:
                k += 1
                blocks.append(_box(f"{'u' if k % 2 else 'k'}{k}", x0, y0, x1, y1, known=k % 2 == 0))
    # overlapping walls are not allowed to be separate blocks? (they may touch: keep them, the
    # format accepts touching blocks)
    return _project("maze", w, h, blocks, (cell / 2, cell / 2, 0.0), (w - cell / 2, h - cell / 2, 0.0))


def pillars(seed: int) -> Project:
    rng = np.random.default_rng([16, seed])
    w, h = 12.0, 8.0
    start, goal = (1.0, rng.uniform(1.0, h - 1.0), 0.0), (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0)
    blocks = []
    tries = 0
    while len(blocks) < 20 and tries < 2000:
        tries += 1
        s = rng.uniform(0.2, 0.4)
        cx, cy = rng.uniform(2.2, w - 2.2), rng.uniform(0.5, h - 0.5)
        # pillars at least 0.9 m apart (edge to edge 0.5+ m: the 0.4 m robot passes between most)
        if any(math.hypot(cx - bx, cy - by) < 1.2 for bx, by in ((b.points[0][0], b.points[0][1]) for b in blocks)):
            continue
        blocks.append(_box(f"u{len(blocks) + 1}", cx, cy, cx + s, cy + s))
    return _project("pillars", w, h, blocks, start, goal)


def u_trap(seed: int, differential: bool = False) -> Project:
    rng = np.random.default_rng([17, seed])
    w, h = 18.0, 8.0
    cy = rng.uniform(3.0, 5.0)
    depth, width, t = rng.uniform(1.6, 2.4), rng.uniform(2.0, 2.8), 0.1
    x0 = rng.uniform(9.5, 10.5)      # the U's mouth faces the start (west), beyond the sensor's 8 m
    blocks = [_box("u1", x0 + depth - t, cy - width / 2, x0 + depth, cy + width / 2),        # its back
              _box("u2", x0, cy - width / 2, x0 + depth - t, cy - width / 2 + t),         # its arms
              _box("u3", x0, cy + width / 2 - t, x0 + depth - t, cy + width / 2)]
    return _project("u-trap-diff" if differential else "u-trap", w, h, blocks, (1.0, cy, 0.0),
                    (w - 1.0, cy + rng.uniform(-0.5, 0.5), 0.0), differential)


def detour(seed: int, differential: bool = False) -> Project:
    rng = np.random.default_rng([18, seed])
    w, h = 18.0, 8.0
    x = rng.uniform(9.7, 11.0)           # beyond the sensor's 8 m at the start
    opening = rng.uniform(1.0, 1.4)
    low = bool(rng.integers(2))          # the opening at the bottom or the top end
    b = _box("u1", x, 0.01 + opening, x + 0.15, h - 0.01) if low else _box("u1", x, 0.01, x + 0.15, h - 0.01 - opening)
    y = rng.uniform(2.5, 5.5)
    return _project("detour-diff" if differential else "detour", w, h, [b], (1.5, y, 0.0),
                    (w - 1.5, y + rng.uniform(-1.0, 1.0), 0.0), differential)


def enclosed(seed: int) -> Project:
    rng = np.random.default_rng([19, seed])
    w, h = 10.0, 6.0
    gx, gy = rng.uniform(6.5, 8.0), rng.uniform(2.2, 3.8)
    r = rng.uniform(0.8, 1.1)
    t = 0.15
    blocks = [_box("u1", gx - r, gy - r, gx + r, gy - r + t), _box("u2", gx - r, gy + r - t, gx + r, gy + r),
              _box("u3", gx - r, gy - r + t, gx - r + t, gy + r - t), _box("u4", gx + r - t, gy - r + t, gx + r, gy + r - t)]
    return _project("enclosed", w, h, blocks, (1.0, rng.uniform(1.0, h - 1.0), 0.0), (gx, gy, 0.0))


def door_closed(seed: int) -> Project:
    rng = np.random.default_rng([20, seed])
    w, h = 14.0, 6.0
    x = rng.uniform(9.0, 10.0)
    dy = rng.uniform(1.0, h - 2.2)
    blocks = [_box("k1", x, 0.01, x + 0.2, dy, known=True), _box("k2", x, dy + 1.2, x + 0.2, h - 0.01, known=True),
              _box("u1", x, dy, x + 0.2, dy + 1.2)]
    return _project("door-closed", w, h, blocks, (1.0, rng.uniform(1.0, h - 1.0), 0.0),
                    (w - 1.0, rng.uniform(1.0, h - 1.0), 0.0))


#: name -> (builder(seed) -> Project, solvable)
FAMILIES = {
    "thin-wall": (thin_wall, True),
    "gap": (gap, True),
    "near-start": (near_start, True),
    "sliver": (sliver, True),
    "maze": (maze, True),
    "pillars": (pillars, True),
    "u-trap": (u_trap, True),
    "u-trap-diff": (lambda s: u_trap(s, True), True),
    "detour": (detour, True),
    "detour-diff": (lambda s: detour(s, True), True),
    "enclosed": (enclosed, False),
    "door-closed": (door_closed, False),
}


def make(family: str, seed: int) -> Project:
    """The family's world for ``seed``; start and goal are valid in the real world."""
    from core.motion.validator import MotionValidator

    build, _ = FAMILIES[family]
    p = build(seed)
    v = MotionValidator(p.world, p.robot)
    assert v.is_valid(p.robot.start) and v.is_valid(p.robot.goal), (family, seed)
    return p


def solvable(family: str) -> bool:
    return FAMILIES[family][1]
