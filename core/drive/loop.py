"""Drive, sense, re-plan: the loop of the thesis's chapter 6 on simulated CiA 402 drives.

The robot's drives are :class:`canopen.devices.SimulatedRobot` drives (``time_mode="manual"``)
on a private python-can ``virtual`` channel; our :class:`canopen.CanOpenServer` drives them
over SDO, PDO and SYNC as the exported script does (``core.drive.drives``: profile position mode,
RPDO1 controlword taken at SYNC, every drive homed at the start pose).  Time is simulated:

1. every control step (``step`` seconds, default 20 ms) the server sends one SYNC; each drive
   applies its buffered RPDO1 and answers with TPDO2 (statusword, position actual value) and
   TPDO3 (statusword, velocity actual value); then every drive's axis is advanced by ``step``;
2. the pose is the odometry of the drives' positions (``core.drive.drives.pose_from_counts``, exact
   for wheels that move proportionally, which they do within one motion and during a stop);
3. at the sensor's rate the sensor scans the *real* world (every block) from that pose; hits
   that the known map does not explain go into the :class:`~core.drive.seen_map.SeenMap`;
4. after a map update the rest of the planned path (from the current pose) is checked with the
   one validity rule (``core.motion.validator.MotionValidator``) against the planning map (known +
   seen); if it would collide, every drive gets a quick-stop deceleration (0x6085) proportional
   to its current speed -- so all wheels stop at the same moment, along the current arc -- and
   the quick-stop controlword by RPDO1 at one SYNC;
5. once stopped, the loop re-plans from the current pose (RRT-Connect, then RRPC) on the
   planning map, re-enables the drives and goes on; it ends when the goal is reached, when no
   path exists (proved by the free-space test below or not found within the planner's
   iteration budget), on abort (``cancel``) or at the time limits; the drives are stopped in
   every case.

The planning map: the wall shrunk and every known block grown by ``margin`` (mitred offsets),
plus the seen polygons (cells grown by ``margin`` + 3 noise sd).  The margin covers the 1 cm
by which the drives' constant-twist arcs may leave the planned straight motions
(``max_deviation``) and the cell/noise discretisation; it must be at least ``max_deviation``.

Stopping distance: a newly seen obstacle is at most ``range_max`` away when first seen (less when
hidden behind known geometry).  From the moment it is in view the robot needs at most one scan
period and one control step to notice and command the stop, then brakes at its motion limits:
``d_stop = v²/(2a) + v (1/rate + step) + r (w²/(2α) + w (1/rate + step))`` with ``v, a, w,
α`` the limits and ``r`` the footprint radius.  :func:`check_setup` refuses a configuration
with ``d_stop + margin > range_max``.

"No path" is *proved* when the robot's reference point cannot get from the current pose to the
goal even as a disk of the footprint's inscribed radius (the free space of that disk, computed
with shapely, puts them in different components: the true free space is smaller); otherwise it
means the planner found none within ``max_iterations`` (said so in the message).

Same seed, same run: the bus exchanges are awaited, the axes move only in ``advance``, the
sensor noise and the planners draw from generators seeded by ``seed``; planning is bounded by
iterations, not by wall-clock time.
"""
from __future__ import annotations

import math
import struct
import threading
import uuid
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import shapely

from core.world import geometry as geo
from core.motion.validator import MotionValidator
from canopen import cia402 as _402
from canopen.errors import CanOpenError

from core.drive.drives import (CW_ENABLE, CW_NEW_SET_POINT, HOMING_CURRENT_POSITION, MODE_PROFILE_POSITION, DriveError,
                     DriveTrajectory, check_robot, counts_per_metre, forward_kinematics, plan_drives,
                     pose_from_counts)
from core.world.geometry import angle_diff
from core.world.model import Block, Limits, Path, Pose, Project, Robot, Wall, World
from core.drive.seen_map import SeenMap
from core.drive.sensing import RangeSensor, Scan, SegmentWorld
from canopen import clock

__all__ = ["DriveConfig", "DriveEvent", "DriveResult", "DriveSetupError", "CanDrives", "check_setup",
           "quick_stop_decelerations",
           "stopping_distance", "run_drive", "free_space_disconnected", "planning_world",
           "STOP_REACHED", "STOP_NO_PATH", "STOP_ABORTED", "STOP_TIMEOUT", "STOP_TIME_LIMIT", "STOP_REPLAN_LIMIT"]

