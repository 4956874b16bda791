"""Our planner against OMPL RRTConnect on generated world families (``bench/families.py``).

Run: ``.venv/bin/python bench/bench_families.py [--seeds 20] [--quick] [--families forest25 door ...]``
(needs the ``bench`` extra: ``scripts/bootstrap --bench``).  ``--quick``: 5 seeds.

Per family and seed, in one process, interleaved (OMPL first on even seeds, ours first on odd):

* OMPL 2.0.1 ``RRTConnect`` on SE(2), shapely state validity checker, 0.5 % motion resolution,
  its default range; then ``PathSimplifier.simplifyMax`` on its path;
* ours as the API and ``mrs plan`` run by default (``PlanningProblem`` defaults, the default
  planner), then RRPC as ``mrs plan`` runs it (``optimise``);
* with ``--variants``: our planner with other settings (the figures that chose the defaults).

Every path of both sides is checked with our exact continuous check (``MotionValidator``).
Differential families have no OMPL counterpart (SE(2) ignores the turn limit): ours only.
Writes ``bench/results/families.json`` and the section of ``docs/benchmarks.md`` between the
``bench_families`` markers.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import numpy as np  # noqa: E402

from core.planning import DEFAULT_PLANNER, PlanningProblem, optimise, path_length, plan  # noqa: E402
from core.motion.checker import clear_prepared  # noqa: E402
from core.motion.validator import MotionValidator  # noqa: E402
from families import FAMILIES, make  # noqa: E402
from lower_bound import disc_shortest_path  # noqa: E402

DOC = ROOT / "docs" / "benchmarks.md"
RESULTS = ROOT / "bench" / "results" / "families.json"
START, END = "<!-- bench_families:start (written by bench/bench_families.py) -->", "<!-- bench_families:end -->"

#: other settings of ours, measured with --variants (label -> planner, PlanningProblem keywords, options)
VARIANTS = {
    "rrt-connect, no aligned step (align 0)": ("rrt-connect", {}, {"align": 0.0}),
    "rrt-connect, rotate first with p 0.5": ("rrt-connect", {}, {"rotate_first": 0.5, "rotate_probability": 1.0}),
    "rrt-connect, step 0.5 m": ("rrt-connect", {"step": 0.5}, {}),
    "rrt, step 0.5 m (the old default)": ("rrt", {"step": 0.5}, {}),
}


def pct(xs, q):
    return float(np.percentile(xs, q)) if xs else float("nan")


def ms(s):
    return "-" if s != s else (f"{s * 1000:.1f}" if s < 10 else f"{s * 1000:.0f}")


def run_ompl(ompl, project, seed, timeout, validator):
    found, dt, arr, _ = ompl.solve(project, "RRTConnect", seed, timeout)
    row = {"found": found, "time": dt if found else timeout}
    if found:
        row["valid"] = validator.path_valid(arr)
        row["length"] = path_length(arr)
        simp, st = ompl.simplify_max(project, arr)
        row.update({"simp_length": path_length(simp), "simp_time": st, "simp_valid": validator.path_valid(simp)})
    # the whole job: solve + simplifyMax (a failure counts with the time limit)
    row["total"] = row["time"] + row.get("simp_time", 0.0)
    return row


def run_ours(project, seed, timeout, validator, planner=None, kw=None, options=None, stages=False):
    pr = PlanningProblem.from_project(project, seed=seed, timeout=timeout, **(kw or {}), options=dict(options or {}))
    # set-up included, from cold: the harness's own validator (built for checking) must not hand the
    # plan its prepared geometry through the process's cache (core.motion.checker._PREPARED)
    clear_prepared()
    t0 = time.perf_counter()
    r = plan(pr, planner or DEFAULT_PLANNER)
    dt = time.perf_counter() - t0  # set-up included
    row = {"found": r.found, "time": dt if r.found else timeout, "iterations": r.iterations,
           "total": dt if r.found else timeout}
    if r.found:
        row["valid"] = validator.path_valid(r.path)
        row["length"] = r.path.length()
        row["raw"] = len(r.path)
        # as mrs plan runs it: the optimisation ends by the same deadline as the whole command
        o = optimise(pr, r.path, seed=seed, deadline=t0 + timeout)
        row["total"] = dt + o.time
        row["cut_by_deadline"] = bool(getattr(o, "cut_by_deadline", False))
        if stages and not project.robot.kinematics.is_differential:
            # the RRPC stage alone (deterministic for the seed): SHORTEN's cost is the difference
            row["shorten_time"] = max(0.0, o.time - optimise(pr, r.path, seed=seed, shorten=False).time)
        row.update({"opt_length": o.length, "opt_count": o.count, "opt_time": o.time,
                    "opt_valid": validator.path_valid(o.path), "rrpc_count": o.rrpc_count,
                    "rrpc_length": o.rrpc_length})
    return row


def summarise(rows):
    ok = [r for r in rows if r["found"]]
    times = [r["time"] for r in rows]
    out = {"runs": len(rows), "success": len(ok), "median_s": statistics.median(times) if times else float("nan"),
           "p90_s": pct(times, 90), "invalid": sum(not r["valid"] for r in ok)}
    totals = [r["total"] for r in rows if "total" in r]
    if totals:
        out["total_median_s"], out["total_p90_s"] = statistics.median(totals), pct(totals, 90)
    final = [(r["opt_length"] if "opt_length" in r else r.get("simp_length")) for r in ok]
    q = [f / r["bound"] for f, r in zip(final, ok) if f is not None and r.get("bound")]
    if q:  # the final path's length over the bound: median, p90, worst
        out["final_over_bound"] = {"median": statistics.median(q), "p90": pct(q, 90), "max": max(q)}
    for key in ("length", "opt_length", "rrpc_length", "simp_length", "opt_time", "simp_time", "shorten_time"):
        vals = [r[key] for r in ok if key in r]
        if vals:
            out[key] = statistics.median(vals)
    for key in ("opt_length", "rrpc_length", "simp_length", "length"):
        q = [r[key] / r["bound"] for r in ok if key in r and r.get("bound")]
        if q:
            out[key + "_over_bound"] = statistics.median(q)
    valid_simp = [r for r in ok if r.get("simp_valid")]  # OMPL's simplified paths that pass the exact check
    out["simp_valid_count"] = len(valid_simp)
    if valid_simp:
        out["simp_valid_length"] = statistics.median(r["simp_length"] for r in valid_simp)
        q = [r["simp_length"] / r["bound"] for r in valid_simp if r.get("bound")]
        if q:
            out["simp_valid_length_over_bound"] = statistics.median(q)
    bounds = [r["bound"] for r in rows if r.get("bound")]
    if bounds:
        out["bound"] = statistics.median(bounds)
    if any("simp_valid" in r for r in ok):
        out["simp_invalid"] = sum(not r["simp_valid"] for r in ok if "simp_valid" in r)
    if any("opt_valid" in r for r in ok):
        out["opt_invalid"] = sum(not r["opt_valid"] for r in ok if "opt_valid" in r)
        red = [1 - r["rrpc_count"] / r["raw"] for r in ok if r.get("rrpc_count") and r["raw"]]
        out["reduction"] = statistics.median(red) if red else float("nan")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="5 seeds")
    ap.add_argument("--timeout", type=float, default=10.0, help="per run (a failure counts with it)")
    ap.add_argument("--families", nargs="*", help=f"default: all of {', '.join(FAMILIES)}")
    ap.add_argument("--variants", action="store_true", help="also our other settings (slower)")
    ap.add_argument("--stages", action="store_true", help="also time SHORTEN alone (RRPC run twice)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    seeds = list(range(5 if args.quick else args.seeds))
    fams = args.families or list(FAMILIES)
    from bench_planning import OMPL_VERSION, Ompl

    ompl = Ompl()
    results = {"machine": {"cpus": os.cpu_count(), "load": os.getloadavg()[0]}, "seeds": len(seeds),
               "timeout_s": args.timeout, "ompl": OMPL_VERSION(), "families": {},
               "command": "bench/bench_families.py" + (" --quick" if args.quick else f" --seeds {len(seeds)}")
               + (" --variants" if args.variants else "")}
    t_all = time.perf_counter()
    for fam in fams:
        rows = {"OMPL RRTConnect": [], "ours": []}
        if args.variants:
            rows.update({k: [] for k in VARIANTS})
        diff = False
        for seed in seeds:
            project = make(fam, seed)
            diff = project.robot.kinematics.is_differential
            validator = MotionValidator(project.world, project.robot)
            jobs = [("ours", lambda: run_ours(project, seed, args.timeout, validator, stages=args.stages))]
            if not diff:
                jobs.append(("OMPL RRTConnect", lambda: run_ompl(ompl, project, seed, args.timeout, validator)))
            if args.variants:
                for k, (pl, kw, opts) in VARIANTS.items():
                    jobs.append((k, lambda pl=pl, kw=kw, opts=opts: run_ours(project, seed, args.timeout, validator,
                                                                            pl, kw, opts)))
            if seed % 2 == 0:
                jobs.reverse()
            bound = disc_shortest_path(project)  # the disc's path bounds differential robots too
            for k, job in jobs:
                row = job()
                row["bound"] = bound
                rows[k].append(row)
        if diff:
            rows.pop("OMPL RRTConnect")
        summary = {k: summarise(v) for k, v in rows.items()}
        results["families"][fam] = {"differential": diff, "summary": summary, "rows": rows}
        line = [f"{fam:<24}"]
        for k, s in summary.items():
            fb = s.get("final_over_bound")
            line.append(f"{k}: {s['success']}/{s['runs']} search {ms(s['median_s'])} / {ms(s['p90_s'])} ms,"
                        f" whole {ms(s.get('total_median_s', float('nan')))} / {ms(s.get('total_p90_s', float('nan')))} ms"
                        f" invalid {s['invalid']}" + (f" final/bound {fb['median']:.3f} (p90 {fb['p90']:.3f}, max {fb['max']:.3f})" if fb else ""))
        print("  ".join(line), flush=True)
    results["total_s"] = time.perf_counter() - t_all
    print(f"total {results['total_s']:.0f} s")
    if not args.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(results, indent=1))
        write_doc(results)
        print(f"written {DOC.relative_to(ROOT)}, {RESULTS.relative_to(ROOT)}")
    return 0


def ratio(a, b):
    return "-" if not (a == a and b == b and b > 0) else f"{a / b:.2f}"


def same_seeds(rows) -> str:
    """Our median optimised length on the seeds where OMPL's simplified path is valid (the same worlds)."""
    ours = [u["opt_length"] for o, u in zip(rows.get("OMPL RRTConnect", []), rows["ours"])
            if o.get("simp_valid") and "opt_length" in u]
    return f"; ours on those seeds {statistics.median(ours):.2f}" if ours else ""


