"""From a planned path to the robot's drives: time parametrisation, wheel kinematics, set-points
and the CANopen script that runs them (the loop the thesis left open).

No Qt here.  The model:

- Every drive of ``robot.drives`` is a wheel at ``angle`` / ``distance`` from the robot's
  reference point (robot frame, x forward), with ``radius`` and ``counts_per_rev``.
- Rolling direction: an *omnidirectional* robot's wheels roll tangentially (perpendicular to
  the radius, positive counter-clockwise); a *differential* robot's wheels roll forward
  (positive = the robot moves forward).  A wheel's surface speed is
  ``v_i = d_i . (vx - w*y_i, vy + w*x_i)`` for the robot-frame twist ``(vx, vy, w)``; the
  rows of that linear map are :func:`jacobian`.
- The path is cut into *motions* (``core.drive.simulation.motion_segments``: for a differential robot
  separate turns and straight drives).  During a motion the robot moves with a constant
  body-frame twist (the SE(2) logarithm of the relative pose), so every wheel turns by an
  amount proportional to one common profile ``s(t)``: that is exactly what drives in profile
  position mode do when they start together and their profile velocity and acceleration are
  scaled to their travel.  A translation with a turn is split into pieces so that the arc of
  constant twist deviates from the planned straight line by at most ``max_deviation``.
- Each motion has a trapezoidal (or triangular) profile under the robot's ``limits``.
- Forward kinematics: wheel travels -> twist (least squares, exact for three omni wheels and
  for two differential wheels) -> pose by the SE(2) exponential; :func:`odometry` chains it
  over samples of the drives' actual positions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core.world.angles import diff as angle_diff, wrap as wrap_angle
from core.world.model import DIFFERENTIAL, Drive, Limits, Path, Pose, Project, Robot
from core.drive.simulation import motion_segments

from canopen import cia402 as _402   # the CiA 402 numbers live in one place
from canopen.script import comment_text

#: the controlwords of the synchronised moves (RPDO1 at SYNC; the per-drive setup goes through
#: the CiA 402 master, canopen.cia402.Cia402Master and the script's Drive* commands)
CW_ENABLE = _402.CW_ENABLE
#: enable operation + bit 4 "new set-point" (absolute; bit 5 = 0: a set-point that comes while
#: the drive still moves starts when the move ends)
CW_NEW_SET_POINT = _402.CW_ENABLE | _402.CW_NEW_SET_POINT
MODE_PROFILE_POSITION = _402.MODE_PROFILE_POSITION
HOMING_CURRENT_POSITION = 35   # CiA 402 homing on the current position (37 in newer editions)


class DriveError(ValueError):
    """The robot or path cannot be turned into drive commands (message says why)."""


# ---------------------------------------------------------------------------------------- kinematics
def rolling_direction(drive: Drive, kinematics: str) -> tuple[float, float]:
    if kinematics == DIFFERENTIAL:
        return (1.0, 0.0)
    return (-math.sin(drive.angle), math.cos(drive.angle))


def jacobian(robot: Robot) -> np.ndarray:
    """(n_drives, 3) matrix: wheel surface speeds [m/s] = J @ (vx, vy, w) (robot frame)."""
    rows = []
    for d in robot.drives:
        x, y = d.distance * math.cos(d.angle), d.distance * math.sin(d.angle)
        dx, dy = rolling_direction(d, robot.kinematics.type)
        rows.append((dx, dy, dy * x - dx * y))
    return np.array(rows, dtype=float).reshape(-1, 3)


def check_robot(robot: Robot) -> None:
    """Raise DriveError unless the drives can realise the robot's kinematics."""
    n = len(robot.drives)
    if robot.kinematics.type == DIFFERENTIAL:
        if n != 2:
            raise DriveError(f"a differential robot needs 2 drives, robot.xml has {n}")
        if np.linalg.matrix_rank(jacobian(robot)[:, [0, 2]]) < 2:
            raise DriveError("the two differential drives must sit on different sides of the centre")
    else:
        if n < 3:
            raise DriveError(f"an omnidirectional robot needs at least 3 drives, robot.xml has {n}")
        if np.linalg.matrix_rank(jacobian(robot)) < 3:
            raise DriveError("the omnidirectional drives' wheel angles do not span x, y and rotation")
    nodes = [d.node for d in robot.drives]
    if len(set(nodes)) != len(nodes):
        raise DriveError(f"two drives share a node id: {nodes}")


