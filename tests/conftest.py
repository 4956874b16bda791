"""Test-wide settings.

Qt widgets are tested on a real X server started by pytest-xvfb (the OpenGL view needs one:
the ``offscreen`` platform cannot create a QOpenGLWidget).  Tests of ``core`` and ``canopen``
never import Qt.
"""
import os

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
os.environ.setdefault("PYQTGRAPH_QT_LIB", "PySide6")
