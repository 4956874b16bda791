"""Screenshots of the World editor for the docs (run under xvfb-run, as docs/world-editor.md says).

    QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python -m app.world_editor.screenshot docs/img

writes ``world-editor.png`` (the non-convex block "L" of projects/differential.mrp selected, with
its transform handles, the rulers and the crosshair) and ``world-editor-points.png`` (point mode).
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    out = argv[0] if argv else "docs/img"
    from PySide6.QtCore import QPoint, QPointF
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv[:1])
    from core.session.engine import MobileRobotEngine

    from ..image_file import save_image
    from . import WorldEditor

    tmp = tempfile.mkdtemp()
    try:
        path = os.path.join(tmp, "differential.mrp")
        shutil.copy(os.path.join(os.path.dirname(__file__), "..", "..", "projects", "differential.mrp"), path)
        engine = MobileRobotEngine()
        engine.open(path)
        ed = WorldEditor(engine)
        ed.resize(1360, 820)
        ed.show()
        QTest.qWaitForWindowExposed(ed)
        for _ in range(10):
            app.processEvents()
        ed.fit_world()
        ed.select(ed.doc.world.block("L"))

        def hover(x, y):
            vp = ed.view.viewport()
            p = ed.view.mapFromScene(QPointF(x, y))
            QTest.mouseMove(vp, p + QPoint(1, 1))
            QTest.mouseMove(vp, p)
            for _ in range(5):
                app.processEvents()

        hover(7.9, 6.45)
        os.makedirs(out, exist_ok=True)
        save_image(ed.grab(), os.path.join(out, "world-editor.png"))
        ed.set_vertex_mode(True)
        ed.set_selected_vertex(3)
        ed.panel.refresh()
        hover(6.95, 6.75)
        save_image(ed.grab(), os.path.join(out, "world-editor-points.png"))
        ed.stack.setClean()
        ed.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {out}/world-editor.png and {out}/world-editor-points.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
