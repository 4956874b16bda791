"""``mrs plan PROJECT``: plan a path headless (``docs/spec/cli.md``).

Exit 0 when a path was found, 1 when the planner stopped without one (time limit, iteration
limit), 2 for bad input.  ``--json`` prints one JSON object on stdout; progress goes to stderr,
and only when stderr is a terminal.
"""
from __future__ import annotations

import json
import math
import os
import sys
import time

from core.planning_names import DEFAULT_PLANNER, PLANNER_NAMES as PLANNERS
from core.world.text import clean

# numpy, shapely and the planners are imported when a plan is made (``run``), so that ``mrs``
# starts quickly

DEFAULTS = {"seed": 0, "step": None, "goal_bias": 0.1, "max_iterations": None, "timeout": 10.0, "rrpc_errors": 50}


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a path from the robot's start to its goal (exit 0 found, 1 not found)")
    p.add_argument("project", metavar="PROJECT", help=".mrp file or unpacked project folder")
    p.add_argument("--planner", choices=PLANNERS, default=DEFAULT_PLANNER, help=f"planner (default {DEFAULT_PLANNER})")
    p.add_argument("--seed", type=int, default=DEFAULTS["seed"],
                   help="random seed, any integer: the same seed gives the same path")
    p.add_argument("--step", type=float, default=DEFAULTS["step"], metavar="METRES",
                   help="RRT step (default: a fifth of the diagonal of the wall's bounding box)")
    p.add_argument("--goal-bias", type=float, default=DEFAULTS["goal_bias"], metavar="P",
                   help="probability of steering towards the goal (default 0.1)")
    p.add_argument("--max-iterations", type=int, default=DEFAULTS["max_iterations"], metavar="N",
                   help="iteration limit (default none: the time limit decides)")
    p.add_argument("--timeout", type=float, default=DEFAULTS["timeout"], metavar="SECONDS",
                   help="time limit of the whole command (default 10 s)")
    p.add_argument("--optimize", choices=("rrpc", "none"), default="rrpc", help="optimise the path (default rrpc)")
    p.add_argument("--rrpc-errors", type=int, default=DEFAULTS["rrpc_errors"], metavar="N",
                   help="RRPC's E_max: failed removals that end a pass (default 50)")
    p.add_argument("--no-shorten", dest="shorten", action="store_false",
                   help="after RRPC, do not pull an omnidirectional path taut (SHORTEN, on by default)")
    p.add_argument("--out", metavar="PATH.xml", help="write the path as path.xml")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _process_age() -> float:
    """Seconds since this process started (Linux /proc), so that interpreter start-up counts
    against ``--timeout`` when this process is the ``mrs`` command itself."""
    try:
        with open("/proc/self/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        start_ticks = int(fields[19])
        with open("/proc/uptime", "rb") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def _usage(message: str) -> int:
    print(f"mrs plan: {message}", file=sys.stderr)
    return 2


def _check_args(args) -> str | None:
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        return "--step must be a positive number of metres"
    if not (math.isfinite(args.goal_bias) and 0 <= args.goal_bias <= 1):
        return "--goal-bias must be between 0 and 1"
    if args.max_iterations is not None and args.max_iterations < 1:
        return "--max-iterations must be at least 1"
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        return "--timeout must be a positive number of seconds"
    if args.rrpc_errors < 1:
        return "--rrpc-errors must be at least 1"
    if args.out is not None and not args.out.strip():
        return "--out needs a file name (got an empty one)"
    if args.out:
        from core.world.storage import PathRefused, check_output

        try:
            check_output(args.out, "path file")
        except PathRefused as e:
            return f"--out {clean(args.out)}: {e}"
    return None


class _TerminalProgress:
    """One self-overwriting status line on stderr, at most a few times a second."""

    def __init__(self, stream):
        self.stream = stream
        self.shown = False
        self.last = 0.0

    def __call__(self, p) -> None:
        now = time.monotonic()
        if now - self.last < 0.2:
            return
        self.last = now
        self.stream.write(f"\rplanning: {p.iterations} iterations, tree {p.tree_size}, {p.elapsed:.1f} s ")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def run(args) -> int:
    problem_msg = _check_args(args)
    if problem_msg:
        return _usage(problem_msg)
    from core import planning
    from core.planning import PlanningProblem, plan
    from core.planning.paths import path_length
    from core.world.project import atomic_write, path_to_xml
    from core.cli.check import load_or_report

    # only the mrs command itself counts its start-up; called in-process (tests, other tools,
    # "python -m pytest") the clock starts now
    started = time.perf_counter() - (_process_age() if getattr(args, "standalone", False) else 0.0)
    project = load_or_report(args.project)
    if project is None:
        return 2
    # the whole command honours --timeout: set-up and search get what start-up left, minus a
    # reserve for the output; RRPC (and shortening) run until the same deadline at the latest
    deadline = started + args.timeout - min(0.1, 0.02 * args.timeout)
    budget = max(0.01, deadline - time.perf_counter())
    problem = PlanningProblem.from_project(project, seed=args.seed, step=args.step, goal_bias=args.goal_bias,
                                           max_iterations=args.max_iterations, timeout=budget)
    progress = _TerminalProgress(sys.stderr) if sys.stderr.isatty() else None
    try:
        result = plan(problem, args.planner, progress=progress, report_interval=0.2)
    finally:
        if progress is not None:
            progress.close()
    if result.message:
        print(f"mrs plan: {result.message}", file=sys.stderr)
    raw_count = len(result.path) if result.found else 0
    path = result.path
    optimize_time = 0.0
    if result.found and args.optimize == "rrpc":
        opt = planning.optimise(problem, result.path, e_max=args.rrpc_errors, seed=args.seed, deadline=deadline,
                       shorten=getattr(args, "shorten", True))
        path, optimize_time = opt.path, opt.time
        path.planner, path.seed = result.planner, args.seed
    if result.found and args.out:
        try:
            atomic_write(args.out, path_to_xml(path))
        except OSError as e:
            print(f"mrs plan: cannot write {clean(args.out)}: {clean(e.strerror or e)}", file=sys.stderr)
            return 2
    rows = [[round(p.x, 6), round(p.y, 6), round(math.degrees(p.theta), 6)] for p in path.configurations] if path else None
    out = {
        "found": result.found,
        "stop_reason": result.stop_reason,
        "planner": result.planner,
        "seed": args.seed,
        "iterations": result.iterations,
        "tree_size": result.tree_size,
        "plan_time_s": round(result.plan_time, 6),
        "optimize_time_s": round(optimize_time, 6),
        "raw_configurations": raw_count,
        "configurations": len(path) if path else 0,
        "length_m": round(path_length(path.as_array()), 6) if path else None,
        "path": rows,
    }
    if args.json:
        print(json.dumps(out))
    else:
        if result.found:
            print(f"found a path with {args.planner} (seed {args.seed}): {out['configurations']} configurations"
                  + (f" (raw {raw_count})" if args.optimize == "rrpc" else "")
                  + f", {out['length_m']:.3f} m; {result.iterations} iterations, tree {result.tree_size},"
                  f" {result.plan_time:.3f} s planning" + (f" + {optimize_time:.3f} s RRPC" if optimize_time else ""))
            for x, y, th in rows:
                print(f"  {x:10.4f} {y:10.4f} {th:9.3f}")
            if args.out:
                print(f"written {clean(args.out)}")
        else:
            print(f"no path found with {args.planner} (seed {args.seed}): stopped by {result.stop_reason} after "
                  f"{result.iterations} iterations, {result.plan_time:.3f} s, tree {result.tree_size}")
    return 0 if result.found else 1
