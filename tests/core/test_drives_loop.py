"""Closing the loop in simulation: for each sample project's planned path, the exported script
compiles, runs against simulated drives, and the pose recovered from the drives' actual
positions matches the goal within 1 cm and 1 degree."""
from __future__ import annotations

import itertools
import math
import os
import pathlib
import re

import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
# tests/canopen (no __init__.py) would shadow the canopen package when tests/ is on sys.path
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import pytest  # noqa: E402

from canopen import CanOpenServer
from canopen.devices import OPERATION_ENABLED, SimulatedRobot
from canopen.script import CommandParser
from core.drive.drives import export_script, odometry, plan_drives, positions_from_run
from core.world.geometry import angle_diff
from core.world.model import Path, Pose
from core.world.project import read_project

SAMPLES = ["room", "maze", "narrow", "differential"]
_n = itertools.count()
TIME_SCALE = 40          # the same geometric motion, 40 times faster (simulation only)


def planned_path(project):
    """The project's path, else one planned with core.planning (fixed seed), else a hand-made one."""
    if project.path is not None and len(project.path) >= 2:
        return project.path
    try:
        from core.planning import PLANNERS, path_is_valid, plan, rrpc
        from core.planning.base import PlanningProblem
    except ImportError:  # pragma: no cover - the planner is part of the product
        r = project.robot
        return Path([r.start, r.goal])
    problem = PlanningProblem.from_project(project, seed=3, timeout=1e9, max_iterations=50_000)  # bounded by iterations
    result = plan(problem, "rrt-connect" if "rrt-connect" in PLANNERS else "rrt")
    assert result.found, result.stop_reason
    path = rrpc(problem, result.path, seed=3).path
    assert path_is_valid(project.world, project.robot, path)
    return path


_CHECK = re.compile(r"SdoRead\s+(\d+)\s+0x6064\s+0\s+i32\s+expect\s+(-?\d+)", re.IGNORECASE)


def _until_reached(sim, wait_until):
    """A progress callback that holds a position check until the simulated drive got there: the
    drives run in real time on a shared machine, so a slow tick must not fail the geometry test
    (the time-outs are checked in simulated time by test_the_wait_covers_every_motion_of_a_slower_drive)."""
    def progress(ev):
        m = _CHECK.match(ev.text) if ev.kind == "start" else None
        if m:
            drive, target = sim[int(m.group(1))], int(m.group(2))
            wait_until(lambda: drive.position == target)
    return progress


@pytest.mark.parametrize("name", ["room", "differential"])
def test_the_wait_covers_every_motion_of_a_slower_drive(name):
    """In simulated time (manual mode, no bus), drives that reach only half the demanded velocity
    arrive at each motion's target (target reached: within the position window) within the
    time-out of the exported script's DriveWaitTarget for that motion."""
    from canopen import datatypes as dt
    from canopen.devices import SimulatedDrive

    project = read_project(ROOT / "projects" / f"{name}.mrp")
    robot = project.robot
    s, g = robot.start, robot.goal
    path = Path([s, Pose((s.x + g.x) / 2, s.y + 0.7, 1.2), g])
    traj = plan_drives(robot, path)
    text = export_script(project, path)
    assert "Sleep" not in text
    first = robot.drives[0].node
    waits = [int(line.split()[2]) for line in text.splitlines() if line.startswith(f"DriveWaitTarget {first} ")]
    assert len(waits) == len(traj.motions)
    drives = [SimulatedDrive(d.node, channel=f"unused-{name}", time_mode="manual", speed=0.5) for d in robot.drives]

    def write(drive, index, value, dtype):
        drive.write_object(drive.od.get(index, 0), dt.encode(dtype, value))

    for d in drives:
        for cw in (0x06, 0x07, 0x0F):
            write(d, 0x6040, cw, dt.UNSIGNED16)
        write(d, 0x6060, 1, dt.INTEGER8)
    for m, wait_ms in zip(traj.motions, waits):
        for i, d in enumerate(drives):
            write(d, 0x607A, m.targets[i], dt.INTEGER32)
            write(d, 0x6081, m.velocity[i], dt.UNSIGNED32)
            write(d, 0x6083, m.acceleration[i], dt.UNSIGNED32)
            write(d, 0x6084, m.acceleration[i], dt.UNSIGNED32)
            write(d, 0x6040, 0x1F, dt.UNSIGNED16)
        for d in drives:
            write(d, 0x6040, 0x0F, dt.UNSIGNED16)
            used = d.run_until(lambda d: d.target_reached, max_time=wait_ms / 1000.0, step=0.005)
            assert used > m.duration            # half the speed: later than the profile says
        assert [d.position for d in drives] == m.targets


