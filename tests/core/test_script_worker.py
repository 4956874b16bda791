"""The Command editor's whole run in a worker process (core.session.script_worker.ScriptWorker):
steps and live poses streamed from the child, Stop's quick stop done there, a killed child
failing the run and replaced, the child stopping the drives and ending when the studio dies."""
from __future__ import annotations

import itertools
import math
import os
import random
import signal
import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import pytest  # noqa: E402

from canopen.devices import OPERATION_ENABLED, QUICK_STOP_ACTIVE, SimulatedRobot  # noqa: E402
from core.drive.drives import export_script  # noqa: E402
from core.drive.playback import distance_to_path  # noqa: E402
from core.session.script_worker import ScriptWorker  # noqa: E402
from core.world.model import Path as RobotPath  # noqa: E402
from core.world.model import Pose  # noqa: E402
from core.world.project import read_project  # noqa: E402

T = 120.0
_channels = itertools.count()
#: a drive set moving, then a wait the test ends with Stop (or a kill)
MOVING = ("Open virtual:robot\nSdoWrite 1 0x605A 0 i16 6\nDriveEnable 1 60000\nDriveVelocity 1 5000\n"
          "Sleep 600000\n")


class Recorder:
    def __init__(self):
        self.events = []

    def __call__(self, kind, data):
        self.events.append((kind, data))

    def kinds(self, kind):
        return [d for k, d in self.events if k == kind]

    def steps(self):
        return [e for batch in self.kinds("steps") for e in batch]


def generated_project(seed: int):
    """The room project with a path through two waypoints drawn with ``seed`` (free of the room's
    obstacles: the script generator's exact check refuses a colliding path)."""
    p = read_project(ROOT / "projects" / "room.mrp")
    r = p.robot
    rng = random.Random(seed)
    mid = Pose(rng.uniform(1.6, 2.4), rng.uniform(1.0, 1.4), rng.uniform(-0.3, 0.3))
    goal = Pose(rng.uniform(2.6, 3.2), rng.uniform(1.1, 1.5), rng.uniform(-0.5, 0.5))
    p.path = RobotPath([r.start, mid, goal])
    return p


def spec(worker, text, **kw):
    s = worker.parser(**kw)
    s.set_source(text)
    return s


def running_line(rec, line):
    return any(e.kind == "start" and e.line == line for e in rec.steps())


@pytest.mark.parametrize("seed", [3, 11])
def test_the_run_steps_and_live_pose_arrive_from_the_child(seed, wait_until):
    project = generated_project(seed)
    goal = project.path.configurations[-1]
    rec = Recorder()
    worker = ScriptWorker(project.robot, project.path, on_event=rec)
    nodes = [d.node for d in project.robot.drives]
    threads_before = {t.ident for t in threading.enumerate()}
    try:
        s = spec(worker, export_script(project, time_scale=3, margin_ms=300), simulated_nodes=nodes)
        worker.start(s)
        assert worker.live_active() and worker.live_nodes == nodes
        assert wait_until(lambda: (worker.pump(), rec.kinds("finished"))[1], timeout=T)
        outcome = rec.kinds("finished")[0]
        assert outcome.status == "completed", outcome.message
        # the run is in the child: not one thread of it in this process
        assert {t.ident for t in threading.enumerate()} <= threads_before
        assert worker.pid != os.getpid() and worker.simulated_robot.pid == worker.pid
        # every step came, in order, before finished; live-started before the first pose
        kinds = [k for k, _ in rec.events if k not in ("telemetry",)]
        assert kinds[-1] == "finished" and kinds.count("finished") == 1
        assert kinds.index("live-started") < kinds.index("live-pose")
        steps = rec.steps()
        assert [e.kind for e in steps].count("ok") == len(s.commands) == len(outcome.run.results)
        assert [e.line for e in steps if e.kind == "start"] == [c.line for c in s.commands]
        # the live pose, streamed: from the homed start to the goal, each with its deviation
        poses = rec.kinds("live-pose")
        assert len(worker.live_track) >= 10
        assert worker.live_track[0].as_tuple() == pytest.approx(project.robot.start.as_tuple())
        for p, dev in poses:
            assert dev == pytest.approx(distance_to_path(project.path, p.x, p.y))
        assert worker.live_deviation_max == pytest.approx(max(d for _, d in poses))
        last = worker.live_track[-1]
        assert math.hypot(last.x - goal.x, last.y - goal.y) < 0.02
        # the counts of the last pose are where the drives in the child stand
        assert worker.live_counts == worker.simulated_robot.positions(nodes)
        assert outcome.final_error < 0.02 and not outcome.odometry_error
        # telemetry demand and actual, sampled in the child
        samples = [x for batch in rec.kinds("telemetry") for x in batch]
        assert {n for _, n, *_ in samples} == set(nodes)
        assert all(dp is not None and ap is not None for _, _, dp, ap, _, _ in samples)
        # the panel's rows
        assert [r[0] for r in worker.simulated_robot.rows()] == nodes
    finally:
        worker.close()
    assert not worker.is_alive() and worker.simulated_robot is None


def test_stop_quick_stops_the_drives_in_the_child(wait_until):
    rec = Recorder()
    worker = ScriptWorker(on_event=rec)
    try:
        worker.start(spec(worker, MOVING, simulated_nodes=[1, 2]))
        assert wait_until(lambda: (worker.pump(), running_line(rec, 5))[1], timeout=T)
        drive = worker.simulated_robot[1]
        assert wait_until(lambda: drive.velocity > 0, timeout=T) and drive.state == OPERATION_ENABLED
        worker.stop()
        assert worker.wait(T)
        outcome = worker.outcome
        assert outcome.status == "cancelled" and outcome.run.stopped == [1]
        assert "quick stop sent to drive 1" in [e.message for e in rec.steps() if e.kind == "quick-stop"][0]
        assert wait_until(lambda: drive.state == QUICK_STOP_ACTIVE and drive.velocity == 0, timeout=T)
    finally:
        worker.close()