STOP_REACHED = "reached"
STOP_NO_PATH = "no-path"
STOP_ABORTED = "aborted"
STOP_TIMEOUT = "timeout"            # the wall-clock limit
STOP_TIME_LIMIT = "time-limit"      # the simulated-time limit
STOP_REPLAN_LIMIT = "replan-limit"

CW_QUICK_STOP = _402.CW_QUICK_STOP  # CiA 402 controlword: quick stop (by RPDO1, at one SYNC for all drives)
QUICK_STOP_STAY = 6                 # 605Ah: slow down on the quick-stop ramp and stay in quick stop active


class DriveSetupError(ValueError):
    """The project or the configuration cannot be driven (bad input; the message says why)."""


@dataclass(frozen=True)
class DriveConfig:
    sensor: RangeSensor = field(default_factory=RangeSensor)
    step: float = 0.02                 # control step [s]: one SYNC, one odometry sample
    margin: float = 0.05               # safety margin [m] around every obstacle (>= max_deviation)
    cell: float = 0.05                 # seen-map cell [m]
    max_deviation: float = 0.01        # arcs vs planned straight motions [m] (core.drive.drives)
    planner: str = "rrt-connect"
    plan_step: float = 0.5             # the RRT step [m]
    max_iterations: int = 20_000       # per (re-)plan: the bound that keeps runs reproducible
    e_max: int = 50                    # RRPC passes
    max_replans: int = 50
    max_time: float = 600.0            # simulated seconds
    timeout: float | None = None       # wall-clock seconds for the whole run (None: no limit)
    goal_tolerance: float = 0.01       # m
    goal_tolerance_deg: float = 1.0
    max_motion: float = 6.0            # longer straight motions are cut (bounds the wheels' drift, doc)
    correct_tolerance: float = 0.001   # m: an omnidirectional robot re-times from its actual pose
    correct_tolerance_deg: float = 0.05


@dataclass
class DriveEvent:
    time: float                        # simulated seconds
    kind: str                          # start, obstacle, stop, replan, resume, reached, no-path, aborted, ...
    message: str
    data: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"t": round(self.time, 4), "kind": self.kind, "message": self.message, **self.data}


@dataclass
class DriveResult:
    reached: bool
    stop_reason: str
    message: str
    replans: int
    replan_times_s: list[float]
    distance_m: float
    trajectory: list[Pose]
    sim_time_s: float
    events: list[DriveEvent]
    seen_polygons: list[list[tuple[float, float]]]
    paths: list[Path]                  # the initial plan and every re-plan, in order
    drives_stopped: bool               # every drive at zero velocity at the end
    final_pose: Pose
    scans: int = 0
    frames_sent: int = 0
    frames_received: int = 0

    def as_json(self) -> dict:
        return {
            "reached": self.reached,
            "stop_reason": self.stop_reason,
            "message": self.message,
            "replans": self.replans,
            "replan_times_s": [round(t, 6) for t in self.replan_times_s],
            "distance_m": round(self.distance_m, 6),
            "sim_time_s": round(self.sim_time_s, 4),
            "drives_stopped": self.drives_stopped,
            "final_pose": [round(self.final_pose.x, 6), round(self.final_pose.y, 6),
                           round(math.degrees(self.final_pose.theta), 4)],
            "scans": self.scans,
            "seen_cells_polygons": len(self.seen_polygons),
            "frames": {"sent": self.frames_sent, "received": self.frames_received},
            "events": [e.as_dict() for e in self.events],
            "paths": [[[round(p.x, 6), round(p.y, 6), round(math.degrees(p.theta), 4)] for p in path.configurations]
                      for path in self.paths],
            "trajectory": [[round(p.x, 6), round(p.y, 6), round(math.degrees(p.theta), 4)] for p in self.trajectory],
        }


# ====================================================================================== setup rules
def _limits(robot: Robot) -> Limits:
    return robot.limits or Limits()


def stopping_distance(robot: Robot, config: DriveConfig) -> float:
    """How far the footprint may move between an obstacle coming into view and standing still."""
    lim = _limits(robot)
    react = 1.0 / config.sensor.rate + config.step
    v, a = lim.max_velocity, lim.max_acceleration
    w, al = lim.max_angular_velocity, lim.max_angular_acceleration
    lin = v * v / (2 * a) + v * react
    rot = robot.radius * (w * w / (2 * al) + w * react)
    return lin + rot


