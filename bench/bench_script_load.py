"""Exported scripts under load: every sample's script, N runs with both cores busy.

Issue 25: the exported scripts used to race the drive (a fixed Sleep, then an exact position
check) and failed on a loaded machine.  Now they wait for *target reached* within the position
window.  This runs ``mrs export-script`` for every sample project, then ``mrs script run
--simulate-drives ... --drive-speed F`` RUNS times per sample and speed while BUSY processes
spin (default: one per core), and reports the passes per sample and the run time relative to
the motion time of the script (a ratio: the machine's load swings absolute times 2-8x).

    .venv/bin/python bench/bench_script_load.py                      # 10 runs, speeds 1.0 and 0.5
    .venv/bin/python bench/bench_script_load.py --runs 3 --time-scale 20 --json bench/results/script_load.json
"""
from __future__ import annotations

import argparse
import glob
import json
import multiprocessing
import os
import platform
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _spin(stop):
    x = 0
    while not stop.is_set():
        for _ in range(10000):
            x = (x * 1103515245 + 12345) & 0x7FFFFFFF


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10, help="runs per sample and speed (default 10)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0, 0.5], help="drive speeds (default 1.0 0.5)")
    ap.add_argument("--busy", type=int, default=os.cpu_count() or 2, help="busy processes (default: one per core)")
    ap.add_argument("--time-scale", type=float, default=10.0,
                    help="export with this time scale (default 10: the same motions 10x faster)")
    ap.add_argument("--samples", nargs="*", default=None, help="sample names (default: every projects/*.mrp)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    samples = args.samples or sorted(os.path.splitext(os.path.basename(p))[0]
                                     for p in glob.glob(os.path.join(ROOT, "projects", "*.mrp")))
    stop = multiprocessing.Event()
    spinners = [multiprocessing.Process(target=_spin, args=(stop,), daemon=True) for _ in range(args.busy)]
    for p in spinners:
        p.start()
    out = {"python": platform.python_version(), "machine": platform.machine(), "cores": os.cpu_count(),
           "busy": args.busy, "runs": args.runs, "time_scale": args.time_scale, "load_at_start": os.getloadavg()[0],
           "samples": {}}
    failures = 0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name in samples:
                script = os.path.join(tmp, f"{name}.cos")
                r = subprocess.run([sys.executable, "-m", "core.cli", "export-script",
                                    os.path.join(ROOT, "projects", f"{name}.mrp"), "--out", script,
                                    "--time-scale", str(args.time_scale)], env=env, cwd=ROOT,
                                   capture_output=True, text=True)
                if r.returncode != 0:
                    print(f"{name}: export failed: {r.stderr.strip()}")
                    failures += 1
                    continue
                text = open(script).read()
                motion_s = float(re.search(r"motions, ([0-9.]+) s", text).group(1))   # already time-scaled
                nodes = sorted({int(m) for m in re.findall(r"^DriveEnable (\d+)", text, re.M)})
                per = {}
                for speed in args.speeds:
                    passed, ratios, errors = 0, [], []
                    for _ in range(args.runs):
                        t0 = time.monotonic()
                        r = subprocess.run([sys.executable, "-m", "core.cli", "script", "run", script,
                                            "--simulate-drives", ",".join(map(str, nodes)),
                                            "--drive-speed", str(speed), "-q"],
                                           env=env, cwd=ROOT, capture_output=True, text=True)
                        elapsed = time.monotonic() - t0
                        if r.returncode == 0:
                            passed += 1
                            ratios.append(elapsed / (motion_s / speed))
                        else:
                            errors.append(r.stderr.strip().splitlines()[:2])
                    failures += args.runs - passed
                    ratios.sort()
                    per[str(speed)] = {"passed": passed, "runs": args.runs,
                                       "median_run_over_motion_time": ratios[len(ratios) // 2] if ratios else None,
                                       "errors": errors}
                    print(f"{name:16s} speed {speed:3.1f}: {passed}/{args.runs} passed; run / motion time "
                          f"{per[str(speed)]['median_run_over_motion_time'] or float('nan'):.2f} "
                          f"(motion {motion_s / speed:.1f} s)" + (f"; first error {errors[0]}" if errors else ""),
                          flush=True)
                out["samples"][name] = {"motion_s": motion_s, "speeds": per}
    finally:
        stop.set()
        for p in spinners:
            p.join(timeout=5)
    out["load_at_end"] = os.getloadavg()[0]
    print(f"load average {out['load_at_start']:.1f} at the start, {out['load_at_end']:.1f} at the end; "
          f"{failures} failed runs")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
