"""``mrs drive`` on every sample with unknown blocks, 10 seeds each: reached, collisions under the
exact continuous check of the driven trajectory against the REAL world, re-plans, re-plan time
(median / max), distance driven vs the shortest path in hindsight (the best of 5 seeds of
RRT-Connect + RRPC on the real world with every block known, same safety margin), simulated and
wall-clock time.  Then the re-plan latency: from each re-plan's start pose on the map as finally
seen, RRT-Connect (the loop's choice: a fresh bidirectional search) against RRT (one tree from
the start), interleaved, same seeds.  Draws docs/img/drive-<sample>.png (Qt, offscreen).

Run: ``QT_QPA_PLATFORM=offscreen .venv/bin/python bench/bench_drive.py [--seeds 10] [--json bench/results/drive.json]``
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from core.motion.collision import MotionChecker  # noqa: E402
from core.drive.loop import DriveConfig, planning_world, run_drive  # noqa: E402
from core.world.model import World  # noqa: E402
from core.planning import PlanningProblem, optimise, plan  # noqa: E402
from core.world.project import read_project  # noqa: E402

SAMPLES = ["corridor-detour", "corridor-closed"]


def collisions(project, trajectory) -> int:
    arr = np.array([p.as_tuple() for p in trajectory])
    if len(arr) < 2:
        return 0
    return int((~MotionChecker(project.world, project.robot).motions_free(arr[:-1], arr[1:])).sum())


def hindsight(project, cfg: DriveConfig) -> float | None:
    world = planning_world(World(wall=project.world.wall, blocks=[_known(b) for b in project.world.blocks]), [],
                           cfg.margin)
    best = None
    for seed in range(5):
        prob = PlanningProblem(world=world, robot=project.robot, start=project.robot.start, goal=project.robot.goal,
                               seed=seed, step=cfg.plan_step, max_iterations=cfg.max_iterations, timeout=1e9)
        r = plan(prob, cfg.planner)
        if r.found:
            length = optimise(prob, r.path, e_max=cfg.e_max, seed=seed).path.length()
            best = length if best is None else min(best, length)
    return best


def _known(b):
    from dataclasses import replace
    return replace(b, known=True)


def latency(project, result, cfg: DriveConfig, times: dict, found: dict, reps: int = 2) -> None:
    world = planning_world(project.world.known_world(), result.seen_polygons, cfg.margin)
    for path in result.paths[1:]:
        start = path.configurations[0]
        for rep in range(reps):
            for name in times:          # interleaved
                prob = PlanningProblem(world=world, robot=project.robot, start=start, goal=project.robot.goal,
                                       seed=rep, step=cfg.plan_step, max_iterations=cfg.max_iterations, timeout=1e9)
                t0 = time.perf_counter()
                r = plan(prob, name)
                times[name].append(time.perf_counter() - t0)
                found[name] += int(r.found)


def draw(project, result, target: Path) -> None:
    from PySide6.QtCore import QPointF, Qt
    from PySide6.QtGui import QBrush, QColor, QGuiApplication, QImage, QPainter, QPen, QPolygonF

    app = QGuiApplication.instance() or QGuiApplication([])  # noqa: F841
    x0, y0, x1, y1 = project.world.bounds()
    scale = 1200 / max(x1 - x0, 1e-9)
    w, h = int((x1 - x0) * scale) + 40, int((y1 - y0) * scale) + 40
    img = QImage(w, h, QImage.Format_ARGB32)
    img.fill(QColor("white"))
    p = QPainter(img)
    p.setRenderHint(QPainter.Antialiasing)

    def pt(x, y):
        return QPointF(20 + (x - x0) * scale, h - 20 - (y - y0) * scale)

    def poly(points, pen, brush):
        p.setPen(pen)
        p.setBrush(brush)
        p.drawPolygon(QPolygonF([pt(x, y) for x, y in points]))

    poly(project.world.wall.points, QPen(QColor("#555"), 2), QBrush(QColor("#f4f2ee")))
    for b in project.world.blocks:
        if b.known:
            poly(b.points, QPen(QColor("#335"), 1), QBrush(QColor("#4f7fbf")))
        else:
            poly(b.points, QPen(QColor("#b03030"), 2, Qt.DashLine), QBrush(Qt.NoBrush))
    for s in result.seen_polygons:
        poly(s, QPen(QColor("#c06000"), 1), QBrush(QColor(230, 140, 40, 120)))
    colors = ["#999999", "#7a4fbf", "#2f9f6f", "#bf4f9f", "#9f9f2f"]
    for i, path in enumerate(result.paths):
        p.setPen(QPen(QColor(colors[min(i, len(colors) - 1)]), 2, Qt.DashLine))
        c = path.configurations
        for a, b in zip(c, c[1:]):
            p.drawLine(pt(a.x, a.y), pt(b.x, b.y))
    p.setPen(QPen(QColor("#d02020"), 3))
    t = result.trajectory
    for a, b in zip(t, t[1:]):
        p.drawLine(pt(a.x, a.y), pt(b.x, b.y))
    for pose, color in ((project.robot.start, "#20a020"), (result.final_pose, "#d02020")):
        poly(project.robot.footprint_at(pose), QPen(QColor(color), 2), QBrush(Qt.NoBrush))
    p.end()
    target.parent.mkdir(parents=True, exist_ok=True)
    img.save(str(target))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--json", default=None)
    ap.add_argument("--no-draw", action="store_true")
    args = ap.parse_args()
    cfg = DriveConfig()
    out = {}
    for name in SAMPLES:
        project = read_project(ROOT / "projects" / f"{name}.mrp")
        rows = []
        ltimes, lfound = {"rrt-connect": [], "rrt": []}, {"rrt-connect": 0, "rrt": 0}
        for seed in range(1, args.seeds + 1):
            t0 = time.perf_counter()
            r = run_drive(project, seed=seed, config=cfg)
            wall = time.perf_counter() - t0
            rows.append({"seed": seed, "reached": r.reached, "stop_reason": r.stop_reason, "replans": r.replans,
                         "replan_times_s": r.replan_times_s, "distance_m": r.distance_m,
                         "collisions": collisions(project, r.trajectory), "sim_time_s": r.sim_time_s,
                         "wall_s": wall, "drives_stopped": r.drives_stopped})
            if seed == 1 and not args.no_draw:
                draw(project, r, ROOT / "docs" / "img" / f"drive-{name}.png")
            latency(project, r, cfg, ltimes, lfound)
        lat = {k: {"median_s": statistics.median(v) if v else None, "max_s": max(v) if v else None,
                   "found": lfound[k], "runs": len(v)} for k, v in ltimes.items()}
        best = hindsight(project, cfg)
        times = [t for row in rows for t in row["replan_times_s"]]
        summary = {
            "runs": len(rows), "reached": sum(r["reached"] for r in rows),
            "collisions": sum(r["collisions"] for r in rows),
            "drives_stopped": sum(r["drives_stopped"] for r in rows),
            "stop_reasons": sorted({r["stop_reason"] for r in rows}),
            "replans_median": statistics.median(r["replans"] for r in rows),
            "replans_max": max(r["replans"] for r in rows),
            "replan_time_median_s": statistics.median(times) if times else None,
            "replan_time_max_s": max(times) if times else None,
            "distance_median_m": statistics.median(r["distance_m"] for r in rows),
            "distance_max_m": max(r["distance_m"] for r in rows),
            "hindsight_m": best,
            "sim_time_median_s": statistics.median(r["sim_time_s"] for r in rows),
            "wall_median_s": statistics.median(r["wall_s"] for r in rows),
            "replan_latency": lat,
        }
        out[name] = {"summary": summary, "runs": rows}
        s = summary
        ratio = f"{s['distance_median_m'] / best:.2f}x" if best else "-"
        print(f"{name}: reached {s['reached']}/{s['runs']}, collisions {s['collisions']}, stop {s['stop_reasons']}, "
              f"re-plans median {s['replans_median']} max {s['replans_max']}, re-plan time median "
              f"{(s['replan_time_median_s'] or 0) * 1000:.0f} ms max {(s['replan_time_max_s'] or 0) * 1000:.0f} ms, "
              f"distance median {s['distance_median_m']:.2f} m (max {s['distance_max_m']:.2f}) vs hindsight "
              f"{best if best is None else round(best, 2)} m = {ratio}, sim {s['sim_time_median_s']:.1f} s in "
              f"{s['wall_median_s']:.1f} s wall")
        if any(v["runs"] for v in lat.values()):
            print("   re-plan latency on the map as seen:", json.dumps(lat))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
