"""The drive loop's data: its configuration (:class:`DriveConfig`), events, result, the stop
reasons, and the set-up rules (:func:`stopping_distance`, :func:`check_setup`) -- see
``core.drive.loop`` for the loop itself and ``docs/sensing.md``."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from core.drive.drives import DriveError, check_robot
from core.drive.sensing import RangeSensor
from core.world.model import Limits, Pose, Path, Project, Robot

__all__ = ["DriveConfig", "DriveEvent", "DriveResult", "DriveSetupError", "check_setup", "stopping_distance",
           "STOP_REACHED", "STOP_NO_PATH", "STOP_NOT_FOUND", "STOP_ABORTED", "STOP_TIMEOUT", "STOP_TIME_LIMIT", "STOP_REPLAN_LIMIT"]

STOP_REACHED = "reached"
STOP_NO_PATH = "no-path"          # proved: no way to the goal (the event says which proof)
STOP_NOT_FOUND = "not-found"      # no planner found a path, and none is proved impossible
STOP_ABORTED = "aborted"
STOP_TIMEOUT = "timeout"            # the wall-clock limit
STOP_TIME_LIMIT = "time-limit"      # the simulated-time limit
STOP_REPLAN_LIMIT = "replan-limit"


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
    proof: dict | None = None          # with stop_reason no-path: how it was proved
    escapes: int = 0                   # escapes driven out of the safety margin
    scans: int = 0
    frames_sent: int = 0
    frames_received: int = 0
    replan_cpu_s: list[float] = field(default_factory=list)     # CPU time of each re-plan (planning thread)
    replan_map_cpu_s: list[float] = field(default_factory=list)  # ... of which rebuilding maps
    replan_kinds: list[str] = field(default_factory=list)       # which stage answered (route, rrt, bare, ...)

    def as_json(self) -> dict:
        return {
            "reached": self.reached,
            "stop_reason": self.stop_reason,
            "message": self.message,
            "proof": self.proof,
            "replans": self.replans,
            "escapes": self.escapes,
            "replan_times_s": [round(t, 6) for t in self.replan_times_s],
            "replan_cpu_s": [round(t, 6) for t in self.replan_cpu_s],
            "replan_kinds": list(self.replan_kinds),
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