def test_a_killed_child_fails_the_run_and_the_next_run_starts_a_fresh_one(wait_until):
    rec = Recorder()
    worker = ScriptWorker(on_event=rec)
    try:
        worker.start(spec(worker, MOVING, simulated_nodes=[1]))
        assert wait_until(lambda: (worker.pump(), running_line(rec, 5))[1], timeout=T)
        first = worker.pid
        os.kill(first, signal.SIGKILL)
        assert worker.wait(T)
        outcome = rec.kinds("finished")[0]
        assert outcome.status == "failed"
        assert "the run's worker process ended (killed by signal 9)" in outcome.message
        assert not worker.is_running() and worker.simulated_robot is None
        # the next run: a fresh child, and it works
        worker.start(spec(worker, "Open virtual:robot\nSdoRead 1 0x1000 0 u32 expect 0x00020192\n",
                          simulated_nodes=[1]))
        assert worker.wait(T)
        assert worker.outcome.status == "completed", worker.outcome.message
        assert worker.pid != first and worker.is_alive()
    finally:
        worker.close()


def _gone(pid: int) -> bool:
    """The process has ended (a zombie nobody reaped has ended too)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except FileNotFoundError:
        return True


def test_the_child_stops_the_drives_on_a_bus_and_ends_when_the_studio_is_killed(wait_until, tmp_path):
    """The studio SIGKILLed (no clean-up of its own) during a run that keeps a drive moving on a
    real bus (drives of this process behind python-can-remote on loopback): the worker sees its
    parent gone, quick-stops the drive over the bus and ends."""
    from canopen.devices.__main__ import _RemoteFront

    channel = f"worker-bus-{os.getpid()}-{next(_channels)}"
    with SimulatedRobot((1, 2), "virtual", channel) as drives:
        front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
        try:
            code = ("import os, signal, sys, time\n"
                    "from core.session.script_worker import ScriptWorker\n"
                    "w = ScriptWorker()\n"
                    "s = w.parser(redirect_open=('remote', sys.argv[1]))\n"
                    f"s.set_source({MOVING!r})\n"
                    "w.start(s)\n"
                    "print(w.pid, flush=True)\n"
                    "sys.stdin.readline()\n"        # the test says when: the drive is moving
                    "os.kill(os.getpid(), signal.SIGKILL)\n")
            env = dict(os.environ, PYTHONPATH=str(ROOT))
            studio = subprocess.Popen([sys.executable, "-c", code, front.url], cwd=tmp_path, env=env,
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True)
            try:
                line = studio.stdout.readline()
                assert line.strip().isdigit(), studio.stderr.read()
                pid = int(line)
                drive = drives[1]
                assert wait_until(lambda: drive.velocity > 0, timeout=T), "the drive never moved"
                studio.stdin.write("\n")
                studio.stdin.flush()
                assert studio.wait(T) == -signal.SIGKILL
                assert wait_until(lambda: drive.state == QUICK_STOP_ACTIVE and drive.velocity == 0, timeout=T)
                assert wait_until(lambda: _gone(pid), timeout=T)
            finally:
                if studio.poll() is None:
                    studio.kill()
                    studio.wait()
        finally:
            front.close()


def test_simulate_on_and_off_and_a_drive_read_in_the_child(wait_until):
    """Commands to the child between runs: simulated drives on (their rows stream in), a drive's
    attribute read from the child, off again (and the proxy says so)."""
    worker = ScriptWorker()
    try:
        worker.simulate([4, 5], speed=0.5)
        assert wait_until(lambda: (worker.pump(), worker.simulated_robot is not None
                                   and len(worker.simulated_robot.rows()) == 2)[1], timeout=T)
        robot = worker.simulated_robot
        assert [r[0] for r in robot.rows()] == [4, 5] and len(robot) == 2
        assert robot[4].node_id == 4 and robot[5].position == 0
        with pytest.raises(KeyError):
            robot[1]
        with pytest.raises(AttributeError):
            robot[4].no_such_attribute
        worker.stop_simulation()
        assert wait_until(lambda: (worker.pump(), worker.simulated_robot is None)[1], timeout=T)
        assert not robot.is_alive()
    finally:
        worker.close()


def test_sigterm_to_the_child_quick_stops_the_drive_on_a_bus(wait_until):
    """SIGTERM (what multiprocessing sends daemon children when the studio exits, or a kill):
    the worker quick-stops the drive it set moving on the bus before it ends."""
    from canopen.devices.__main__ import _RemoteFront

    channel = f"worker-term-{os.getpid()}-{next(_channels)}"
    rec = Recorder()
    with SimulatedRobot((1,), "virtual", channel) as drives:
        front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
        worker = ScriptWorker(on_event=rec)
        try:
            worker.start(spec(worker, MOVING, redirect_open=("remote", front.url)))
            drive = drives[1]
            assert wait_until(lambda: (worker.pump(), drive.velocity > 0)[1], timeout=T)
            os.kill(worker.pid, signal.SIGTERM)
            assert wait_until(lambda: drive.state == QUICK_STOP_ACTIVE and drive.velocity == 0, timeout=T)
            assert worker.wait(T)
            assert worker.outcome.status in ("cancelled", "failed")
        finally:
            worker.close()
            front.close()
