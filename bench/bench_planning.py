"""Planning against OMPL on the benchmark worlds (bench/worlds), and RRPC against OMPL's ``simplifyMax``.

Run: ``.venv/bin/python bench/bench_planning.py [--seeds 20] [--timeout 10]``
(or ``scripts/bench bench/bench_planning.py``).  Needs the ``bench`` extra (``ompl``,
``matplotlib``); OMPL is used only here.

Same worlds (``bench/worlds/*.mrp``), same process, runs interleaved seed by seed:

* OMPL ``RRT`` and ``RRTConnect`` on SE(2) with a shapely state validity checker (footprint
  covered by the wall, not intersecting a block) at 0.5 % motion-check resolution, default range.
* Our ``rrt``, ``rrt-connect``, ``rrt-star`` with the step set to OMPL's range, and
  ``rrt-connect`` without the initial direct start-goal attempt (``direct=False``) so that the
  search itself is measured where the straight motion happens to be free.
* Every returned path (both sides) is checked with OUR exact continuous check
  (``core.planning.path_is_valid``).

RRPC vs ``PathSimplifier.simplifyMax``: on the same raw paths (our thesis-style RRT, step
0.5 m), vertex reduction, final length, time, and validity under the exact check.  RRPC on the
differential sample project (turn limit 30 degrees) is compared with the thesis's 54 %.

Writes ``docs/benchmarks.md`` (section between the planning markers), ``docs/img/bench_planning.png``
and ``bench/results/planning.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import shapely  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.motion.validator import MotionValidator  # noqa: E402
from core.planning import REFINED, TURN_AWARE, PlanningProblem, path_is_valid, path_length, plan, rrpc  # noqa: E402
from core.world.project import read_project  # noqa: E402

WORLDS = sorted((ROOT / "bench" / "worlds").glob("*.mrp"))
DIFFERENTIAL = ROOT / "projects" / "differential.mrp"
DOC = ROOT / "docs" / "benchmarks.md"
IMG = ROOT / "docs" / "img" / "bench_planning.png"
RESULTS = ROOT / "bench" / "results" / "planning.json"

OURS = [  # (label, planner, options)
    ("rrt", "rrt", {}),
    ("rrt-connect", "rrt-connect", {}),
    ("rrt-connect (no direct)", "rrt-connect", {"direct": False}),
    ("rrt-star", "rrt-star", {"refine": 0.5}),
]
OMPL_PLANNERS = ["RRT", "RRTConnect"]


# --------------------------------------------------------------------------- OMPL side

class Ompl:
    def __init__(self):
        from ompl import base as ob, geometric as og, util as ou

        ou.setLogLevel(ou.LOG_NONE)
        self.ob, self.og, self.ou = ob, og, ou

    def setup(self, project):
        ob, og = self.ob, self.og
        space = ob.SE2StateSpace()
        bounds = ob.RealVectorBounds(2)
        x0, y0, x1, y1 = geo.bounds(project.world.wall.points)
        bounds.setLow(0, x0)
        bounds.setLow(1, y0)
        bounds.setHigh(0, x1)
        bounds.setHigh(1, y1)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        wall = geo.to_shapely(project.world.wall.points)
        shapely.prepare(wall)
        blocks = shapely.union_all([geo.to_shapely(b.points) for b in project.world.blocks])
        shapely.prepare(blocks)
        shape = project.robot.shape

        def valid(s) -> bool:
            fp = geo.to_shapely(geo.place(shape, s.getX(), s.getY(), s.getYaw()))
            return bool(wall.covers(fp) and not blocks.intersects(fp))

        ss.setStateValidityChecker(valid)
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(0.005)
        ss.setStartAndGoalStates(self.state(space, project.robot.start), self.state(space, project.robot.goal))
        return ss, space, si

    @staticmethod
    def state(space, pose):
        st = space.allocState()
        st.setX(pose.x)
        st.setY(pose.y)
        st.setYaw(geo.wrap_angle(pose.theta))  # [-pi, pi): OMPL refuses +pi
        return st

    def solve(self, project, name: str, seed: int, timeout: float):
        self.ou.RNG.setSeed(seed + 1)
        ss, space, si = self.setup(project)
        planner = getattr(self.og, name)(si)
        ss.setPlanner(planner)
        t0 = time.perf_counter()
        status = ss.solve(timeout)
        dt = time.perf_counter() - t0
        found = bool(status) and ss.haveExactSolutionPath()
        arr = self.to_array(ss.getSolutionPath()) if found else None
        return found, dt, arr, planner.getRange()

    @staticmethod
    def to_array(path) -> np.ndarray:
        return np.array([(s.getX(), s.getY(), s.getYaw()) for s in (path.getState(i) for i in range(path.getStateCount()))])

    def simplify_max(self, project, arr: np.ndarray, checker: MotionValidator | None = None):
        """``simplifyMax`` on a copy of ``arr``; with ``checker`` OMPL checks states and motions with
        our exact checker (a custom MotionValidator) instead of its discrete 0.5 % sampling."""
        ss, space, si = self.setup(project)
        if checker is not None:
            ob = self.ob

            class ExactMotions(ob.MotionValidator):
                def checkMotion(self, s1, s2, *rest):
                    return checker.motion_free((s1.getX(), s1.getY(), s1.getYaw()), (s2.getX(), s2.getY(), s2.getYaw()))

            ss.setStateValidityChecker(lambda st: checker.pose_free((st.getX(), st.getY(), st.getYaw())))
            self._keep = ExactMotions(si)  # keep the Python object alive while OMPL uses it
            si.setMotionValidator(self._keep)
        ss.setup()  # the motion validator the simplifier uses
        path = self.og.PathGeometric(si)
        for x, y, t in arr:
            path.append(self.state(space, type("P", (), {"x": x, "y": y, "theta": t})()))
        simplifier = self.og.PathSimplifier(si)
        t0 = time.perf_counter()
        simplifier.simplifyMax(path)
        dt = time.perf_counter() - t0
        return self.to_array(path), dt

    def default_range(self, project) -> float:
        ss, space, si = self.setup(project)
        return 0.2 * space.getMaximumExtent()


# --------------------------------------------------------------------------- helpers

def median(xs):
    return statistics.median(xs) if xs else float("nan")


def summarise(runs, timeout):
    ok = [r for r in runs if r["found"]]
    return {
        "success": len(ok), "runs": len(runs),
        # a failed run counts with the time it used (the time limit)
        "median_time_s": median([r["time"] for r in runs]),
        "median_length_m": median([r["length"] for r in ok]),
        "colliding": sum(1 for r in ok if not r["valid"]),
    }


def fmt_ms(s):
    return "-" if s != s else (f"{s * 1000:.1f}" if s < 10 else f"{s * 1000:.0f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--timeout", type=float, default=10.0)
    ap.add_argument("--worlds", nargs="*", help="world names (default: all of bench/worlds)")
    ap.add_argument("--no-write", action="store_true", help="print only; do not write docs/")
    ap.add_argument("--replot", action="store_true", help="rewrite the doc and plot from bench/results/planning.json")
    ap.add_argument("--rrpc-only", action="store_true",
                    help="rerun only the RRPC part (all its worlds, same seeds) and keep the planning figures "
                         "stored in bench/results/planning.json")
    args = ap.parse_args(argv)
    if args.replot:
        results = json.loads(RESULTS.read_text())
        plot(results, IMG)
        write_doc(results, DOC)
        return 0
    ompl = Ompl()
    worlds = [w for w in WORLDS if not args.worlds or w.stem in args.worlds]
    seeds = list(range(args.seeds))
    results = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()[0]}, "seeds": len(seeds),
               "timeout_s": args.timeout, "planning": {}, "rrpc": {}}
    t_all = time.perf_counter()
    if args.rrpc_only:
        stored = json.loads(RESULTS.read_text())
        if stored["seeds"] != len(seeds):
            print(f"--rrpc-only: the stored planning run has {stored['seeds']} seeds, not {len(seeds)}", file=sys.stderr)
            return 2
        results = {**stored, "rrpc": {}, "rrpc_run": {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()[0]},
                                                       "seeds": len(seeds), "timeout_s": args.timeout}}
        run_rrpc(results, worlds, seeds, args.timeout, ompl)
        results["rrpc_run"]["total_s"] = time.perf_counter() - t_all
        return finish(results, args)

    # ---------------------------------------------------------------- planning
    for wpath in worlds:
        project = read_project(wpath)
        name = wpath.stem
        checker = MotionValidator(project.world, project.robot)
        step = ompl.default_range(project)
        runs = {label: [] for label in [f"OMPL {n}" for n in OMPL_PLANNERS] + [o[0] for o in OURS]}
        for seed in seeds:
            for n in OMPL_PLANNERS:
                found, dt, arr, _ = ompl.solve(project, n, seed, args.timeout)
                runs[f"OMPL {n}"].append({"found": found, "time": dt, "length": path_length(arr) if found else None,
                                          "valid": bool(found and path_is_valid(project.world, project.robot, arr,
                                                                                checker=checker)),
                                          "states": len(arr) if found else 0})
            for label, planner, options in OURS:
                pr = PlanningProblem.from_project(project, seed=seed, step=step, timeout=args.timeout,
                                                  max_iterations=10 ** 9, options=dict(options))
                r = plan(pr, planner)
                runs[label].append({"found": r.found, "time": r.plan_time,
                                    "length": r.path.length() if r.found else None,
                                    "valid": bool(r.found and path_is_valid(project.world, project.robot, r.path,
                                                                            checker=checker)),
                                    "states": len(r.path) if r.found else 0})
        results["planning"][name] = {"step_m": step, **{k: summarise(v, args.timeout) for k, v in runs.items()},
                                     "runs": runs}
        s = results["planning"][name]
        print(f"{name}: step {step:.3f} m")
        for k in runs:
            print(f"  {k:<26} success {s[k]['success']:>2}/{len(seeds)}  median {fmt_ms(s[k]['median_time_s']):>7} ms"
                  f"  length {s[k]['median_length_m']:.2f} m  colliding {s[k]['colliding']}")

    run_rrpc(results, worlds, seeds, args.timeout, ompl)
    results["total_s"] = time.perf_counter() - t_all
    return finish(results, args)


def finish(results, args) -> int:
    if not args.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(results, indent=1))
        plot(results, IMG)
        write_doc(results, DOC)
        print(f"written {DOC.relative_to(ROOT)}, {IMG.relative_to(ROOT)}, {RESULTS.relative_to(ROOT)}")
    return 0


def run_rrpc(results, worlds, seeds, timeout, ompl) -> None:
    """RRPC vs simplifyMax on the same raw paths; RRPC (thesis and turn-aware) on the differential project."""
    for wpath in worlds + [DIFFERENTIAL]:
        project = read_project(wpath)
        name = wpath.stem if wpath != DIFFERENTIAL else "differential (max-turn 30°)"
        diff = wpath == DIFFERENTIAL
        checker = MotionValidator(project.world, project.robot)
        rows = []
        for seed in seeds:
            pr = PlanningProblem.from_project(project, seed=seed, step=0.5, timeout=timeout, max_iterations=10 ** 9,
                                              options={"direct": False})
            raw = plan(pr, "rrt")
            if not raw.found:
                continue
            arr = raw.path.as_array()
            o = rrpc(pr, raw.path, seed=seed, checker=checker)
            o10 = rrpc(pr, raw.path, seed=seed, checker=checker, schedule=REFINED)
            row = {"raw": len(arr), "raw_length": path_length(arr), "rrpc": o.count, "rrpc_length": o.length,
                   "rrpc_time": o.time, "rrpc_valid": path_is_valid(project.world, project.robot, o.path, checker=checker),
                   "rrpc10": o10.count, "rrpc10_length": o10.length, "rrpc10_time": o10.time,
                   "rrpc10_valid": path_is_valid(project.world, project.robot, o10.path, checker=checker)}
            if diff:  # the turn-aware extension, from the same raw path
                ota = rrpc(pr, raw.path, seed=seed, checker=checker, **TURN_AWARE)
                row.update({"rrpcta": ota.count, "rrpcta_length": ota.length, "rrpcta_time": ota.time,
                            "rrpcta_valid": path_is_valid(project.world, project.robot, ota.path, checker=checker),
                            "rrpcta_vs_thesis": ota.count - o.count})
            if not diff:
                simp, dt = ompl.simplify_max(project, arr)
                row.update({"ompl": len(simp), "ompl_length": path_length(simp), "ompl_time": dt,
                            "ompl_valid": path_is_valid(project.world, project.robot, simp, checker=checker)})
                simp, dt = ompl.simplify_max(project, arr, checker)
                row.update({"omplx": len(simp), "omplx_length": path_length(simp), "omplx_time": dt,
                            "omplx_valid": path_is_valid(project.world, project.robot, simp, checker=checker)})
            rows.append(row)
        agg = {
            "paths": len(rows),
            "raw_median": median([r["raw"] for r in rows]),
            "rrpc_reduction": median([1 - r["rrpc"] / r["raw"] for r in rows]),
            "rrpc_length_median": median([r["rrpc_length"] for r in rows]),
            "rrpc_time_median": median([r["rrpc_time"] for r in rows]),
            "rrpc_invalid": sum(not r["rrpc_valid"] for r in rows),
            "rrpc10_reduction": median([1 - r["rrpc10"] / r["raw"] for r in rows]),
            "rrpc10_length_median": median([r["rrpc10_length"] for r in rows]),
            "rrpc10_time_median": median([r["rrpc10_time"] for r in rows]),
            "rrpc10_invalid": sum(not r["rrpc10_valid"] for r in rows),
        }
        if diff:
            agg.update({
                "rrpcta_reduction": median([1 - r["rrpcta"] / r["raw"] for r in rows]),
                "rrpcta_length_median": median([r["rrpcta_length"] for r in rows]),
                "rrpcta_time_median": median([r["rrpcta_time"] for r in rows]),
                "rrpcta_invalid": sum(not r["rrpcta_valid"] for r in rows),
                "rrpcta_worse_than_thesis": sum(r["rrpcta_vs_thesis"] > 0 for r in rows),
                "rrpcta_count_median": median([r["rrpcta"] for r in rows]),
                "rrpc_count_median": median([r["rrpc"] for r in rows]),
            })
        if not diff:
            agg.update({
                "ompl_reduction": median([1 - r["ompl"] / r["raw"] for r in rows]),
                "ompl_length_median": median([r["ompl_length"] for r in rows]),
                "ompl_time_median": median([r["ompl_time"] for r in rows]),
                "ompl_invalid": sum(not r["ompl_valid"] for r in rows),
                "length_ratio_median": median([r["rrpc_length"] / r["ompl_length"] for r in rows]),
                "omplx_reduction": median([1 - r["omplx"] / r["raw"] for r in rows]),
                "omplx_length_median": median([r["omplx_length"] for r in rows]),
                "omplx_time_median": median([r["omplx_time"] for r in rows]),
                "omplx_invalid": sum(not r["omplx_valid"] for r in rows),
                "length_ratio_x_median": median([r["rrpc_length"] / r["omplx_length"] for r in rows]),
                "length_ratio_10x_median": median([r["rrpc10_length"] / r["omplx_length"] for r in rows]),
            })
        results["rrpc"][name] = {**agg, "rows": rows}
        print(f"RRPC {name}: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in agg.items()))


# --------------------------------------------------------------------------- report

def plot(results, target: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(results["planning"])
    labels = [k for k in results["planning"][worlds[0]] if isinstance(results["planning"][worlds[0]][k], dict)
              and "median_time_s" in results["planning"][worlds[0]][k]]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 4.8))
    width = 0.8 / len(labels)
    for i, lab in enumerate(labels):
        ys = [results["planning"][w][lab]["median_time_s"] * 1000 for w in worlds]
        ax1.bar(np.arange(len(worlds)) + i * width, ys, width, label=lab)
    ax1.set_yscale("log")
    ax1.set_xticks(np.arange(len(worlds)) + width * (len(labels) - 1) / 2, worlds)
    ax1.set_ylabel("median planning time [ms] (log)")
    ax1.set_title(f"Planning, {results['seeds']} seeds per world")
    ax1.legend(fontsize=7)
    names = list(results["rrpc"])
    x = np.arange(len(names))
    series = [("RRPC", "rrpc"), ("RRPC refined", "rrpc10"), ("RRPC turn-aware", "rrpcta"), ("simplifyMax", "ompl"),
              ("simplifyMax (exact)", "omplx")]
    bw = 0.8 / len(series)
    for i, (lab, key) in enumerate(series):
        ys = [100 * results["rrpc"][w].get(key + "_reduction", float("nan")) for w in names]
        ax2.bar(x + (i - (len(series) - 1) / 2) * bw, ys, bw, label=lab)
    for xi, w in zip(x, names):
        r = results["rrpc"][w]
        if "length_ratio_x_median" in r:
            ax2.text(xi, 5, f"length / simplifyMax(exact)\nRRPC {r['length_ratio_x_median']:.3f}\n"
                     f"refined {r['length_ratio_10x_median']:.3f}", ha="center", fontsize=7,
                     bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"})
    ax2.set_xticks(x, [n.replace(" (max-turn 30°)", "\n(max-turn 30°)") for n in names], fontsize=8)
    ax2.set_ylabel("median vertex reduction [%]")
    ax2.set_title("RRPC vs simplifyMax on the same raw RRT paths")
    ax2.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=5)
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=90)


def write_doc(results, doc: Path) -> None:
    lines = ["<!-- bench_planning:start (written by bench/bench_planning.py) -->", "## Planning vs OMPL", ""]
    m = results["machine"]
    lines.append(f"`bench/bench_planning.py --seeds {results['seeds']} --timeout {results['timeout_s']:g}`, "
                 f"{m['cpus']} CPUs shared with other jobs (load {m['load']:.1f} at the start), total "
                 f"{results['total_s']:.0f} s. OMPL {OMPL_VERSION()} RRT / RRTConnect on SE(2), shapely validity "
                 "checker, 0.5 % resolution, default range; ours with the step set to that range. Time: median over "
                 "all runs (a failure counts with the time it used). Colliding: returned paths that fail our exact "
                 "continuous check (`path_is_valid`).")
    lines.append("")
    for w, data in results["planning"].items():
        lines.append(f"### {w} (step/range {data['step_m']:.2f} m)")
        lines.append("")
        lines.append("| planner | success | median time [ms] | median length [m] | colliding paths |")
        lines.append("|---|---|---|---|---|")
        for k, s in data.items():
            if not isinstance(s, dict) or "success" not in s:
                continue
            lines.append(f"| {k} | {s['success']}/{s['runs']} | {fmt_ms(s['median_time_s'])} | "
                         f"{s['median_length_m']:.2f} | {s['colliding']} |")
        ref = data["OMPL RRTConnect"]["median_time_s"]
        best = min((s["median_time_s"], k) for k, s in data.items() if isinstance(s, dict) and "success" in s
                   and not k.startswith("OMPL") and s["success"] == s["runs"])
        lines.append("")
        lines.append(f"Best of ours: **{best[1]}**, {fmt_ratio(best[0] / ref)}× OMPL RRTConnect's median time.")
        lines.append("")
    lines.append("## RRPC vs OMPL simplifyMax (same raw paths)")
    lines.append("")
    if "rrpc_run" in results:
        rr = results["rrpc_run"]
        lines.append(f"This part was rerun on its own: `bench/bench_planning.py --rrpc-only --seeds {rr['seeds']}` "
                     f"(load {rr['machine']['load']:.1f} at the start, {rr['total_s']:.0f} s); the planning tables "
                     "above are from the full run.")
        lines.append("")
    lines.append("Raw paths: our RRT (thesis style, step 0.5 m, no direct start-goal motion), one per seed. "
                 "**RRPC**: exactly the thesis (FIRST_PASS + one SECOND_PASS, E_max 50); **RRPC refined**: an "
                 "extension, SECOND_PASS three times cutting every segment into 8, 4, then 2 pieces (`schedule=REFINED`). "
                 "**RRPC turn-aware** (differential only): an extension, `rrpc(..., **TURN_AWARE)`: the thesis's run, "
                 "then 3 runs of FIRST_PASS + 3 × (MERGE_PASS + SECOND_PASS) + MERGE_PASS + FIRST_PASS, where MERGE_PASS "
                 "first moves every configuration once where that shortens the path, then replaces 2–3 neighbouring "
                 "configurations with one point (or 3–4 with two) placed by sampling the headings within max-turn; "
                 "the fewest configurations win, so it is never worse than the thesis's run "
                 "(see docs/planning.md). **simplifyMax**: OMPL's, with its own discrete 0.5 % motion "
                 "checking; **simplifyMax (exact)**: the same with our exact motion check as OMPL's MotionValidator, "
                 "so its output is valid. Medians over the paths; reduction = 1 − optimised/raw configurations; "
                 "invalid = optimised paths failing our exact continuous check.")
    lines.append("")
    lines.append("| world | paths | raw | method | reduction | length [m] | length / simplifyMax (exact) | "
                 "time [ms] | invalid |")
    lines.append("|---|---|---|---|---|---|---|---|---|")
    for w, r in results["rrpc"].items():
        ref = r.get("omplx_length_median")
        methods = [("RRPC", "rrpc"), ("RRPC refined", "rrpc10")]
        if "rrpcta_reduction" in r:
            methods.append(("RRPC turn-aware", "rrpcta"))
        if "ompl_reduction" in r:
            methods += [("simplifyMax", "ompl"), ("simplifyMax (exact)", "omplx")]
        for label, key in methods:
            ratio = f"{r[key + '_length_median'] / ref:.3f}" if ref else "-"
            lines.append(f"| {w} | {r['paths']} | {r['raw_median']:.0f} | {label} | {100 * r[key + '_reduction']:.1f} % | "
                         f"{r[key + '_length_median']:.2f} | {ratio} | {1000 * r[key + '_time_median']:.1f} | "
                         f"{r[key + '_invalid']} |")
    lines.append("")
    lines.append("Thesis: 89 % reduction for the free robot (44 → 5), 54 % with the turn limit (50 → 23).")
    lines.append("")
    lines.append("### Targets")
    lines.append("")
    for w, data in results["planning"].items():
        ours = {k: v for k, v in data.items() if isinstance(v, dict) and "success" in v and not k.startswith("OMPL")}
        full = all(v["success"] == v["runs"] for v in ours.values())
        coll = sum(v["colliding"] for v in ours.values())
        ref = data["OMPL RRTConnect"]["median_time_s"]
        best_k = min(ours, key=lambda k: ours[k]["median_time_s"])
        nd = ours.get("rrt-connect (no direct)")
        lines.append(f"- {w}: our planners {'100 %' if full else 'NOT 100 %'} success, {coll} colliding paths; "
                     f"best ({best_k}) {fmt_ratio(ours[best_k]['median_time_s'] / ref)}× OMPL RRTConnect"
                     + (f"; rrt-connect without the direct attempt {fmt_ratio(nd['median_time_s'] / ref)}×" if nd else "")
                     + f" (target ≤ 0.5×: {'met' if ours[best_k]['median_time_s'] <= 0.5 * ref else 'missed'}).")
    for w, r in results["rrpc"].items():
        if "omplx_reduction" in r:
            lines.append(f"- RRPC {w}: reduction {100 * r['rrpc_reduction']:.1f} % (thesis 89 %: "
                         f"{'met' if r['rrpc_reduction'] >= 0.89 else 'missed'}; simplifyMax {100 * r['ompl_reduction']:.1f} %"
                         f" / exact {100 * r['omplx_reduction']:.1f} %), length {r['length_ratio_median']:.3f}× simplifyMax's"
                         f" and {r['length_ratio_x_median']:.3f}× simplifyMax (exact)'s (target ≤ 1.05), "
                         f"time {1000 * r['rrpc_time_median']:.1f} ms vs {1000 * r['ompl_time_median']:.1f} / "
                         f"{1000 * r['omplx_time_median']:.1f} ms.")
            lines.append(f"- RRPC refined {w}: reduction {100 * r['rrpc10_reduction']:.1f} %, length "
                         f"{r['length_ratio_10x_median']:.3f}× simplifyMax (exact)'s, time "
                         f"{1000 * r['rrpc10_time_median']:.1f} ms vs {1000 * r['omplx_time_median']:.1f} ms (exact) / "
                         f"{1000 * r['ompl_time_median']:.1f} ms (discrete).")
        else:
            lines.append(f"- RRPC {w}: reduction {100 * r['rrpc_reduction']:.1f} % (thesis 54 %: "
                         f"{'met' if r['rrpc_reduction'] >= 0.54 else 'missed'}), all paths within the turn limit "
                         f"({r['rrpc_invalid']} invalid).")
            if "rrpcta_reduction" in r:
                lines.append(f"- RRPC turn-aware {w}: reduction {100 * r['rrpcta_reduction']:.1f} % (thesis 54 %: "
                             f"{'met' if r['rrpcta_reduction'] >= 0.54 else 'missed'}), median "
                             f"{r['rrpcta_count_median']:g} configurations vs {r['rrpc_count_median']:g} (thesis "
                             f"passes) from {r['raw_median']:g}, time {1000 * r['rrpcta_time_median']:.0f} ms, "
                             f"{r['rrpcta_invalid']} invalid, {r['rrpcta_worse_than_thesis']} paths worse than the "
                             "thesis's passes.")
    lines.append("")
    lines.append("Notes. *narrow*: the straight start–goal motion is free (the robot fits the gap at theta 0), "
                 "so every planner of ours that tries it first answers at once; the `no direct` row measures the "
                 "search. *RRPC room*: about 7 vertices are needed to pass the three walls, so 52 raw "
                 "configurations cannot go below ~86 %; the thesis's 89 % was 44 → 5 in its own world. "
                 "*RRPC differential*: with a 30° turn limit the route around the walls needs about 570–600° of "
                 "turning, i.e. at least ~20 configurations; the thesis's passes end at ~35 from the zig-zagging raw "
                 "RRT path, because removing one configuration of a turn-limited path mostly needs a turn above "
                 "max-turn at a neighbour; the turn-aware MERGE_PASS replaces two or three of them with one point "
                 "that carries their turns together and ends at ~21. "
                 "OMPL's simplifyMax has no turn limit, so there is no constrained comparison. "
                 "*OMPL validity*: with its discrete 0.5 % checking many of OMPL's paths clip corners or "
                 "the narrow gap (the colliding columns); with our exact checker as its MotionValidator "
                 "its simplifier returns valid paths.")
    lines.append("")
    lines.append("![planning benchmark](img/bench_planning.png)")
    lines.append("<!-- bench_planning:end -->")
    block = "\n".join(lines) + "\n"
    old = doc.read_text() if doc.exists() else "# Benchmarks\n\n"
    pat = re.compile(r"<!-- bench_planning:start.*?<!-- bench_planning:end -->\n?", re.S)
    new = pat.sub(lambda _: block, old) if pat.search(old) else old.rstrip() + "\n\n" + block
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(new)


def fmt_ratio(x: float) -> str:
    return f"{x:.3f}" if x < 0.1 else f"{x:.2f}"


def OMPL_VERSION() -> str:
    try:
        from importlib.metadata import version

        return version("ompl")
    except Exception:  # pragma: no cover
        return "?"


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    os._exit(code)  # skip nanobind's leak report from OMPL's bindings at interpreter exit
