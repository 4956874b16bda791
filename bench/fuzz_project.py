"""The project-file fuzzer of the suite (``tests/core/fuzzing.py``), run for longer.

Run: ``.venv/bin/python bench/fuzz_project.py [--cases 5000] [--first 0] [--no-trace]``

Every case must end as a clean ``ProjectError`` or a valid project that round-trips, archive and
folder, also after the studio's edits (a script saved under ``./scripts/...``, a description);
folder cases may hold special files (a FIFO, a socket, symbolic links, a non-UTF-8 name), and
neither reading nor ``mrs check`` / ``mrs info`` may change a file (see ``tests/core/fuzzing.py``); the run prints the outcomes, the seconds, the slowest case and the
peak memory (Python allocations traced per case, and the process's maximum RSS; tracing
itself costs memory and time, so ``--no-trace`` gives the true RSS and speed).  A failing
case is printed with its number: ``check_case(N, dir)`` reproduces it.
"""
from __future__ import annotations

import argparse
import collections
import resource
import sys
import tempfile
import time
import tracemalloc
import traceback
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "core"))

from fuzzing import check_case  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=5000)
    ap.add_argument("--first", type=int, default=0)
    ap.add_argument("--no-trace", action="store_true", help="do not trace allocations (true RSS and speed)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")  # zipfile warns about the duplicate names we write on purpose
    outcomes: collections.Counter[str] = collections.Counter()
    failures = []
    slowest = (0.0, -1)
    peak = (0, -1)
    t0 = time.perf_counter()
    for k in range(args.first, args.first + args.cases):
        with tempfile.TemporaryDirectory() as d:
            if not args.no_trace:
                tracemalloc.start()
            t = time.perf_counter()
            try:
                outcomes[check_case(k, Path(d))] += 1
            except Exception:
                failures.append(k)
                print(f"case {k} FAILED\n{traceback.format_exc()}", file=sys.stderr)
            dt = time.perf_counter() - t
            p = 0
            if not args.no_trace:
                _, p = tracemalloc.get_traced_memory()
                tracemalloc.stop()
            slowest = max(slowest, (dt, k))
            peak = max(peak, (p, k))
    total = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"cases {args.cases} (from {args.first}): {dict(outcomes)}, failures {len(failures)} {failures[:20]}")
    traced = "untraced" if args.no_trace else "traced"
    print(f"seconds {total:.1f} ({1000 * total / args.cases:.1f} ms per case, {traced}); slowest case {slowest[1]}: "
          f"{slowest[0] * 1000:.0f} ms")
    if not args.no_trace:
        print(f"peak traced allocation {peak[0] / 2**20:.1f} MiB (case {peak[1]})")
    print(f"max RSS {rss:.0f} MiB")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
