"""Planner benchmark: N seeds x the chosen planners on one project, each plan followed by RRPC,
in a process pool (``mrs bench`` and the studio's Tools -> Benchmark run this same code).

Every run is bounded by ``max_iterations`` and seeded, so its outcome (found, iterations,
configurations, length, RRPC's reduction) is the same on every machine; only the times differ.
No Qt here.
"""
from __future__ import annotations

import csv
import io
import multiprocessing as mp
import os
import statistics
import threading
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass
from typing import Callable

from core.world.model import Project

#: the figures of one run, in the order of the CSV columns
FIELDS = ("planner", "seed", "found", "stop_reason", "iterations", "configurations", "plan_time_s",
          "path_length_m", "path_configurations", "rrpc_configurations", "rrpc_length_m", "reduction_percent",
          "rrpc_time_s")
#: the figures that depend on the machine's speed (left out when two runs are compared)
TIMING_FIELDS = ("plan_time_s", "rrpc_time_s")


@dataclass(frozen=True)
class BenchSettings:
    step: float = 0.5
    goal_bias: float = 0.1
    max_iterations: int = 20_000
    timeout: float = 600.0  # a safety net only: the iterations bound every run
    e_max: int = 30


def run_one(project: Project, planner: str, seed: int, settings: BenchSettings) -> dict:
    """Plan once and optimise the path (in the calling process)."""
    from core.planning import PlanningProblem, optimise, plan

    problem = PlanningProblem.from_project(project, seed=seed, step=settings.step, goal_bias=settings.goal_bias,
                                           max_iterations=settings.max_iterations, timeout=settings.timeout)
    r = plan(problem, planner)
    row = {"planner": planner, "seed": seed, "found": bool(r.found), "stop_reason": r.stop_reason,
           "iterations": r.iterations, "configurations": r.tree_size, "plan_time_s": round(r.plan_time, 6),
           "path_length_m": None, "path_configurations": None, "rrpc_configurations": None,
           "rrpc_length_m": None, "reduction_percent": None, "rrpc_time_s": None}
    if r.found:
        o = optimise(problem, r.path, e_max=settings.e_max, seed=seed)
        row.update(path_length_m=round(r.path.length(), 9), path_configurations=len(r.path),
                   rrpc_configurations=o.count, rrpc_length_m=round(o.length, 9),
                   reduction_percent=round(100.0 * o.reduction, 6), rrpc_time_s=round(o.time, 6))
    return row


def _run_job(args):
    return run_one(*args)


def run_benchmark(project: Project, planners: list[str], seeds: int, settings: BenchSettings | None = None, *,
                  workers: int | None = None, progress: Callable[[int, int], None] | None = None,
                  cancel: threading.Event | None = None) -> list[dict]:
    """Every planner x seeds 1..N; rows sorted by (planner order, seed).  ``progress(done, total)``
    after each run; ``cancel`` stops it (the rows done so far come back)."""
    from core.planning import PLANNERS

    settings = settings or BenchSettings()
    for p in planners:
        if p not in PLANNERS:
            raise ValueError(f"unknown planner {p!r} (one of {', '.join(PLANNERS)})")
    if seeds < 1:
        raise ValueError("at least one seed")
    jobs = [(project, p, s, settings) for p in planners for s in range(1, seeds + 1)]
    workers = max(1, min(workers or os.cpu_count() or 1, len(jobs)))
    rows: list[dict] = []
    # spawn, never fork: the studio runs this beside Qt's threads (a forked child may hang on their locks)
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        pending = {pool.submit(_run_job, j) for j in jobs}
        while pending:
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            rows.extend(f.result() for f in done)
            if done and progress:
                progress(len(rows), len(jobs))
            if cancel is not None and cancel.is_set():
                for f in pending:
                    f.cancel()
                break
    order = {p: i for i, p in enumerate(planners)}
    return sorted(rows, key=lambda r: (order[r["planner"]], r["seed"]))


def _stats(values: list[float]) -> dict | None:
    if not values:
        return None
    return {"median": statistics.median(values), "mean": statistics.fmean(values), "min": min(values),
            "max": max(values)}


def summarise(rows: list[dict]) -> dict[str, dict]:
    """Per planner: runs, success rate, and median/mean/min/max of time, length, configurations
    and RRPC reduction (over the successful runs)."""
    out: dict[str, dict] = {}
    for p in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == p]
        ok = [r for r in mine if r["found"]]
        out[p] = {"runs": len(mine), "found": len(ok), "success_rate": len(ok) / len(mine),
                  "plan_time_s": _stats([r["plan_time_s"] for r in mine]),
                  "path_length_m": _stats([r["rrpc_length_m"] for r in ok]),
                  "configurations": _stats([r["configurations"] for r in mine]),
                  "reduction_percent": _stats([r["reduction_percent"] for r in ok])}
    return out


def to_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(FIELDS), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r[k]) for k in FIELDS})
    return buf.getvalue()


def without_timing(rows: list[dict]) -> list[dict]:
    """The rows without the machine-dependent figures (to compare two runs)."""
    return [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows]


def settings_dict(settings: BenchSettings) -> dict:
    return asdict(settings)


__all__ = ["BenchSettings", "FIELDS", "TIMING_FIELDS", "run_one", "run_benchmark", "summarise", "to_csv",
           "without_timing", "settings_dict"]
