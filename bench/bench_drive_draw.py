"""Draws one drive (bench/bench_drive.py --draw): the known map, the unknown blocks dashed, what was seen,
the plans and the driven trajectory (Qt, offscreen)."""
from __future__ import annotations

from pathlib import Path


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
