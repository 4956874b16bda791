"""Path planning: the RRT family behind one interface (``base``), exact continuous collision
checks of motions (``core.motion.collision.MotionChecker``) and the RRPC path optimisation.

    from core.planning import PlanningProblem, plan, rrpc, path_is_valid, PLANNERS
    problem = PlanningProblem.from_project(project, seed=7, step=0.5)
    result = plan(problem, "rrt", progress=callback, abort=threading.Event())
    if result.found:
        optimised = rrpc(problem, result.path, e_max=50)
        assert path_is_valid(project.world, project.robot, optimised.path)
"""
from __future__ import annotations

import threading

# numpy's random module loads lazily, on first use: in ``mrs plan`` that was inside the first (and
# only) plan's timed set-up (``plan_time_s``, ~6 ms, more than a small world's whole search); it is
# loaded with the package instead, like numpy itself (the command's total time is the same)
import numpy.random  # noqa: F401

from core.planning.base import (DEFAULT_PLANNER, STOP_ABORTED, STOP_FOUND, STOP_MAX_ITERATIONS, STOP_REASONS, STOP_TIMEOUT, Planner,
                   PlanningProblem, PlanResult, Progress, ProgressCallback)
from core.planning.rrpc import FEWEST_ONLY, MERGE_ONLY, REFINED, TURN_AWARE, RrpcResult, rrpc
from core.planning.rrt import RRT
from core.planning.rrt_connect import RRTConnect
from core.planning.rrt_star import RRTStar
from core.planning.paths import path_is_valid, path_length
from canopen import clock

#: ``optimise`` starts SHORTEN from the disc's route when it is shorter than this share of RRPC's
#: path (a route only a little shorter pulls taut no better than RRPC's path: measured on forests)
ROUTE_GAIN = 0.95

_PLANNERS: dict[str, type] = {"rrt": RRT, "rrt-connect": RRTConnect, "rrt-star": RRTStar}

#: the planner names ``plan`` accepts
PLANNERS: tuple[str, ...] = tuple(_PLANNERS)


def get_planner(name: str) -> Planner:
    try:
        return _PLANNERS[name]()
    except KeyError:
        raise ValueError(f"unknown planner {name!r} (one of {', '.join(PLANNERS)})") from None


def plan(problem: PlanningProblem, planner_name: str = DEFAULT_PLANNER, progress: ProgressCallback | None = None,
         abort: threading.Event | None = None, report_interval: float = 0.05) -> PlanResult:
    """Plan with the named planner; see ``PlanResult`` for what comes back."""
    return get_planner(planner_name).solve(problem, progress=progress, abort=abort, report_interval=report_interval)


def optimise(problem: PlanningProblem, path, e_max: int = 50, seed: int | None = None, *, abort=None,
             deadline: float | None = None, shorten: bool = True, route: bool = True):
    """RRPC as the studio and ``mrs`` run it: the thesis's passes, plus for a turn-limited
    (differential) robot the turn-aware extension (``TURN_AWARE``: merge runs, then FEWEST), which
    is never worse and on every differential sample removes more (``bench/bench_rrpc.py``,
    ``docs/planning.md``), and for a differential robot that turns in place FEWEST alone
    (``FEWEST_ONLY``); then, for an
    omnidirectional robot and unless ``shorten`` is False, SHORTEN (``core.planning.shorten``),
    which pulls the path taut -- starting from the circumscribed disc's shortest route
    (``core.planning.disc.disc_route``) instead when that is valid and shorter (``route=False``:
    never).  ``abort`` and ``deadline`` (a ``clock.perf_counter()`` value)
    end either stage early with a valid path.  The result's ``rrpc_count`` / ``rrpc_length``
    are the thesis stage's figures."""

    from core.planning.base import Stop
    from core.planning.shorten import shorten_path
    from core.planning.space import problem_validator
    from core.planning.paths import to_path

    diff = problem.robot.kinematics.is_differential
    # turn-limited (the thesis's max-turn): the turn-aware extension; a differential drive that
    # turns in place: the thesis's passes and FEWEST (the merges' heading samples buy nothing
    # without a limit and cost 20x: office-differential, 6 seeds, same median length)
    extra = (TURN_AWARE if problem.robot.kinematics.turn_limit is not None else FEWEST_ONLY) if diff else {}
    out = rrpc(problem, path, e_max=e_max, seed=seed, abort=abort, deadline=deadline, **extra)
    out.rrpc_count, out.rrpc_length = out.count, out.length
    if shorten and not diff:
        t0 = clock.perf_counter()
        stop = Stop(abort, deadline)
        v = problem_validator(problem)
        P = out.path.as_array()
        if route and not stop.is_set():
            # the circumscribed disc's shortest route, when valid and shorter: SHORTEN starts from
            # it (it goes around the right side of the obstacles, where RRPC's path may not)
            from core.planning.disc import disc_route

            R = disc_route(v, P[0], P[-1], stop=stop)
            if R is not None and path_length(R) < ROUTE_GAIN * path_length(P) and v.path_valid(R):
                P = R
        P = shorten_path(P, v, stop)
        out.cut_by_deadline = out.cut_by_deadline or stop.cut
        src = out.path
        out.path = to_path(P, problem.robot, src.planner, src.seed)
        out.count, out.length = len(out.path), path_length(P)
        out.time += clock.perf_counter() - t0
    return out


__all__ = ["DEFAULT_PLANNER", "FEWEST_ONLY", "MERGE_ONLY", "REFINED", "TURN_AWARE", "optimise", "PLANNERS", "PlanningProblem", "PlanResult", "Progress", "RrpcResult", "plan", "rrpc", "path_is_valid",
           "path_length", "get_planner", "STOP_FOUND", "STOP_TIMEOUT", "STOP_MAX_ITERATIONS", "STOP_ABORTED",
           "STOP_REASONS"]
