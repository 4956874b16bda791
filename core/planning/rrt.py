"""RRT as the thesis builds it (BUILD_TREE, chapter 4.3.3):

    while not abort:
        p_rand  <- GET_RANDOM_POINT()            # uniform / goal bias / Gaussian around a region
        c_near  <- GET_NEAREST_CONF(p_rand)
        c_new   <- CREATE_NEW_CONF(c_near, p_rand)   # step dq (bent towards the goal, variable)
        if not IS_COLLISION(c_near -> c_new):        # the whole motion, continuously
            G.add_new_conf(c_new)
            if CHECK_END_CONF(c_new):                # in the goal region and the exact motion
                found; break                         # to the goal is free
    P <- the branch from the goal back to the start

Stop conditions: found, abort flag, maximum iterations, time limit (``stop_reason``).
The variable step: when the full step collides, the step is halved (option ``min_step``,
default a quarter of the step) before the iteration gives up.
"""
from __future__ import annotations

import math
import threading

import numpy as np

from core.motion.checker import SetupTimeout
from core.planning.base import STOP_FOUND, STOP_TIMEOUT, PlanningProblem, PlanResult, ProgressCallback, make_rng
from core.planning.space import Sampler, make_space, problem_validator
from core.planning.tree import Run, Tree
from core.planning.paths import to_path


def start_goal(problem: PlanningProblem):
    s, g = problem.start, problem.goal
    return np.array([s.x, s.y, s.theta]), np.array([g.x, g.y, g.theta])


def endpoint_failure(problem: PlanningProblem, space, planner: str, run) -> PlanResult | None:
    """A result at once when the start or the goal configuration is not free (no search can help)."""
    start, goal = start_goal(problem)
    for tag, q in (("start", start), ("goal", goal)):
        if not space.validator.is_valid(q):
            return PlanResult(found=False, stop_reason="max-iterations", path=None, iterations=0, tree_size=1,
                              plan_time=run.elapsed(), planner=planner, seed=problem.seed,
                              message=f"the {tag} configuration is not free")
    return None


def setup(problem: PlanningProblem, progress, abort, report_interval):
    """What every planner starts with: the run (stop conditions, progress), the configuration
    space, a sampler seeded by the problem, and the start and goal configurations.  The space is
    None when the time limit ran out while it was prepared (``setup_timed_out``)."""
    run = Run(problem, progress, abort, report_interval)
    try:  # preparing the checks counts against the time limit
        space = make_space(problem, problem_validator(problem, None if run.deadline == math.inf else run.deadline))
    except SetupTimeout:
        space = None
    sampler = Sampler(problem, make_rng(problem.seed))
    start, goal = start_goal(problem)
    if space is not None and problem.options.get("prove", True):
        from core.planning.disc import prove_unsolvable

        shape = getattr(space.validator, "shape", problem.robot.shape)
        run.prover = lambda: prove_unsolvable(problem.world, shape, start, goal)
    return run, space, sampler, start, goal


def setup_timed_out(problem: PlanningProblem, planner: str, run) -> PlanResult:
    return PlanResult(found=False, stop_reason=STOP_TIMEOUT, path=None, iterations=0, tree_size=0,
                      plan_time=run.elapsed(), planner=planner, seed=problem.seed,
                      message="the time limit ran out while the world was prepared")


def extend(tree: Tree, space, sampler: Sampler, step: float, min_step: float, distance):
    """BUILD_TREE's inner step: a random sample, its nearest vertex, and the first candidate
    configuration towards it whose motion is free.  Returns ``(i_near, q_near, q_new)``, with
    ``q_new`` None when no candidate is free or the free one does not move."""
    q_rand = sampler.sample()
    i_near = tree.nearest(q_rand)
    q_near = tree.nodes[i_near]
    for cand in space.candidates(q_near, q_rand, step, min_step):
        if space.motion_free(q_near, cand):
            return i_near, q_near, (None if distance(q_near, cand) <= 1e-12 else cand)
    return i_near, q_near, None


class RRT:
    name = "rrt"

    def solve(self, problem: PlanningProblem, *, progress: ProgressCallback | None = None,
              abort: threading.Event | None = None, report_interval: float = 0.05) -> PlanResult:
        run, space, sampler, start, goal = setup(problem, progress, abort, report_interval)
        if space is None:
            return setup_timed_out(problem, self.name, run)
        tree = Tree(start, space)
        run.watch(tree)
        step = problem.step_m()
        min_step = float(problem.options.get("min_step", step / 4))
        tol = float(problem.goal_tolerance if problem.goal_tolerance is not None else step)
        found_at = -1
        reason = None
        failure = endpoint_failure(problem, space, self.name, run)
        if failure is not None:
            return failure
        if problem.options.get("direct", True) and space.goal_connect(start, goal):
            found_at = tree.add(goal, 0)
        while found_at < 0:
            reason = run.stop_reason()
            if reason is not None:
                break
            run.iterations += 1
            i_near, q_near, q_new = extend(tree, space, sampler, step, min_step, space.distance)
            if q_new is None:
                continue
            i_new = tree.add(q_new, i_near)
            if math.hypot(q_new[0] - goal[0], q_new[1] - goal[1]) <= tol and space.goal_connect(q_new, goal):
                found_at = tree.add(goal, i_new)
        run.finish()
        found = found_at >= 0
        path = to_path(tree.branch(found_at), problem.robot, self.name, problem.seed) if found else None
        return PlanResult(found=found, stop_reason=STOP_FOUND if found else (reason or "max-iterations"),
                          path=path, iterations=run.iterations, tree_size=len(tree), plan_time=run.elapsed(),
                          planner=self.name, seed=problem.seed, message=run.message, edges=tree.edges())
