"""RRT-Connect (Kuffner & LaValle 2000): two trees, from the start and from the goal; each
iteration EXTENDs one tree towards a random sample and CONNECTs the other to the new vertex
greedily, then the trees swap roles.  CONNECT first tries the whole motion at once (the motion
check is an exact swept-area test, so one long motion costs about as much as a short one) and
otherwise steps towards the target until trapped.

Omnidirectional steps: the translation first (the heading kept), then with ROTATE_PROBABILITY the
step that also turns towards the sample's theta, then with ALIGN the aligned step (a turn in place
to the heading of travel, added as a vertex, and the drive at that heading), which lets a long
robot through a door that it fits only turned.

Differential robots: the goal tree grows *backwards*.  Its vertices hold the heading they leave
with (towards the goal); the goal itself accepts any heading (the final turn is exempt).  A
junction between a start-tree vertex (arriving with heading h_a) and a goal-tree vertex (leaving
with heading d_m) needs both turns within max-turn and the rotations and the drive free.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from core.planning.base import STOP_FOUND, PlanningProblem, PlanResult, ProgressCallback
from core.planning.rrt import endpoint_failure, setup_timed_out, setup
from core.planning.tree import Tree
from core.world.angles import wrap
from core.planning.paths import TURN_EPS, to_path

#: the rotation rule of an omnidirectional EXTEND (``docs/benchmarks.md``): with probability
#: ROTATE_FIRST the step towards the sample's heading is tried first (then the translation);
#: otherwise the translation first, then the rotating step with probability ROTATE_PROBABILITY
ROTATE_FIRST = 0.0
ROTATE_PROBABILITY = 0.3
#: and when those steps are blocked, with probability ALIGN the aligned step: a turn in place to
#: the heading of travel, then the drive at it (``_OmniOps.extend``; figures in docs/planning.md)
ALIGN = 1.0
#: after this many iterations without a path (option ``route_after``; None: never), or after
#: V**2 / ROUTE_VERTEX_SCALE on a world of V block vertices (the route costs more there), an
#: omnidirectional search tries once the circumscribed disc's shortest route around the blocks
#: themselves (``core.planning.disc.disc_route(hulls=False)``), checked exactly: a corridor or a
#: spiral that would take the trees thousands of iterations is then a few milliseconds.  The
#: search pays for the route only when it has itself cost about as much (a forest of 25 blocks
#: is mostly solved sooner)
ROUTE_AFTER = 40
ROUTE_VERTEX_SCALE = 100
#: no route on worlds with more block vertices than this (its offsets and visibility tests would
#: cost more than the search they could save)
ROUTE_MAX_BLOCK_VERTICES = 400


class _OmniOps:
    """Omnidirectional motions are reversible, so both trees grow alike."""

    def __init__(self, space):
        self.space = space

    def nearest(self, tree: Tree, q, backward: bool) -> int:
        return tree.nearest(q)

    def extend(self, tree: Tree, i: int, target, step: float, backward: bool, min_step: float | None = None):
        """The new configuration towards target and its parent's index (or (None, i))."""
        a = tree.nodes[i]
        sp = self.space
        for q in sp.candidates(a, target, step, step if min_step is None else min_step):
            if sp.motion_free(a, q):
                return q, i
        if sp.align > 0.0 and (sp.align >= 1.0 or sp.rng.random() < sp.align):
            # blocked: turn in place to the heading of travel, then drive there (a door that
            # only a turned robot fits); both motions checked, the turn added as a vertex
            turn = sp.aligned(a, target)
            if abs(wrap(turn[2] - a[2])) > 1e-9:
                q = sp.steer_translation(turn, target, step)
                # the drive first (a translation: cheap), the turn in place only if it is free
                if sp.motion_free(turn, q) and sp.motion_free(a, turn):
                    return q, tree.add(turn, i)
        return None, i

    def junction(self, a, b) -> bool:
        """Start-tree vertex a to goal-tree vertex b."""
        return self.space.motion_free(a, b)

    def reached(self, q, target) -> bool:
        return self.space.distance(q, target) <= 1e-9


