"""The OpenGL widget of the 3D view and the GL items it is drawn with (pyqtgraph).

:class:`GLView` is pyqtgraph's ``GLViewWidget`` with the studio's keys, a signal on manual input
and the pose tool; the helpers make the items :class:`app.view3d.View3D` puts in it.  Split out
of ``app/view3d.py`` (which builds the scene from the model) by concern.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pyqtgraph.opengl as gl
from OpenGL import GL
from pyqtgraph.opengl import shaders
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QFontMetrics, QImage, QMatrix4x4, QPainter, QVector3D

from core.world.model import Pose

from . import scene

EDGE_COLOR = (0.1, 0.1, 0.1, 1.0)

#: opaque, with the back faces culled: for the closed solids of the scene (blocks, the wall band), whose
#: faces all wind counter-clockwise seen from outside (``app.scene.prism``); llvmpipe then sets up and
#: fills about half the triangles
OPAQUE_CULLED = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: True, "glCullFace": (GL.GL_BACK,)}
#: the other items must not inherit the culling (pyqtgraph's presets switch it off again)
OPAQUE = {GL.GL_DEPTH_TEST: True, GL.GL_BLEND: False, GL.GL_CULL_FACE: False}


def mesh_item(mesh: scene.Mesh, *, visible: bool = True, translucent: bool = False,
              cull: bool = False) -> gl.GLMeshItem:
    """A GL item of ``mesh`` (one colour per face).  pyqtgraph keeps its vertices in GPU buffers and
    uploads them again only when the data change; ``cull`` draws only the front faces of a closed
    solid (never for a translucent item: its inside shows)."""
    opts = "translucent" if translucent else (OPAQUE_CULLED if cull else OPAQUE)
    item = gl.GLMeshItem(
        vertexes=mesh.vertices.astype(np.float32),
        faces=mesh.faces.astype(np.int32),
        faceColors=mesh.colors.astype(np.float32),
        smooth=False,
        computeNormals=False,
        drawEdges=False,
        edgeColor=EDGE_COLOR,
        glOptions=opts,
    )
    item.setVisible(visible)
    return item


#: pyqtgraph's plain colour shader with the colour not interpolated (``flat``): each triangle is drawn in
#: its last vertex's colour, so that faces can share vertices (:class:`app.scene.FlatMesh`).  GLSL 1.30
#: (OpenGL 3.0, every Mesa since 2012); where it does not compile, :class:`FlatMeshItem` draws the
#: same triangles the old way
FLAT_SHADER = shaders.ShaderProgram("mrs-flat-colour", [
    shaders.VertexShader("""#version 130
        uniform mat4 u_mvp;
        in vec4 a_position;
        in vec4 a_color;
        flat out vec4 v_color;
        void main() {
            v_color = a_color;
            gl_Position = u_mvp * a_position;
        }
    """),
    shaders.FragmentShader("""#version 130
        flat in vec4 v_color;
        void main() {
            gl_FragColor = v_color;
        }
    """),
])


class FlatMeshItem(gl.GLMeshItem):
    """A :class:`app.scene.FlatMesh` drawn with :data:`FLAT_SHADER`: its vertices shared between faces,
    uploaded once (indices and uint8 colours).  When the mesh is tiled (:func:`app.scene.tiled_blocks`),
    each frame draws the tiles in view, those far enough simplified (:func:`app.scene.tile_runs`),
    one ``glDrawElements`` per run of neighbouring tiles.  ``flat`` is the mesh; ``last_runs`` the runs of the last frame;
    ``fell_back`` says the shader could not be compiled: the faces are then drawn three vertices each,
    all of them, by pyqtgraph's own ``paint``."""

    def __init__(self, flat: scene.FlatMesh, *, cull: bool = False):
        self.flat = flat
        self.fell_back = False
        self.last_runs: list[tuple[int, int]] = []
        super().__init__(vertexes=flat.vertices, faces=flat.faces, vertexColors=flat.colors, smooth=True,
                         computeNormals=False, drawEdges=False, edgeColor=EDGE_COLOR, shader=FLAT_SHADER,
                         glOptions=OPAQUE_CULLED if cull else OPAQUE)
        self._cull = cull
        #: draw tiles whose simplification is below half a pixel simplified (False: always in full)
        self.lod = True

    def parseMeshData(self):
        dirty = super().parseMeshData()
        if self.opts["drawEdges"] and self.flat.tiles and self.edges is not None:
            # the wireframe: the edges of the full tiles only (not of their simplified copies)
            f = self.flat.faces.astype(np.int64)
            keep = np.zeros(len(f), dtype=bool)
            for t in self.flat.tiles:
                keep[t.full[0]:t.full[0] + t.full[1]] = True
            f = f[keep]
            e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
            self.edges = np.unique(e, axis=0).astype(np.uint32)
        return dirty

    def eye(self) -> np.ndarray:
        """The camera's position in the item's coordinates."""
        inv, ok = self.modelViewMatrix().inverted()
        p = inv.map(QVector3D(0.0, 0.0, 0.0)) if ok else QVector3D(0.0, 0.0, 1e9)
        return np.array([p.x(), p.y(), p.z()])

    def runs(self) -> list[tuple[int, int]]:
        """The (first face, face count) runs to draw now (:func:`app.scene.tile_runs`): the tiles in
        view, each in full or, where that moves nothing by more than half a pixel, simplified."""
        view = self.view()
        if view is None or not self.flat.tiles:
            return [(0, self.flat.face_count)] if self.flat.face_count else []
        w = max(1.0, view.width() * view.devicePixelRatioF())
        h = max(1.0, view.height() * view.devicePixelRatioF())
        tan = math.tan(math.radians(view.opts["fov"]) / 2)
        f_px = (w / 2) / tan
        cos2 = 1.0 / (1.0 + tan * tan * (1.0 + (h / w) ** 2))
        mvp = np.array(self.mvpMatrix().data(), dtype=float).reshape(4, 4).T  # column-major data
        return scene.tile_runs(self.flat, self.eye(), mvp, f_px, cos2, lod=self.lod)

    def paint(self):
        if not self.fell_back:
            try:
                ok = FLAT_SHADER.program() != -1
            except Exception:
                ok = False
            if not ok:
                self.fall_back()
        if self.fell_back or self.opts.get("drawEdges"):
            super().paint()
            return
        self.setupGLState()
        if (dirty_bits := self.parseMeshData()):
            self.upload_vertex_buffers(dirty_bits)
        if not self.opts["drawFaces"] or self.vertexes is None or self.faces is None:
            return
        mvp = np.array(self.mvpMatrix().data(), dtype=np.float32)
        program = FLAT_SHADER.program()
        enabled = []
        for name, vbo, size, kind, norm in (("a_position", self.m_vbo_position, 3, GL.GL_FLOAT, False),
                                            ("a_color", self.m_vbo_color, 4, GL.GL_UNSIGNED_BYTE, True)):
            loc = GL.glGetAttribLocation(program, name)
            if loc == -1:
                continue
            vbo.bind()
            GL.glVertexAttribPointer(loc, size, kind, norm, 0, None)
            vbo.release()
            GL.glEnableVertexAttribArray(loc)
            enabled.append(loc)
        self.last_runs = self.runs()
        try:
            with FLAT_SHADER:
                GL.glUniformMatrix4fv(GL.glGetUniformLocation(program, "u_mvp"), 1, False, mvp)
                self.m_ibo_faces.bind()
                for first, count in self.last_runs:
                    GL.glDrawElements(GL.GL_TRIANGLES, 3 * count, GL.GL_UNSIGNED_INT, ctypes.c_void_p(12 * first))
                self.m_ibo_faces.release()
        finally:
            for loc in enabled:
                GL.glDisableVertexAttribArray(loc)

    def fall_back(self) -> None:
        """Draw the faces with a colour each and pyqtgraph's own shader (no ``flat`` varyings)."""
        self.fell_back = True
        flat = self.flat
        if flat.tiles:  # the full tiles only (not their simplified copies)
            keep = np.zeros(flat.face_count, dtype=bool)
            for t in flat.tiles:
                keep[t.full[0]:t.full[0] + t.full[1]] = True
            flat = scene.FlatMesh(flat.vertices, flat.faces[keep], flat.colors)
        m = flat.expanded()
        self.setShader(None)
        self.setMeshData(vertexes=m.vertices.astype(np.float32), faces=m.faces.astype(np.int32),
                         faceColors=m.colors.astype(np.float32), smooth=False)


