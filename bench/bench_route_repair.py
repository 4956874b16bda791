"""The drive loop's route, side by side in one run: at every re-plan of ``mrs drive`` on the
generated families (``bench/drive_families.py``), the route on the same map and from the same pose
by three variants, in turn (the order rotates), each timed by the planning thread's CPU time:

- ``all``: every corner of the disc's free space, a new graph at every re-plan (the route before);
- ``reflex``: only the reflex corners, a new graph at every re-plan;
- ``memory``: the reflex corners and the graph kept from one re-plan to the next (``RouteMemory``,
  what the loop does now).

Reports per family the CPU time p50 / p95 / max of each variant, the ratios to ``all`` (sum over
the re-plans), whether the three routes have the same length, and the memory's share of edge
answers reused.  Run: ``PYTHONPATH=. .venv/bin/python bench/bench_route_repair.py [--seeds 3]
[--families a,b] [--json bench/results/route_repair.json]``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import drive_families  # noqa: E402
from core.drive import replan  # noqa: E402
from core.drive.guide import RouteMemory, route_path  # noqa: E402
from core.drive.loop import DriveConfig, run_drive  # noqa: E402

VARIANTS = ("all", "reflex", "memory")


def one_run(family: str, seed: int) -> dict:
    rows = []
    memories = {"memory": RouteMemory()}
    orig = replan.Replanner.plan

    def plan(self, start, attempt, deadline):
        world, validator = self.maps.get("plan")
        goal = self.robot.goal
        if validator.is_valid(start.as_tuple()) and validator.is_valid(goal.as_tuple()):
            row = {}
            k = len(rows)
            for v in VARIANTS[k % 3:] + VARIANTS[:k % 3]:
                c0 = time.thread_time()
                path = route_path(world, validator, start, goal, memory=memories.get(v),
                                  corners="all" if v == "all" else "reflex")
                row[v] = {"cpu_s": time.thread_time() - c0, "length": None if path is None else path.length()}
            rows.append(row)
        return orig(self, start, attempt, deadline)

    replan.Replanner.plan = plan
    try:
        r = run_drive(drive_families.make(family, seed), seed=seed, config=DriveConfig())
    finally:
        replan.Replanner.plan = orig
    m = memories["memory"]
    return {"seed": seed, "reached": r.reached, "routes": rows, "reused": m.reused, "computed": m.computed}


def summary(runs: list[dict]) -> dict:
    rows = [row for run in runs for row in run["routes"][1:]]      # the re-plans (not the initial plan)
    out = {"replans": len(rows)}
    for v in VARIANTS:
        cpu = [row[v]["cpu_s"] for row in rows]
        out[v] = {"p50_s": float(np.percentile(cpu, 50)) if cpu else None,
                  "p95_s": float(np.percentile(cpu, 95)) if cpu else None, "max_s": max(cpu, default=None),
                  "sum_s": float(sum(cpu))}
    base = out["all"]["sum_s"]
    out["ratio_to_all"] = {v: (out[v]["sum_s"] / base if base else None) for v in VARIANTS}
    same = [abs((row["memory"]["length"] or -1) - (row["all"]["length"] or -1)) < 1e-6 and
            abs((row["reflex"]["length"] or -1) - (row["all"]["length"] or -1)) < 1e-6 for row in rows]
    out["same_length"] = f"{sum(same)}/{len(same)}"
    reused, computed = sum(r["reused"] for r in runs), sum(r["computed"] for r in runs)
    out["reused_share"] = reused / (reused + computed) if reused + computed else None
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--families", default="maze,pillars,u-trap,u-trap-diff,detour,detour-diff,enclosed")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    out = {}
    for fam in args.families.split(","):
        runs = [one_run(fam, s) for s in range(1, args.seeds + 1)]
        out[fam] = {"summary": summary(runs), "runs": runs}
        print(fam, json.dumps(out[fam]["summary"]), flush=True)
    allruns = [r for v in out.values() for r in v["runs"]]
    out["_overall"] = summary(allruns)
    print("| family | re-plans | CPU p50 / p95 / max [ms]: all corners, new graph | reflex, new graph | reflex + kept "
          "graph | CPU ratio to all (sum) reflex / kept | same length | edges reused |")
    print("|---|---|---|---|---|---|---|---|")
    for fam, v in out.items():
        s = v if fam == "_overall" else v["summary"]
        ms = lambda d: "–" if d["p50_s"] is None else f"{d['p50_s'] * 1e3:.0f} / {d['p95_s'] * 1e3:.0f} / {d['max_s'] * 1e3:.0f}"  # noqa: E731
        r = s["ratio_to_all"]
        rr = "–" if r["all"] is None else f"{r['reflex']:.2f} / {r['memory']:.2f}"
        share = "–" if s["reused_share"] is None else f"{100 * s['reused_share']:.0f} %"
        print(f"| {fam.strip('_')} | {s['replans']} | {ms(s['all'])} | {ms(s['reflex'])} | {ms(s['memory'])} | {rr} | "
              f"{s['same_length']} | {share} |")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