def check_setup(project: Project, config: DriveConfig) -> None:
    """Raise DriveSetupError unless the project can be driven with ``config``."""
    robot = project.robot
    try:
        check_robot(robot)
    except DriveError as e:
        raise DriveSetupError(f"robot.xml: {e}") from None
    lim = _limits(robot)
    for name in ("max_velocity", "max_acceleration", "max_angular_velocity", "max_angular_acceleration"):
        value = getattr(lim, name)
        if not (math.isfinite(value) and value > 0):
            raise DriveSetupError(f"robot.xml: limits {name.replace('_', '-')} must be positive")
    if not (config.step > 0 and config.step <= 1.0 / config.sensor.rate):
        raise DriveSetupError("the control step must be positive and at most one scan period")
    if config.margin < config.max_deviation:
        raise DriveSetupError(f"the safety margin ({config.margin:g} m) must be at least the largest arc "
                              f"deviation ({config.max_deviation:g} m)")
    d = stopping_distance(robot, config)
    if d + config.margin > config.sensor.range_max:
        raise DriveSetupError(
            f"the robot cannot stop within the sensor's range: stopping distance {d:.3f} m + margin "
            f"{config.margin:g} m > range {config.sensor.range_max:g} m (lower the limits in robot.xml "
            "or use a longer-range sensor)")


# ====================================================================================== maps
def _mitred(points, distance: float) -> list[tuple[float, float]]:
    poly = geo.to_shapely(points).buffer(distance, join_style="mitre", mitre_limit=10.0)
    if poly.geom_type != "Polygon":  # a negative offset that split the wall: keep the largest piece
        parts = sorted(shapely.get_parts(poly), key=lambda g: g.area)
        if not parts:
            return []
        poly = parts[-1]
    poly = shapely.geometry.polygon.orient(poly, 1.0)
    return [(float(x), float(y)) for x, y in list(poly.exterior.coords)[:-1]]


def planning_world(known: World, seen: list[list[tuple[float, float]]], margin: float) -> World:
    """The map the loop plans and checks on: the wall shrunk and the known blocks grown by
    ``margin``, plus the seen polygons (already inflated)."""
    wall_pts = _mitred(known.wall.points, -margin) if margin > 0 else list(known.wall.points)
    blocks = [Block(name=b.name, points=_mitred(b.points, margin) if margin > 0 else list(b.points),
                    height=b.height) for b in known.blocks if b.known]
    blocks += [Block(name=f"seen{i + 1}", points=list(p), height=0.3) for i, p in enumerate(seen)]
    return World(wall=Wall(name=known.wall.name, points=wall_pts, height=known.wall.height), blocks=blocks)


def inscribed_radius(robot: Robot) -> float:
    """Radius of the largest disk around the reference point inside the footprint (0 if outside)."""
    fp = geo.to_shapely(robot.shape)
    origin = shapely.Point(0.0, 0.0)
    if not fp.contains(origin):
        return 0.0
    return float(fp.exterior.distance(origin))


def free_space_disconnected(world: World, robot: Robot, a: Pose, b: Pose) -> bool:
    """True when no path can join ``a`` and ``b`` (proved with the inscribed disk, see module doc)."""
    r = inscribed_radius(robot) * 0.999
    if r <= 0:
        return False
    space = geo.to_shapely(world.wall.points).buffer(-r)
    obstacles = [geo.to_shapely(blk.points) for blk in world.blocks]
    if obstacles:
        space = space.difference(shapely.union_all(obstacles).buffer(r))
    pa, pb = shapely.Point(a.x, a.y), shapely.Point(b.x, b.y)
    parts = list(shapely.get_parts(space))
    ia = next((i for i, g in enumerate(parts) if g.distance(pa) <= 1e-9), None)
    ib = next((i for i, g in enumerate(parts) if g.distance(pb) <= 1e-9), None)
    # a point outside every part cannot be a free configuration's reference point at all
    return ia is None or ib is None or ia != ib


# ====================================================================================== the bus
def _u16(v: int) -> bytes:
    return struct.pack("<H", v)