def floor_pos(xy, z: float) -> np.ndarray:
    """The (n, 2) points ``xy`` at height ``z``: an (n, 3) float32 array for a GL line."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    pos = np.zeros((len(xy), 3), dtype=np.float32)
    pos[:, :2] = xy
    pos[:, 2] = z
    return pos


def floor_line(xy, z: float, color, width: float, *, mode: str = "line_strip",
                antialias: bool = True) -> gl.GLLinePlotItem:
    """A line over the floor at height ``z`` through the (n, 2) points ``xy``."""
    return gl.GLLinePlotItem(pos=floor_pos(xy, z), color=color, width=width, antialias=antialias, mode=mode,
                             glOptions="translucent")


class LabelsItem(gl.GLGraphicsItem.GLGraphicsItem):
    """Many text labels at 3D points, drawn with ONE QPainter per frame (pyqtgraph's ``GLTextItem``
    opens a painter per label: with a label per block that was a third of a frame on llvmpipe).
    ``texts[i]`` is drawn centred at ``points[i]``; labels behind the camera are skipped."""

    def __init__(self, points, texts, *, color=(255, 240, 120, 255), font: QFont | None = None):
        super().__init__()
        self.setGLOptions(OPAQUE)
        self.points = np.asarray(points, dtype=float).reshape(-1, 3)
        self.texts = [str(t) for t in texts]
        self.color = QColor(*color)
        self.font = font or QFont("Sans", 10, QFont.Weight.Bold)
        metrics = QFontMetrics(self.font)
        self._sizes = [metrics.tightBoundingRect(t) for t in self.texts]

    def screen_points(self) -> tuple[np.ndarray, np.ndarray]:
        """The labels' widget coordinates (n, 2) and which are in front of the camera."""
        view = self.view()
        rect = QRectF(view.rect())
        to_px = QMatrix4x4()
        to_px.viewport(rect.left(), rect.bottom(), rect.width(), -rect.height())
        m = np.array((to_px * self.mvpMatrix()).data(), dtype=float).reshape(4, 4).T  # column-major data
        h = np.c_[self.points, np.ones(len(self.points))] @ m.T
        w = h[:, 3]
        front = w > 1e-9
        xy = np.zeros((len(h), 2))
        xy[front] = h[front, :2] / w[front, None]
        return xy, front

    def paint(self):
        if not self.texts:
            return
        self.setupGLState()
        xy, front = self.screen_points()
        painter = QPainter(self.view())
        try:
            painter.setPen(self.color)
            painter.setFont(self.font)
            painter.setRenderHints(QPainter.RenderHint.Antialiasing | QPainter.RenderHint.TextAntialiasing)
            for (x, y), ok, text, r in zip(xy, front, self.texts, self._sizes):
                if ok:
                    painter.drawText(QPointF(x - r.width() / 2.0, y + r.height() / 2.0), text)
        finally:
            painter.end()


