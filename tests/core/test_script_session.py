"""core.session.script_session.ScriptSession, headless: the run, its events, the live pose,
the odometry and the quick stop on every failure, on simulated drives and on a bus."""
from __future__ import annotations

import itertools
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
