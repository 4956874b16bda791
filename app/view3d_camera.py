"""The 3D view's camera and display modes: top view, saved cameras, auto-rotation, zoom,
wireframe and the OpenGL facts (a mixin of :class:`app.view3d.View3D`, split out by concern)."""
from __future__ import annotations

import math

import pyqtgraph.opengl as gl
from PySide6.QtGui import QVector3D

from .gl_view import EDGE_COLOR

DEFAULT_FOV = 60.0
TOP_VIEW_FOV = 5.0  # nearly parallel rays: the top view looks like a plan (orthographic); narrower
#                     puts the camera so far that the depth buffer cannot tell 1 cm apart


class CameraMixin:
    """Needs ``self.gl`` (a GLView), ``self.project``, ``self._wireframe``, ``self._auto_rotate``,
    ``self._rotate_timer``, ``self.floor_item`` and the ``autoRotateChanged`` signal."""

    def top_view(self) -> None:
        """Look straight down on the whole world with nearly parallel rays (a plan view)."""
        pts = list(self.project.world.wall.points) or [(0.0, 0.0), (10.0, 8.0)]
        xs, ys = [q[0] for q in pts], [q[1] for q in pts]
        cx, cy = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
        aspect = self.gl.width() / max(1, self.gl.height())
        # the field of view is horizontal: the picture's height is the width over the aspect
        fit = 1.06 * max(max(xs) - min(xs), (max(ys) - min(ys)) * aspect, 1.0)
        distance = fit / (2 * math.tan(math.radians(TOP_VIEW_FOV) / 2))
        self.set_auto_rotate(False)
        self.gl.setCameraParams(center=QVector3D(cx, cy, 0.0), distance=distance, elevation=90, azimuth=-90,
                                fov=TOP_VIEW_FOV)

    def set_camera(self, cam: dict) -> None:
        """Put the camera where :meth:`camera` said it was (e.g. a saved camera)."""
        c = cam["center"]
        self.set_auto_rotate(False)
        self.gl.setCameraParams(center=QVector3D(*c), distance=float(cam["distance"]),
                                elevation=float(cam["elevation"]), azimuth=float(cam["azimuth"]),
                                fov=float(cam.get("fov", DEFAULT_FOV)))

    # ------------------------------------------------------------------ display modes
    def mesh_items(self) -> list[gl.GLMeshItem]:
        return [i for i in self.gl.items if isinstance(i, gl.GLMeshItem)]

    def wireframe(self) -> bool:
        return self._wireframe

    def set_wireframe(self, on: bool) -> None:
        self._wireframe = bool(on)
        for item in self.mesh_items():
            if item.opts["drawEdges"] != self._wireframe:
                item.opts["drawEdges"] = self._wireframe
                item.opts["drawFaces"] = not self._wireframe
                item.opts["edgeColor"] = (0.9, 0.9, 0.9, 1.0) if self._wireframe else EDGE_COLOR
                item.meshDataChanged()
        if self.floor_item is not None:
            # hidden: its triangulation's corner-to-corner diagonal is no edge of the world and
            # looks like a path; the grid and the wall's edges show the floor
            self.floor_item.setVisible(not self._wireframe)
        self.gl.update()

    def auto_rotate(self) -> bool:
        return self._auto_rotate

    def set_auto_rotate(self, on: bool) -> None:
        on = bool(on)
        if on:
            self._rotate_timer.start()
        else:
            self._rotate_timer.stop()
        if on != self._auto_rotate:
            self._auto_rotate = on
            self.autoRotateChanged.emit(on)

    def _rotate_step(self) -> None:
        self.gl.orbit(0.4, 0)

    def camera(self) -> dict:
        o = self.gl.opts
        c = o["center"]
        return {"center": (c.x(), c.y(), c.z()), "distance": o["distance"], "elevation": o["elevation"],
                "azimuth": o["azimuth"], "fov": o["fov"]}

    def _world_extent(self) -> tuple[float, float, float]:
        pts = list(self.project.world.wall.points) or [(0.0, 0.0), (10.0, 8.0)]
        xs = [q[0] for q in pts]
        ys = [q[1] for q in pts]
        return (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2, max(max(xs) - min(xs), max(ys) - min(ys), 1.0)

    def reset_camera(self) -> None:
        cx, cy, extent = self._world_extent()
        self.gl.opts["fov"] = DEFAULT_FOV
        # pyqtgraph's field of view is horizontal: a wide view needs more distance to fit the height
        aspect = self.gl.width() / max(1, self.gl.height())
        distance = extent * max(1.35, 0.88 * aspect)
        self.gl.setCameraPosition(pos=QVector3D(cx, cy, 0.0), distance=distance, elevation=38, azimuth=-75)

    def zoom(self, factor: float) -> None:
        self.gl.opts["distance"] = max(0.2, self.gl.opts["distance"] * factor)
        self.gl.update()

    def zoom_in(self) -> None:
        self.zoom(1 / 1.2)

    def zoom_out(self) -> None:
        self.zoom(1.2)

    # ------------------------------------------------------------------ OpenGL facts
    def gl_info(self) -> dict[str, str]:
        """OpenGL vendor, renderer, version and shading language of the view's context."""
        from OpenGL import GL

        if self.gl.context() is None or not self.gl.isValid():
            return {"OpenGL": "no context yet (the view has not been shown)"}
        self.gl.makeCurrent()
        try:
            out = {}
            for key, enum in (("OpenGL vendor", GL.GL_VENDOR), ("OpenGL renderer", GL.GL_RENDERER),
                              ("OpenGL version", GL.GL_VERSION),
                              ("GLSL version", GL.GL_SHADING_LANGUAGE_VERSION)):
                try:
                    v = GL.glGetString(enum)
                    out[key] = v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
                except Exception as e:  # pragma: no cover - driver specific
                    out[key] = f"unavailable ({e})"
            fmt = self.gl.format()
            out["Context profile"] = f"{fmt.majorVersion()}.{fmt.minorVersion()} {fmt.profile().name}"
            return out
        finally:
            self.gl.doneCurrent()
