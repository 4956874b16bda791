"""The MotionValidator's set-up cost, two versions of the code side by side in one run.

Per world (generated SLAM-like maps imported by ``mrs import``, and ``bench/families.py``
clutter / nonconvex / blocks1500 / forest100): the time to build ``MotionValidator(world, robot)``
from nothing (every cache cleared; the median of ``--repeats``) and, for the code that has it, a
second build served from the prepared-geometry cache; ``mrs plan --json``'s ``plan_time_s``
(a fresh process; its check builds the checker first) on the imported maps; and the search from
cold as ``bench/bench_families.py`` times it (after the check the prepared cache is cleared, so
the set-up is part of the search's time) on every world.  Each measurement runs the two trees
alternately in fresh processes, so both see the same load; the figures to read are the ratios.

    .venv/bin/python bench/bench_setup.py --before /path/to/old/tree [--seeds 3]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

BUILD = r"""
import json, sys, time, statistics
sys.path.insert(0, 'bench')
from core.world.project import load_project
from core.motion.validator import MotionValidator
import core.motion.pieces as pc, core.motion.checker as ck
src, reps = sys.argv[1], int(sys.argv[2])
if src.endswith('.mrp'):
    p = load_project(src)
else:
    import families
    p = families.FAMILIES[src](1)
ts = []
for _ in range(reps):
    pc._PIECES_CACHE.clear(); getattr(ck, 'clear_prepared', lambda: None)()
    t = time.perf_counter(); MotionValidator(p.world, p.robot); ts.append(time.perf_counter() - t)
t = time.perf_counter(); v = MotionValidator(p.world, p.robot); again = time.perf_counter() - t
print(json.dumps({"build_s": statistics.median(ts), "again_s": again, "pieces": v._motion.n_obstacles,
                  "blocks": len(p.world.blocks)}))
"""


COLD_PLAN = r"""
import json, sys, time
sys.path.insert(0, 'bench')
from core.world.project import load_project
from core.motion.validator import MotionValidator
import core.motion.checker as ck
from core.planning import DEFAULT_PLANNER, PlanningProblem, plan
src, seed = sys.argv[1], int(sys.argv[2])
p = load_project(src) if src.endswith('.mrp') else __import__('families').FAMILIES[src](1)
MotionValidator(p.world, p.robot)  # as `mrs plan` checks the project first
ck.clear_prepared()  # then cold, as bench_families times it: the set-up is part of the search
pr = PlanningProblem.from_project(p, seed=seed, timeout=10.0)
t = time.perf_counter(); r = plan(pr, DEFAULT_PLANNER); dt = time.perf_counter() - t
print(json.dumps({"plan_s": dt, "found": bool(r.found)}))
"""


def run(tree: Path, args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, *args], cwd=str(tree), env=env, capture_output=True, text=True, timeout=1800)
    try:
        return json.loads(p.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"error": (p.stderr or p.stdout)[-300:]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", required=True, type=Path, help="the other tree (e.g. `git archive REV | tar -x`)")
    ap.add_argument("--sizes", type=int, nargs="*", default=[256, 512])
    ap.add_argument("--families", nargs="*", default=["clutter", "nonconvex", "blocks1500", "forest100"])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "bench"))
    from bench_maps import slam_grid, write_map

    trees = {"before": args.before.resolve(), "after": ROOT}
    tmp = Path(tempfile.mkdtemp(prefix="bench_setup_"))
    worlds = []
    for n in args.sizes:
        write_map(tmp, f"slam{n}", slam_grid(n))
        mrp = tmp / f"slam{n}.mrp"
        subprocess.run([sys.executable, "-m", "core.cli", "import", str(tmp / f"slam{n}.yaml"), "--out", str(mrp),
                        "--force", "--json"], cwd=str(ROOT), env=dict(os.environ, PYTHONPATH=str(ROOT)),
                       capture_output=True, timeout=1800, check=True)
        worlds.append((f"slam{n}", str(mrp)))
    worlds += [(f, f) for f in args.families]
    print(f"{'world':<12} {'blocks':>6} {'pieces b/a':>11} {'build before':>13} {'build after':>12} {'ratio':>6}"
          f" {'cached after':>13}")
    out = {"build": {}, "plan": {}}
    for name, src in worlds:
        r = {k: run(t, ["-c", BUILD, src, str(args.repeats)]) for k, t in trees.items()}
        out["build"][name] = r
        b, a = r["before"], r["after"]
        if "error" in b or "error" in a:
            print(name, b.get("error"), a.get("error"))
            continue
        print(f"{name:<12} {a['blocks']:>6} {b['pieces']:>5}/{a['pieces']:<5} {b['build_s'] * 1e3:>10.1f} ms"
              f" {a['build_s'] * 1e3:>9.1f} ms {a['build_s'] / b['build_s']:>6.2f} {a['again_s'] * 1e3:>10.2f} ms",
              flush=True)
    print(f"\nmrs plan --json, plan_time_s (median of {args.seeds} seeds; fresh process, set-up included)")
    for name, src in worlds:
        if not src.endswith(".mrp"):
            continue
        times: dict[str, list[float]] = {"before": [], "after": []}
        for seed in range(args.seeds):
            for k, t in (trees.items() if seed % 2 == 0 else reversed(list(trees.items()))):
                j = run(t, ["-m", "core.cli", "plan", src, "--seed", str(seed), "--json"])
                if "plan_time_s" in j:
                    times[k].append(float(j["plan_time_s"]))
        out["plan"][name] = times
        if times["before"] and times["after"]:
            b, a = statistics.median(times["before"]), statistics.median(times["after"])
            print(f"{name:<12} before {b * 1e3:8.1f} ms  after {a * 1e3:8.1f} ms  ratio {a / b:.2f}", flush=True)
    print(f"\nthe search from cold (set-up included, the prepared cache cleared after the check; median of {args.seeds} seeds)")
    out["cold_plan"] = {}
    for name, src in worlds:
        times = {"before": [], "after": []}
        for seed in range(args.seeds):
            for k, t in (trees.items() if seed % 2 == 0 else reversed(list(trees.items()))):
                j = run(t, ["-c", COLD_PLAN, src, str(seed)])
                if j.get("found"):
                    times[k].append(float(j["plan_s"]))
        out["cold_plan"][name] = times
        if times["before"] and times["after"]:
            b, a = statistics.median(times["before"]), statistics.median(times["after"])
            print(f"{name:<12} before {b * 1e3:8.1f} ms  after {a * 1e3:8.1f} ms  ratio {a / b:.2f}", flush=True)
    res = ROOT / "bench" / "results" / "setup.json"
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text(json.dumps(out, indent=1))
    print(f"written {res.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