@pytest.mark.parametrize("name", SAMPLES)
def test_export_run_and_recover_the_goal(name, wait_until):
    project = read_project(ROOT / "projects" / f"{name}.mrp")
    robot = project.robot
    path = planned_path(project)
    assert path.configurations[-1].distance(robot.goal) < 1e-6
    text = export_script(project, path, time_scale=TIME_SCALE, margin_ms=60)
    nodes = [d.node for d in robot.drives]
    channel = f"loop-{os.getpid()}-{next(_n)}"
    server = CanOpenServer(sdo_timeout=30.0)  # a time-out that only a broken bus reaches
    try:
        with SimulatedRobot(nodes, channel=channel) as sim:
            parser = CommandParser(server, redirect_open=("virtual", channel))
            parser.set_source(text)
            assert parser.compile() == []
            run = parser.execute(progress=_until_reached(sim, wait_until))
            assert run.completed and all(r.ok for r in run.results)
            assert all(sim[n].state == OPERATION_ENABLED for n in nodes)
            final = [sim[n].position for n in nodes]
    finally:
        server.close()
    traj = plan_drives(robot, path, time_scale=TIME_SCALE)
    assert final == traj.final_counts()
    # the drives' actual positions as the script read them after every motion
    samples = positions_from_run(run, nodes)
    assert len(samples) == len(traj.motions) + 1 and samples[-1] == final
    pose = odometry(robot, robot.start, samples)[-1]
    goal = robot.goal
    assert math.hypot(pose.x - goal.x, pose.y - goal.y) < 0.01
    assert abs(math.degrees(angle_diff(pose.theta, goal.theta))) < 1.0


def _on_a_simulated_clock(sim, nodes, wait_until, motions):
    """A progress callback for drives in manual time: when the script starts waiting for the
    first drive's target (DriveWaitTarget), once every drive has taken the set-point and the
    cleared bit the two SYNCs before it carried (position demand 6062h = the motion's target,
    statusword bit 12 off again), advance every drive by the motion's time.  The drives'
    positions then depend on the script alone, never on the machine's speed."""
    from canopen.cia402 import SW_BIT12

    k = itertools.count()

    def progress(ev):
        if ev.kind == "start" and ev.command.name == "DriveWaitTarget" and ev.command.args[0] == nodes[0]:
            m = motions[next(k)]
            assert wait_until(lambda: all(sim[n]["Position demand value"] == t and not sim[n].statusword & SW_BIT12
                                          for n, t in zip(nodes, m.targets)))
            sim.advance(m.duration * 1.02 + 0.002)
    return progress


def _run_exported(text, sim, channel, nodes, wait_until, motions, cancel=None, at_motion=None):
    server = CanOpenServer(sdo_timeout=30.0)
    try:
        parser = CommandParser(server, redirect_open=("virtual", channel))
        parser.set_source(text)
        assert parser.compile() == []
        clock = _on_a_simulated_clock(sim, nodes, wait_until, motions)
        seen = itertools.count()

        def progress(ev):
            if cancel is not None and ev.kind == "start" and ev.command.name == "DriveWaitTarget" \
                    and ev.command.args[0] == nodes[0] and next(seen) == at_motion:
                m = motions[at_motion]
                assert wait_until(lambda: all(sim[n]["Position demand value"] == t for n, t in zip(nodes, m.targets)))
                sim.advance(m.duration / 2)      # half the motion's time, then Stop
                cancel.set()
                return
            clock(ev)
        return parser.execute(progress=progress, cancel=cancel)
    finally:
        server.close()


