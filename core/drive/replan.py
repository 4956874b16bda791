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
path of the circumscribed disc on the plan map, deterministic, milliseconds; its visibility graph
can be kept from one re-plan to the next, ``RouteMemory``, measured and not used: see
``Replanner.__init__``), the sampling
planner (RRT-Connect + RRPC, bounded by iterations and by the run's deadline) on the plan map,
then the same on the bare map (driven at reduced speed).

"No path" is said only when it is **proved**, on the *optimistic* map (known blocks as they are,
the seen cells grown by 3 noise sd, every unseen place free) for the bare footprint: the robot's
inscribed disc cannot get from the robot to the goal (``core.planning.disc.prove_unsolvable``,
``proof = "disc-disconnected"``).  The seen obstacles enter at the seen map's resolution (a hit
marks its 5 cm cell), so a real gap less than about a cell wider than the inscribed disc can be
taken for closed.  A planner that finds
nothing without a proof ends the run with ``not-found`` (not "no path").
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import shapely

from core.drive.config import DriveConfig
from core.drive.guide import RouteMemory, route_path
from core.drive.maps import inscribed_radius, planning_world
from core.drive.seen_map import SeenMap
from core.motion.validator import MotionValidator
from core.world import geometry as geo
from core.world.model import Block, Path, Pose, Robot, Wall, World
from canopen import clock

__all__ = ["Maps", "PlanOutcome", "Replanner", "PROOF_DISC", "no_path_proof", "ESCAPE_SPEED"]

PROOF_DISC = "disc-disconnected"
#: escapes and bare-map paths run at this fraction of the robot's limits
ESCAPE_SPEED = 0.5
#: escape candidates: distances (metres) x directions
ESCAPE_STEPS = (0.03, 0.06, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7)
ESCAPE_DIRECTIONS = 24
#: the planning thread's CPU time (a seam: the benchmark reports it beside the wall clock, the honest
#: proxy for a quiet machine when the machine is loaded)
cpu_time = time.thread_time


class Maps:
    """The plan, keep and bare maps of the known world + the seen map (module doc)."""

    def __init__(self, known: World, seen: SeenMap, robot: Robot, cfg: DriveConfig):
        self.known, self.seen, self.robot, self.cfg = known, seen, robot, cfg
        sd = cfg.sensor.noise_sd
        keep = 0.5 * (cfg.margin + cfg.max_deviation)
        self.margins = {"plan": cfg.margin, "keep": keep, "bare": cfg.max_deviation, "escape": 0.0, "proof": 0.0}
        self.noise = 3.0 * sd
        self._cache: dict[str, tuple[int, World, MotionValidator]] = {}
        self.build_cpu_s = 0.0      # CPU time spent rebuilding maps (the benchmark's figure)

    #: where the current escape starts (``get("escape")`` leaves out the hits at the robot there)
    escape_from: Pose | None = None

    def get(self, kind: str) -> tuple[World, MotionValidator]:
        key = (len(self.seen.fine), self.escape_from) if kind == "escape" else len(self.seen)
        hit = self._cache.get(kind)
        if hit is None or hit[0] != key:
            c0 = cpu_time()
            m = self.margins[kind]
            seen = self._escape_cells() if kind == "escape" else self.seen.polygons_at(m + self.noise)
            world = planning_world(self.known, seen, m)
            hit = (key, world, MotionValidator(world, self.robot))
            self._cache[kind] = hit
            self.build_cpu_s += cpu_time() - c0
        return hit[1], hit[2]


    def _escape_cells(self) -> list:
        """The hits' 1 cm cells, but those touching the footprint where the escape starts grown by
        3 sd + one cell: the robot stands there, so such a hit is noise of a surface that is
        outside the footprint (the escape's end must be free on the plan map, margin and all)."""
        cells = self.seen.fine_polygons()
        if self.escape_from is None or not cells:
            return cells
        here = geo.to_shapely(self.robot.footprint_at(self.escape_from)).buffer(self.noise + self.seen.fine_cell)
        return [c for c in cells if not here.intersects(geo.to_shapely(c))]

    def delta(self, kind: str, since: int) -> MotionValidator | None:
        """A checker of only the cells marked after the first ``since`` (grown for ``kind``), in a
        wall far around the known one, or None when there are none: a path free on the map of
        ``since`` cells is free on the map now exactly when it is free here (buffering
        distributes over the union)."""
        keys = self.seen.order[since:]
        if kind == "escape":
            # an escape is checked on the bare map's new cells, but those at the robot where it
            # started (noise of a surface it stands beside, see _escape_cells)
            here = geo.to_shapely(self.robot.footprint_at(self.escape_from)).buffer(self.noise + self.seen.cell)
            c = self.seen.cell
            keys = [k for k in keys if not here.intersects(shapely.box(k[0] * c, k[1] * c, (k[0] + 1) * c, (k[1] + 1) * c))]
            kind = "bare"
        if not keys:
            return None
        m = self.margins[kind]
        polys = self.seen.grown_cells(keys, m + self.noise)
        x0, y0, x1, y1 = geo.to_shapely(self.known.wall.points).bounds
        wall = Wall(name="around", points=[(x0 - 10, y0 - 10), (x1 + 10, y0 - 10), (x1 + 10, y1 + 10), (x0 - 10, y1 + 10)])
        world = World(wall=wall, blocks=[Block(name=f"new{i}", points=p) for i, p in enumerate(polys)])
        return MotionValidator(world, self.robot)


