"""Two code trees side by side in one run: the search (set-up included, as ``plan_time_s``), the
whole job (search + ``optimise``, ended by the same deadline as ``mrs plan``) and the final
length over the lower bound, against OMPL 2.0.1 RRTConnect (``solve``; ``solve`` +
``simplifyMax``), interleaved per seed on the families of ``bench/families.py``.

Run: ``.venv/bin/python bench/bench_search_ab.py --before /path/to/other/tree [--families room
spiral ...] [--seeds 5] [--timeout 20]``.  Each tree plans in a worker process of its own (its
code imported once, lazy imports warmed up on another world), the process's geometry cache
cleared before every plan (a cold set-up); this tree's ``bench/families.py`` makes the worlds for
both (the worker of ``--before`` imports that tree's families module: keep the generators equal).
Also prints the median CPU time of the search per tree (robust on a loaded machine).
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def worker(root: str) -> None:
    sys.path.insert(0, root)
    sys.path.insert(0, root + "/bench")
    from families import make
    from core.planning import PlanningProblem, optimise, plan
    from core.motion.checker import clear_prepared
    from core.motion.validator import MotionValidator

    pr = PlanningProblem.from_project(make("room", 99), seed=99, timeout=5)
    r = plan(pr)
    optimise(pr, r.path, seed=99)
    for line in sys.stdin:
        fam, seed, timeout = line.split()
        seed, timeout = int(seed), float(timeout)
        p = make(fam, seed)
        v = MotionValidator(p.world, p.robot)
        pr = PlanningProblem.from_project(p, seed=seed, timeout=timeout)
        clear_prepared()
        c0, t0 = time.process_time(), time.perf_counter()
        r = plan(pr)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        out = {"t": dt if r.found else timeout, "cpu": cpu, "found": r.found, "total": dt if r.found else timeout,
               "iterations": r.iterations}
        if r.found:
            o = optimise(pr, r.path, seed=seed, deadline=t0 + timeout)
            out.update(total=dt + o.time, final=o.length, valid=bool(v.path_valid(r.path) and v.path_valid(o.path)))
        print(json.dumps(out), flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", required=True, help="the other code tree (a checkout of the repository)")
    ap.add_argument("--after", default=str(ROOT))
    ap.add_argument("--families", nargs="*")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker)
        return 0
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "bench"))
    import numpy as np
    from bench_planning import Ompl
    from families import FAMILIES, make
    from lower_bound import disc_shortest_path

    W = {k: subprocess.Popen([sys.executable, __file__, "--before", "-", "--worker", root], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
         for k, root in (("before", args.before), ("after", args.after))}
    ompl = Ompl()
    med = statistics.median
    p90 = lambda xs: float(np.percentile(xs, 90))  # noqa: E731
    print(f"{args.seeds} seeds, {args.timeout:g} s; before = {args.before}, after = {args.after}")
    print("| family | search ÷ OMPL: before → after (p90) | search CPU [ms]: before → after | whole ÷ OMPL: before → after (p90) "
          "| final ÷ bound p90: before → after (max) | invalid |")
    print("|---|---|---|---|---|---|")
    for fam in args.families or list(FAMILIES):
        R = {"before": [], "after": [], "O": []}
        bounds = []
        for s in range(args.seeds):
            p = make(fam, s)
            jobs = ["before", "after"] + ([] if p.robot.kinematics.is_differential else ["O"])
            if s % 2:
                jobs.reverse()
            for k in jobs:
                if k == "O":
                    f, dt, arr, _ = ompl.solve(p, "RRTConnect", s, args.timeout)
                    row = {"t": dt if f else args.timeout, "total": dt if f else args.timeout}
                    if f:
                        row["total"] += ompl.simplify_max(p, arr)[1]
                    R["O"].append(row)
                else:
                    W[k].stdin.write(f"{fam} {s} {args.timeout}\n")
                    W[k].stdin.flush()
                    R[k].append(json.loads(W[k].stdout.readline()))
            bounds.append(disc_shortest_path(p))

        def ratio(k, key, q):
            return q([r[key] for r in R[k]]) / q([r[key] for r in R["O"]]) if R["O"] else float("nan")

        def fb(k, q):
            xs = [r["final"] / b for r, b in zip(R[k], bounds) if "final" in r and b]
            return q(xs) if xs else float("nan")
        bad = {k: sum(1 for r in R[k] if r.get("valid") is False or not r["found"]) for k in ("before", "after")}
        cpu = {k: 1e3 * med([r["cpu"] for r in R[k]]) for k in ("before", "after")}
        print(f"| {fam} | {ratio('before', 't', med):.2f} → **{ratio('after', 't', med):.2f}** "
              f"({ratio('before', 't', p90):.2f} → {ratio('after', 't', p90):.2f}) "
              f"| {cpu['before']:.1f} → {cpu['after']:.1f} "
              f"| {ratio('before', 'total', med):.2f} → {ratio('after', 'total', med):.2f} "
              f"({ratio('before', 'total', p90):.2f} → {ratio('after', 'total', p90):.2f}) "
              f"| {fb('before', p90):.3f} → {fb('after', p90):.3f} ({fb('before', max):.3f} → {fb('after', max):.3f}) "
              f"| {bad['before']} / {bad['after']} |", flush=True)
    for w in W.values():
        w.stdin.close()
        w.wait()
    return 0


if __name__ == "__main__":
    sys.exit(main())
