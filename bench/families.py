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


def maze_openings(rng, cols: int, rows: int) -> set[tuple[int, int, str]]:
    """The walls a random depth-first maze of ``cols`` x ``rows`` cells removes: (i, j, 'E') opens
    cell (i, j) to (i + 1, j), (i, j, 'N') to (i, j + 1).  One generator for the planners' and the
    drive loop's mazes (``bench/drive_families.py``)."""
    seen = np.zeros((cols, rows), bool)
    open_e = set()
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
        open_e.add((min(i, ni), j, "E") if ni != i else (i, min(j, nj), "N"))
        stack.append((ni, nj))
    return open_e


def maze(seed: int, cols: int = 5, rows: int = 4, cell: float = 2.0) -> Project:
    """A random depth-first maze of 5 cm walls; start in one corner cell, goal in the opposite."""
    rng = np.random.default_rng([404, seed])
    open_e = maze_openings(rng, cols, rows)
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
    p.robot.kinematics = Kinematics("differential", math.radians(45), turn_in_place=False)  # turn-limited: the thesis variant
    return p


# --------------------------------------------------------------------------- issue 23's families
# (time to the final path on big and cluttered worlds; generated from the descriptions, every
# parameter drawn from the seed)

def _thin_rect(x0, y0, x1, y1):
    """An axis-aligned block from corner to corner."""
    return geo.rectangle(abs(x1 - x0), abs(y1 - y0), ((x0 + x1) / 2, (y0 + y1) / 2))


def _first_free(project, candidates, which):
    """The first of ``candidates`` (x, y, theta) where the robot is free, set as start or goal."""
    v = MotionValidator(project.world, project.robot)
    for q in candidates:
        if v.is_valid(q):
            setattr(project.robot, which, Pose(*map(float, q)))
            return project
    raise AssertionError(f"{project.name}: no free {which}")


def office(seed: int, kinematics=None) -> Project:
    """4-6 rooms (a 2 x 2, 5 x 1 or 3 x 2 grid of 3.5-5 m rooms) joined by 0.9 m doors in 12 cm
    walls (a random spanning tree of the rooms, plus one more door with probability 1/2); the
    0.8 x 0.5 m robot starts in the first room and ends in the room farthest from it."""
    rng = np.random.default_rng([606, seed])
    cols, rows = [(2, 2), (5, 1), (3, 2)][int(rng.integers(3))]
    X = np.concatenate([[0.0], np.cumsum(rng.uniform(3.5, 5.0, cols))])
    Y = np.concatenate([[0.0], np.cumsum(rng.uniform(3.5, 5.0, rows))])
    t, door_w = 0.12, 0.9
    cells = [(i, j) for i in range(cols) for j in range(rows)]
    # a random spanning tree (depth first), then maybe one more door
    seen, stack, doors = {(0, 0)}, [(0, 0)], set()
    while stack:
        i, j = stack[-1]
        nb = [(i + a, j + b) for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1)) if (i + a, j + b) in cells
              and (i + a, j + b) not in seen]
        if not nb:
            stack.pop()
            continue
        c = nb[int(rng.integers(len(nb)))]
        seen.add(c)
        doors.add(frozenset([(i, j), c]))
        stack.append(c)
    pairs = [frozenset([(i, j), (i + a, j + b)]) for i, j in cells for a, b in ((1, 0), (0, 1)) if (i + a, j + b) in cells]
    extra = [p for p in pairs if p not in doors]
    if extra and rng.random() < 0.5:
        doors.add(extra[int(rng.integers(len(extra)))])
    W, H = float(X[-1]), float(Y[-1])
    e = 0.01  # internal walls stop 1 cm short of the outer wall (inside it, no robot fits)
    blocks = []
    for i in range(1, cols):  # vertical walls at X[i], one per row of rooms
        for j in range(rows):
            y0, y1 = (Y[j] + (t / 2 if j else e)), (Y[j + 1] - (t / 2 if j < rows - 1 else e))
            if frozenset([(i - 1, j), (i, j)]) in doors:
                d = rng.uniform(y0 + 0.3, y1 - 0.3 - door_w)
                blocks += [_thin_rect(X[i] - t / 2, y0, X[i] + t / 2, d), _thin_rect(X[i] - t / 2, d + door_w, X[i] + t / 2, y1)]
            else:
                blocks.append(_thin_rect(X[i] - t / 2, y0, X[i] + t / 2, y1))
    for j in range(1, rows):  # horizontal walls at Y[j], full width (the vertical ones stop at them)
        for i in range(cols):
            x0, x1 = (X[i] + (t / 2 if i else e)), (X[i + 1] - (t / 2 if i < cols - 1 else e))
            if frozenset([(i, j - 1), (i, j)]) in doors:
                d = rng.uniform(x0 + 0.3, x1 - 0.3 - door_w)
                blocks += [_thin_rect(x0, Y[j] - t / 2, d, Y[j] + t / 2), _thin_rect(d + door_w, Y[j] - t / 2, x1, Y[j] + t / 2)]
            else:
                blocks.append(_thin_rect(x0, Y[j] - t / 2, x1, Y[j] + t / 2))
    # joints: the vertical walls' ends meet the horizontal walls' sides (no overlap)
    # the goal room: the farthest from room (0, 0) through the doors
    far, frontier, depth = (0, 0), [(0, 0)], {(0, 0): 0}
    while frontier:
        c = frontier.pop(0)
        for p in doors:
            if c in p:
                (o,) = p - {c}
                if o not in depth:
                    depth[o] = depth[c] + 1
                    frontier.append(o)
                    if depth[o] > depth[far]:
                        far = o

    def inside(c):
        i, j = c
        cx, cy = (X[i] + X[i + 1]) / 2, (Y[j] + Y[j + 1]) / 2
        return [(cx + dx, cy + dy, th) for dx, dy, th in
                zip(rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20), rng.uniform(-math.pi, math.pi, 20))]

    p = _project("office" if kinematics is None else "office-differential", (W, H), blocks, (0, 0, 0), (0, 0, 0),
                 shape=geo.rectangle(0.8, 0.5), kinematics=kinematics)
    _first_free(p, inside((0, 0)), "start")
    return _first_free(p, inside(far), "goal")