def no_path_proof(maps: "Maps", robot: Robot, a: Pose, b: Pose) -> dict | None:
    """The proof that no motion of the robot joins ``a`` and ``b`` on the optimistic map, or None
    (module doc): ``core.planning.disc.prove_unsolvable`` (the planners' own rule) on the known
    map as it is plus the seen cells grown by 3 noise sd, every unseen place free."""
    from core.planning.disc import prove_unsolvable

    world, _ = maps.get("proof")
    why = prove_unsolvable(world, robot.shape, a, b)
    if why is None or "at the start" in why:     # the robot stands there: that proves nothing
        return None
    return {"proof": PROOF_DISC, "detail": why}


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
        # the route's visibility graph kept from one re-plan to the next (``RouteMemory``): exact,
        # but on the drive families it reuses only 0-12 % of the edge answers and its bookkeeping
        # costs more than that saves (bench/bench_route_repair.py: CPU 0.60x of the old route with
        # it, 0.48x without), so the loop searches a new graph at each re-plan (``None``)
        self.memory: RouteMemory | None = None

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
        proof = no_path_proof(self.maps, self.robot, start, goal)
        if proof is not None:
            return PlanOutcome(None, reason=f"the way to the goal is closed ({proof['detail']}; proved)", proof=proof)
        if not plan_v.is_valid(start.as_tuple()):
            self.maps.escape_from = Pose(start.x, start.y, start.theta)
            _, escape_v = self.maps.get("escape")
            if not escape_v.is_valid(start.as_tuple()):
                return PlanOutcome(None, reason="the robot stands on what it has seen or knows (a hit inside "
                                                "its footprint)")
            path = self.escape(start)
            if path is not None:
                return PlanOutcome(path, kind="escape", slow=True)
            # no short escape: a whole path on the bare map, slowly
            return self._sampled("bare", start, attempt, deadline, slow=True)
        if not plan_v.is_valid(goal.as_tuple()):
            _, bare_v = self.maps.get("bare")
            if bare_v.is_valid(goal.as_tuple()):
                return self._sampled("bare", start, attempt, deadline, slow=True)
            return PlanOutcome(None, reason=f"the goal lies within the safety margin ({self.cfg.margin:g} m) of "
                                            "the wall, a block or what the robot has seen")
        path = route_path(plan_world, plan_v, start, goal, memory=self.memory, stop=self.abort)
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