class _DiffOps:
    def __init__(self, space, goal):
        self.space = space
        self.validator = space.validator
        self.max_turn = space.max_turn
        self.pen = space.turn_penalty
        self.goal = goal

    def nearest(self, tree: Tree, q, backward: bool) -> int:
        if not backward:
            return tree.nearest(q)
        nodes = tree.nodes[: tree.n]
        dx = nodes[:, 0] - q[0]
        dy = nodes[:, 1] - q[1]
        d = np.sqrt(dx * dx + dy * dy)
        turn = np.abs(wrap(nodes[:, 2] - np.arctan2(dy, dx)))
        excess = np.maximum(0.0, turn - getattr(self.space, "soft_turn", self.max_turn))
        excess[0] = 0.0  # the goal takes any heading
        return int(np.argmin(d + self.pen * excess))

    def extend(self, tree: Tree, i: int, target, step: float, backward: bool, min_step: float | None = None):
        if not backward:
            q = self.space.steer(tree.nodes[i], target, step)
            return (q if self.space.motion_free(tree.nodes[i], q) else None), i
        # backwards: a new vertex m before vertex n, driving m -> n with heading g, then turning to d_n
        n = tree.nodes[i]
        dx, dy = n[0] - target[0], n[1] - target[1]
        dist = math.hypot(dx, dy)
        if dist <= 1e-12:
            return None, i
        g = math.atan2(dy, dx)
        end_heading = self.goal[2] if i == 0 else n[2]
        if i != 0:
            turn = wrap(n[2] - g)
            if abs(turn) > self.max_turn:
                g = wrap(n[2] - math.copysign(self.max_turn, turn))
        s = min(step, dist)
        m = np.array([n[0] - s * math.cos(g), n[1] - s * math.sin(g), g])
        A = np.array([[m[0], m[1], g], [n[0], n[1], g]])
        B = np.array([[n[0], n[1], g], [n[0], n[1], g + wrap(end_heading - g)]])
        return (m if self.validator.all_free(A, B) else None), i

    def junction(self, a, m, m_is_goal: bool = False) -> bool:
        dx, dy = m[0] - a[0], m[1] - a[1]
        if math.hypot(dx, dy) <= 1e-12:  # the same place: only a turn in place from h_a to d_m
            end = self.goal[2] if m_is_goal else m[2]
            t = wrap(end - a[2])
            if not m_is_goal and abs(t) > self.max_turn + TURN_EPS:
                return False
            return self.validator.motion_free((a[0], a[1], a[2]), (a[0], a[1], a[2] + t))
        b = math.atan2(dy, dx)
        t1 = wrap(b - a[2])
        if abs(t1) > self.max_turn + TURN_EPS:
            return False
        end = self.goal[2] if m_is_goal else m[2]
        t2 = wrap(end - b)
        if not m_is_goal and abs(t2) > self.max_turn + TURN_EPS:
            return False
        A = np.array([[a[0], a[1], a[2]], [a[0], a[1], b], [m[0], m[1], b]])
        B = np.array([[a[0], a[1], a[2] + t1], [m[0], m[1], b], [m[0], m[1], b + t2]])
        return self.validator.all_free(A, B)

    def reached(self, q, target) -> bool:
        return math.hypot(q[0] - target[0], q[1] - target[1]) <= 1e-9


