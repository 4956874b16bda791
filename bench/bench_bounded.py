"""Issue 23's "bounded": the whole ``mrs plan`` command against its ``--timeout``, and its memory.

Run: ``.venv/bin/python bench/bench_bounded.py [--runs 5] [--load 2] [--cases star2000 ...]``

Every run is the real command in a process of its own, under ``/usr/bin/time -v``:
``mrs plan PROJECT --json --seed S --timeout T``.  Measured per case: the wall clock of the
whole command (interpreter start-up included -- ``mrs plan`` counts it against ``--timeout``),
its overrun past ``--timeout`` (p50 / p95 / max over the runs), the maximum resident set size
(the larger of ``/usr/bin/time``'s and the peak ``VmHWM`` of the process tree polled every 5 ms
from /proc: the work runs in a child that the supervising process does not wait for),
whether a path came and whether the output was one JSON object.  ``--load N`` keeps N busy
processes running meanwhile (default 2: both cores of the machine busy), so the figures are the
loaded ones.  Seeds are the run numbers: no case is tuned to one.

Cases (generated here, seeds fixed per run):

* ``star2000``: a 2 000-vertex star block between start and goal, ``--timeout 1``;
* ``tiny-huge``: a 2 x 1 cm robot in a 1 km hall with 40 blocks, ``--timeout 5``;
* ``wall150k``: a wall of 150 000 vertices (a wavy ring ~60 m across, digitised finely) with 30 blocks, ``--timeout 5``;
* ``blocks1500-3s``, ``clutter-1s``, ``warehouse-1s``, ``office-diff-1s``: the families of
  ``bench/families.py`` with a time limit that cuts the optimisation;
* ``start-up``: ``mrs plan --help`` -- what the interpreter and the imports cost before any
  guard can exist (the floor under every ``--timeout`` on this machine, with this load).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

import numpy as np  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.world.model import Block, Kinematics, Pose, Project, Robot, Wall, World  # noqa: E402
from core.world.project import save_project  # noqa: E402
from families import make  # noqa: E402

MRS = [sys.executable, "-c", "import sys; from core.cli import main; sys.argv[0] = 'mrs'; sys.exit(main())"]


def star(n: int, r0: float, r1: float, cx: float, cy: float, rng) -> list[tuple[float, float]]:
    """A star-shaped polygon of ``n`` vertices, radii alternating around r0 / r1 with noise."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, r1, r0) * rng.uniform(0.95, 1.05, n)
    return [(float(cx + ri * math.cos(ai)), float(cy + ri * math.sin(ai))) for ri, ai in zip(r, a)]


def star2000(seed: int) -> Project:
    rng = np.random.default_rng([2000, seed])
    world = World(wall=Wall(name="wall", points=geo.rectangle(20, 20, (10, 10))),
                  blocks=[Block(name="star", points=star(2000, 2.0, 4.0, 10 + rng.uniform(-1, 1), 10 + rng.uniform(-1, 1), rng))])
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), start=Pose(1.5, 1.5, 0), goal=Pose(18.5, 18.5, 1.0),
                  kinematics=Kinematics())
    return Project(name="star2000", world=world, robot=robot)


def tiny_huge(seed: int) -> Project:
    rng = np.random.default_rng([1000, seed])
    blocks = [Block(name=f"b{i}", points=geo.place(geo.rectangle(*rng.uniform(5, 60, 2)), *rng.uniform(100, 900, 2),
                                                    rng.uniform(-math.pi, math.pi))) for i in range(40)]
    world = World(wall=Wall(name="wall", points=geo.rectangle(1000, 1000, (500, 500))), blocks=blocks)
    robot = Robot(name="r", shape=geo.rectangle(0.02, 0.01), start=Pose(2, 2, 0), goal=Pose(998, 998, 1.0),
                  kinematics=Kinematics())
    return Project(name="tiny-huge", world=world, robot=robot)


def wall150k(seed: int) -> Project:
    rng = np.random.default_rng([150, seed])
    n = 150_000
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    # a finely digitised room: a wavy ring (a few long bumps) with sub-millimetre noise
    r = 28.0 + 1.5 * np.sin(5 * a + rng.uniform(0, 6)) + 0.0003 * rng.standard_normal(n)
    wall = [(float(30 + ri * math.cos(ai)), float(30 + ri * math.sin(ai))) for ri, ai in zip(r, a)]
    blocks = []
    for i in range(30):
        c = rng.uniform(15, 45, 2)
        if min(np.hypot(*(c - (12, 30))), np.hypot(*(c - (48, 30)))) < 3:
            continue
        blocks.append(Block(name=f"b{i}", points=geo.place(geo.rectangle(*rng.uniform(1, 3, 2)), *c,
                                                           rng.uniform(-math.pi, math.pi))))
    world = World(wall=Wall(name="wall", points=wall), blocks=blocks)
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), start=Pose(12, 30, 0), goal=Pose(48, 30, 0),
                  kinematics=Kinematics())
    return Project(name="wall150k", world=world, robot=robot)


