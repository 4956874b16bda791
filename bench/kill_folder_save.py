"""SIGKILL a folder save at every crash point and at random moments; count old / new / broken.

Run: ``.venv/bin/python bench/kill_folder_save.py [--trials 100] [--seed 14]``

``step`` trials kill the saving process just before each of its file-system calls in turn
(every crash point once); ``time`` trials kill a process that saves old and new alternately
after a random delay (0 to 0.4 s).  After each kill the folder is opened again: it must read
back whole, as the old or the new project, without the read changing anything; the next save's
recovery must leave no temporary beside it.
"""
from __future__ import annotations

import argparse
import collections
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "core"))

import killsave  # noqa: E402


def kill_after(folder: Path, delay: float) -> None:
    """SIGKILL a child that saves ``folder`` over and over, ``delay`` seconds after it is ready (a
    random moment of a running save: the benchmark's random-time trials; the suite kills at counted
    crash points instead)."""
    import signal

    p = killsave.run_child(folder, "loop")
    assert p.stdout.readline().strip() == "ready"
    time.sleep(delay)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=120)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=100, help="random-time kills")
    ap.add_argument("--seed", type=int, default=14)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    results: dict[str, collections.Counter] = {"step": collections.Counter(), "time": collections.Counter()}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        probe = Path(d) / "probe" / "proj"
        probe.parent.mkdir()
        killsave.prepare(probe)
        total = killsave.steps(probe)
        for n in range(1, total + 1):
            folder = Path(d) / f"s{n}" / "proj"
            folder.parent.mkdir()
            old, new = killsave.prepare(folder)
            killsave.kill_at_step(folder, n)
            try:
                results["step"][killsave.read_back(folder, old, new)] += 1
            except AssertionError as e:
                results["step"]["broken"] += 1
                print(f"step {n}: {e}", file=sys.stderr)
        for k in range(args.trials):
            folder = Path(d) / f"t{k}" / "proj"
            folder.parent.mkdir()
            old, new = killsave.prepare(folder)
            kill_after(folder, rng.uniform(0.0, 0.4))
            try:
                results["time"][killsave.read_back(folder, old, new)] += 1
            except AssertionError as e:
                results["time"]["broken"] += 1
                print(f"time trial {k}: {e}", file=sys.stderr)
    print(f"crash points of one save: {total}; step kills {dict(results['step'])}")
    print(f"random-time kills: {args.trials} trials {dict(results['time'])}")
    print(f"seconds {time.perf_counter() - t0:.1f}")
    return 1 if results["step"]["broken"] or results["time"]["broken"] else 0


if __name__ == "__main__":
    sys.exit(main())