def image_to_array(img: QImage) -> np.ndarray:
    """A QImage as a (height, width, 4) RGBA uint8 array (row 0 = top of the image)."""
    img = img.convertToFormat(QImage.Format.Format_RGBA8888)
    w, h = img.width(), img.height()
    buf = np.frombuffer(img.constBits(), dtype=np.uint8, count=img.sizeInBytes())
    return buf.reshape(h, img.bytesPerLine())[:, : w * 4].reshape(h, w, 4).copy()


class GLView(gl.GLViewWidget):
    """``GLViewWidget`` with extra keys (zoom, pan, reset), a signal on manual input, and the
    pose tool: while ``pose_tool`` is "start" or "goal", a left press on the floor places that
    pose and the drag gives its heading (RViz's 2D Pose Estimate / 2D Nav Goal)."""

    userInput = Signal()
    zoomRequested = Signal(float)
    resetRequested = Signal()
    #: (which, Pose) while the pose tool drags, and poseSet(which, Pose) on release
    posePreview = Signal(str, object)
    poseSet = Signal(str, object)

    pose_tool: str | None = None
    _pose_press: tuple[float, float] | None = None

    def floor_point(self, x: float, y: float) -> tuple[float, float] | None:
        """Where the ray through the widget pixel (x, y) meets the floor (z = 0), or None."""
        from PySide6.QtGui import QVector4D

        w, h = max(1, self.width()), max(1, self.height())
        vp = self.getViewport()
        m = self.projectionMatrix(vp, vp) * self.viewMatrix()
        inv, ok = m.inverted()
        if not ok:
            return None
        nx, ny = 2.0 * x / w - 1.0, 1.0 - 2.0 * y / h
        a, b = inv.map(QVector4D(nx, ny, -1.0, 1.0)), inv.map(QVector4D(nx, ny, 1.0, 1.0))
        if a.w() == 0 or b.w() == 0:
            return None
        p0 = np.array([a.x(), a.y(), a.z()]) / a.w()
        p1 = np.array([b.x(), b.y(), b.z()]) / b.w()
        dz = p1[2] - p0[2]
        if abs(dz) < 1e-12:
            return None
        t = -p0[2] / dz
        if t < 0:
            return None
        q = p0 + t * (p1 - p0)
        return float(q[0]), float(q[1])

    def _tool_pose(self, ev) -> Pose | None:
        here = self.floor_point(ev.position().x(), ev.position().y())
        if here is None or self._pose_press is None:
            return None
        (x0, y0), (x1, y1) = self._pose_press, here
        theta = math.atan2(y1 - y0, x1 - x0) if math.hypot(x1 - x0, y1 - y0) > 1e-6 else 0.0
        return Pose(x0, y0, theta)

    def mousePressEvent(self, ev):
        if self.pose_tool and ev.button() == Qt.MouseButton.LeftButton:
            self._pose_press = self.floor_point(ev.position().x(), ev.position().y())
            if self._pose_press is not None:
                self.posePreview.emit(self.pose_tool, Pose(*self._pose_press, 0.0))
            ev.accept()
            return
        self.userInput.emit()
        super().mousePressEvent(ev)

    def mouseMoveEvent(self, ev):
        if self.pose_tool and self._pose_press is not None:
            pose = self._tool_pose(ev)
            if pose is not None:
                self.posePreview.emit(self.pose_tool, pose)
            ev.accept()
            return
        super().mouseMoveEvent(ev)

    def mouseReleaseEvent(self, ev):
        if self.pose_tool and self._pose_press is not None and ev.button() == Qt.MouseButton.LeftButton:
            pose = self._tool_pose(ev)
            which = self.pose_tool
            self._pose_press = None
            if pose is not None:
                self.poseSet.emit(which, pose)
            ev.accept()
            return
        super().mouseReleaseEvent(ev)

    def wheelEvent(self, ev):
        self.userInput.emit()
        super().wheelEvent(ev)

    def keyPressEvent(self, ev):
        key = ev.key()
        step = 0.05 * self.opts["distance"]
        if key in (Qt.Key.Key_Plus, Qt.Key.Key_Equal):
            self.zoomRequested.emit(1 / 1.2)
        elif key == Qt.Key.Key_Minus:
            self.zoomRequested.emit(1.2)
        elif key == Qt.Key.Key_Home:
            self.resetRequested.emit()
        elif key in (Qt.Key.Key_W, Qt.Key.Key_S, Qt.Key.Key_A, Qt.Key.Key_D):
            self.userInput.emit()
            dx = {Qt.Key.Key_A: -step, Qt.Key.Key_D: step}.get(key, 0.0)
            dy = {Qt.Key.Key_W: step, Qt.Key.Key_S: -step}.get(key, 0.0)
            self.pan(dx, dy, 0, relative="view-upright")
        else:
            if key in self.noRepeatKeys:
                self.userInput.emit()
            super().keyPressEvent(ev)
            return
        ev.accept()