def write_doc(results) -> None:
    m = results["machine"]
    L = [START, "## Planning on generated world families vs OMPL RRTConnect", ""]
    L.append(f"`.venv/bin/python {results['command']}` ({results['seeds']} seeds per family, {results['timeout_s']:g} s "
             f"per run; {m['cpus']} CPUs shared with other jobs, load {m['load']:.1f} at the start; total "
             f"{results['total_s']:.0f} s).  Worlds: `bench/families.py`, generated from the seed.  OMPL "
             f"{results['ompl']} RRTConnect on SE(2) with a shapely validity checker at 0.5 % resolution and its "
             "default range; **ours**: the defaults of the API and `mrs plan` (planner, step, rotation rule), "
             "set-up included.  Times: median and 90th percentile over all runs, a failure counting with the "
             "time limit.  *Invalid*: returned paths that fail our exact continuous check.  Lengths: median "
             "of OMPL + `simplifyMax` and of ours after `optimise` as `mrs plan` runs it (the thesis's RRPC, then "
             "SHORTEN for omnidirectional robots); */ bound*: the median ratio to the lower bound of each world, "
             "the shortest path of the robot's inscribed disc (`bench/lower_bound.py`; – where the visibility "
             "graph is too large); *RRPC only*: the thesis stage's length before SHORTEN.  *Reduction*: RRPC's "
             "(the thesis stage: 1 − its configurations / the raw path's).  *optimise*: median time of "
             "RRPC + SHORTEN; *SHORTEN*: median time of SHORTEN alone (the same run minus the RRPC stage run "
             "alone).  *simplifyMax, valid only*: the median over those of OMPL's simplified paths that pass "
             "our exact check (how many in brackets) and our median on the same seeds, the fair reading where "
             "most of OMPL's clip a corner.")
    L.append("")
    L.append("| family | OMPL median / p90 [ms] | OMPL success | OMPL invalid | ours median / p90 [ms] | ours success "
             "| ours invalid | median ratio | p90 ratio | length: OMPL + simplifyMax (invalid) [/ bound] "
             "| OMPL + simplifyMax, valid only (count) [/ bound] | ours optimised (invalid) [/ bound] "
             "| RRPC only [/ bound] | bound [m] | reduction | optimise [ms] | SHORTEN [ms] |")
    L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")

    def over(s, key):
        v = s.get(key + "_over_bound")
        return "" if v is None else f" / {v:.3f}"
    for fam, data in results["families"].items():
        s = data["summary"]
        o, u = s.get("OMPL RRTConnect"), s["ours"]
        if o:
            L.append(f"| {fam} | {ms(o['median_s'])} / {ms(o['p90_s'])} | {o['success']}/{o['runs']} | {o['invalid']} "
                     f"| {ms(u['median_s'])} / {ms(u['p90_s'])} | {u['success']}/{u['runs']} | {u['invalid']} "
                     f"| {ratio(u['median_s'], o['median_s'])} | {ratio(u['p90_s'], o['p90_s'])} "
                     f"| {o.get('simp_length', float('nan')):.2f} ({o.get('simp_invalid', 0)}){over(o, 'simp_length')} "
                     f"| {o.get('simp_valid_length', float('nan')):.2f} ({o.get('simp_valid_count', 0)})"
                     f"{over(o, 'simp_valid_length')}{same_seeds(data['rows'])} "
                     f"| {u.get('opt_length', float('nan')):.2f} ({u.get('opt_invalid', 0)}){over(u, 'opt_length')} "
                     f"| {u.get('rrpc_length', float('nan')):.2f}{over(u, 'rrpc_length')} "
                     f"| {u.get('bound', float('nan')):.2f} | {100 * u.get('reduction', float('nan')):.0f} % "
                     f"| {ms(u.get('opt_time', float('nan')))} | {ms(u.get('shorten_time', float('nan')))} |")
        else:
            L.append(f"| {fam} (differential) | – | – | – | {ms(u['median_s'])} / {ms(u['p90_s'])} "
                     f"| {u['success']}/{u['runs']} | {u['invalid']} | – | – | – | – "
                     f"| {u.get('opt_length', float('nan')):.2f} ({u.get('opt_invalid', 0)}) | – | – "
                     f"| {100 * u.get('reduction', float('nan')):.0f} % | {ms(u.get('opt_time', float('nan')))} | – |")
    L.append("")
    L.append("**End to end** (what a user waits for), same runs: *search* = ours (set-up included, as "
             "`plan_time_s`) / OMPL `solve`; *whole* = ours (search + `optimise`, ended by the same deadline as "
             "`mrs plan`) / OMPL (`solve` + `simplifyMax`), ratio of the medians (of the 90th percentiles); "
             "*final ÷ bound*: the final path's length over the lower bound, median (90th percentile, worst "
             "seed), and OMPL's simplified paths' median (valid or not); *cut*: runs whose optimisation the "
             "deadline ended.")
    L.append("")
    L.append("| family | search: ours / OMPL median (p90) | whole: ours / OMPL median (p90) | ours whole median / p90 [ms] "
             "| final ÷ bound: ours median (p90, max) · OMPL simplified | cut |")
    L.append("|---|---|---|---|---|---|")
    for fam, data in results["families"].items():
        s = data["summary"]
        o, u = s.get("OMPL RRTConnect"), s["ours"]
        fb = u.get("final_over_bound")
        fbs = f"{fb['median']:.2f} ({fb['p90']:.2f}, {fb['max']:.2f})" if fb else "–"
        ofb = o.get("final_over_bound") if o else None
        cut = sum(bool(r.get("cut_by_deadline")) for r in data["rows"]["ours"])
        whole = f"{ms(u.get('total_median_s', float('nan')))} / {ms(u.get('total_p90_s', float('nan')))}"
        if o and o["success"] == 0:  # no ratio against a time limit
            L.append(f"| {fam} | – (OMPL solved none in {results['timeout_s']:g} s) | – | {whole} | {fbs} · – | {cut} |")
        elif o:
            L.append(f"| {fam} | {ratio(u['median_s'], o['median_s'])} ({ratio(u['p90_s'], o['p90_s'])}) "
                     f"| {ratio(u['total_median_s'], o['total_median_s'])} ({ratio(u['total_p90_s'], o['total_p90_s'])}) "
                     f"| {whole} | {fbs} · {ofb['median']:.2f} | {cut} |" if ofb else
                     f"| {fam} | {ratio(u['median_s'], o['median_s'])} ({ratio(u['p90_s'], o['p90_s'])}) "
                     f"| {ratio(u['total_median_s'], o['total_median_s'])} ({ratio(u['total_p90_s'], o['total_p90_s'])}) "
                     f"| {whole} | {fbs} · – | {cut} |")
        else:
            L.append(f"| {fam} (differential) | – | – | {whole} | {fbs} · – | {cut} |")
    variants = [k for k in next(iter(results["families"].values()))["summary"] if k not in ("ours", "OMPL RRTConnect")]
    if variants:
        L.append("")
        L.append("Other settings of ours (median ms, success), same runs:")
        L.append("")
        L.append("| family | ours (defaults) | " + " | ".join(variants) + " |")
        L.append("|---|---|" + "---|" * len(variants))
        for fam, data in results["families"].items():
            s = data["summary"]
            L.append(f"| {fam} | {ms(s['ours']['median_s'])} ({s['ours']['success']}) | "
                     + " | ".join(f"{ms(s[k]['median_s'])} ({s[k]['success']})" for k in variants) + " |")
    L.append(END)
    text = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
    block = "\n".join(L)
    if START in text and END in text:
        a, b = text.index(START), text.index(END) + len(END)
        text = text[:a] + block + text[b:]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    DOC.write_text(text)


if __name__ == "__main__":
    sys.exit(main())