def spiral(seed: int) -> Project:
    """A square spiral corridor 1.2-1.6 m wide of at most three turns (10 cm walls, one
    non-convex block) in a 10-14 m room, from its mouth in the lower left to its centre."""
    import shapely

    rng = np.random.default_rng([707, seed])
    S = rng.uniform(10.0, 14.0)
    c = rng.uniform(1.2, 1.6)
    t = 0.1
    pts = [(c, 0.02)]
    k = 1
    while k <= 3:  # up, right, down, left, each loop one corridor width further in
        x0, y0, x1, y1 = k * c, (k - 1) * c, S - k * c, S - k * c
        if x1 - x0 < 2 * c or y1 - y0 < 2 * c:
            break
        pts += [(x0, y1), (x1, y1), (x1, k * c), ((k + 1) * c, k * c)]
        k += 1
    wall = shapely.LineString(pts).buffer(t / 2, cap_style="flat", join_style="mitre")
    blocks = [geo.from_shapely(wall)]
    p = _project("spiral", (S, S), blocks, (c / 2, c, math.pi / 2), (0, 0, 0))
    # the goal: the free point nearest the room's centre
    g = rng.uniform(-0.3, 0.3, (200, 2)) * np.linspace(0.1, 4.0, 200)[:, None] + S / 2
    return _first_free(p, [(x, y, rng.uniform(-math.pi, math.pi)) for x, y in g], "goal")


