"""World editor speed with a large world (needs-display: run under xvfb-run, as scripts/bench does).

Measures, for a world of N blocks (default 1000):
  - open: constructing the WorldEditor over the engine, showing it and its first paint;
  - drag: N_STEPS simulated mouse moves dragging one block (each step = the move event and the
    repaint it causes), with the whole world in view (the heaviest case) and zoomed in;
  - commit: the mouse release (the undoable edit, the scene update, the start/goal check);
  - undo: one undo of that move;
  - duplicate, delete and insert of a block.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python bench/bench_world_editor.py [--blocks 1000] [--steps 200]
"""
from __future__ import annotations

import argparse
import math
import os
import random
import statistics
import sys
import time

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")

from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.session.engine import MobileRobotEngine  # noqa: E402
from core.world.model import Block, Pose, Project, Robot, Wall, World  # noqa: E402


def big_project(n: int, seed: int = 1) -> Project:
    rnd = random.Random(seed)
    side = math.ceil(math.sqrt(n))
    cell = 2.0
    size = side * cell
    blocks = []
    for i in range(n):
        cx = (i % side + 0.5) * cell
        cy = (i // side + 0.5) * cell + 1.0
        kind = i % 4
        if kind == 0:
            pts = geo.rectangle(rnd.uniform(0.3, 1.0), rnd.uniform(0.3, 1.0), (cx, cy))
        elif kind == 1:
            pts = geo.regular_polygon(rnd.randint(3, 8), rnd.uniform(0.2, 0.5), (cx, cy))
        elif kind == 2:
            pts = geo.star(5, 0.5, 0.2, (cx, cy))
        else:  # an L, non-convex
            pts = [(cx - .4, cy - .4), (cx + .4, cy - .4), (cx + .4, cy - .2), (cx - .2, cy - .2),
                   (cx - .2, cy + .4), (cx - .4, cy + .4)]
        blocks.append(Block(name=f"b{i + 1}", points=pts, height=0.4))
    wall = Wall(name="wall", points=geo.rectangle(size, size + 2.0, (size / 2, (size + 2.0) / 2)))
    robot = Robot(start=Pose(0.6, 0.5, 0.0), goal=Pose(size - 0.6, 0.5, 0.0))
    return Project(name=f"{n} blocks", world=World(wall=wall, blocks=blocks), robot=robot)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args(argv)
    app = QApplication.instance() or QApplication(sys.argv)
    from app.world_editor import WorldEditor

    engine = MobileRobotEngine(big_project(args.blocks))
    t0 = time.perf_counter()
    ed = WorldEditor(engine)
    t_build = time.perf_counter() - t0
    ed.show()
    QTest.qWaitForWindowExposed(ed)
    ed.fit_world()
    app.processEvents()
    ed.view.viewport().repaint()
    t_open = time.perf_counter() - t0
    print(f"world: {args.blocks} blocks, {ed.doc.world.vertex_count()} vertices")
    print(f"open: construct {t_build * 1000:.0f} ms, construct+show+first paint {t_open * 1000:.0f} ms")

    vp = ed.view.viewport()
    for label, zoom in (("whole world in view", None), ("zoomed in (~60 px/m)", 60.0)):
        if zoom:
            ed.view.zoom(zoom / ed.view.ppm())
        target = ed.doc.world.blocks[len(ed.doc.world.blocks) // 2]
        cx, cy = geo.centroid(target.points)
        ed.view.centerOn(QPointF(cx, cy))
        app.processEvents()
        a = ed.view.mapFromScene(QPointF(cx, cy))
        QTest.mouseMove(vp, a + QPoint(1, 1))
        QTest.mouseMove(vp, a)
        app.processEvents()
        before = list(target.points)
        QTest.mousePress(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, a)
        app.processEvents()
        times = []
        for i in range(1, args.steps + 1):
            ang = 2 * math.pi * i / args.steps
            p = a + QPoint(round(80 * math.sin(ang)), round(40 * (1 - math.cos(ang))) + 1)
            s = time.perf_counter()
            QTest.mouseMove(vp, p)
            app.processEvents()  # the repaint the move caused
            times.append(time.perf_counter() - s)
        s = time.perf_counter()
        QTest.mouseRelease(vp, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, p)
        app.processEvents()
        t_commit = time.perf_counter() - s
        moved = target.points != before
        s = time.perf_counter()
        ed.stack.undo()
        app.processEvents()
        t_undo = time.perf_counter() - s
        times_ms = sorted(t * 1000 for t in times)
        print(f"drag, {label}: {args.steps} steps, mean {statistics.mean(times_ms):.2f} ms/step, "
              f"median {statistics.median(times_ms):.2f}, p95 {times_ms[int(0.95 * len(times_ms)) - 1]:.2f}, "
              f"max {times_ms[-1]:.2f} ms; release (commit) {t_commit * 1000:.1f} ms; undo {t_undo * 1000:.1f} ms; "
              f"moved={moved}, restored={target.points == before}")
    # whole-object edits that touch the block list (the Objects list is rebuilt)
    target = ed.doc.world.blocks[10]
    ed.select(target)
    s = time.perf_counter()
    ed.duplicate()
    app.processEvents()
    t_dup = time.perf_counter() - s
    s = time.perf_counter()
    ed.delete_selected()
    app.processEvents()
    t_del = time.perf_counter() - s
    s = time.perf_counter()
    ed.insert_shape("star", (1.0, 1.0))
    app.processEvents()
    t_ins = time.perf_counter() - s
    print(f"duplicate {t_dup * 1000:.1f} ms, delete {t_del * 1000:.1f} ms, insert a star {t_ins * 1000:.1f} ms")
    ed.stack.setClean()
    ed.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
