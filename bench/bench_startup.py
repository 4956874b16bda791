"""How long ``mrs`` takes to start and do its first line of work, against a bare
``python -c pass``, interleaved, medians of ``--runs``: ``mrs --help`` (parser built), ``mrs info``
(a project read without numpy and shapely), ``mrs check`` (read, then the geometry checks, which
need shapely and so numpy).  For each command it also reports whether numpy / shapely were
imported (one extra run that lists them) and the three slowest imports of ``python -X importtime``.

Run: ``.venv/bin/python bench/bench_startup.py [--runs 15] [--against main]``; prints a table
(docs/cli.md quotes it).  ``--against REF`` also runs every command on a ``git archive`` of REF
(same Python, interleaved with ours) and adds its median and the ratio ours / REF.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROOM = str(ROOT / "projects" / "room.mrp")
_RUN = "import sys; from core.cli import main; sys.exit(main())"
_LIST = ("import sys, atexit; from core.cli import main; "
         "atexit.register(lambda: print('HEAVY', ' '.join(m for m in ('numpy', 'shapely') if m in sys.modules) or '-',"
         " file=sys.stderr)); sys.exit(main())")
CASES = {
    "python -c pass": None,
    "mrs --help": ["--help"],
    "mrs info projects/room.mrp": ["info", ROOM],
    "mrs info --json projects/room.mrp": ["info", "--json", ROOM],
    "mrs check projects/room.mrp": ["check", ROOM],
}


def command(args, code=_RUN, flags=()):
    return [sys.executable, *flags, "-c", "pass"] if args is None else [sys.executable, *flags, "-c", code, *args]


def heavy(args, cwd=ROOT) -> str:
    if args is None:
        return "-"
    err = subprocess.run(command(args, _LIST), cwd=cwd, capture_output=True, text=True).stderr
    return next((ln.split(" ", 1)[1] for ln in err.splitlines() if ln.startswith("HEAVY ")), "?")


def slowest_imports(args, n: int = 3) -> str:
    """The ``n`` top-level imports with the largest cumulative time in one ``-X importtime`` run."""
    if args is None:
        return "-"
    err = subprocess.run(command(args, flags=("-X", "importtime")), cwd=ROOT, capture_output=True, text=True).stderr
    rows = []
    for ln in err.splitlines():
        if not ln.startswith("import time:") or "|" not in ln:
            continue
        _, cum, name = ln.split("|")
        if not name.startswith(" ") or name[1:2] == " ":  # top level only (deeper ones are indented)
            continue
        try:
            rows.append((int(cum), name.strip()))
        except ValueError:
            continue
    rows.sort(reverse=True)
    return ", ".join(f"{m} {c / 1000:.0f}" for c, m in rows[:n])


def checkout(ref: str, into: str) -> Path:
    """REF's tree (``git archive``) unpacked in ``into``; ``python -c`` there imports its ``core``."""
    data = subprocess.run(["git", "archive", ref], cwd=ROOT, capture_output=True, check=True).stdout
    dest = Path(into) / "tree"
    dest.mkdir()
    with tempfile.TemporaryFile() as f:
        f.write(data)
        f.seek(0)
        with tarfile.open(fileobj=f) as t:
            t.extractall(dest, filter="data")
    return dest


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=15)
    ap.add_argument("--against", metavar="REF", help="also run every command on this git ref, interleaved")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"ours": ROOT}
        if args.against:
            trees[args.against] = checkout(args.against, tmp)
        times = {(t, k): [] for t in trees for k in CASES}
        for _ in range(args.runs):
            for k, a in CASES.items():
                for t, cwd in trees.items():
                    t0 = time.perf_counter()
                    subprocess.run(command(a), cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                   check=False)
                    times[t, k].append(time.perf_counter() - t0)
        base = statistics.median(times["ours", "python -c pass"])
        head = "| command | median [ms] | minus bare python [ms] | numpy / shapely imported | slowest imports [ms] |"
        rule = "|---|---|---|---|---|"
        if args.against:
            head += f" {args.against} median [ms] | {args.against}: numpy / shapely | ours / {args.against} |"
            rule += "---|---|---|"
        print(head)
        print(rule)
        for k, a in CASES.items():
            m = statistics.median(times["ours", k])
            row = f"| `{k}` | {m * 1000:.0f} | {(m - base) * 1000:.0f} | {heavy(a)} | {slowest_imports(a)} |"
            if args.against:
                o = statistics.median(times[args.against, k])
                row += f" {o * 1000:.0f} | {heavy(a, trees[args.against])} | {m / o:.2f} |"
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