class CanDrives:
    """The robot's drives as simulated CiA 402 drives on a private virtual CAN channel, driven by
    our CanOpenServer (public API only)."""

    def __init__(self, robot: Robot, *, channel: str | None = None, sdo_timeout: float = 2.0,
                 wait_timeout: float = 5.0):
        from canopen import CanOpenServer
        from canopen.devices import SimulatedRobot

        self.robot = robot
        self.nodes = [d.node for d in robot.drives]
        self.channel = channel or f"mrs-drive-{uuid.uuid4().hex[:12]}"
        self.sim = SimulatedRobot(self.nodes, interface="virtual", channel=self.channel, time_mode="manual")
        self.server = CanOpenServer(sdo_timeout=sdo_timeout, timeout=sdo_timeout)
        self.wait_timeout = wait_timeout
        self._cond = threading.Condition()
        self._rx: dict[int, bytes] = {}
        self._want = {0x280 + n for n in self.nodes} | {0x380 + n for n in self.nodes}
        self.positions = [0] * len(self.nodes)
        self.velocities = [0] * len(self.nodes)
        self.statuswords = [0] * len(self.nodes)
        self._open = False

    # -------------------------------------------------------------- life cycle
    def open(self) -> "CanDrives":
        self.sim.start()
        try:
            self.server.open("virtual", self.channel)
            self.server.add_listener(self._on_frame)
            for n in self.nodes:
                self._setup(n)
            self._open = True
            self.sync()
        except Exception:
            self.close()
            raise
        return self

    def close(self) -> None:
        try:
            self.server.remove_listener(self._on_frame)
            self.server.close()
        finally:
            self.sim.stop()
            self._open = False

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _w(self, node: int, index: int, sub: int, fmt: str, value: int) -> None:
        self.server.sdo_write(node, index, sub, struct.pack(fmt, value))

    def _r(self, node: int, index: int, sub: int, fmt: str) -> int:
        return struct.unpack(fmt, self.server.sdo_read(node, index, sub))[0]

    def _setup(self, n: int) -> None:
        """NMT start, RPDO1 synchronous, quick stop option; then the CiA 402 master: Operation
        enabled (a fault reset first), homing on the current position (the start pose is
        position 0), profile position mode."""
        s = self.server
        s.nmt_start(n)
        s.wait_state(n, "operational", timeout=self.wait_timeout)
        self._w(n, 0x1400, 2, "<B", 1)                 # RPDO1 (controlword) synchronous: taken at SYNC
        self._w(n, 0x605A, 0, "<h", QUICK_STOP_STAY)   # quick stop: ramp down and hold
        self._w(n, 0x607C, 0, "<i", 0)                 # home offset
        drive = _402.Cia402Master(s, n, timeout=self.wait_timeout)
        try:
            drive.enable()
            drive.homing(HOMING_CURRENT_POSITION)
            drive.op_mode = MODE_PROFILE_POSITION
        except CanOpenError as e:
            raise DriveError(f"drive {n}: {e}") from None

    # -------------------------------------------------------------- SYNC round
    def _on_frame(self, frame) -> None:
        if frame.can_id in self._want and getattr(frame, "direction", "rx") == "rx":
            with self._cond:
                self._rx[frame.can_id] = bytes(frame.data)
                self._cond.notify_all()

    def sync(self) -> None:
        """One SYNC: buffered RPDOs take effect; wait for every drive's TPDO2 and TPDO3."""
        with self._cond:
            self._rx.clear()
        self.server.sync()
        deadline = clock.monotonic() + self.wait_timeout
        with self._cond:
            while len(self._rx) < len(self._want):
                left = deadline - clock.monotonic()
                if left <= 0:
                    missing = sorted(self._want - set(self._rx))
                    raise DriveError(f"no TPDO answer to SYNC from COB-IDs {[hex(c) for c in missing]}")
                self._cond.wait(left)
            rx = dict(self._rx)
        for i, n in enumerate(self.nodes):
            sw, pos = struct.unpack_from("<Hi", rx[0x280 + n])
            _, vel = struct.unpack_from("<Hi", rx[0x380 + n])
            self.statuswords[i], self.positions[i], self.velocities[i] = sw, pos, vel

    def advance(self, dt: float) -> None:
        self.sim.advance(dt)

    def controlword(self, cw: int) -> None:
        """The controlword to every drive by RPDO1 (taken at the next SYNC)."""
        for n in self.nodes:
            self.server.pdo_write(n, 1, _u16(cw))

    # -------------------------------------------------------------- motions
    def set_point(self, targets, velocity, acceleration) -> None:
        """A new absolute set-point for every drive, started together by one SYNC."""
        for i, n in enumerate(self.nodes):
            self._w(n, 0x607A, 0, "<i", int(targets[i]))
            self._w(n, 0x6081, 0, "<I", int(velocity[i]))
            self._w(n, 0x6083, 0, "<I", int(acceleration[i]))
            self._w(n, 0x6084, 0, "<I", int(acceleration[i]))
        self.controlword(CW_NEW_SET_POINT)
        self.sync()
        self.controlword(CW_ENABLE)         # clears the new-set-point bit at the next SYNC

    def all_reached(self) -> bool:
        return all(sw & (1 << 10) for sw in self.statuswords)

    def standing(self) -> bool:
        return all(v == 0 for v in self.velocities)

    def quick_stop(self, decelerations) -> None:
        for i, n in enumerate(self.nodes):
            self._w(n, 0x6085, 0, "<I", max(1, int(math.ceil(decelerations[i]))))
        self.controlword(CW_QUICK_STOP)
        self.sync()

    def resume(self) -> None:
        """Quick stop active -> operation enabled (the drives hold their positions)."""
        self.controlword(CW_ENABLE)
        self.sync()

    @property
    def frames(self) -> tuple[int, int]:
        return self.server.frames_sent, self.server.frames_received


