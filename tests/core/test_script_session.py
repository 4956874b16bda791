"""core.session.script_session.ScriptSession, headless: the run, its events, the live pose,
the odometry and the quick stop on every failure, on simulated drives and on a bus."""
from __future__ import annotations

import itertools
import os
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:  # tests/canopen must not shadow our canopen package
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import pytest  # noqa: E402

from canopen.devices import SimulatedRobot  # noqa: E402
from canopen.script import CommandParser  # noqa: E402
from core.drive.drives import export_script  # noqa: E402
from core.drive.playback import distance_to_path  # noqa: E402
from core.session.script_session import ScriptSession  # noqa: E402
from core.world.model import Path as RobotPath  # noqa: E402
from core.world.model import Pose  # noqa: E402
from core.world.project import read_project  # noqa: E402

T = 120.0
GOAL = Pose(3.0, 1.4, 0.4)
_channels = itertools.count()


@pytest.fixture
def project():
    p = read_project(ROOT / "projects" / "room.mrp")
    r = p.robot
    p.path = RobotPath([r.start, Pose(2.0, 1.2, 0.2), GOAL])
    return p


class Recorder:
    def __init__(self):
        self.events = []

    def __call__(self, kind, data):
        self.events.append((kind, data))

    def kinds(self, kind):
        return [d for k, d in self.events if k == kind]


def compiled(parser: CommandParser, text: str) -> CommandParser:
    parser.set_source(text)
    assert parser.compile() == []
    return parser


def run_to_end(session: ScriptSession, rec: Recorder, wait_until):
    """Poll the live pose as the studio's timer does until the run has finished."""
    assert wait_until(lambda: (session.poll_live(), rec.kinds("finished"))[1], timeout=T)
    session.end_live()
    return rec.kinds("finished")[0]


@pytest.fixture
def bus_drives(project):
    """The robot's drives on a virtual channel of their own: the session sees a bus."""
    channel = f"session-bus-{next(_channels)}"
    robot = SimulatedRobot([d.node for d in project.robot.drives], interface="virtual", channel=channel).start()
    yield channel, robot
    robot.stop()


@pytest.mark.parametrize("target", ["simulated", "child", "bus"])
def test_a_generated_script_runs_with_live_pose_and_odometry(project, target, request, wait_until):
    """``child``: the simulated drives in a child process (the studio's way), reached over loopback."""
    rec = Recorder()
    session = ScriptSession(project.robot, project.path, on_event=rec, drives_in_child=target == "child")
    nodes = [d.node for d in project.robot.drives]
    try:
        if target in ("simulated", "child"):
            parser = session.parser(simulated_nodes=nodes)
            drives = session.simulated_robot
        else:
            channel, drives = request.getfixturevalue("bus_drives")
            parser = session.parser(redirect_open=("virtual", channel))
            assert session.simulated_robot is None
        compiled(parser, export_script(project, time_scale=3, margin_ms=500))
        session.start(parser)
        assert session.live_active()
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "completed", outcome.message
        # events: live-started first, a start and an ok per step, finished last of the run's
        kinds = [k for k, _ in rec.events]
        run_kinds = [k for k in kinds if k != "live-pose"]
        assert kinds[0] == "live-started" and run_kinds[-1] == "finished" and kinds.count("finished") == 1
        steps = rec.kinds("step")
        assert [e.kind for e in steps].count("ok") == len(parser.commands) == len(outcome.run.results)
        # the live pose: from the homed start to where the drives stand, each with its deviation
        poses = rec.kinds("live-pose")
        assert len(session.live_track) >= 10
        assert session.live_track[0].as_tuple() == pytest.approx(project.robot.start.as_tuple())
        # where the drives stand (on a bus: interpolated between the last frames' instants)
        assert session.live_counts == pytest.approx(drives.positions(nodes), abs=50 if target == "bus" else 0)
        for p, dev in poses:
            assert dev == pytest.approx(distance_to_path(project.path, p.x, p.y))
        assert session.live_deviation_max == pytest.approx(max(d for _, d in poses))
        last = session.live_track[-1]
        assert math.hypot(last.x - GOAL.x, last.y - GOAL.y) < 0.02
        # the odometry from the positions the script read
        assert not outcome.odometry_error
        assert outcome.goal == GOAL and outcome.final_error < 0.02
        assert outcome.odometry_path.configurations == outcome.odometry
        assert len(outcome.odometry) >= 3
    finally:
        session.close()
    assert session.simulated_robot is None and not session.server.is_open