class RRTConnect:
    name = "rrt-connect"

    def solve(self, problem: PlanningProblem, *, progress: ProgressCallback | None = None,
              abort: threading.Event | None = None, report_interval: float = 0.05) -> PlanResult:
        run, space, sampler, start, goal = setup(problem, progress, abort, report_interval)
        if space is None:
            return setup_timed_out(problem, self.name, run)
        sampler.goal_bias = 0.0  # the goal tree replaces the goal bias
        diff = space.differential
        ops = _DiffOps(space, goal) if diff else _OmniOps(space)
        trees = [Tree(start, space), Tree(goal, space)]
        run.watch(*trees)
        step = problem.step_m()
        # CONNECT makes long motions cheap: no step halving by default, and translations first
        # (they keep the heading the start or goal has, which is what narrow passages need)
        min_step = float(problem.options.get("min_step", step))
        if not diff and "translate_first" not in problem.options:
            space.translate_first = True
        if not diff:
            space.rng = sampler.rng  # one random stream for sampling and steering
            space.rotate_probability = float(problem.options.get("rotate_probability", ROTATE_PROBABILITY))
            space.rotate_first = float(problem.options.get("rotate_first", ROTATE_FIRST))
            space.align = float(problem.options.get("align", ALIGN))
        max_connect = int(problem.options.get("connect_steps", 10_000))
        link = None  # (start-tree vertex, goal-tree vertex)
        reason = None

        def junction(ia: int, ib: int) -> bool:
            a, b = trees[0].nodes[ia], trees[1].nodes[ib]
            if diff:
                return ops.junction(a, b, ib == 0)
            return ops.junction(a, b)

        failure = endpoint_failure(problem, space, self.name, run)
        if failure is not None:
            return failure
        if problem.options.get("direct", True) and junction(0, 0):
            link = (0, 0)
        route_at = _route_at(problem, diff)
        route = None  # the route's path, when it was found and passed the exact check
        k = 0  # the tree that extends this iteration
        while link is None:
            if run.iterations == route_at:
                route = _try_route(space.validator, start, goal, run)
                if route is not None:
                    break
            reason = run.stop_reason()
            if reason is not None:
                break
            run.iterations += 1
            ta, tb = trees[k], trees[1 - k]
            q_rand = sampler.sample()
            i_near = ops.nearest(ta, q_rand, backward=k == 1)
            q_new, i_par = ops.extend(ta, i_near, q_rand, step, backward=k == 1, min_step=min_step)
            if q_new is not None and space.distance(ta.nodes[i_par], q_new) > 1e-12:
                i_new = ta.add(q_new, i_par)
                # CONNECT the other tree to q_new: the whole way at once, else step by step
                j = ops.nearest(tb, q_new, backward=k == 0)
                gap = space.distance(tb.nodes[j], q_new)
                for _ in range(max_connect):
                    ia, ib = (i_new, j) if k == 0 else (j, i_new)
                    if junction(ia, ib):
                        link = (ia, ib)
                        break
                    q, j_par = ops.extend(tb, j, q_new, step, backward=k == 0)
                    if q is None:
                        break
                    g = space.distance(q, q_new)
                    if g >= gap - 1e-9:  # no progress (e.g. a differential turn limit): trapped
                        break
                    gap = g
                    j = tb.add(q, j_par)
                    if ops.reached(q, q_new) or run.stop_reason() is not None:
                        break
            k = 1 - k
        run.finish()
        found = link is not None or route is not None
        path = None
        if route is not None:
            route[0], route[-1] = start, goal
            path = to_path(route, problem.robot, self.name, problem.seed)
        elif found:
            a = trees[0].branch(link[0])
            b = trees[1].branch(link[1])[::-1]
            if link[0] == 0 and link[1] == 0:
                arr = np.array([start, goal])
            else:
                arr = np.concatenate([a, b])
            arr[-1] = goal
            if diff:  # inner configurations carry the heading they arrive with
                for i in range(1, len(arr) - 1):
                    arr[i, 2] = math.atan2(arr[i, 1] - arr[i - 1, 1], arr[i, 0] - arr[i - 1, 0])
            path = to_path(arr, problem.robot, self.name, problem.seed)
        edges = np.concatenate([trees[0].edges(), trees[1].edges()])
        return PlanResult(found=found, stop_reason=STOP_FOUND if found else (reason or "max-iterations"),
                          path=path, iterations=run.iterations, tree_size=len(trees[0]) + len(trees[1]),
                          plan_time=run.elapsed(), planner=self.name, seed=problem.seed, message=run.message, edges=edges)


def _route_at(problem, diff: bool) -> int:
    """The iteration at which the search tries the disc's route (-1: never)."""
    if diff:
        return -1
    V = sum(len(b.points) for b in problem.world.blocks)
    if "route_after" in problem.options:
        at = problem.options["route_after"]
        return -1 if at is None or at < 0 else int(at)
    if V > ROUTE_MAX_BLOCK_VERTICES:
        return -1
    return max(ROUTE_AFTER, V * V // ROUTE_VERTEX_SCALE)


def _try_route(validator, start, goal, run):
    """The circumscribed disc's route around the blocks themselves, when it passes the exact
    check of the whole path; else None (also when the run's deadline or abort flag cut it)."""
    from core.planning.base import Stop
    from core.planning.disc import disc_route

    stop = Stop(run.abort, None if run.deadline == math.inf else run.deadline)
    R = disc_route(validator, start, goal, stop=stop, hulls=False)
    if R is None or stop.is_set() or not validator.path_valid(R):
        return None
    return R