def quick_stop_decelerations(robot: Robot, velocities) -> tuple[float, list[float]]:
    """The common stopping time T and each drive's quick-stop deceleration (counts/s², for 6085h)
    from the drives' velocities (counts/s): ``|v_i| / T`` with ``T = max(v/a_max, w/alpha_max)``
    of the robot's current twist, so every wheel stops at the same moment, along the current arc,
    braking at the robot's limits."""
    lim = _limits(robot)
    vel = [float(v) for v in velocities]
    if not any(vel):
        return 0.0, [1.0] * len(vel)
    wheel = [v / counts_per_metre(d) for v, d in zip(vel, robot.drives)]        # m/s at each wheel
    vx, vy, w = forward_kinematics(robot, wheel)
    t_stop = max(math.hypot(vx, vy) / lim.max_acceleration, abs(w) / lim.max_angular_acceleration, 1e-3)
    return t_stop, [abs(v) / t_stop for v in vel]


# ====================================================================================== the loop
class _Cancelled(Exception):
    pass


def _cancelled(cancel) -> bool:
    if cancel is None:
        return False
    if isinstance(cancel, threading.Event):
        return cancel.is_set()
    return bool(cancel())


def run_drive(project: Project, *, seed: int = 1, config: DriveConfig | None = None,
              cancel: threading.Event | Callable[[], bool] | None = None,
              observer: Callable[[str, dict], None] | None = None,
              inject: Callable[[float, SeenMap], None] | None = None) -> DriveResult:
    """Drive ``project``'s robot from its start to its goal, sensing and re-planning (module doc).

    ``cancel`` (an Event or a callable) aborts the run: the drives are quick-stopped first.
    ``observer(kind, data)`` sees every event (``kind`` = the event kind, data has ``event``) and
    every scan (``kind`` = "scan": time, pose, scan, seen polygons, current path).
    ``inject(t, seen_map)`` is called before each map update (tests inject obstacles with it).
    Raises DriveSetupError on bad input.
    """
    config = config or DriveConfig()
    check_setup(project, config)
    return _Loop(project, seed, config, cancel, observer, inject).run()