#: case -> (project maker, --timeout)
CASES = {
    "star2000": (star2000, 1.0),
    "tiny-huge": (tiny_huge, 5.0),
    "wall150k": (wall150k, 5.0),
    "blocks1500-3s": (lambda s: make("blocks1500", s), 3.0),
    "clutter-1s": (lambda s: make("clutter", s), 1.0),
    "warehouse-1s": (lambda s: make("warehouse", s), 1.0),
    "office-diff-1s": (lambda s: make("office-differential", s), 1.0),
}


def _env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as installed: compiled modules cached (the first run writes them)
    return env


def run_once(location: str, seed: int, timeout: float) -> dict:
    cmd = ["/usr/bin/time", "-v", *MRS, "plan", location, "--json", "--seed", str(seed), "--timeout", str(timeout)]
    env = _env()
    t0 = time.perf_counter()
    with tempfile.TemporaryFile("w+") as fo, tempfile.TemporaryFile("w+") as fe:
        p = subprocess.Popen(cmd, stdout=fo, stderr=fe, text=True, env=env, cwd=str(ROOT))
        hwm = 0  # the worker is not waited for by the supervisor: /usr/bin/time does not see its memory
        while p.poll() is None:
            hwm = max(hwm, _tree_hwm_kb(p.pid))
            time.sleep(0.005)
        wall = time.perf_counter() - t0
        fo.seek(0)
        fe.seek(0)
        stdout, stderr = fo.read(), fe.read()
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", stderr)
    row = {"wall_s": wall, "overrun_s": wall - timeout, "rss_mb": max(hwm, int(m.group(1)) if m else 0) / 1024,
           "time_rss_mb": int(m.group(1)) / 1024 if m else None, "code": p.returncode}
    try:
        out = json.loads(stdout)
        row.update(found=bool(out.get("found")), cut=bool(out.get("cut_by_deadline")), json=True,
                   stop=out.get("stop_reason"), verified=out.get("verified"))
    except ValueError:
        row.update(found=False, json=False)
    row["traceback"] = "Traceback" in stderr
    return row


def _tree_hwm_kb(pid: int) -> int:
    """The largest peak resident set (VmHWM, kB) among ``pid`` and its descendants (Linux /proc)."""
    best, todo = 0, [pid]
    while todo:
        q = todo.pop()
        try:
            with open(f"/proc/{q}/status") as f:
                for line in f:
                    if line.startswith("VmHWM:"):
                        best = max(best, int(line.split()[1]))
            with open(f"/proc/{q}/task/{q}/children") as f:
                todo.extend(int(c) for c in f.read().split())
        except (OSError, ValueError):
            pass
    return best


def pct(xs, q):
    return float(np.percentile(xs, q))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--load", type=int, default=2, help="busy processes meanwhile (default 2)")
    ap.add_argument("--cases", nargs="*", default=["start-up", *CASES])
    args = ap.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))  # a kill still ends the busy processes (finally)
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    results = {}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for case in args.cases:
                if case == "start-up":
                    walls = []
                    for _ in range(args.runs):
                        t0 = time.perf_counter()
                        subprocess.run([*MRS, "plan", "--help"], capture_output=True, cwd=str(ROOT),
                                       env=_env())
                        walls.append(time.perf_counter() - t0)
                    results[case] = {"wall_p50_ms": 1000 * statistics.median(walls), "wall_max_ms": 1000 * max(walls)}
                    print(f"{case:<18} mrs plan --help: p50 {results[case]['wall_p50_ms']:.0f} ms, max "
                          f"{results[case]['wall_max_ms']:.0f} ms", flush=True)
                    continue
                maker, timeout = CASES[case]
                rows = []
                for seed in range(args.runs):
                    location = os.path.join(tmp, f"{case}-{seed}")
                    save_project(maker(seed), location, folder=True)
                    rows.append(run_once(location, seed, timeout))
                over = [r["overrun_s"] for r in rows]
                rss = [r["rss_mb"] for r in rows if r["rss_mb"] is not None]
                s = {"timeout_s": timeout, "runs": len(rows), "found": sum(r["found"] for r in rows),
                     "json": sum(r["json"] for r in rows), "tracebacks": sum(r["traceback"] for r in rows),
                     "overrun_p50_ms": 1000 * statistics.median(over), "overrun_p95_ms": 1000 * pct(over, 95),
                     "overrun_max_ms": 1000 * max(over), "rss_max_mb": max(rss) if rss else None}
                results[case] = {"summary": s, "rows": rows}
                print(f"{case:<18} --timeout {timeout:g}: found {s['found']}/{s['runs']}, json {s['json']}, "
                      f"tracebacks {s['tracebacks']}, overrun p50 {s['overrun_p50_ms']:.0f} ms p95 "
                      f"{s['overrun_p95_ms']:.0f} ms max {s['overrun_max_ms']:.0f} ms, max RSS "
                      f"{s['rss_max_mb']:.0f} MB", flush=True)
    finally:
        for b in busy:
            b.kill()
            b.wait()
    out = ROOT / "bench" / "results" / "bounded.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"load": args.load, "cpus": os.cpu_count(), "cases": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
