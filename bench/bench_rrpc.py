"""RRPC on differential robots: the thesis's passes against the turn-aware extensions, per sample.

Run: ``.venv/bin/python bench/bench_rrpc.py [--seeds 10] [--raw defaults|thesis|both]``.

Samples: every differential sample project in ``projects/`` and the differential families of
``bench/families.py`` (door-differential, forest100-differential), ``--seeds`` seeds each.  Raw
paths: ``defaults`` -- the planner as the API and ``mrs plan`` run it (rrt-connect, step
diagonal / 5: few, long segments); ``thesis`` -- the thesis's setting (rrt, step 0.5 m: long
zig-zagging raw paths, what the thesis's 50 -> 23 was measured on).  On the same raw path, side by
side in one process:

* **thesis** -- ``rrpc(problem, path)``: FIRST_PASS + SECOND_PASS, E_max 50, as chapter 3.2;
* **merge** -- ``rrpc(..., **MERGE_ONLY)``: the turn-aware extension as it was (MERGE_PASS, restarts);
* **fewest-only** -- ``rrpc(..., **FEWEST_ONLY)``: the thesis's run, then FEWEST (``fewest_turns``);
* **turn-aware** -- ``rrpc(..., **TURN_AWARE)``: the merge runs, then FEWEST, what ``optimise``
  and ``mrs plan`` run for a differential robot.

Reduction = 1 - configurations / raw configurations; per sample the median and the minimum over
the seeds.  *Turn budget*: ceil(the result's total non-final turning / max-turn) + 2, the
configurations any path turning as much needs (a rough floor, for reading the reduction).
*< 1 cm*: segments shorter than 1 cm in all results.  *Invalid*: results failing the exact check.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import numpy as np  # noqa: E402

from core.planning import FEWEST_ONLY, MERGE_ONLY, TURN_AWARE, PlanningProblem, plan, rrpc  # noqa: E402
from core.planning.space import problem_validator  # noqa: E402
from core.world import angles  # noqa: E402
from core.world.project import read_project  # noqa: E402
from families import make  # noqa: E402

METHODS = {"thesis": {}, "merge": MERGE_ONLY, "fewest-only": FEWEST_ONLY, "turn-aware": TURN_AWARE}
RAW = {"defaults": ("rrt-connect", {}), "thesis": ("rrt", {"step": 0.5})}


def samples():
    out = {}
    for f in sorted((ROOT / "projects").glob("*.mrp")):
        p = read_project(f)
        if p.robot.kinematics.is_differential:
            out[f"projects/{f.name}"] = (lambda p=p: (lambda seed: p))()
    for fam in ("door-differential", "forest100-differential"):
        out[fam] = (lambda fam=fam: (lambda seed: make(fam, seed)))()
    return out


def turn_budget(P: np.ndarray, max_turn: float) -> int:
    heading, total = P[0, 2], 0.0
    for a, b in zip(P[:-1], P[1:]):
        if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-12:
            h = math.atan2(b[1] - a[1], b[0] - a[0])
            total += abs(angles.diff(heading, h))
            heading = h
    return int(math.ceil(total / max_turn - 1e-9)) + 2


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--raw", choices=("defaults", "thesis", "both"), default="both")
    args = ap.parse_args(argv)
    raws = list(RAW) if args.raw == "both" else [args.raw]
    print("| raw paths | sample | paths | raw (median) | method | configurations (median) | reduction median / min "
          "| samples ≥ 54 % | turn budget | < 1 cm | time [ms] | invalid |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    t_all = time.perf_counter()
    for raw_kind in raws:
        planner, kw = RAW[raw_kind]
        for name, project_of in samples().items():
            rows = {m: [] for m in METHODS}
            raws_n = []
            for seed in range(args.seeds):
                project = project_of(seed)
                pr = PlanningProblem.from_project(project, seed=seed, timeout=120, **kw)
                r = plan(pr, planner)
                if not r.found:
                    continue
                v = problem_validator(pr)
                raws_n.append(len(r.path))
                mt = pr.robot.kinematics.max_turn or math.pi
                for m, extra in METHODS.items():  # the same raw path, one after the other
                    t0 = time.perf_counter()
                    o = rrpc(pr, r.path, seed=seed, validator=v, **extra)
                    dt = time.perf_counter() - t0
                    P = o.path.as_array()
                    seg = np.hypot(*np.diff(P[:, :2], axis=0).T)
                    rows[m].append({"count": o.count, "red": o.reduction, "time": dt, "valid": v.path_valid(o.path),
                                    "short": int((seg < 0.01).sum()), "budget": turn_budget(P, mt)})
            for m, rs in rows.items():
                if not rs:
                    continue
                red = [x["red"] for x in rs]
                print(f"| {raw_kind} | {name} | {len(rs)} | {statistics.median(raws_n):g} | {m} "
                      f"| {statistics.median(x['count'] for x in rs):g} "
                      f"| {100 * statistics.median(red):.1f} % / {100 * min(red):.1f} % "
                      f"| {sum(x >= 0.54 for x in red)}/{len(rs)} "
                      f"| {statistics.median(x['budget'] for x in rs):g} | {sum(x['short'] for x in rs)} "
                      f"| {1000 * statistics.median(x['time'] for x in rs):.0f} | {sum(not x['valid'] for x in rs)} |",
                      flush=True)
    print(f"\n(total {time.perf_counter() - t_all:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