def test_a_failing_step_quick_stops_the_drive_it_set_moving(wait_until):
    rec = Recorder()
    session = ScriptSession(on_event=rec)
    try:
        parser = compiled(session.parser(simulated_nodes=[1]),
                          "Open virtual:robot\nDriveEnable 1\nDriveVelocity 1 5000\nSdoRead 1 0x1000 0 u32 expect 0\n")
        drive = session.simulated_robot[1]
        session.start(parser)
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "failed" and outcome.line == 4 and "expect" in outcome.message
        assert outcome.stopped == [1] and outcome.stop_failures == []
        assert wait_until(lambda: drive.velocity == 0, timeout=T)
        assert (drive.controlword & 0x06) == 0x02      # the quick stop command
        assert any(e.kind == "quick-stop" for e in rec.kinds("step"))
        # no robot: no live pose, no odometry
        assert rec.kinds("live-started") == [] and outcome.odometry is None
    finally:
        session.close()


@pytest.mark.parametrize("stop_drives", [True, False])
def test_stop_cancels_the_run_and_quick_stops_unless_told_not_to(stop_drives, wait_until):
    rec = Recorder()
    session = ScriptSession(on_event=rec)
    try:
        parser = compiled(session.parser(simulated_nodes=[1], stop_drives=stop_drives),
                          "Open virtual:robot\nDriveEnable 1\nDriveVelocity 1 5000\nSleep 600000\n")
        drive = session.simulated_robot[1]
        session.start(parser)
        assert wait_until(lambda: any(e.kind == "start" and e.line == 4 for e in rec.kinds("step")), timeout=T)
        assert session.is_running()
        session.stop()
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "cancelled" and not session.is_running()
        if stop_drives:
            assert outcome.stopped == [1]
            assert wait_until(lambda: drive.velocity == 0, timeout=T)
        else:
            assert outcome.stopped == [] and drive.velocity != 0
    finally:
        session.close()


def test_close_during_a_run_stops_it_and_the_drives(wait_until):
    session = ScriptSession()
    parser = compiled(session.parser(simulated_nodes=[2]),
                      "Open virtual:robot\nDriveEnable 2\nDriveVelocity 2 5000\nSleep 600000\n")
    robot = session.simulated_robot
    session.start(parser)
    assert wait_until(lambda: robot[2].velocity != 0, timeout=T)
    session.close()
    assert not session.is_running() and session.outcome.status == "cancelled" and session.outcome.stopped == [2]
    assert session.simulated_robot is None


def test_an_odometry_error_is_reported_not_hidden(project, monkeypatch, wait_until):
    import core.drive.drives as drives

    def broken(*a, **k):
        raise ZeroDivisionError("no counts per metre")

    monkeypatch.setattr(drives, "odometry", broken)
    rec = Recorder()
    session = ScriptSession(project.robot, project.path, on_event=rec)
    try:
        parser = compiled(session.parser(simulated_nodes=[d.node for d in project.robot.drives]),
                          export_script(project, time_scale=5, margin_ms=300))
        session.start(parser, live=False)
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "completed"
        assert outcome.odometry is None
        assert "ZeroDivisionError: no counts per metre" in outcome.odometry_error
    finally:
        session.close()


def test_a_second_start_while_running_is_refused_and_a_single_command_runs(wait_until):
    rec = Recorder()
    session = ScriptSession(on_event=rec)
    try:
        parser = compiled(session.parser(simulated_nodes=[1]), "Open virtual:robot\nSleep 600000\n")
        session.start(parser)
        with pytest.raises(RuntimeError):
            session.start(parser)
        session.stop()
        assert session.wait(T)
        # a DoCommand after an Open prelude: on the simulated robot's bus
        rec.events.clear()
        session.start(session.parser(simulated_nodes=[1]), single_command="SdoRead 1 0x1000 0 u32",
                      prelude=["Open virtual:robot"])
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.single and outcome.status == "completed", outcome.message
        assert session.on_simulated_bus()
    finally:
        session.close()