def inverse_kinematics(robot: Robot, twist) -> np.ndarray:
    """Wheel surface speeds (or travels) [m] for a robot-frame twist (vx, vy, w)."""
    return jacobian(robot) @ np.asarray(twist, dtype=float)


def forward_kinematics(robot: Robot, wheel) -> np.ndarray:
    """Robot-frame twist (vx, vy, w) from wheel surface speeds (or travels): least squares."""
    J = jacobian(robot)
    return np.linalg.lstsq(J, np.asarray(wheel, dtype=float), rcond=None)[0]


def se2_log(a: Pose, b: Pose) -> tuple[float, float, float]:
    """The constant body twist (per unit time) that takes pose ``a`` to pose ``b``."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    dx, dy = b.x - a.x, b.y - a.y
    lx, ly = c * dx + s * dy, -s * dx + c * dy          # b in a's frame
    th = angle_diff(a.theta, b.theta)
    if abs(th) < 1e-9:
        return (lx, ly, th)
    sa, ca = math.sin(th), math.cos(th)
    # V = 1/th [[sin, -(1-cos)], [1-cos, sin]]; solve V v = l
    v11, v12, v21, v22 = sa / th, -(1 - ca) / th, (1 - ca) / th, sa / th
    det = v11 * v22 - v12 * v21
    return ((v22 * lx - v12 * ly) / det, (-v21 * lx + v11 * ly) / det, th)


def se2_exp(a: Pose, twist) -> Pose:
    """Pose after moving from ``a`` with the constant body ``twist`` for unit time."""
    vx, vy, w = (float(t) for t in twist)
    if abs(w) < 1e-9:
        lx, ly = vx, vy
    else:
        sa, ca = math.sin(w), math.cos(w)
        lx = (sa * vx - (1 - ca) * vy) / w
        ly = ((1 - ca) * vx + sa * vy) / w
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(a.x + c * lx - s * ly, a.y + s * lx + c * ly, wrap_angle(a.theta + w))


def arc_deviation(a: Pose, b: Pose) -> float:
    """Largest distance between the constant-twist arc from a to b and the straight line."""
    vx, vy, w = se2_log(a, b)
    if abs(w) < 1e-9:
        return 0.0
    chord = a.distance(b)
    half = abs(w) / 2
    if chord < 1e-12:
        return 0.0
    r = chord / (2 * math.sin(half)) if math.sin(half) > 1e-12 else float("inf")
    return r * (1 - math.cos(half))


# ---------------------------------------------------------------------------------------- profiles
@dataclass(frozen=True)
class Profile:
    """A trapezoidal profile of the normalised progress s in [0, 1]: peak rate ``v`` [1/s],
    acceleration ``a`` [1/s²], acceleration time ``t_acc`` and total ``duration`` [s]."""

    v: float
    a: float
    t_acc: float
    duration: float

    @classmethod
    def fit(cls, v_max: float, a_max: float) -> "Profile":
        """Fastest rest-to-rest profile over s = 0 ... 1 with |s'| <= v_max, |s''| <= a_max."""
        if v_max <= 0 or a_max <= 0 or math.isinf(v_max) and math.isinf(a_max):
            return cls(0.0, 0.0, 0.0, 0.0)
        if v_max * v_max / a_max >= 1.0:           # triangular: never reaches v_max
            t = math.sqrt(1.0 / a_max)
            return cls(a_max * t, a_max, t, 2 * t)
        t_acc = v_max / a_max
        return cls(v_max, a_max, t_acc, t_acc + 1.0 / v_max)

    def time_at(self, s: float) -> float:
        """The inverse of :meth:`s`: when the progress reaches ``s`` (0 ... 1)."""
        if self.duration <= 0:
            return 0.0
        s = min(max(s, 0.0), 1.0)
        ta, d = self.t_acc, self.duration
        s_acc = 0.5 * self.a * ta * ta
        if s < s_acc:
            return math.sqrt(2.0 * s / self.a)
        if s <= 1.0 - s_acc:
            return ta + (s - s_acc) / self.v
        return d - math.sqrt(max(0.0, 2.0 * (1.0 - s) / self.a))

    def s(self, t: float) -> float:
        if self.duration <= 0:
            return 1.0
        t = min(max(t, 0.0), self.duration)
        ta, d = self.t_acc, self.duration
        if t < ta:
            return 0.5 * self.a * t * t
        if t <= d - ta:
            return 0.5 * self.a * ta * ta + self.v * (t - ta)
        r = d - t
        return 1.0 - 0.5 * self.a * r * r


