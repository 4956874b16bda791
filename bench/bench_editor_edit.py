"""The World editor's GUI thread after an edit of a big imported map: the pose rule (start / goal
free?) as the whole world's rule built by a worker thread (``old``: the previous round's way, which
still paused the window while the thread held the GIL) against the same rule made of the blocks near
the poses only (``new``: ``app/world_editor/pose_rule.py``, ``core.motion.validator.near_validator``),
side by side in one run (needs a display: run under xvfb-run).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1366x768x24" .venv/bin/python bench/bench_editor_edit.py [--edits 6] [--size 1024]

The world: a SLAM-like map of ``--size`` cells a side (``bench_maps.slam_grid``, seed 1) imported as
``mrs import`` does (about 1 500 blocks at 1024, 1 852 at 1500).  Per edit (alternating old / new), in
turn: a block moved by 5 cm, a block added on the start, the goal moved by 10 cm, the last edit undone,
the biggest block moved by 1 mm (``KINDS``), through the editor's undo stack; then the event loop runs until the poses are checked again;
a 10 ms timer measures how late its ticks come (the GUI's longest pause).  Reported: the longest
pause per edit (p50 / max over the edits, and the max per kind) and the time until the markers show
the answer.
``--screenshot PNG`` saves the editor window (1366 x 768) after the last edit, ``--screenshot-start
PNG`` also the window zoomed onto the start.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
os.environ.setdefault("QT_QPA_PLATFORM", "xcb")


#: the edits, in turn: a block moved, a block added on the start, the goal moved, the last edit undone,
#: the map's biggest block (its traced border: thousands of vertices, near a pose) moved
KINDS = ("move", "add", "pose", "undo", "big")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--edits", type=int, default=6)
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--screenshot", default="")
    ap.add_argument("--screenshot-start", default="", help="also a shot zoomed onto the start")
    args = ap.parse_args(argv)

    from PySide6.QtCore import QElapsedTimer, QTimer
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QApplication

    from bench_maps import slam_grid, write_map
    from app.world_editor import WorldEditor
    from app.world_editor.document import AddBlockEdit, PointsEdit, PoseEdit
    from core.world import geometry as geo
    from core.world.model import Block, Pose
    from core.session.engine import MobileRobotEngine
    from core.world.maps.build import import_map, make_project

    app = QApplication.instance() or QApplication([sys.argv[0]])
    folder = Path(tempfile.mkdtemp(prefix="mrs-edit-"))
    project = make_project(import_map(write_map(folder, f"slam{args.size}", slam_grid(args.size))))
    print(f"world: {len(project.world.blocks)} blocks, {project.world.vertex_count()} vertices", flush=True)
    editors = {}
    for mode in ("old", "new"):
        ed = WorldEditor(MobileRobotEngine(project.copy()))
        if mode == "old":
            ed.pose_rule.whole_world = True  # the last round's way: the whole world's rule, built by a thread
        ed.resize(1366, 768)
        ed.show()
        QTest.qWaitForWindowExposed(ed)
        ed.fit_world()
        t0 = time.perf_counter()
        while ed.pose_checking() and time.perf_counter() - t0 < 120:
            app.processEvents()
        ed.pose_problems_text()
        editors[mode] = ed

    clock = QElapsedTimer()
    late: list[int] = []
    last = [0]

    def tick():
        now = clock.elapsed()
        late.append(max(0, now - last[0] - 10))
        last[0] = now

    timer = QTimer()
    timer.setInterval(10)
    timer.timeout.connect(tick)
    out = {"old": [], "new": []}
    per_kind = {"old": {}, "new": {}}
    answer = {"old": [], "new": []}
    for i in range(args.edits):
        for mode in (("old", "new") if i % 2 == 0 else ("new", "old")):
            ed = editors[mode]
            ed.raise_()
            for _ in range(5):
                app.processEvents()
            kind = KINDS[i % len(KINDS)]
            block = ed.doc.world.blocks[(37 * i + 11) % len(ed.doc.world.blocks)]
            moved = [(x + 0.05, y) for x, y in block.points]
            s = ed.doc.robot.start
            late.clear()
            clock.start()
            last[0] = 0
            timer.start()
            t0 = time.perf_counter()
            if kind == "move":  # a block moved by 5 cm
                ed.push(PointsEdit(ed.doc, block, list(block.points), moved, "move"))
            elif kind == "add":  # a block put on the start (the answer changes)
                ed.push(AddBlockEdit(ed.doc, Block(name=f"new{i}", points=geo.rectangle(0.5, 0.5, (s.x, s.y))), "add"))
            elif kind == "pose":  # the goal moved by 10 cm
                g = ed.doc.robot.goal
                ed.push(PoseEdit(ed.doc, "goal", g, Pose(g.x + 0.1, g.y, g.theta), "move goal"))
            elif kind == "big":  # the biggest block moved by 1 mm
                big = max(ed.doc.world.blocks, key=lambda b: len(b.points))
                ed.push(PointsEdit(ed.doc, big, list(big.points), [(x + 0.001, y) for x, y in big.points], "move"))
            else:  # undo the last edit
                ed.stack.undo()
            # the editor's own follow-up: the panel asks the poses' state (the old way builds here)
            ed.panel.refresh_poses()
            while ed.pose_checking() and time.perf_counter() - t0 < 120:
                app.processEvents()
            t_answer = time.perf_counter() - t0
            end = time.perf_counter() + 0.3
            while time.perf_counter() < end:
                app.processEvents()
            timer.stop()
            out[mode].append(max(late) if late else 0)
            per_kind[mode].setdefault(kind, []).append(out[mode][-1])
            answer[mode].append(1000 * t_answer)
    for mode in ("old", "new"):
        print(f"{mode}: longest GUI pause after an edit p50 {statistics.median(out[mode]):.0f} ms, max {max(out[mode])} ms"
              f" (10 ms timer, {args.edits} edits); poses answered after p50 {statistics.median(answer[mode]):.0f} ms",
              flush=True)
    for mode in ("old", "new"):
        print(f"{mode} max per edit kind: " + ", ".join(f"{k} {max(v)} ms" for k, v in per_kind[mode].items()))
    print(f"old/new longest pause: {statistics.median(out['old']) / max(1, statistics.median(out['new'])):.1f}x")
    if args.screenshot:
        ed = editors["new"]
        ed.raise_()
        for _ in range(20):
            app.processEvents()
        ed.grab().save(args.screenshot)
        print(f"screenshot: {args.screenshot}")
        if args.screenshot_start:  # the same window zoomed onto the start (the block added on it)
            from PySide6.QtCore import QRectF

            s = ed.doc.robot.start
            ed.view.fit(QRectF(s.x - 3.0, s.y - 2.0, 6.0, 4.0))
            for _ in range(20):
                app.processEvents()
            ed.grab().save(args.screenshot_start)
            print(f"screenshot: {args.screenshot_start}")
    for ed in editors.values():
        ed.stack.setClean()
        ed.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