class _Loop:
    def __init__(self, project, seed, config: DriveConfig, cancel, observer, inject):
        self.project = project
        self.robot: Robot = project.robot
        self.seed = int(seed)
        self.cfg = config
        self.cancel = cancel
        self.observer = observer
        self.inject = inject
        self.real = SegmentWorld.from_world(project.world)          # what the sensor sees: every block
        self.known = project.world.known_world()
        sd = config.sensor.noise_sd
        self.seen = SeenMap(self.known, cell=config.cell, tolerance=SeenMap.tolerance_for(sd),
                            inflation=SeenMap.inflation_for(sd, config.margin))
        self.rng = np.random.default_rng(self.seed)
        self.events: list[DriveEvent] = []
        self.t = 0.0
        self.pose = Pose(self.robot.start.x, self.robot.start.y, self.robot.start.theta)
        self.trajectory = [Pose(self.pose.x, self.pose.y, self.pose.theta)]
        self.paths: list[Path] = []
        self.replan_times: list[float] = []
        self.scans = 0
        self.wall_start = clock.monotonic()
        self.lim = _limits(self.robot)
        self.cpm = [counts_per_metre(d) for d in self.robot.drives]
        self._world_cache: tuple[int, World, MotionValidator] | None = None

    # -------------------------------------------------------------- helpers
    def event(self, kind: str, message: str, **data) -> None:
        ev = DriveEvent(self.t, kind, message, data)
        self.events.append(ev)
        if self.observer is not None:
            self.observer(kind, {"event": ev})

    def planning(self) -> tuple[World, MotionValidator]:
        key = len(self.seen)
        if self._world_cache is None or self._world_cache[0] != key:
            world = planning_world(self.known, self.seen.polygons(), self.cfg.margin)
            self._world_cache = (key, world, MotionValidator(world, self.robot))
        return self._world_cache[1], self._world_cache[2]

    def check_abort(self) -> None:
        if _cancelled(self.cancel):
            raise _Cancelled()

    def over_time(self) -> str | None:
        if self.t >= self.cfg.max_time:
            return STOP_TIME_LIMIT
        if self.cfg.timeout is not None and clock.monotonic() - self.wall_start >= self.cfg.timeout:
            return STOP_TIMEOUT
        return None

    # -------------------------------------------------------------- one control step
    def tick(self) -> None:
        """Advance the simulated clock by one step and take the next SYNC sample."""
        d = self.drives
        before = list(d.positions)
        d.advance(self.cfg.step)
        self.t += self.cfg.step
        d.sync()
        self.odometry(before)

    def odometry(self, before) -> None:
        after = self.drives.positions
        if after != before:
            self.pose = pose_from_counts(self.robot, self.pose, before, after)
            last = self.trajectory[-1]
            if (last.distance(self.pose) > 1e-9 or abs(angle_diff(last.theta, self.pose.theta)) > 1e-9):
                self.trajectory.append(Pose(self.pose.x, self.pose.y, self.pose.theta))

    def scan_due(self) -> bool:
        period = 1.0 / self.cfg.sensor.rate
        due = self.scans * period
        return self.t + 1e-9 >= due

    def sense(self, traj: DriveTrajectory | None, motion: int) -> bool:
        """Scan, update the seen map; True when the rest of the path would now collide."""
        scan = self.cfg.sensor.scan(self.real, self.pose, rng=self.rng, time=self.t)
        self.scans += 1
        before = len(self.seen)
        if self.inject is not None:
            self.inject(self.t, self.seen)
        new = self.seen.add(scan)
        if self.observer is not None:
            self.observer("scan", {"time": self.t, "pose": self.pose, "scan": scan,
                                   "seen": self.seen.polygons(), "path": self.paths[-1] if self.paths else None})
        if len(self.seen) == before or traj is None:
            return False
        blocked = self.remaining_collides(traj, motion)
        if blocked is not None:
            self.event("obstacle", f"obstacle seen: the path collides {blocked:.2f} m ahead",
                       cells=len(self.seen) - before, ahead_m=round(blocked, 4))
            return True
        return False

    def remaining_collides(self, traj: DriveTrajectory, motion: int) -> float | None:
        """Distance along the rest of the path to the first pose that collides, or None if free."""
        _, checker = self.planning()
        A, B = [self.pose.as_tuple()], [traj.motions[motion].end.as_tuple()]
        for m in traj.motions[motion + 1:]:
            A.append(m.start.as_tuple())
            B.append(m.end.as_tuple())
        A, B = np.asarray(A), np.asarray(B)
        free = checker.motions_free(A, B)
        if free.all():
            return None
        k = int(np.argmin(free))
        before = float(np.hypot(*(B[:k, :2] - A[:k, :2]).T).sum()) if k else 0.0
        a, b = A[k], B[k]
        d = b - a
        d[2] = angle_diff(a[2], b[2])
        lo, hi = 0.0, 1.0          # the motion a -> a + f d is free for f <= lo, collides for f = hi
        if not checker.motion_free(tuple(a), tuple(a)):
            return before
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            if checker.motion_free(tuple(a), tuple(a + mid * d)):
                lo = mid
            else:
                hi = mid
        return before + lo * math.hypot(d[0], d[1])

    # -------------------------------------------------------------- stopping
    def stop(self, why: str) -> None:
        """Quick stop over CANopen, every wheel braking in the same time (along the current arc)."""
        d = self.drives
        vel = [float(v) for v in d.velocities]
        t_stop, dec = quick_stop_decelerations(self.robot, vel)
        start = Pose(self.pose.x, self.pose.y, self.pose.theta)
        d.quick_stop(dec)
        t0 = self.t
        limit = self.t + 5.0 + 2 * t_stop
        while not d.standing() or d.velocities != [0] * len(vel):
            if self.t > limit:
                raise DriveError("the drives did not stop on quick stop")
            self.tick()
            if self.scan_due():
                self.sense(None, 0)     # the map keeps growing while the robot brakes
        self.tick()   # one more sample at rest
        self.event("stop", f"quick stop ({why}): stood after {self.t - t0:.2f} s and {start.distance(self.pose):.3f} m",
                   stop_time_s=round(self.t - t0, 4), stop_distance_m=round(start.distance(self.pose), 4))

    # -------------------------------------------------------------- planning
    def plan(self, start: Pose, attempt: int) -> tuple[Path | None, str]:
        from core.planning import PlanningProblem, optimise, plan

        world, checker = self.planning()
        goal = self.robot.goal
        m = self.cfg.margin
        if not checker.pose_free(start.as_tuple()):
            return None, (f"the robot stands within the safety margin ({m:g} m) of the wall, a block or "
                          "what it has seen")
        if not checker.pose_free(goal.as_tuple()):
            return None, (f"the goal lies within the safety margin ({m:g} m) of the wall, a block or "
                          "what the robot has seen")
        if free_space_disconnected(world, self.robot, start, goal):
            return None, "the obstacles close every way to the goal (proved: the free space is disconnected)"
        problem = PlanningProblem(world=world, robot=self.robot, start=start, goal=goal,
                                  seed=self.seed * 1000 + attempt, step=self.cfg.plan_step,
                                  max_iterations=self.cfg.max_iterations, timeout=1e9)
        abort = _AbortAdapter(self.cancel)
        result = plan(problem, self.cfg.planner, abort=abort)
        self.check_abort()
        if not result.found:
            return None, (result.message or f"{self.cfg.planner} found no path within "
                          f"{self.cfg.max_iterations} iterations ({result.stop_reason})")
        path = optimise(problem, result.path, e_max=self.cfg.e_max, seed=problem.seed, abort=abort).path
        self.check_abort()
        return path, ""

    # -------------------------------------------------------------- run
    def run(self) -> DriveResult:
        self.drives = CanDrives(self.robot)
        self.drives.open()
        stop_reason, message = STOP_NO_PATH, ""
        try:
            stop_reason, message = self._run()
        except _Cancelled:
            stop_reason, message = STOP_ABORTED, "aborted: the drives were stopped"
            self._safe_stop("abort")
            self.event("aborted", message)
        except BaseException:
            self._safe_stop("error")
            raise
        finally:
            try:
                stopped = self.drives.standing()
                frames = self.drives.frames
            finally:
                self.drives.close()
        distance = sum(a.distance(b) for a, b in zip(self.trajectory, self.trajectory[1:]))
        return DriveResult(reached=stop_reason == STOP_REACHED, stop_reason=stop_reason, message=message,
                           replans=len(self.replan_times), replan_times_s=list(self.replan_times),
                           distance_m=distance, trajectory=list(self.trajectory), sim_time_s=self.t,
                           events=list(self.events), seen_polygons=self.seen.polygons(), paths=list(self.paths),
                           drives_stopped=stopped, final_pose=self.pose, scans=self.scans,
                           frames_sent=frames[0], frames_received=frames[1])

    def _safe_stop(self, why: str) -> None:
        try:
            if not self.drives.standing():
                saved, self.cancel = self.cancel, None
                try:
                    self.stop(why)
                finally:
                    self.cancel = saved
        except Exception:  # the bus itself failed: nothing more can be done here
            pass

    def _run(self) -> tuple[str, str]:
        self.event("start", f"start at x={self.pose.x:.3f} y={self.pose.y:.3f}; "
                            f"stopping distance {stopping_distance(self.robot, self.cfg):.3f} m")
        self.check_abort()
        self.sense(None, 0)
        path, why = self.plan(self.pose, 0)
        if path is None:
            self.event("no-path", f"no path: {why}")
            return STOP_NO_PATH, f"no path: {why}"
        self.paths.append(path)
        self.event("plan", f"planned {len(path)} configurations, {path.length():.2f} m")
        while True:
            traj = plan_drives(self.robot, _cut(path, self.cfg.max_motion), start_counts=list(self.drives.positions),
                               max_deviation=self.cfg.max_deviation)
            outcome = self._follow(traj)
            while isinstance(outcome, Path):          # re-timed from the actual pose (omnidirectional)
                traj = plan_drives(self.robot, outcome, start_counts=list(self.drives.positions),
                                   max_deviation=self.cfg.max_deviation)
                outcome = self._follow(traj)
            if outcome == "done":
                goal = self.robot.goal
                err = self.pose.distance(goal)
                err_deg = abs(math.degrees(angle_diff(self.pose.theta, goal.theta)))
                if err <= self.cfg.goal_tolerance and err_deg <= self.cfg.goal_tolerance_deg:
                    msg = f"reached the goal ({err * 1000:.1f} mm, {err_deg:.2f}° off) after {self.t:.2f} s"
                    self.event("reached", msg)
                    return STOP_REACHED, msg
                why = f"the drives ended {err * 1000:.1f} mm / {err_deg:.2f}° off the goal"
                # far off: try once more from here (counts as a re-plan)
            elif outcome in (STOP_TIME_LIMIT, STOP_TIMEOUT):
                msg = ("the simulated-time limit" if outcome == STOP_TIME_LIMIT else "the time-out") + \
                      f" was reached after {self.t:.2f} s simulated"
                self._safe_stop(outcome)
                self.event(outcome, msg)
                return outcome, msg
            else:
                why = "blocked"
            if len(self.replan_times) >= self.cfg.max_replans:
                msg = f"gave up after {len(self.replan_times)} re-plans"
                self.event(STOP_REPLAN_LIMIT, msg)
                return STOP_REPLAN_LIMIT, msg
            t0 = clock.perf_counter()
            path, reason = self.plan(self.pose, len(self.replan_times) + 1)
            self.replan_times.append(clock.perf_counter() - t0)
            if path is None:
                msg = f"no path: {reason}"
                self.event("no-path", msg, replan_time_s=round(self.replan_times[-1], 6))
                return STOP_NO_PATH, msg
            self.paths.append(path)
            self.event("replan", f"re-planned in {self.replan_times[-1] * 1000:.0f} ms: "
                                 f"{len(path)} configurations, {path.length():.2f} m ({why})",
                       replan_time_s=round(self.replan_times[-1], 6))
            self.drives.resume()
            self.event("resume", "drives re-enabled, going on")

    def _follow(self, traj: DriveTrajectory) -> str:
        """Run the motions; "done", "blocked" (stopped for an obstacle) or a time-limit reason."""
        d = self.drives
        for k, m in enumerate(traj.motions):
            self.check_abort()
            if self.scan_due() and self.sense(traj, k):
                self.stop("obstacle ahead")
                return "blocked"
            d.set_point(m.targets, m.velocity, m.acceleration)
            while True:
                self.tick()
                self.check_abort()
                over = self.over_time()
                if over:
                    return over
                if self.scan_due() and self.sense(traj, k):
                    self.stop("obstacle ahead")
                    return "blocked"
                if d.all_reached():
                    break
            redo = self._drifted(traj, k)
            if redo is not None:
                return redo
        return "done"

    def _drifted(self, traj: DriveTrajectory, k: int) -> Path | None:
        """After motion k: the rest of the path from the actual pose when the robot is off its end
        (the wheels' integer profiles never move them exactly in proportion), else None."""
        m = traj.motions[k]
        goal_left = k == len(traj.motions) - 1
        off = self.pose.distance(m.end)
        off_deg = abs(math.degrees(angle_diff(self.pose.theta, m.end.theta)))
        if self.robot.kinematics.is_differential or (off <= self.cfg.correct_tolerance
                                                     and off_deg <= self.cfg.correct_tolerance_deg):
            return None
        if goal_left and off <= self.cfg.goal_tolerance * 0.5 and off_deg <= self.cfg.goal_tolerance_deg * 0.5:
            return None
        rest = [m.end] + [n.end for n in traj.motions[k + 1:]]
        here = Pose(self.pose.x, self.pose.y, self.pose.theta)
        _, checker = self.planning()
        if not checker.motion_free(here.as_tuple(), rest[0].as_tuple()):
            return None       # the correction itself is not free: leave it to the path check / re-plan
        self.event("correct", f"{off * 1000:.1f} mm / {off_deg:.2f}° off the motion's end: re-timed from here",
                   off_m=round(off, 6))
        return Path([here] + rest)


def _cut(path: Path, longest: float) -> Path:
    """The path with every segment longer than ``longest`` cut into equal pieces (same motions)."""
    c = path.configurations
    out = [c[0]]
    for a, b in zip(c, c[1:]):
        n = max(1, int(math.ceil(a.distance(b) / longest - 1e-9)))
        dth = angle_diff(a.theta, b.theta)
        for i in range(1, n):
            f = i / n
            out.append(Pose(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), a.theta + f * dth))
        out.append(b)
    return Path(out, robot=path.robot, kinematics=path.kinematics, planner=path.planner, seed=path.seed)


class _AbortAdapter:
    """An Event-like view of the loop's cancel (an Event or a callable) for the planners."""

    def __init__(self, cancel):
        self.cancel = cancel

    def is_set(self) -> bool:
        return _cancelled(self.cancel)
