"""How long ``mrs`` takes to start: ``mrs --help`` (parser built, nothing heavy imported),
``mrs check`` of a sample project (start-up plus reading: numpy and shapely are needed from
there on), each against a bare ``python -c pass``, interleaved, medians of ``--runs``.

Run: ``.venv/bin/python bench/bench_startup.py [--runs 15]``; prints a table (docs/cli.md quotes it).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MRS = [sys.executable, "-c", "import sys; from core.cli import main; sys.exit(main())"]
CASES = {
    "python -c pass": [sys.executable, "-c", "pass"],
    "mrs --help": MRS + ["--help"],
    "mrs check projects/room.mrp": MRS + ["check", str(ROOT / "projects" / "room.mrp")],
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    args = ap.parse_args(argv)
    times = {k: [] for k in CASES}
    for _ in range(args.runs):
        for k, cmd in CASES.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
            times[k].append(time.perf_counter() - t0)
    base = statistics.median(times["python -c pass"])
    print("| command | median [ms] | minus bare python [ms] |")
    print("|---|---|---|")
    for k, v in times.items():
        m = statistics.median(v)
        print(f"| `{k}` | {m * 1000:.0f} | {(m - base) * 1000:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