# ------------------------------------------------------------------ the drives in a child process
def _gone(pid: int) -> bool:
    """The process has ended (a zombie nobody reaped has ended too)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def test_drives_in_a_child_quick_stop_after_a_failing_step_and_end_with_the_session(wait_until):
    """The studio's way: the drives run in another process (not a thread of this one), the
    quick stop after a failing step reaches them over the bus, close ends their process."""
    import os
    import threading

    rec = Recorder()
    session = ScriptSession(on_event=rec, drives_in_child=True)
    threads = threading.active_count()
    try:
        parser = compiled(session.parser(simulated_nodes=[1, 2]),
                          "Open virtual:robot\nDriveEnable 1\nDriveVelocity 1 5000\nSdoRead 1 0x1000 0 u32 expect 0\n")
        robot = session.simulated_robot
        assert robot.pid != os.getpid() and session.sim_bus[0] == "remote"
        assert threading.active_count() == threads       # no drive or clock thread here
        drive = robot[1]
        session.start(parser, live=False)
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "failed" and outcome.line == 4 and "expect" in outcome.message
        assert outcome.stopped == [1] and outcome.stop_failures == []
        assert wait_until(lambda: drive.velocity == 0, timeout=T)
        assert (drive.controlword & 0x06) == 0x02      # the quick stop command, seen in the child
        assert [r[0] for r in robot.rows()] == [1, 2] and robot.rows()[0][2] == drive.state
        # an answer that came too late is not taken for the next request's
        from core.session.drives_process import DrivesGone

        try:
            robot._ask("rows", timeout=0.0)
        except DrivesGone:
            pass
        assert robot.positions([1, 2]) == [drive.position, robot[2].position]
        pid = robot.pid
    finally:
        session.close()
    assert session.simulated_robot is None
    assert wait_until(lambda: _gone(pid), timeout=T)


def test_a_dead_drives_child_is_reported_and_replaced(wait_until):
    from core.session.drives_process import DrivesGone

    session = ScriptSession(drives_in_child=True)
    try:
        session.parser(simulated_nodes=[1])
        robot = session.simulated_robot
        robot._proc.kill()
        assert wait_until(lambda: not robot.is_alive(), timeout=T)
        with pytest.raises(DrivesGone):
            robot[1].position
        # the next run gets fresh drives and runs on them
        rec = Recorder()
        session.on_event = rec
        parser = compiled(session.parser(simulated_nodes=[1]), "Open virtual:robot\nSdoRead 1 0x1000 0 u32\n")
        assert session.simulated_robot is not robot and session.simulated_robot.is_alive()
        session.start(parser, live=False)
        outcome = run_to_end(session, rec, wait_until)
        assert outcome.status == "completed", outcome.message
        # the option turned off: the drives come back into this process, the child ends (the bus
        # to it closed first: a bus left open to a dead child could not be shut down)
        child = session.simulated_robot
        session.drives_in_child = False
        session.parser(simulated_nodes=[1])
        assert isinstance(session.simulated_robot, SimulatedRobot) and session.sim_bus[0] == "virtual"
        assert not child.is_alive() and not session.server.is_open
    finally:
        session.close()


@pytest.mark.parametrize("how", ["killed", "pipe closed"])
def test_the_drives_child_ends_when_its_parent_is_gone(how, wait_until, tmp_path):
    """The studio killed (SIGKILL: no clean-up of its own) or its end of the pipe gone: the
    drives' process stops the drives and ends -- it never runs on for nobody."""
    import subprocess

    code = ("import os, signal, sys\n"
            "from core.session.drives_process import DrivesProcess\n"
            "d = DrivesProcess([1, 2]).start()\n"
            "print(d.pid, flush=True)\n"
            + ("os.kill(os.getpid(), signal.SIGKILL)\n" if how == "killed" else
               "d._conn.close()\nd._proc.join(120)\nprint('ended' if not d._proc.is_alive() else 'alive', flush=True)\n"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    lines = proc.stdout.split()
    assert lines and lines[0].isdigit(), proc.stderr
    pid = int(lines[0])
    assert wait_until(lambda: _gone(pid), timeout=T)
    if how == "pipe closed":
        assert lines[1:] == ["ended"], proc.stderr