@pytest.mark.parametrize("name", SAMPLES)
def test_exported_script_on_a_simulated_clock(name, wait_until):
    """The exported script, its CiA 402 setup (DriveEnable, DriveHoming, DriveMode) included, runs
    on drives whose axes move only when the script waits for them: every motion's ``expect`` holds and the
    drives end exactly at the planned counts.  A drive in fault at the start is reset by
    DriveEnable."""
    from canopen.devices import FAULT

    project = read_project(ROOT / "projects" / f"{name}.mrp")
    robot = project.robot
    path = planned_path(project)
    text = export_script(project, path, time_scale=TIME_SCALE, margin_ms=5)
    nodes = [d.node for d in robot.drives]
    channel = f"loop-clock-{os.getpid()}-{next(_n)}"
    with SimulatedRobot(nodes, channel=channel, time_mode="manual") as sim:
        sim[nodes[0]].inject_fault(0x2310)
        assert sim[nodes[0]].state == FAULT
        run = _run_exported(text, sim, channel, nodes, wait_until, plan_drives(robot, path, time_scale=TIME_SCALE).motions)
        assert run.completed and all(r.ok for r in run.results)
        assert all(sim[n].state == OPERATION_ENABLED for n in nodes)
        final = [sim[n].position for n in nodes]
    traj = plan_drives(robot, path, time_scale=TIME_SCALE)
    assert final == traj.final_counts()
    samples = positions_from_run(run, nodes)
    assert samples == [traj.start_counts] + [m.targets for m in traj.motions]


def test_a_stopped_run_can_be_run_again(wait_until):
    """Stop in the middle of the exported script: the runner quick-stops the drives; the same
    script then runs again from where the robot stands (homed there) to the planned counts."""
    import threading

    from canopen.devices import QUICK_STOP_ACTIVE, SWITCH_ON_DISABLED

    project = read_project(ROOT / "projects" / "room.mrp")
    robot = project.robot
    path = planned_path(project)
    text = export_script(project, path, time_scale=TIME_SCALE, margin_ms=5)
    motions = plan_drives(robot, path, time_scale=TIME_SCALE).motions
    nodes = [d.node for d in robot.drives]
    channel = f"loop-stop-{os.getpid()}-{next(_n)}"
    with SimulatedRobot(nodes, channel=channel, time_mode="manual") as sim:
        stopped = _run_exported(text, sim, channel, nodes, wait_until, motions, threading.Event(), 1)
        assert stopped.cancelled and stopped.stopped == nodes
        assert all(sim[n].state == QUICK_STOP_ACTIVE for n in nodes)
        assert any(sim[n].velocity != 0 for n in nodes)          # stopped in the middle of a motion
        for _ in range(1000):             # the drives ramp down; quick stop option 2: then Switch on disabled
            if all(sim[n].state == SWITCH_ON_DISABLED for n in nodes):
                break
            sim.advance(0.01)
        assert all(sim[n].state == SWITCH_ON_DISABLED and sim[n].velocity == 0 for n in nodes)
        motion2 = plan_drives(robot, path, time_scale=TIME_SCALE).motions[1].targets
        assert [sim[n].position for n in nodes] != motion2
        run = _run_exported(text, sim, channel, nodes, wait_until, motions)
        assert run.completed
        final = [sim[n].position for n in nodes]
    assert final == plan_drives(robot, path, time_scale=TIME_SCALE).final_counts()