@dataclass
class Motion:
    """One set-point for every drive: from ``start`` to ``end`` with a constant twist."""

    index: int
    start: Pose
    end: Pose
    segment: int                  # the path configuration this motion leaves
    kind: str                     # "move", "turn" or "move+turn"
    twist: tuple[float, float, float]
    profile: Profile
    t0: float = 0.0               # start time [s] in the whole trajectory
    travel: list[float] = field(default_factory=list)        # wheel travel [m]
    targets: list[int] = field(default_factory=list)         # absolute target [counts] after the motion
    velocity: list[int] = field(default_factory=list)        # profile velocity [counts/s]
    acceleration: list[int] = field(default_factory=list)    # profile acceleration [counts/s²]

    @property
    def duration(self) -> float:
        return self.profile.duration


@dataclass
class DriveTrajectory:
    """A time-parametrised path with the set-points of every drive."""

    robot: Robot
    start: Pose
    start_counts: list[int]
    motions: list[Motion]

    @property
    def duration(self) -> float:
        return sum(m.duration for m in self.motions)

    @property
    def nodes(self) -> list[int]:
        return [d.node for d in self.robot.drives]

    def final_counts(self) -> list[int]:
        return list(self.motions[-1].targets) if self.motions else list(self.start_counts)

    def pose_at(self, t: float) -> Pose:
        """Where the robot is after ``t`` seconds (the planned motion)."""
        elapsed = 0.0
        for m in self.motions:
            if t <= elapsed + m.duration:
                s = m.profile.s(t - elapsed)
                return se2_exp(m.start, tuple(s * c for c in m.twist))
            elapsed += m.duration
        return self.motions[-1].end if self.motions else self.start

    def counts_at(self, t: float) -> list[float]:
        """Every drive's planned position [counts] after ``t`` seconds."""
        prev = list(self.start_counts)
        elapsed = 0.0
        for m in self.motions:
            if t <= elapsed + m.duration:
                s = m.profile.s(t - elapsed)
                return [p + s * (q - p) for p, q in zip(prev, m.targets)]
            elapsed += m.duration
            prev = m.targets
        return [float(c) for c in prev]


def counts_per_metre(drive: Drive) -> float:
    return drive.counts_per_rev / (2 * math.pi * drive.radius)


def _limits(robot: Robot) -> Limits:
    return robot.limits or Limits()


def _pieces(a: Pose, b: Pose, differential: bool, max_deviation: float) -> list[tuple[Pose, Pose]]:
    """Split a translation with a turn so that the arcs stay within ``max_deviation``."""
    if differential or arc_deviation(a, b) <= max_deviation:
        return [(a, b)]
    th = angle_diff(a.theta, b.theta)
    n = 2
    while True:
        step = Pose(a.x + (b.x - a.x) / n, a.y + (b.y - a.y) / n, a.theta + th / n)
        if arc_deviation(a, step) <= max_deviation or n > 1000:
            break
        n += 1
    out = []
    prev = a
    for k in range(1, n + 1):
        nxt = b if k == n else Pose(a.x + (b.x - a.x) * k / n, a.y + (b.y - a.y) * k / n,
                                    wrap_angle(a.theta + th * k / n))
        out.append((prev, nxt))
        prev = nxt
    return out


@dataclass
class TimedPiece:
    """One piece of the time-parametrised path: a constant twist under one profile."""

    motion: int                   # index into ``motion_segments(path, kinematics)``
    segment: int                  # the path configuration it leaves
    start: Pose
    end: Pose
    twist: tuple[float, float, float]
    profile: Profile
    t0: float                     # start time [s]
    u0: float                     # the part of its motion it covers: u0 ... u1 (0 ... 1)
    u1: float

    @property
    def duration(self) -> float:
        return self.profile.duration


