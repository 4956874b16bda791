"""SHORTEN before / after, side by side in one run: the optimisation as ``mrs plan`` runs it
(``core.planning.optimise``: RRPC, the disc route, SHORTEN) on the same raw paths, with the
``core/planning/shorten.py`` of a git revision (``--base``, default ``main``) against this tree's.

Run: ``.venv/bin/python bench/bench_shorten.py [--seeds 5] [--families forest25 clutter ...] [--base main]``

Per family and seed: one raw path (the default planner, the seed), then both optimisations on it,
interleaved (the base first on even seeds), ``--repeat`` times each (the fastest run counts: the
machine is shared).  Printed per family: the median optimisation time of
each, the ratio of the medians (new / base) and of SHORTEN alone, the final length / the lower
bound (median, p90, worst) of each, and on how many seeds the paths are the same.  Every path is
checked with the exact check.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import numpy as np  # noqa: E402

import core.planning.shorten as new_shorten  # noqa: E402
from core.planning import PlanningProblem, optimise, path_length, plan  # noqa: E402
from core.motion.validator import MotionValidator  # noqa: E402
from families import FAMILIES, make  # noqa: E402
from lower_bound import disc_shortest_path  # noqa: E402


def load_base(rev: str):
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:core/planning/shorten.py"], check=True,
                         capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "shorten_base.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("shorten_base", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run(mod, problem, raw, seed):
    """``optimise`` with ``mod``'s SHORTEN; (seconds, SHORTEN's seconds, path array)."""
    spent = [0.0]
    inner = mod.shorten_path

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            spent[0] += time.perf_counter() - t

    saved = new_shorten.shorten_path
    new_shorten.shorten_path = timed
    try:
        problem.validator = None  # a fresh validator (and disc filter) for each side
        t0 = time.perf_counter()
        o = optimise(problem, raw, seed=seed)
        dt = time.perf_counter() - t0
    finally:
        new_shorten.shorten_path = saved
    return dt, spent[0], o.path.as_array()


def pct(xs, q):
    return float(np.percentile(xs, q)) if xs else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--families", nargs="*")
    ap.add_argument("--base", default="main")
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=2, help="runs per side and seed, interleaved (the fastest counts)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    base = load_base(args.base)
    fams = args.families or [f for f in FAMILIES if not make(f, 0).robot.kinematics.is_differential]
    out = {}
    t_all = time.perf_counter()
    print(f"{'family':<12} {'opt base':>9} {'opt new':>9} {'ratio':>6} {'SH ratio':>8}  "
          f"{'base /bound med p90 max':>24}  {'new /bound med p90 max':>24}  {'len base':>9} {'len new':>9}  same  invalid", flush=True)
    for fam in fams:
        rows = []
        for seed in range(args.seeds):
            project = make(fam, seed)
            pr = PlanningProblem.from_project(project, seed=seed, timeout=args.timeout)
            r = plan(pr)
            if not r.found:
                continue
            bound = disc_shortest_path(project)
            checker = MotionValidator(project.world, project.robot)
            sides = [("base", base), ("new", new_shorten)]
            if seed % 2:
                sides.reverse()
            row = {"seed": seed, "bound": bound}
            for _ in range(args.repeat):
                for name, mod in sides:
                    dt, st, P = run(mod, pr, r.path, seed)
                    if name in row:  # the fastest of the repeats (the same path every time)
                        dt, st = min(dt, row[name]["time"]), min(st, row[name]["shorten"])
                    row[name] = {"time": dt, "shorten": st, "length": path_length(P),
                                 "valid": bool(checker.path_valid(P)), "path": P}
            row["same"] = (row["base"]["path"].shape == row["new"]["path"].shape
                           and bool(np.allclose(row["base"]["path"], row["new"]["path"], atol=1e-9)))
            rows.append(row)
        if not rows:
            print(f"{fam:<12} no raw path")
            continue

        def med(side, key):
            return statistics.median(r[side][key] for r in rows)

        def bounds(side):
            q = [r[side]["length"] / r["bound"] for r in rows if r["bound"]]
            return (statistics.median(q), pct(q, 90), max(q)) if q else (float("nan"),) * 3
        b, n = med("base", "time"), med("new", "time")
        sb, sn = med("base", "shorten"), med("new", "shorten")
        qb, qn = bounds("base"), bounds("new")
        inv = sum(not r[s]["valid"] for r in rows for s in ("base", "new"))
        print(f"{fam:<12} {b * 1000:8.0f}ms {n * 1000:8.0f}ms {n / b:6.2f} {sn / sb if sb else float('nan'):8.2f}  "
              f"{qb[0]:8.3f}{qb[1]:8.3f}{qb[2]:8.3f}  {qn[0]:8.3f}{qn[1]:8.3f}{qn[2]:8.3f}  "
              f"{med('base', 'length'):8.2f}m {med('new', 'length'):8.2f}m  "
              f"{sum(r['same'] for r in rows)}/{len(rows)}  {inv}", flush=True)
        out[fam] = {"base_opt_s": b, "new_opt_s": n, "base_shorten_s": sb, "new_shorten_s": sn,
                    "base_over_bound": qb, "new_over_bound": qn,
                    "base_length": med("base", "length"), "new_length": med("new", "length"), "same": sum(r["same"] for r in rows),
                    "runs": len(rows), "invalid": inv,
                    "rows": [{"seed": r["seed"], "bound": r["bound"],
                              **{s: {k: v for k, v in r[s].items() if k != "path"} for s in ("base", "new")}}
                             for r in rows]}
    print(f"total {time.perf_counter() - t_all:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
