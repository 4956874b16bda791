"""RRT* (Karaman & Frazzoli 2011): RRT whose new vertex picks the cheapest free parent among its
neighbours, and which then rewires the neighbours through the new vertex when that is cheaper.
The path cost decreases as the tree grows: after the first solution the planner keeps refining
for ``refine`` times the iterations the first solution took (option, default 1.0; at least 200
more iterations) -- or until the time limit, max iterations or abort -- and returns the best path.

Neighbourhood radius: option ``rewire_radius`` (metres), default the shrinking
``gamma * (log n / n) ** (1/3)`` capped at 2 steps and floored at the step.

Differential robots: a vertex's heading is the heading it arrives with, so changing its parent
changes the first turn of each of its children; a rewire is accepted only if every child's turn
stays within max-turn and its rotation is free.  (Vertices already connected to the goal are
not rewired.)
"""
from __future__ import annotations

import math
import threading

import numpy as np

from core.planning.base import STOP_FOUND, PlanningProblem, PlanResult, ProgressCallback
from core.planning.rrt import endpoint_failure, setup_timed_out, extend, setup
from core.planning.tree import Tree
from core.world.angles import wrap
from core.planning.paths import TURN_EPS, to_path

TWO_PI = 2 * math.pi


class RRTStar:
    name = "rrt-star"

    def solve(self, problem: PlanningProblem, *, progress: ProgressCallback | None = None,
              abort: threading.Event | None = None, report_interval: float = 0.05) -> PlanResult:
        run, space, sampler, start, goal = setup(problem, progress, abort, report_interval)
        if space is None:
            return setup_timed_out(problem, self.name, run)
        validator = space.validator
        diff = space.differential
        tree = Tree(start, space)
        children: list[list[int]] = [[]]
        run.watch(tree)
        step = problem.step_m()
        min_step = float(problem.options.get("min_step", step / 4))
        tol = float(problem.goal_tolerance if problem.goal_tolerance is not None else step)
        fixed_radius = problem.options.get("rewire_radius")
        refine = float(problem.options.get("refine", 1.0))
        x0, y0, x1, y1 = sampler.lo[0], sampler.lo[1], sampler.hi[0], sampler.hi[1]
        gamma = 2.0 * ((x1 - x0) * (y1 - y0) * TWO_PI) ** (1 / 3)
        max_turn = space.max_turn if diff else math.pi
        goal_links: set[int] = set()
        stop_at = None  # the iteration to stop refining at
        reason = None

        def dist(a, b) -> float:
            return space.distance(a, b)

        def diff_edge(p: np.ndarray, q: np.ndarray):
            """Differential edge p -> q: (ok, heading of q)."""
            dx, dy = q[0] - p[0], q[1] - p[1]
            if math.hypot(dx, dy) <= 1e-12:
                return False, 0.0
            h = math.atan2(dy, dx)
            t = wrap(h - p[2])
            if abs(t) > max_turn + TURN_EPS:
                return False, h
            A = np.array([[p[0], p[1], p[2]], [p[0], p[1], h]])
            B = np.array([[p[0], p[1], p[2] + t], [q[0], q[1], h]])
            return validator.all_free(A, B), h

        def propagate(j: int, delta: float) -> None:
            stack = [j]
            while stack:
                v = stack.pop()
                tree.cost[v] += delta
                stack.extend(children[v])

        failure = endpoint_failure(problem, space, self.name, run)
        if failure is not None:
            return failure
        if problem.options.get("direct", True) and space.goal_connect(start, goal):
            goal_links.add(0)
            stop_at = 0
        while stop_at is None or (stop_at >= 0 and run.iterations < stop_at):
            reason = run.stop_reason()
            if reason is not None:
                break
            run.iterations += 1
            i_near, q_near, q_new = extend(tree, space, sampler, step, min_step, dist)
            if q_new is None:
                continue
            n = len(tree)
            r = float(fixed_radius) if fixed_radius else max(step, min(2 * step, gamma * (math.log(n + 1) / (n + 1)) ** (1 / 3)))
            near = tree.near(q_new, r)
            near = near[near != i_near]
            # --- choose the cheapest free parent
            best_parent, best_cost = i_near, tree.cost[i_near] + dist(q_near, q_new)
            if len(near):
                if diff:
                    d = np.hypot(*(tree.nodes[near, :2] - q_new[:2]).T)
                else:
                    d = np.sqrt(space.distances(tree.nodes[near], q_new))
                via = tree.cost[near] + d
                order = np.argsort(via)
                for o in order:
                    if via[o] >= best_cost - 1e-12:
                        break
                    j = int(near[o])
                    if diff:
                        ok, _ = diff_edge(tree.nodes[j], q_new)
                    else:
                        ok = validator.motion_free(tree.nodes[j], q_new)
                    if ok:
                        best_parent, best_cost = j, float(via[o])
                        break
            if diff:
                p = tree.nodes[best_parent]
                q_new = q_new.copy()
                q_new[2] = math.atan2(q_new[1] - p[1], q_new[0] - p[0])
            i_new = tree.add(q_new, best_parent, best_cost)
            children.append([])
            children[best_parent].append(i_new)
            # --- rewire the neighbours through the new vertex
            if len(near):
                cand = near[near != best_parent]
                if diff:
                    d = np.hypot(*(tree.nodes[cand, :2] - q_new[:2]).T)
                else:
                    d = np.sqrt(space.distances(tree.nodes[cand], q_new))
                better = best_cost + d < tree.cost[cand] - 1e-9
                cand, d = cand[better], d[better]
                if len(cand) and not diff:
                    free = validator.motions_free(np.repeat(q_new[None], len(cand), 0), tree.nodes[cand])
                    cand, d = cand[free], d[free]
                for j, dj in zip(cand.tolist(), d.tolist()):
                    if j in goal_links and diff:
                        continue
                    if _is_ancestor(tree, j, i_new):
                        continue
                    if diff:
                        ok, h = diff_edge(q_new, tree.nodes[j])
                        if not ok or not _children_ok(tree, children, j, h, max_turn, validator):
                            continue
                        tree.nodes[j, 2] = h
                    old = int(tree.parent[j])
                    children[old].remove(j)
                    children[i_new].append(j)
                    tree.parent[j] = i_new
                    propagate(j, best_cost + dj - tree.cost[j])
            # --- the goal region
            if math.hypot(q_new[0] - goal[0], q_new[1] - goal[1]) <= tol and space.goal_connect(q_new, goal):
                goal_links.add(i_new)
                if stop_at is None:
                    stop_at = max(run.iterations + 200, int(run.iterations * (1.0 + refine)))
        run.finish()
        found = bool(goal_links)
        path = None
        if found:
            links = sorted(goal_links)
            costs = [tree.cost[i] + dist(tree.nodes[i], goal) for i in links]
            best = links[int(np.argmin(costs))]
            arr = np.concatenate([tree.branch(best), goal[None]])
            path = to_path(arr, problem.robot, self.name, problem.seed)
        return PlanResult(found=found, stop_reason=STOP_FOUND if found else (reason or "max-iterations"),
                          path=path, iterations=run.iterations, tree_size=len(tree), plan_time=run.elapsed(),
                          planner=self.name, seed=problem.seed, message=run.message, edges=tree.edges())


def _is_ancestor(tree: Tree, j: int, i: int) -> bool:
    """Is j on the branch from the root to i (rewiring j under i would make a cycle)?"""
    while i >= 0:
        if i == j:
            return True
        i = int(tree.parent[i])
    return False


def _children_ok(tree: Tree, children, j: int, h: float, max_turn: float, validator) -> bool:
    """With j arriving at heading h, are the first turns of j's children still allowed and free?"""
    kids = children[j]
    if not kids:
        return True
    p = tree.nodes[j]
    A, B = [], []
    for c in kids:
        q = tree.nodes[c]
        hc = math.atan2(q[1] - p[1], q[0] - p[0])
        t = wrap(hc - h)
        if abs(t) > max_turn + TURN_EPS:
            return False
        A.append((p[0], p[1], h))
        B.append((p[0], p[1], h + t))
    return validator.all_free(np.asarray(A), np.asarray(B))