def time_parametrise(robot: Robot, path: Path, *, kinematics: str | None = None, max_deviation: float = 0.01,
                     time_scale: float = 1.0) -> list[TimedPiece]:
    """The path's motions cut into constant-twist pieces, each with the fastest rest-to-rest
    profile under ``robot.limits`` (the timing the drives run and the studio plays back)."""
    lim = _limits(robot)
    kin = kinematics or robot.kinematics.type
    differential = kin == DIFFERENTIAL
    out: list[TimedPiece] = []
    t = 0.0
    for m, (a, b, seg) in enumerate(motion_segments(path, kin)):
        pieces = _pieces(a, b, differential, max_deviation)
        for j, (pa, pb) in enumerate(pieces):
            twist = se2_log(pa, pb)
            length = math.hypot(twist[0], twist[1])          # arc length of the constant twist
            turn = abs(twist[2])
            if length < 1e-9 and turn < 1e-9:
                continue
            v_max = min(lim.max_velocity / length if length > 1e-9 else math.inf,
                        lim.max_angular_velocity / turn if turn > 1e-9 else math.inf)
            a_max = min(lim.max_acceleration / length if length > 1e-9 else math.inf,
                        lim.max_angular_acceleration / turn if turn > 1e-9 else math.inf)
            prof = Profile.fit(v_max * time_scale, a_max * time_scale * time_scale)
            out.append(TimedPiece(m, seg, pa, pb, twist, prof, t, j / len(pieces), (j + 1) / len(pieces)))
            t += prof.duration
    return out


def plan_drives(robot: Robot, path: Path, *, start_counts: list[int] | None = None,
                max_deviation: float = 0.01, time_scale: float = 1.0) -> DriveTrajectory:
    """Time-parametrise ``path`` under ``robot.limits`` and compute every drive's set-points.

    ``time_scale`` > 1 runs the same geometric motion that many times faster (velocities times
    k, accelerations times k²): for simulation only.
    """
    check_robot(robot)
    if path is None or len(path.configurations) < 1:
        raise DriveError("the path has no configurations")
    if time_scale <= 0:
        raise DriveError("time scale must be positive")
    cpm = [counts_per_metre(d) for d in robot.drives]
    counts0 = list(start_counts) if start_counts is not None else [0] * len(robot.drives)
    if len(counts0) != len(robot.drives):
        raise DriveError(f"{len(counts0)} start positions for {len(robot.drives)} drives")
    exact = [float(c) for c in counts0]        # unrounded cumulative positions
    current = list(counts0)
    motions: list[Motion] = []
    for piece in time_parametrise(robot, path, max_deviation=max_deviation, time_scale=time_scale):
        twist, prof = piece.twist, piece.profile
        length, turn = math.hypot(twist[0], twist[1]), abs(twist[2])
        travel = list(inverse_kinematics(robot, twist))
        targets, vel, acc = [], [], []
        for i in range(len(robot.drives)):
            exact[i] += travel[i] * cpm[i]
            target = int(round(exact[i]))
            delta = abs(target - current[i])
            targets.append(target)
            vel.append(max(1, int(round(prof.v * delta))))
            acc.append(max(1, int(round(prof.a * delta))))
        kind = "turn" if length < 1e-9 else ("move" if turn < 1e-9 else "move+turn")
        motions.append(Motion(len(motions), piece.start, piece.end, piece.segment, kind, twist, prof, piece.t0,
                              travel, targets, vel, acc))
        current = targets
    return DriveTrajectory(robot, path.configurations[0], list(counts0), motions)


# ---------------------------------------------------------------------------------------- odometry
def pose_from_counts(robot: Robot, start: Pose, before: list[float], after: list[float]) -> Pose:
    """The pose after the drives moved from ``before`` to ``after`` [counts] proportionally."""
    travel = [(q - p) / counts_per_metre(d) for p, q, d in zip(before, after, robot.drives)]
    return se2_exp(start, forward_kinematics(robot, travel))


