"""The 3D view's moving parts: the robot's pose, the live track from the drives, the simulated
sensor's scan and the overlay (a mixin of :class:`app.view3d.View3D`, split out by concern)."""
from __future__ import annotations

import math

import numpy as np
import pyqtgraph.opengl as gl

from core.drive.sensing import SegmentWorld
from core.world.model import Pose

from .gl_view import floor_line as _floor_line, floor_pos as _floor_pos

LIVE_COLOR = (0.0, 1.0, 0.6, 1.0)       # the robot's pose from the drives during a run
SCAN_RAY_COLOR = (1.0, 0.45, 0.1, 0.35)   # the simulated lidar's rays from the robot's pose
SCAN_HIT_COLOR = (1.0, 0.3, 0.0, 1.0)     # where they meet the real world (unknown blocks too)
SCAN_HEIGHT = 0.15                         # drawn a little above the floor


class LiveMixin:
    """Needs ``self.gl``, ``self.project``, ``self.overlay``, ``self.sensor``, ``self._layers`` and
    the items ``robot_item``, ``start_item``, ``goal_item``, ``live_item``, ``scan_item``."""

    # ------------------------------------------------------------------ live pose from the drives
    def clear_live(self) -> None:
        """Forget the live track (a new run starts)."""
        if self.live_item is not None:
            self.gl.removeItem(self.live_item)
            self.live_item = None
        self._live: list[tuple[float, float]] = []
        self._live_deviation: float | None = None
        self._update_overlay()

    def add_live_pose(self, pose: Pose, deviation: float = float("nan")) -> None:
        """The robot where its drives say it is now: move it and extend the live track (drawn
        beside the planned path; ``deviation`` [m] from it goes into the overlay)."""
        live = getattr(self, "_live", None)
        if live is None:
            self._live = live = []
        live.append((pose.x, pose.y))
        self._live_deviation = deviation if deviation == deviation else None
        self.live_updates = getattr(self, "live_updates", 0) + 1
        self._draw_live()
        self.set_robot_pose(pose)

    def _draw_live(self) -> None:
        live = getattr(self, "_live", None) or []
        if len(live) < 2:
            return
        if self.live_item is None:
            self.live_item = _floor_line(live, 0.06, LIVE_COLOR, 3.0)
            self.live_item.setVisible(self._layers["odometry"])
            self.gl.addItem(self.live_item)
        else:
            self.live_item.setData(pos=_floor_pos(live, 0.06))

    def preview_marker(self, which: str, pose: Pose) -> None:
        """Show the start / goal marker at ``pose`` while the pose tool drags (the model keeps
        its pose until the release)."""
        item = self.start_item if which == "start" else self.goal_item
        if item is None:
            return
        o = getattr(self.project.robot, which)
        item.resetTransform()
        item.translate(-o.x, -o.y, 0.0)
        item.rotate(math.degrees(pose.theta - o.theta), 0, 0, 1)
        item.translate(pose.x, pose.y, 0.0)

    def live_track(self) -> list[tuple[float, float]]:
        return list(getattr(self, "_live", []))

    # ------------------------------------------------------------------ robot and overlay
    def robot_pose(self) -> Pose:
        return self._pose

    def set_robot_pose(self, pose: Pose) -> None:
        self._pose = Pose(pose.x, pose.y, pose.theta)
        if self.robot_item is not None:
            self.robot_item.resetTransform()
            self.robot_item.rotate(math.degrees(pose.theta), 0, 0, 1)
            self.robot_item.translate(pose.x, pose.y, 0.0)
        self._draw_scan()
        self._update_overlay()

    def _draw_scan(self) -> None:
        """The "scan" layer: what the simulated range sensor sees from the robot's pose in the real
        world (every block, ``known="false"`` ones too); cast only while the layer is shown."""
        if not self._layers.get("scan") or len(self.project.world.wall.points) < 3:
            return
        if self._scan_world is None:
            self._scan_world = SegmentWorld.from_world(self.project.world)
        scan = self.last_scan = self.sensor.scan(self._scan_world, self._pose)
        ox, oy, _ = scan.origin
        ends = scan.ray_ends()
        rays = np.empty((2 * len(ends), 3), dtype=np.float32)
        rays[0::2] = (ox, oy, SCAN_HEIGHT)
        rays[1::2, :2] = ends
        rays[1::2, 2] = SCAN_HEIGHT
        hits = scan.points()
        hits3 = np.column_stack([hits, np.full(len(hits), SCAN_HEIGHT)]).astype(np.float32) if len(hits) else np.zeros((0, 3), np.float32)
        if self.scan_item is None:
            self.scan_item = gl.GLLinePlotItem(pos=rays, mode="lines", color=SCAN_RAY_COLOR, width=1.0,
                                               antialias=False, glOptions="translucent")
            self.scan_hits_item = gl.GLScatterPlotItem(pos=hits3, color=SCAN_HIT_COLOR, size=4.0, pxMode=True)
            self.gl.addItem(self.scan_item)
            self.gl.addItem(self.scan_hits_item)
        else:
            self.scan_item.setData(pos=rays)
            self.scan_hits_item.setData(pos=hits3)

    def set_frame(self, index: int | None, count: int = 0, percent: float = 0.0, pose: Pose | None = None) -> None:
        """The simulation's current frame for the overlay (``None``: no simulation)."""
        self._frame = None if index is None else (index, count, percent)
        if pose is not None:
            self.set_robot_pose(pose)
        else:
            self._update_overlay()

    def overlay_text(self) -> str:
        p = self._pose
        lines = [f"Project: {self.project.name}",
                 f"Robot:   x = {p.x:7.3f} m   y = {p.y:7.3f} m   \u03b8 = {math.degrees(p.theta):7.2f}\u00b0"]
        dev = getattr(self, "_live_deviation", None)
        if getattr(self, "_live", None):
            lines.append("Drives:  live" + (f", {dev * 100:5.1f} cm off the plan" if dev is not None else ""))
        if self._frame is None:
            lines.append("Frame:   no path")
        else:
            i, n, pct = self._frame
            lines.append(f"Frame:   {i}/{max(n - 1, 0)}   ({pct:5.1f} %)")
        return "\n".join(lines)

    def _update_overlay(self) -> None:
        self.overlay.setText(self.overlay_text())
        self.overlay.adjustSize()
