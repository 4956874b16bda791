"""Drive, sense, re-plan: the loop of the thesis's chapter 6 on simulated CiA 402 drives.

The robot's drives are :class:`canopen.devices.SimulatedRobot` drives (``time_mode="manual"``)
on a private python-can ``virtual`` channel; our :class:`canopen.CanOpenServer` drives them
over SDO, PDO and SYNC as the exported script does (``core.drive.adapter``: profile position mode,
RPDO1 controlword taken at SYNC, every drive homed at the start pose).  Time is simulated:

1. every control step (``step`` seconds, default 20 ms) the server sends one SYNC; each drive
   applies its buffered RPDO1 and answers with TPDO2 (statusword, position actual value) and
   TPDO3 (statusword, velocity actual value); then every drive's axis is advanced by ``step``;
2. the pose is the odometry of the drives' positions (``core.drive.drives.pose_from_counts``, exact
   for wheels that move proportionally, which they do within one motion and during a stop);
3. at the sensor's rate the sensor scans the *real* world (every block) from that pose; hits
   that the known map does not explain go into the :class:`~core.drive.seen_map.SeenMap`;
4. after a map update the rest of the path (from the current pose) is checked with the exact
   motion checker on the *keep* map (``core.drive.replan``: a smaller margin than the plan's --
   hysteresis); the path is kept while it is free there.  When it is blocked (anywhere ahead:
   braking costs no distance, driving on could), every drive gets a quick-stop deceleration
   (0x6085) proportional to its current speed -- all wheels stop at the same moment, along the
   current arc -- and the quick-stop controlword by RPDO1 at one SYNC.  Each ``obstacle`` event records the distance
   to the first collision along the path on the bare map (``obstacle_m``, what the robot would
   hit) and the braking distance from the current speed (``braking_m``);
5. at rest, the loop plans from the current pose (``core.drive.replan.Replanner``: an escape
   when the robot stands inside the margin, else the disc route, else RRT-Connect + RRPC),
   re-enables the drives and goes on; it ends when the goal is reached, when no path exists
   (**proved** on the optimistic map, ``proof`` in the event), when no planner finds one
   (``not-found``), on abort (``cancel``) or at the time limits; the drives are stopped in every
   case.

Stopping distance: a newly seen obstacle is at most ``range_max`` away when first seen (less when
hidden behind known geometry).  From the moment it is in view the robot needs at most one scan
period and one control step to notice and command the stop, then brakes at its motion limits:
``d_stop = v²/(2a) + v (1/rate + step) + r (w²/(2α) + w (1/rate + step))`` with ``v, a, w,
α`` the limits and ``r`` the footprint radius.  :func:`check_setup` refuses a configuration
with ``d_stop + margin > range_max``.

Same seed, same run: the bus exchanges are awaited, the axes move only in ``advance``, the
sensor noise and the planners draw from generators seeded by ``seed``; planning is bounded by
iterations (and by ``timeout``, the wall-clock limit of the whole run, when one is given).
"""
from __future__ import annotations

import math
import threading
from typing import Callable

import numpy as np

from core.drive.adapter import CanDrives, quick_stop_decelerations
from core.drive.config import (STOP_ABORTED, STOP_NO_PATH, STOP_NOT_FOUND, STOP_REACHED, STOP_REPLAN_LIMIT, STOP_TIME_LIMIT,
                               STOP_TIMEOUT, DriveConfig, DriveEvent, DriveResult, DriveSetupError, _limits,
                               check_setup, stopping_distance)
from core.drive.drives import (DriveError, DriveTrajectory, counts_per_metre, forward_kinematics, plan_drives,
                               pose_from_counts)
from core.drive.maps import free_space_disconnected, inscribed_radius, planning_world
from core.drive.replan import ESCAPE_SPEED, Maps, Replanner, cpu_time
from core.drive.seen_map import SeenMap
from core.drive.sensing import SegmentWorld
from core.motion.validator import MotionValidator
from core.world.geometry import angle_diff
from core.world.model import Path, Pose, Project, Robot, World
from canopen import clock

