"""The drive loop's planning side: three maps, the escape, the route, the fallbacks and the proof.

Maps (each: the known map + the seen cells, rebuilt only when a cell was added):

- **plan** -- the wall shrunk and the known blocks grown by the safety margin, seen cells grown by
  margin + 3 noise sd: every new path is planned here;
- **keep** -- the same with half-way between the arc deviation and the margin (default 3 cm): the
  current path is kept while it is free *here* (hysteresis: one or two new cells beside the path
  that only touch its margin do not restart the search);
- **bare** -- only the drives' arc deviation (1 cm) around the bare footprint (the distance to a
  collision in the ``obstacle`` events; paths planned here are driven at reduced speed);
- **escape** -- the bare footprint against the known map and the hits themselves (1 cm cells,
  not grown): where the robot stands inside the margin (after a stop, or at the start), an
  **escape** -- a short straight motion, exactly checked here, to the nearest pose that is free
  on the plan map -- is driven at reduced speed, then planning goes on with the margin.

A plan from the current pose tries in order: the **route** (``core.drive.guide``: the shortest
path of the circumscribed disc on the plan map, deterministic, milliseconds), the sampling
planner (RRT-Connect + RRPC, bounded by iterations and by the run's deadline) on the plan map,
then the same on the bare map (driven at reduced speed).

"No path" is said only when it is **proved**, on the *optimistic* map (known blocks as they are,
what was seen, every unseen place free) for the bare footprint: the robot's inscribed disc
cannot get from the robot to the goal (``proof = "disc-disconnected"``), the seen cells taken as
their centres grown by the disc radius less 3 noise sd and half a cell diagonal (an
under-approximation of what the hits show), the known blocks exactly.  A planner that finds
nothing without a proof ends the run with ``not-found`` (not "no path").
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from core.drive.config import DriveConfig
from core.drive.guide import route_path
from core.drive.maps import inscribed_radius, planning_world
from core.drive.seen_map import SeenMap
from core.motion.validator import MotionValidator
from core.world import geometry as geo
from core.world.model import Path, Pose, Robot, World
from canopen import clock

__all__ = ["Maps", "PlanOutcome", "Replanner", "PROOF_DISC", "no_path_proof", "ESCAPE_SPEED"]

PROOF_DISC = "disc-disconnected"
#: escapes and bare-map paths run at this fraction of the robot's limits
ESCAPE_SPEED = 0.5
#: escape candidates: distances (metres) x directions
ESCAPE_STEPS = (0.03, 0.06, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7)
ESCAPE_DIRECTIONS = 24


class Maps:
    """The plan, keep and bare maps of the known world + the seen map (module doc)."""

    def __init__(self, known: World, seen: SeenMap, robot: Robot, cfg: DriveConfig):
        self.known, self.seen, self.robot, self.cfg = known, seen, robot, cfg
        sd = cfg.sensor.noise_sd
        keep = 0.5 * (cfg.margin + cfg.max_deviation)
        self.margins = {"plan": cfg.margin, "keep": keep, "bare": cfg.max_deviation, "escape": 0.0}
        self.noise = 3.0 * sd
        self._cache: dict[str, tuple[int, World, MotionValidator]] = {}

    def get(self, kind: str) -> tuple[World, MotionValidator]:
        key = len(self.seen.fine) if kind == "escape" else len(self.seen)
        hit = self._cache.get(kind)
        if hit is None or hit[0] != key:
            m = self.margins[kind]
            seen = self.seen.fine_polygons() if kind == "escape" else self.seen.polygons_at(m + self.noise)
            world = planning_world(self.known, seen, m)
            hit = (key, world, MotionValidator(world, self.robot))
            self._cache[kind] = hit
        return hit[1], hit[2]


def no_path_proof(known: World, seen: SeenMap, robot: Robot, noise: float, a: Pose, b: Pose) -> dict | None:
    """The proof that no motion of the robot joins ``a`` and ``b`` whatever the unseen space holds,
    or None (module doc): the inscribed disc's free space, with the seen cells under-approximated,
    puts ``a`` and ``b`` in different components (or ``b`` in none)."""
    r = inscribed_radius(robot) * 0.999
    if r <= 0:
        return None
    space = geo.to_shapely(known.wall.points).buffer(-r)
    obstacles = [geo.to_shapely(blk.points).buffer(r) for blk in known.blocks if blk.known]
    rs = r - noise - seen.cell * math.sqrt(0.5)
    centres = seen.centres()
    if rs > 0 and len(centres):
        obstacles.append(shapely.multipoints(centres).buffer(rs, quad_segs=4))
    if obstacles:
        space = space.difference(shapely.union_all(obstacles))
    pa, pb = shapely.Point(a.x, a.y), shapely.Point(b.x, b.y)
    parts = list(shapely.get_parts(space))
    ia = next((i for i, g in enumerate(parts) if g.covers(pa)), None)
    ib = next((i for i, g in enumerate(parts) if g.covers(pb)), None)
    if ia is None:          # the robot's own place is not free for its disc: the under-approximation failed
        return None
    if ib is None:
        return {"proof": PROOF_DISC, "detail": "the goal is covered by what was seen, for the robot's inscribed disc"}
    if ia != ib:
        return {"proof": PROOF_DISC, "detail": "the free space of the robot's inscribed disc separates it from the goal"}
    return None


@dataclass
class PlanOutcome:
    path: Path | None
    kind: str = ""            # route, rrt, bare, escape
    reason: str = ""          # why there is no path (when path is None)
    proof: dict | None = None
    slow: bool = False        # drive at ESCAPE_SPEED


class Replanner:
    def __init__(self, maps: Maps, robot: Robot, cfg: DriveConfig, seed: int, abort):
        self.maps, self.robot, self.cfg, self.seed, self.abort = maps, robot, cfg, seed, abort

    # -------------------------------------------------------------- escape
    def escape(self, pose: Pose) -> Path | None:
        """The shortest straight motion from ``pose`` that is free on the bare map and ends on a
        pose free on the plan map (the most clearance first among equally short ones)."""
        _, plan = self.maps.get("plan")
        _, bare = self.maps.get("escape")
        here = pose.as_tuple()
        angles = pose.theta + np.arange(ESCAPE_DIRECTIONS) * (2 * math.pi / ESCAPE_DIRECTIONS)
        goal = self.robot.goal
        for d in ESCAPE_STEPS:
            ends = np.column_stack([pose.x + d * np.cos(angles), pose.y + d * np.sin(angles),
                                    np.full(len(angles), pose.theta)])
            ok = plan.poses_valid(ends)
            best, best_key = None, None
            for k in np.flatnonzero(ok).tolist():
                end = tuple(ends[k])
                if bare.differential:
                    end = (end[0], end[1], float(angles[k]))
                if not bare.check_motion(here, end)[0]:
                    continue
                key = math.hypot(goal.x - end[0], goal.y - end[1])
                if best is None or key < best_key:
                    best, best_key = end, key
            if best is not None:
                return Path([Pose(*here), Pose(*best)])
        return None

    # -------------------------------------------------------------- plan
    def plan(self, start: Pose, attempt: int, deadline: float | None) -> PlanOutcome:
        from core.planning import PlanningProblem, optimise, plan

        goal = self.robot.goal
        plan_world, plan_v = self.maps.get("plan")
        _, bare_v = self.maps.get("bare")
        _, escape_v = self.maps.get("escape")
        proof = no_path_proof(self.maps.known, self.maps.seen, self.robot, self.maps.noise, start, goal)
        if proof is not None:
            return PlanOutcome(None, reason=f"the way to the goal is closed ({proof['detail']}; proved)", proof=proof)
        if not plan_v.is_valid(start.as_tuple()):
            if not escape_v.is_valid(start.as_tuple()):
                return PlanOutcome(None, reason="the robot stands on what it has seen or knows (a hit inside "
                                                "its footprint)")
            path = self.escape(start)
            if path is not None:
                return PlanOutcome(path, kind="escape", slow=True)
            # no short escape: a whole path on the bare map, slowly
            return self._sampled("bare", start, attempt, deadline, slow=True)
        if not plan_v.is_valid(goal.as_tuple()):
            if bare_v.is_valid(goal.as_tuple()):
                return self._sampled("bare", start, attempt, deadline, slow=True)
            return PlanOutcome(None, reason=f"the goal lies within the safety margin ({self.cfg.margin:g} m) of "
                                            "the wall, a block or what the robot has seen")
        path = route_path(plan_world, plan_v, start, goal)
        if path is not None:
            return PlanOutcome(path, kind="route")
        out = self._sampled("plan", start, attempt, deadline)
        if out.path is None and not _past(deadline):
            bare = self._sampled("bare", start, attempt, deadline, slow=True)
            if bare.path is not None:
                return bare
        return out

    def _sampled(self, kind: str, start: Pose, attempt: int, deadline: float | None, slow: bool = False) -> PlanOutcome:
        from core.planning import PlanningProblem, optimise, plan

        world, _ = self.maps.get(kind)
        left = None if deadline is None else max(0.0, deadline - clock.perf_counter())
        problem = PlanningProblem(world=world, robot=self.robot, start=start, goal=self.robot.goal,
                                  seed=self.seed * 1000 + attempt, step=self.cfg.plan_step,
                                  max_iterations=self.cfg.max_iterations, timeout=1e9 if left is None else left)
        result = plan(problem, self.cfg.planner, abort=self.abort)
        if not result.found:
            return PlanOutcome(None, reason=(f"{self.cfg.planner} found no path within {self.cfg.max_iterations} "
                                             f"iterations on the {kind} map ({result.stop_reason}; not proved)"))
        path = optimise(problem, result.path, e_max=self.cfg.e_max, seed=problem.seed, abort=self.abort,
                        deadline=deadline).path
        return PlanOutcome(path, kind="rrt" if kind == "plan" else "bare", slow=slow)


def _past(deadline: float | None) -> bool:
    return deadline is not None and clock.perf_counter() >= deadline
