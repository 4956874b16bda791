"""``mrs bench PROJECT --planners rrt,rrt-connect --seeds N [--json] [--csv FILE]``."""
from __future__ import annotations

import json
import sys

from core.cli.check import load_or_report
from core.world.text import clean


def register(sub) -> None:
    p = sub.add_parser("bench", help="plan N seeds with each planner (and RRPC) in a process pool; a table or JSON")
    p.add_argument("project", metavar="PROJECT")
    p.add_argument("--planners", default="rrt", help="comma-separated, e.g. rrt,rrt-connect,rrt-star")
    p.add_argument("--seeds", type=int, default=10, help="seeds 1..N for each planner (default 10)")
    p.add_argument("--max-iterations", type=int, default=20_000)
    p.add_argument("--step", type=float, default=0.5)
    p.add_argument("--e-max", type=int, default=30)
    p.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    p.add_argument("--json", action="store_true", help="print one JSON object: settings, runs, summary")
    p.add_argument("--csv", metavar="FILE", help="also write every run as CSV")
    p.set_defaults(func=run_bench)


def run_bench(args) -> int:
    from core.session.benchmark import BenchSettings, run_benchmark, settings_dict, summarise, to_csv
    from core.world.project import atomic_write

    if args.csv is not None:
        from core.world.storage import PathRefused, check_output

        try:
            check_output(args.csv, "CSV file")
        except PathRefused as e:
            print(f"mrs bench: --csv {clean(args.csv)}: {e}", file=sys.stderr)
            return 2
    project = load_or_report(args.project)
    if project is None:
        return 2
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    if args.seeds < 1 or args.seeds > 100_000 or args.max_iterations < 1:
        print("mrs bench: --seeds must be 1 ... 100000 and --max-iterations at least 1", file=sys.stderr)
        return 2
    settings = BenchSettings(step=args.step, max_iterations=args.max_iterations, e_max=args.e_max)
    try:
        rows = run_benchmark(project, planners, args.seeds, settings, workers=args.workers)
    except ValueError as e:
        print(f"mrs bench: {e}", file=sys.stderr)
        return 2
    summary = summarise(rows)
    if args.csv:
        try:
            atomic_write(args.csv, to_csv(rows).encode())
        except OSError as e:
            print(f"mrs bench: --csv {clean(args.csv)}: {clean(e.strerror or e)}", file=sys.stderr)
            return 2
    if args.json:
        print(json.dumps({"project": project.name, "settings": settings_dict(settings), "runs": rows,
                          "summary": summary}))
        return 0
    print(f"{'planner':<12} {'found':>7} {'time [s]':>9} {'length [m]':>11} {'configs':>8} {'RRPC -%':>8}")
    for p, s in summary.items():
        def med(key, fmt):
            return format(s[key]["median"], fmt) if s[key] else "-"
        print(f"{p:<12} {s['found']:>3}/{s['runs']:<3} {med('plan_time_s', '9.3f')} {med('path_length_m', '11.2f')} "
              f"{med('configurations', '8.0f')} {med('reduction_percent', '8.1f')}")
    print("(medians; RRPC -% = configurations removed by RRPC)")
    return 0