def warehouse(seed: int) -> Project:
    """Rows of long shelves (1.0-1.2 m deep, aisles 1.2-1.6 m, cross aisles of 2.5-3 m at both
    ends, a third of the shelves cut by a 1.5 m gap) in a 30 x 20-24 m hall; the 0.8 x 0.5 m
    robot goes from the middle of one aisle to the middle of another, far away."""
    rng = np.random.default_rng([808, seed])
    W = 30.0
    end = rng.uniform(2.5, 3.0)
    y, blocks, aisles = 1.6, [], []
    H = rng.uniform(20.0, 24.0)
    while True:
        d, a = rng.uniform(1.0, 1.2), rng.uniform(1.2, 1.6)
        if y + d + 1.6 > H:
            break
        x0, x1 = end, W - end
        if rng.random() < 1 / 3:
            g = rng.uniform(x0 + 5, x1 - 6.5)
            blocks += [_thin_rect(x0, y, g, y + d), _thin_rect(g + 1.5, y, x1, y + d)]
        else:
            blocks.append(_thin_rect(x0, y, x1, y + d))
        aisles.append(y + d + a / 2)
        y += d + a
    aisles = [a for a in aisles if a < y - 0.5]  # the aisles between two shelves
    i = int(rng.integers(max(1, len(aisles) // 3)))
    j = len(aisles) - 1 - int(rng.integers(max(1, len(aisles) // 3)))
    p = _project("warehouse", (W, H), blocks, (rng.uniform(8, 12), aisles[i], 0.0),
                 (rng.uniform(18, 22), aisles[j], math.pi), shape=geo.rectangle(0.8, 0.5))
    return p


def comb(seed: int) -> Project:
    """5-7 thin walls (10 cm) across a 16-20 x 8 m room, each with one narrow gap (0.55-0.7 m
    for the 0.6 x 0.4 m robot), the gaps alternately near the bottom and the top."""
    rng = np.random.default_rng([909, seed])
    n = int(rng.integers(5, 8))
    W, H = rng.uniform(16.0, 20.0), 8.0
    xs = np.linspace(2.5, W - 2.5, n) + rng.uniform(-0.4, 0.4, n)
    low = rng.random() < 0.5
    blocks = []
    for x in xs:
        g = rng.uniform(0.55, 0.7)
        gy = rng.uniform(0.8, 2.2) if low else rng.uniform(H - 2.2 - g, H - 0.8 - g)
        blocks += [_thin_rect(x - 0.05, 0.01, x + 0.05, gy), _thin_rect(x - 0.05, gy + g, x + 0.05, H - 0.01)]
        low = not low
    return _project("comb", (W, H), blocks, (1.0, rng.uniform(1, H - 1), 0.0), (W - 1.0, rng.uniform(1, H - 1), math.pi))


def clutter(seed: int) -> Project:
    """Clutter of non-overlapping non-convex polygons of 30-60 vertices each (random radial
    polygons: 0.45-1 x a radius of 0.8-1.8 m at sorted random angles) in a 20 m square."""
    rng = np.random.default_rng([1010, seed])
    size = 20.0
    blocks, polys = [], []
    for _ in range(40):
        k = int(rng.integers(30, 61))
        R = rng.uniform(0.8, 1.8)
        cx, cy = rng.uniform(R + 0.1, size - R - 0.1, 2)
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        rad = R * rng.uniform(0.45, 1.0, k)
        pts = [(float(cx + r * math.cos(a)), float(cy + r * math.sin(a))) for r, a in zip(rad, ang)]
        g = geo.to_shapely(pts)
        if not g.is_valid or g.area < 0.05 or any(g.distance(o) < 0.05 for o in polys):
            continue
        blocks.append(pts)
        polys.append(g)
        if len(blocks) >= 16:
            break
    p = _project("clutter", (size, size), blocks, (1.0, 1.0, 0.0), (size - 1.0, size - 1.0, 0.0))
    return _keep_free(p, 0.3)


def blocks1500(seed: int) -> Project:
    """A 100 x 100 m hall with about 1 500 small rotated blocks (0.4-0.9 m sides, 4 % of the floor)."""
    rng = np.random.default_rng([1111, seed])
    size, n = 100.0, 1500
    blocks = []
    for _ in range(n):
        cx, cy = rng.uniform(0.6, size - 0.6, 2)
        blocks.append(geo.place(geo.rectangle(rng.uniform(0.4, 0.9), rng.uniform(0.4, 0.9)), cx, cy,
                                rng.uniform(-math.pi, math.pi)))
    p = _project("blocks1500", (size, size), blocks, (2.0, 2.0, 0.0), (size - 2.0, size - 2.0, math.pi / 2))
    return _keep_free(p, 0.3)


def piano(seed: int, kinematics=None) -> Project:
    """A 1.6 x 0.3 m "piano" and a wall across a 12 x 8 m room with one door 0.5-0.65 m wide:
    it starts and ends heading along the wall, so it must turn to pass the door and turn back."""
    rng = np.random.default_rng([1212, seed])
    w, h = 12.0, 8.0
    x = rng.uniform(5.0, 7.0)
    t = rng.uniform(0.1, 0.3)
    gap = rng.uniform(0.5, 0.65)
    y = rng.uniform(2.0, h - 2.0)
    blocks = [_thin_rect(x - t / 2, 0.01, x + t / 2, y - gap / 2), _thin_rect(x - t / 2, y + gap / 2, x + t / 2, h - 0.01)]
    return _project("piano" if kinematics is None else "piano-differential", (w, h), blocks,
                    (rng.uniform(1.5, 3.0), rng.uniform(1.5, h - 1.5), math.pi / 2),
                    (rng.uniform(9.0, 10.5), rng.uniform(1.5, h - 1.5), math.pi / 2),
                    shape=geo.rectangle(1.6, 0.3), kinematics=kinematics)


#: issue 23's families (``bench_families.py --families`` takes any)
NEW_FAMILIES = {
    "office": office,
    "spiral": spiral,
    "warehouse": warehouse,
    "comb": comb,
    "clutter": clutter,
    "blocks1500": blocks1500,
    "piano": piano,
    "office-differential": lambda s: office(s, Kinematics("differential", math.radians(45))),
    "piano-differential": lambda s: piano(s, Kinematics("differential", math.radians(45))),
}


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
    "door-differential": lambda s: door(s, Kinematics("differential", math.radians(60), turn_in_place=False)),
    "forest100-differential": forest_differential,
    **NEW_FAMILIES,
}


def make(family: str, seed: int) -> Project:
    p = FAMILIES[family](seed)
    v = MotionValidator(p.world, p.robot)
    assert v.is_valid(p.robot.start) and v.is_valid(p.robot.goal), (family, seed)
    return p
