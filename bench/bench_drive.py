"""``mrs drive`` (``core.drive.loop.run_drive``) on generated worlds with unknown blocks
(``bench/drive_families.py``, every family x ``--seeds`` seeds) and on the two samples.

Per run: reached (or, for an unsolvable family, "no path" with the drives stopped), collisions
(motions between consecutive driven poses that are not free in the REAL world under the exact
continuous check), driven distance / the hindsight lower bound (the shortest path of the
robot's inscribed disc in the real world, ``bench/lower_bound.py``: no valid path is shorter),
re-plans, re-plan time p50 / p95 / max (wall clock of each re-plan, and the CPU time of the planning
thread: under load the honest proxy for a quiet machine), which stage answered each re-plan (route,
rrt, bare, escape; none = ended the run), the worst stop decision
(obstacle distance - braking distance, >= 0 means the look-ahead covered the braking), the no-path
proof, simulated and wall time.  Prints a markdown table (``docs/sensing.md``) and writes JSON.

Run: ``PYTHONPATH=. .venv/bin/python bench/bench_drive.py [--seeds 10] [--jobs 2] [--families a,b] [--json bench/results/drive.json]``
(``--jobs 2``: two runs at once in two processes, one per core; each run is single-threaded).
(``--draw`` also draws docs/img/drive-<sample>.png, Qt offscreen).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from core.motion.collision import MotionChecker  # noqa: E402
from core.drive.loop import DriveConfig, run_drive  # noqa: E402
from core.world.project import read_project  # noqa: E402
import drive_families  # noqa: E402
from lower_bound import disc_shortest_path  # noqa: E402

SAMPLES = {"corridor-detour": True, "corridor-closed": False}


def collisions(project, trajectory) -> int:
    arr = np.array([p.as_tuple() for p in trajectory])
    if len(arr) < 2:
        return 0
    return int((~MotionChecker(project.world, project.robot).motions_free(arr[:-1], arr[1:])).sum())


def pct(values, q):
    return float(np.percentile(values, q)) if len(values) else None


def one_run(project, seed: int, cfg: DriveConfig, bound) -> dict:
    t0 = time.perf_counter()
    r = run_drive(project, seed=seed, config=cfg)
    wall = time.perf_counter() - t0
    # stop decisions: the distance to a collision on the bare map (None: the path does not collide
    # there, only within the margin) minus the braking distance
    stops = [e.data for e in r.events if e.kind == "obstacle" and e.data.get("action") == "stop"]
    slack = [d["obstacle_m"] - d["braking_m"] for d in stops if d.get("obstacle_m") is not None]
    proof = next((e.data.get("proof") for e in r.events if e.kind == "no-path"), None)
    return {"seed": seed, "reached": r.reached, "stop_reason": r.stop_reason, "message": r.message,
            "proof": proof, "replans": r.replans, "replan_times_s": r.replan_times_s,
            "replan_cpu_s": r.replan_cpu_s, "replan_map_cpu_s": r.replan_map_cpu_s, "replan_kinds": r.replan_kinds,
            "distance_m": r.distance_m, "bound_m": bound,
            "ratio": r.distance_m / bound if (bound and r.reached) else None,
            "collisions": collisions(project, r.trajectory), "sim_time_s": r.sim_time_s, "wall_s": wall,
            "drives_stopped": r.drives_stopped, "stop_slack_min_m": min(slack) if slack else None,
            "escapes": sum(1 for e in r.events if e.kind == "escape")}


def summarise(rows: list[dict], solvable: bool) -> dict:
    times = [t for row in rows for t in row["replan_times_s"]]
    cpu = [t for row in rows for t in row.get("replan_cpu_s", [])]
    kinds = [k for row in rows for k in row.get("replan_kinds", [])]
    ratios = [row["ratio"] for row in rows if row["ratio"] is not None]
    slack = [row["stop_slack_min_m"] for row in rows if row["stop_slack_min_m"] is not None]
    ok = sum(row["reached"] for row in rows) if solvable else \
        sum(row["stop_reason"] == "no-path" and row["drives_stopped"] for row in rows)
    return {
        "runs": len(rows), "solvable": solvable, "ok": ok,
        "collisions": sum(r["collisions"] for r in rows),
        "drives_stopped": sum(r["drives_stopped"] for r in rows),
        "stop_reasons": sorted({r["stop_reason"] for r in rows}),
        "proofs": sorted({str(r["proof"]) for r in rows if r["proof"]}),
        "replans_median": statistics.median(r["replans"] for r in rows),
        "replans_max": max(r["replans"] for r in rows),
        "replan_p50_s": pct(times, 50), "replan_p95_s": pct(times, 95), "replan_max_s": max(times) if times else None,
        "replan_cpu_p50_s": pct(cpu, 50), "replan_cpu_p95_s": pct(cpu, 95), "replan_cpu_max_s": max(cpu) if cpu else None,
        "replan_kinds": {k: kinds.count(k) for k in sorted(set(kinds))},
        "ratio_median": pct(ratios, 50), "ratio_p90": pct(ratios, 90),
        "stop_slack_min_m": min(slack) if slack else None,
        "sim_time_median_s": statistics.median(r["sim_time_s"] for r in rows),
        "wall_median_s": statistics.median(r["wall_s"] for r in rows),
    }


def _ms(v):
    return "–" if v is None else f"{v * 1000:.0f}"


def table(out: dict) -> str:
    lines = ["| family | ok | collisions | re-plans median / max | re-plan wall p50 / p95 / max [ms] | re-plan CPU "
             "p50 / p95 / max [ms] | answered by | distance / bound median / p90 | worst stop slack | stop reasons (proof) "
             "| simulated / wall median |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, entry in out.items():
        if name.startswith("_"):
            continue
        s = entry["summary"]
        ok = f"{s['ok']}/{s['runs']}" + ("" if s["solvable"] else " no path")
        ratio = "–" if s["ratio_median"] is None else f"{s['ratio_median']:.2f} / {s['ratio_p90']:.2f}"
        slack = "–" if s["stop_slack_min_m"] is None else f"{s['stop_slack_min_m']:+.2f} m"
        reasons = ", ".join(s["stop_reasons"]) + (f" ({', '.join(s['proofs'])})" if s["proofs"] else "")
        kinds = ", ".join(f"{k} {v}" for k, v in s.get("replan_kinds", {}).items()) or "–"
        lines.append(f"| {name} | {ok} | {s['collisions']} | {s['replans_median']:g} / {s['replans_max']} | "
                     f"{_ms(s['replan_p50_s'])} / {_ms(s['replan_p95_s'])} / {_ms(s['replan_max_s'])} | "
                     f"{_ms(s.get('replan_cpu_p50_s'))} / {_ms(s.get('replan_cpu_p95_s'))} / "
                     f"{_ms(s.get('replan_cpu_max_s'))} | {kinds} | {ratio} | "
                     f"{slack} | {reasons} | {s['sim_time_median_s']:.0f} s / {s['wall_median_s']:.1f} s |")
    return "\n".join(lines)


def overall(out: dict) -> dict:
    rows = [(r, e["summary"]["solvable"]) for n, e in out.items() if not n.startswith("_") for r in e["runs"]]
    solv = [r for r, s in rows if s]
    times = [t for r, _ in rows for t in r["replan_times_s"]]
    cpu = [t for r, _ in rows for t in r.get("replan_cpu_s", [])]
    kinds = [k for r, _ in rows for k in r.get("replan_kinds", [])]
    ratios = [r["ratio"] for r in solv if r["ratio"] is not None]
    return {"solvable_runs": len(solv), "reached": sum(r["reached"] for r in solv),
            "unsolvable_runs": len(rows) - len(solv),
            "no_path_clean": sum(r["stop_reason"] == "no-path" and r["drives_stopped"] for r, s in rows if not s),
            "collisions": sum(r["collisions"] for r, _ in rows),
            "replans_median": statistics.median(r["replans"] for r, _ in rows) if rows else None,
            "replans_max": max((r["replans"] for r, _ in rows), default=None),
            "replan_p50_s": pct(times, 50), "replan_p95_s": pct(times, 95), "replan_max_s": max(times) if times else None,
            "replan_cpu_p50_s": pct(cpu, 50), "replan_cpu_p95_s": pct(cpu, 95),
            "replan_cpu_max_s": max(cpu) if cpu else None,
            "replan_kinds": {k: kinds.count(k) for k in sorted(set(kinds))},
            "ratio_median": pct(ratios, 50), "ratio_p90": pct(ratios, 90),
            "stop_slack_min_m": min((r["stop_slack_min_m"] for r, _ in rows if r["stop_slack_min_m"] is not None),
                                    default=None)}


def _worlds() -> dict:
    worlds = {}
    for name in drive_families.FAMILIES:
        worlds[name] = (lambda s, n=name: drive_families.make(n, s), drive_families.solvable(name))
    for name, solvable in SAMPLES.items():
        worlds[name] = (lambda s, n=name: read_project(ROOT / "projects" / f"{n}.mrp"), solvable)
    return worlds


def _job(job: tuple[str, int]) -> tuple[str, dict]:
    """One run (a process of the pool, or this one): the family's world for the seed, its bound, the drive."""
    name, seed = job
    build, solvable = _worlds()[name]
    project = build(seed)
    bound = disc_shortest_path(project) if solvable else None
    return name, one_run(project, seed, DriveConfig(), bound)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--families", default=None, help="comma-separated (default: every family and the samples)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--draw", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="runs in this many processes at once (2 on 2 cores)")
    ap.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                    help="print the table of earlier --json outputs together (no runs)")
    args = ap.parse_args()
    if args.merge:
        out = {}
        for f in args.merge:                 # runs of one family in several files are pooled (by seed)
            for k, v in json.loads(Path(f).read_text()).items():
                if k.startswith("_"):
                    continue
                runs = {r["seed"]: r for r in (out[k]["runs"] if k in out else [])}
                runs.update({r["seed"]: r for r in v["runs"]})
                rows = [runs[s] for s in sorted(runs)]
                out[k] = {"summary": summarise(rows, v["summary"]["solvable"]), "runs": rows}
        out["_overall"] = overall(out)
        print(table(out))
        print(json.dumps(out["_overall"]))
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1))
        return
    chosen = args.families.split(",") if args.families else list(_worlds())
    jobs = [(name, seed) for name in chosen for seed in range(args.first_seed, args.first_seed + args.seeds)]
    out: dict = {}
    done: dict[str, list[dict]] = {name: [] for name in chosen}
    t_all = time.perf_counter()
    load0 = list(os.getloadavg())
    if args.jobs > 1:
        import multiprocessing as mp
        pool = mp.get_context("spawn").Pool(args.jobs)
        results = pool.imap_unordered(_job, jobs)
    else:
        pool, results = None, map(_job, jobs)
    for name, row in results:
        done[name].append(row)
        rows = sorted(done[name], key=lambda r: r["seed"])
        out[name] = {"summary": summarise(rows, _worlds()[name][1]), "runs": rows}
        if args.json:                   # after every run: a long benchmark keeps what it measured
            Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"  {name} seed {row['seed']}: {row['stop_reason']} ({row['message'][:110]}), {row['replans']} re-plans "
              f"{row['replan_kinds']}, {row['distance_m']:.2f} m" + (f" = {row['ratio']:.2f}x bound" if row["ratio"] else "") +
              f", collisions {row['collisions']}, wall {row['wall_s']:.1f} s", flush=True)
    if pool is not None:
        pool.close()
        pool.join()
    out = {name: out[name] for name in chosen if name in out}
    if args.draw:
        from bench_drive_draw import draw
        for name in SAMPLES:
            if name in chosen:
                project = _worlds()[name][0](args.first_seed)
                draw(project, run_drive(project, seed=args.first_seed, config=DriveConfig()),
                     ROOT / "docs" / "img" / f"drive-{name}.png")
    out["_overall"] = overall(out)
    out["_overall"]["wall_total_s"] = time.perf_counter() - t_all
    out["_overall"]["load_average"] = {"start": load0, "end": list(os.getloadavg()), "jobs": args.jobs}
    print(table(out))
    print(json.dumps(out["_overall"]))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