def odometry(robot: Robot, start: Pose, samples: list[list[float]]) -> list[Pose]:
    """Poses along a sequence of the drives' actual positions [counts] (the first sample is at
    ``start``).  Between two samples the wheels are taken to move proportionally, which is exact
    when the samples are the ends of the motions (and close for dense samples)."""
    poses = [start]
    for before, after in zip(samples, samples[1:]):
        poses.append(pose_from_counts(robot, poses[-1], before, after))
    return poses


def odometry_path(robot: Robot, start: Pose, samples: list[list[float]]) -> Path:
    """:func:`odometry` as a Path (for the studio to show beside the planned one)."""
    return Path(configurations=odometry(robot, start, samples), robot=robot.name,
                kinematics=robot.kinematics.type, planner="odometry")


# ---------------------------------------------------------------------------------------- script export
def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f}"


#: the shortest time-out of an exported script's wait for target reached [ms]
MIN_WAIT_MS = 2000


def export_script(project: Project, path: Path | None = None, *, bus: str = "virtual:robot",
                  bitrate: str = "500k", time_scale: float = 1.0, max_deviation: float = 0.01,
                  verify: bool = True, home: bool = True, heartbeat_ms: int = 100, window_m: float = 0.001,
                  window_time_ms: int = 10, timeout_factor: float = 4.0, margin_ms: int = 5000) -> str:
    """The CANopen script (``.cos``) that drives the robot along ``path`` (default: the
    project's path).

    For each drive: heartbeat on, NMT start, RPDO1 (controlword) made synchronous, then the
    CiA 402 commands of the script language (``canopen.cia402.Cia402Master``): ``DriveEnable``
    (a fault is reset first, then the state machine to *Operation enabled*), ``DriveHoming``
    (with ``home``) and ``DriveMode profile-position`` (waits until 6061h shows it).  The
    synchronised moves stay on PDO + SYNC (``DriveMove`` moves one axis at a time).  For each motion: target
    position (607Ah), profile velocity (6081h), acceleration and deceleration (6083h/6084h) by
    SDO; the controlword with the *new set-point* bit by RPDO1 to every drive; one SYNC starts
    them all together and the new set-point bit is cleared with the next SYNC.  Then the script
    waits for the drives, not the clock: ``DriveWaitTarget`` (statusword bit 10, *target
    reached*, which a drive sets when it stands within its position window 6067h for the window
    time 6068h, both written at the start: ``window_m`` of wheel travel, ``window_time_ms``) with
    a time-out derived from the motion's profile (``timeout_factor`` times its duration plus
    ``margin_ms``, at least MIN_WAIT_MS: a drive may be slower than demanded, a real one limited
    by its own maximum velocity or current, a simulated one on a loaded machine); then each drive's actual position (6064h) is checked to be
    within the window of the target (``expect T within W``, when ``verify``).
    Positions are absolute encoder counts; with ``home`` (default) each
    drive is first homed on its current position (homing method 35, offset 0), so the robot's
    start pose is position 0 of every drive.
    """
    path = path if path is not None else project.path
    if path is None:
        raise DriveError("the project has no path: plan one first (mrs plan PROJECT --out PATH.xml)")
    robot = project.robot
    traj = plan_drives(robot, path, max_deviation=max_deviation, time_scale=time_scale)
    nodes = traj.nodes
    if window_m <= 0 or timeout_factor < 1:
        raise DriveError("the position window must be positive and the time-out factor at least 1")
    windows = {d.node: max(1, int(round(window_m * counts_per_metre(d)))) for d in robot.drives}
    # names come from the project file: a newline in one must not end a comment (issue 15)
    names = ", ".join(f"{d.node} ({comment_text(d.name)})" if d.name else str(d.node) for d in robot.drives)
    L = [f"# generated by Mobile Robot Studio from project {comment_text(repr(project.name))}",
         f"# {robot.kinematics.type} robot, drives {names}",
         f"# path: {len(path.configurations)} configurations, {path.length():.3f} m;"
         f" {len(traj.motions)} motions, {traj.duration:.2f} s"
         + (f" (time scale {time_scale:g}: for simulation)" if time_scale != 1 else ""),
         f"# start x={path.configurations[0].x:g} y={path.configurations[0].y:g} "
         f"theta={_deg(path.configurations[0].theta)}; goal x={path.configurations[-1].x:g} "
         f"y={path.configurations[-1].y:g} theta={_deg(path.configurations[-1].theta)}",
         "# positions are absolute encoder counts; " + ("every drive is homed at the start pose (position 0)" if home else "the drives must be at position 0 at the start pose"),
         "",
         f"Open {bus}",
         f"Init {bitrate}",
         ""]
    for d in robot.drives:
        n = d.node
        L += [f"# drive {n}{' (' + comment_text(d.name) + ')' if d.name else ''}: to Operation enabled in profile position mode",
              f"SdoWrite {n} 0x1017 0 u16 {heartbeat_ms}        // heartbeat producer time [ms]",
              f"StartRemoteNode {n}",
              f"WaitState {n} operational 2000",
              f"SdoWrite {n} 0x1400 2 u8 1          // RPDO1 (controlword) synchronous: taken at SYNC",
              f"SdoWrite {n} 0x6067 0 u32 {windows[n]}         // position window [counts]: target reached within it",
              f"SdoWrite {n} 0x6068 0 u16 {window_time_ms}         // position window time [ms]",
              f"DriveEnable {n}                     // CiA 402: a fault is reset, then to Operation enabled"]
        if home:
            L += [f"SdoWrite {n} 0x607C 0 i32 0         // home offset: the start pose is position 0",
                  f"DriveHoming {n} method {HOMING_CURRENT_POSITION}          // homing on the current position"]
        L += [f"DriveMode {n} profile-position      // waits until 6061h shows it",
              f"SdoRead  {n} 0x6064 0 i32" + (" expect 0" if home else "") + "          // position at the start",
              ""]
    lo, hi = CW_NEW_SET_POINT & 0xFF, CW_NEW_SET_POINT >> 8
    elo, ehi = CW_ENABLE & 0xFF, CW_ENABLE >> 8
    for m in traj.motions:
        timeout_ms = max(MIN_WAIT_MS, int(math.ceil(m.duration * 1000 * timeout_factor)) + margin_ms)
        L.append(f"# motion {m.index + 1}/{len(traj.motions)} ({m.kind}, path segment {m.segment + 1}): "
                 f"to x={m.end.x:.4f} y={m.end.y:.4f} theta={_deg(m.end.theta)} in {m.duration:.3f} s")
        for i, n in enumerate(nodes):
            L += [f"SdoWrite {n} 0x607A 0 i32 {m.targets[i]}",
                  f"SdoWrite {n} 0x6081 0 u32 {m.velocity[i]}",
                  f"SdoWrite {n} 0x6083 0 u32 {m.acceleration[i]}",
                  f"SdoWrite {n} 0x6084 0 u32 {m.acceleration[i]}"]
        for n in nodes:
            L.append(f"PdoWrite {n} 1 0x{lo:02X} 0x{hi:02X}            // controlword: new set-point (at SYNC)")
        L.append("Sync                                // all drives start together")
        for n in nodes:
            L.append(f"PdoWrite {n} 1 0x{elo:02X} 0x{ehi:02X}            // controlword: clear new set-point")
        L.append("Sync")
        for i, n in enumerate(nodes):
            L.append(f"DriveWaitTarget {n} {timeout_ms}         // statusword bit 10: within the position window")
            L.append(f"SdoRead  {n} 0x6064 0 i32" + (f" expect {m.targets[i]} within {windows[n]}" if verify else ""))
        L.append("")
    L += ["# at the goal: the drives stay in Operation enabled and hold their positions", "Close", ""]
    return "\n".join(L)


def positions_from_run(run, nodes: list[int]) -> list[list[int]]:
    """The drives' actual positions read by an exported script's ``SdoRead NODE 0x6064`` steps,
    grouped into one sample per motion end (the first sample: the start).  Taken from the
    steps' compiled commands (``StepResult.command``): the script text is not parsed again."""
    per: dict[int, list[int]] = {n: [] for n in nodes}
    for r in run.results:
        cmd = getattr(r, "command", None)
        if r.value is None or cmd is None or cmd.name != "SdoRead":
            continue
        node, index = cmd.args[0], cmd.args[1]
        if index == 0x6064 and node in per:
            per[node].append(int(r.value))
    count = min(len(v) for v in per.values()) if per else 0
    return [[per[n][k] for n in nodes] for k in range(count)]