__all__ = ["DriveConfig", "DriveEvent", "DriveResult", "DriveSetupError", "CanDrives", "check_setup",
           "quick_stop_decelerations", "inscribed_radius",
           "stopping_distance", "run_drive", "free_space_disconnected", "planning_world",
           "STOP_REACHED", "STOP_NO_PATH", "STOP_NOT_FOUND", "STOP_ABORTED", "STOP_TIMEOUT", "STOP_TIME_LIMIT",
           "STOP_REPLAN_LIMIT"]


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


def braking_distance(robot: Robot, velocities, step: float) -> float:
    """How far the footprint moves from the current twist (drive velocities, counts/s) until it
    stands: one control step until the stop takes effect, then braking at the limits."""
    lim = _limits(robot)
    wheel = [float(v) / counts_per_metre(d) for v, d in zip(velocities, robot.drives)]
    vx, vy, w = forward_kinematics(robot, wheel)
    v, w = math.hypot(vx, vy), abs(w)
    return (v * v / (2 * lim.max_acceleration) + v * step
            + robot.radius * (w * w / (2 * lim.max_angular_acceleration) + w * step))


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
        self.maps = Maps(self.known, self.seen, self.robot, config)
        self.rng = np.random.default_rng(self.seed)
        self.events: list[DriveEvent] = []
        self.t = 0.0
        self.pose = Pose(self.robot.start.x, self.robot.start.y, self.robot.start.theta)
        self.trajectory = [Pose(self.pose.x, self.pose.y, self.pose.theta)]
        self.paths: list[Path] = []
        self.replan_times: list[float] = []
        self.replan_cpu: list[float] = []
        self.replan_map_cpu: list[float] = []
        self.replan_kinds: list[str] = []
        self.scans = 0
        self.escapes = 0
        self.proof: dict | None = None
        self.wall_start = clock.perf_counter()
        self.deadline = None if config.timeout is None else self.wall_start + config.timeout
        self.check_kind = "keep"          # the map the current path is kept on ("bare" for escapes)
        self.lim = _limits(self.robot)
        self.cpm = [counts_per_metre(d) for d in self.robot.drives]
        self.replanner = Replanner(self.maps, self.robot, config, self.seed, _AbortAdapter(cancel, self.deadline))

    # -------------------------------------------------------------- helpers
    def event(self, kind: str, message: str, **data) -> None:
        ev = DriveEvent(self.t, kind, message, data)
        self.events.append(ev)
        if self.observer is not None:
            self.observer(kind, {"event": ev})

    def planning(self) -> tuple[World, MotionValidator]:
        """The plan map and its checker (``core.drive.replan.Maps``)."""
        return self.maps.get("plan")

    def check_abort(self) -> None:
        if _cancelled(self.cancel):
            raise _Cancelled()

    def over_time(self) -> str | None:
        if self.t >= self.cfg.max_time:
            return STOP_TIME_LIMIT
        if self.deadline is not None and clock.perf_counter() >= self.deadline:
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

    def sense(self, traj: DriveTrajectory | None, motion: int, moving: bool = True) -> str | None:
        """Scan and update the seen map.  None while the rest of the path stays free on the keep
        map; else "now" (moving: stop now) or "here" (at rest at a motion's end: re-plan here)."""
        scan = self.cfg.sensor.scan(self.real, self.pose, rng=self.rng, time=self.t)
        self.scans += 1
        before = len(self.seen)
        if self.inject is not None:
            self.inject(self.t, self.seen)
        self.seen.add(scan)
        if self.observer is not None:
            self.observer("scan", {"time": self.t, "pose": self.pose, "scan": scan,
                                   "seen": self.seen.polygons(), "path": self.paths[-1] if self.paths else None})
        if len(self.seen) == before or traj is None:
            return None
        keep = self.maps.delta(self.check_kind, before)   # only the new cells: the path was free of the others
        hit = first_collision(keep, traj, motion, self.pose) if keep is not None else None
        if hit is None:
            return None
        _, ahead = hit
        # stop now, wherever ahead the path is blocked: braking costs no distance, driving on
        # to the end of the motion could (the new path may turn back before it)
        now = moving
        _, bare = self.maps.get("bare")
        on_bare = first_collision(bare, traj, motion, self.pose)
        braking = braking_distance(self.robot, self.drives.velocities, self.cfg.step)
        self.event("obstacle", f"obstacle seen: the path is blocked {ahead:.2f} m ahead"
                   + ("" if on_bare is None else f" ({on_bare[1]:.2f} m to a collision)")
                   + (f", braking {braking:.2f} m: stop" if now else ": re-plan here"),
                   cells=len(self.seen) - before, ahead_m=round(ahead, 4),
                   obstacle_m=None if on_bare is None else round(on_bare[1], 4), braking_m=round(braking, 4),
                   action="stop" if now else "re-plan")
        return "now" if now else "here"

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
                           frames_sent=frames[0], frames_received=frames[1], proof=self.proof,
                           escapes=self.escapes, replan_cpu_s=list(self.replan_cpu),
                           replan_map_cpu_s=list(self.replan_map_cpu), replan_kinds=list(self.replan_kinds))

    def _timed(self, wall: float, cpu: float, map_cpu: float, kind: str) -> None:
        self.replan_times.append(wall)
        self.replan_cpu.append(cpu)
        self.replan_map_cpu.append(map_cpu)
        self.replan_kinds.append(kind)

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

    def _timed_out(self, outcome: str) -> tuple[str, str]:
        msg = ("the simulated-time limit" if outcome == STOP_TIME_LIMIT else "the time-out") + \
              f" was reached after {self.t:.2f} s simulated"
        self._safe_stop(outcome)
        self.event(outcome, msg)
        return outcome, msg

    def _run(self) -> tuple[str, str]:
        self.event("start", f"start at x={self.pose.x:.3f} y={self.pose.y:.3f}; "
                            f"stopping distance {stopping_distance(self.robot, self.cfg):.3f} m")
        self.check_abort()
        self.sense(None, 0)
        why = ""
        first = True
        while True:
            over = self.over_time()
            if over:
                return self._timed_out(over)
            if not first and len(self.replan_times) >= self.cfg.max_replans:
                msg = f"gave up after {len(self.replan_times)} re-plans"
                self.event(STOP_REPLAN_LIMIT, msg)
                return STOP_REPLAN_LIMIT, msg
            attempt = len(self.replan_times) + self.escapes + (0 if first else 1)
            t0, c0, m0 = clock.perf_counter(), cpu_time(), self.maps.build_cpu_s
            out = self.replanner.plan(self.pose, attempt, self.deadline)
            elapsed = clock.perf_counter() - t0
            cpu, map_cpu = cpu_time() - c0, self.maps.build_cpu_s - m0
            self.check_abort()
            if out.path is None:
                over = self.over_time()
                if over == STOP_TIMEOUT:
                    return self._timed_out(over)
                if not first:
                    self._timed(elapsed, cpu, map_cpu, "none")
                if out.proof is not None:
                    self.proof = out.proof
                    msg = f"no path: {out.reason}"
                    self.event("no-path", msg, replan_time_s=round(elapsed, 6), **out.proof)
                    return STOP_NO_PATH, msg
                msg = f"no path found: {out.reason}"
                self.event(STOP_NOT_FOUND, msg, replan_time_s=round(elapsed, 6))
                return STOP_NOT_FOUND, msg
            path = out.path
            self.paths.append(path)
            if out.kind == "escape":
                self.escapes += 1
                self.event("escape", f"inside the safety margin: escape {path.length():.2f} m at "
                                     f"{ESCAPE_SPEED:g}x speed (bare footprint, exactly checked)",
                           plan_time_s=round(elapsed, 6))
            elif first:
                self.event("plan", f"planned ({out.kind}) {len(path)} configurations, {path.length():.2f} m"
                           + (" at reduced speed" if out.slow else ""), plan_time_s=round(elapsed, 6),
                           planner=out.kind)
            else:
                self._timed(elapsed, cpu, map_cpu, out.kind)
                self.event("replan", f"re-planned ({out.kind}) in {elapsed * 1000:.0f} ms: "
                                     f"{len(path)} configurations, {path.length():.2f} m ({why})"
                           + (" at reduced speed" if out.slow else ""),
                           replan_time_s=round(elapsed, 6), cpu_s=round(cpu, 6), map_cpu_s=round(map_cpu, 6),
                           planner=out.kind)
            if not first:
                self.drives.resume()
                self.event("resume", "drives re-enabled, going on")
            first = False
            self.check_kind = "escape" if out.kind == "escape" else ("bare" if out.slow else "keep")
            scale = ESCAPE_SPEED if out.slow else 1.0
            traj = plan_drives(self.robot, _cut(path, self.cfg.max_motion), start_counts=list(self.drives.positions),
                               max_deviation=self.cfg.max_deviation, time_scale=scale)
            outcome = self._follow(traj)
            while isinstance(outcome, Path):          # re-timed from the actual pose (omnidirectional)
                traj = plan_drives(self.robot, outcome, start_counts=list(self.drives.positions),
                                   max_deviation=self.cfg.max_deviation, time_scale=scale)
                outcome = self._follow(traj)
            if outcome == "done":
                if out.kind == "escape":
                    why = "out of the margin"
                    continue
                goal = self.robot.goal
                err = self.pose.distance(goal)
                err_deg = abs(math.degrees(angle_diff(self.pose.theta, goal.theta)))
                if err <= self.cfg.goal_tolerance and err_deg <= self.cfg.goal_tolerance_deg:
                    msg = f"reached the goal ({err * 1000:.1f} mm, {err_deg:.2f}° off) after {self.t:.2f} s"
                    self.event("reached", msg)
                    return STOP_REACHED, msg
                why = f"the drives ended {err * 1000:.1f} mm / {err_deg:.2f}° off the goal"
            elif outcome in (STOP_TIME_LIMIT, STOP_TIMEOUT):
                return self._timed_out(outcome)
            else:
                why = "blocked"

    def _follow(self, traj: DriveTrajectory) -> str | Path:
        """Run the motions; "done", "blocked" (stopped for an obstacle, or at the end of a motion
        before one), a time-limit reason, or the re-timed rest of the path (omnidirectional drift)."""
        d = self.drives
        for k, m in enumerate(traj.motions):
            self.check_abort()
            if self.scan_due() and self.sense(traj, k, moving=False):
                return "blocked"                      # at rest at a motion's end: re-plan here
            d.set_point(m.targets, m.velocity, m.acceleration)
            while True:
                self.tick()
                self.check_abort()
                over = self.over_time()
                if over:
                    return over
                if self.scan_due():
                    if self.sense(traj, k):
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
        _, checker = self.maps.get(self.check_kind)
        if not checker.motion_free(here.as_tuple(), rest[0].as_tuple()):
            return None       # the correction itself is not free: leave it to the path check / re-plan
        self.event("correct", f"{off * 1000:.1f} mm / {off_deg:.2f}° off the motion's end: re-timed from here",
                   off_m=round(off, 6))
        return Path([here] + rest)


def first_collision(checker: MotionValidator, traj: DriveTrajectory, motion: int, pose: Pose):
    """(index of the first motion of ``traj`` from ``motion`` on that is not free -- the current
    one from ``pose`` --, distance along the path to its first colliding pose), or None."""
    A, B = [pose.as_tuple()], [traj.motions[motion].end.as_tuple()]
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
        return motion + k, before
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        if checker.motion_free(tuple(a), tuple(a + mid * d)):
            lo = mid
        else:
            hi = mid
    return motion + k, before + lo * math.hypot(d[0], d[1])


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
    """An Event-like view of the loop's cancel (an Event or a callable) and its deadline, for the
    planners."""

    def __init__(self, cancel, deadline: float | None = None):
        self.cancel = cancel
        self.deadline = deadline

    def is_set(self) -> bool:
        return _cancelled(self.cancel) or (self.deadline is not None and clock.perf_counter() >= self.deadline)
