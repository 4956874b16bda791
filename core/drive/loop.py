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
import threading
import time
from typing import Callable

import numpy as np

from core.drive.adapter import CanDrives, quick_stop_decelerations
from core.drive.config import (STOP_ABORTED, STOP_NO_PATH, STOP_REACHED, STOP_REPLAN_LIMIT, STOP_TIME_LIMIT,
                               STOP_TIMEOUT, DriveConfig, DriveEvent, DriveResult, DriveSetupError, _limits,
                               check_setup, stopping_distance)
from core.drive.drives import DriveError, DriveTrajectory, counts_per_metre, plan_drives, pose_from_counts
from core.drive.maps import free_space_disconnected, inscribed_radius, planning_world
from core.drive.seen_map import SeenMap
from core.drive.sensing import SegmentWorld
from core.motion.validator import MotionValidator
from core.world.geometry import angle_diff
from core.world.model import Path, Pose, Project, Robot, World

__all__ = ["DriveConfig", "DriveEvent", "DriveResult", "DriveSetupError", "CanDrives", "check_setup",
           "quick_stop_decelerations", "inscribed_radius",
           "stopping_distance", "run_drive", "free_space_disconnected", "planning_world",
           "STOP_REACHED", "STOP_NO_PATH", "STOP_ABORTED", "STOP_TIMEOUT", "STOP_TIME_LIMIT", "STOP_REPLAN_LIMIT"]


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
        self.wall_start = time.monotonic()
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
        if self.cfg.timeout is not None and time.monotonic() - self.wall_start >= self.cfg.timeout:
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
            t0 = time.perf_counter()
            path, reason = self.plan(self.pose, len(self.replan_times) + 1)
            self.replan_times.append(time.perf_counter() - t0)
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
