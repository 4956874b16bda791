"""``mrs drive PROJECT [--json] [--seed N] [--timeout S]``: drive the robot on simulated CiA 402
drives over a virtual CAN bus, sensing blocks the map does not show and re-planning
(``core.drive.loop``, ``docs/sensing.md``).

Exit codes: 0 the goal was reached, 1 it was not (``no-path``: proved, the JSON's ``proof`` says
how; ``not-found``: no planner found one, not proved; aborted; a time limit), 2 bad input.
``--timeout`` bounds the whole run, the initial plan included.
"""
from __future__ import annotations

import json
import math
import sys

from core.world.text import clean


def register(sub) -> None:
    p = sub.add_parser("drive", help="drive the robot in simulation: sense unknown blocks, stop, re-plan")
    p.add_argument("project", metavar="PROJECT")
    p.add_argument("--json", action="store_true", help="print one JSON object (reached, stop_reason, replans, "
                                                       "replan_times_s, distance_m, trajectory, events, ...)")
    p.add_argument("--seed", type=int, default=1, help="seed of the sensor noise and the planners (default 1)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-clock limit of the whole run in seconds, the initial plan included (default: none)")
    p.add_argument("--max-time", type=float, default=600.0, metavar="S",
                   help="limit of simulated time in seconds (default 600)")
    p.add_argument("--margin", type=float, default=None, metavar="METRES",
                   help="safety margin around every obstacle (default 0.05)")
    p.set_defaults(func=run)


def _positive(value, name: str) -> str | None:
    if value is None:
        return None
    if not (math.isfinite(value) and value > 0):
        return f"mrs drive: {name} must be a positive number of seconds/metres, not {value!r}"
    return None


def run(args) -> int:
    from canopen import clock

    started = clock.perf_counter()
    from core.drive.loop import DriveConfig, DriveSetupError, run_drive
    from core.cli.check import load_or_report

    for value, name in ((args.timeout, "--timeout"), (args.max_time, "--max-time"), (args.margin, "--margin")):
        problem = _positive(value, name)
        if problem:
            print(problem, file=sys.stderr)
            return 2
    if not 0 <= args.seed < 2**32:
        print(f"mrs drive: --seed must be a whole number from 0 to {2**32 - 1}, not {args.seed}", file=sys.stderr)
        return 2
    where = clean(args.project)
    project = load_or_report(args.project)
    if project is None:
        return 2
    # --timeout bounds the whole command: the run gets what reading the project left, less a
    # reserve for stopping the drives, closing the bus and the output
    timeout = None if args.timeout is None else max(0.01, args.timeout - (clock.perf_counter() - started)
                                                    - min(0.2, 0.02 * args.timeout))
    kwargs = {"timeout": timeout, "max_time": args.max_time}
    if args.margin is not None:
        kwargs["margin"] = args.margin
    try:
        config = DriveConfig(**kwargs)
        result = run_drive(project, seed=args.seed, config=config)
    except DriveSetupError as e:
        print(f"{where}: {clean(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        raise
    except Exception as e:  # a bus or planner failure must not become a traceback
        print(f"{where}: the drive failed: {type(e).__name__}: {clean(e)}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result.as_json()))
        if not result.reached:
            print(f"{where}: {clean(result.message)}", file=sys.stderr)
    else:
        for ev in result.events:
            print(f"{ev.time:8.2f} s  {ev.kind:<9} {clean(ev.message)}")
        print(f"{where}: {clean(result.message)}; {result.replans} re-plans, {result.distance_m:.2f} m driven, "
              f"{result.sim_time_s:.1f} s simulated", file=sys.stdout if result.reached else sys.stderr)
    return 0 if result.reached else 1
