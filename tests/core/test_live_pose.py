"""The drives' positions during a drive script on a bus (core.drive.live_pose), without Qt.

The robot's drives run as simulated CANopen nodes on a python-can ``virtual`` channel; the feed
sees them only through a CanOpenServer, as it would see real drives.
"""
from __future__ import annotations

import itertools
import struct
import threading
from pathlib import Path

import pytest

from canopen import CanOpenServer
from canopen.devices import SimulatedRobot
from canopen.script import CommandParser
from core.drive.drives import export_script, pose_from_counts
from core.drive.live_pose import LIVE_TPDO, BusPositions, PositionSampler
from core.world.model import Path as RobotPath
from core.world.model import Pose
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
_channels = itertools.count()


@pytest.fixture
def bus():
    project = read_project(ROOT / "projects" / "room.mrp")
    r = project.robot
    project.path = RobotPath([r.start, Pose(2.0, 1.2, 0.2), Pose(3.0, 1.4, 0.4)])
    nodes = [d.node for d in r.drives]
    channel = f"live-pose-{next(_channels)}"
    drives = SimulatedRobot(nodes, interface="virtual", channel=channel).start()
    # the drives answer every transfer: a time-out of tens of seconds (docs/testing.md), the
    # default 1 s ran out on a loaded machine while a drive's answer was on its way
    server = CanOpenServer(sdo_timeout=60.0)
    yield project, nodes, channel, drives, server
    server.close()
    drives.stop()


def test_the_feed_follows_a_generated_script_on_the_bus(bus, wait_until):
    project, nodes, channel, drives, server = bus
    feed = BusPositions(server, nodes, period_ms=25)
    sampler = PositionSampler(feed.latest, 25, source=feed).start()
    script = export_script(project, time_scale=3, margin_ms=300)
    parser = CommandParser(server, redirect_open=("virtual", channel))
    parser.set_source(script)
    parser.compile()
    run = parser.execute()  # opens the bus; the sampler sets the TPDOs up then
    assert not run.cancelled and all(r.ok for r in run.results)
    assert sampler.stop(30.0)
    samples = list(sampler.samples)
    final = [drives[n].position for n in nodes]
    assert final != [0] * len(nodes)
    # the homed start (every drive at 0) is in the samples, then the motion, then the end
    zero = samples.index([0] * len(nodes))
    moving = samples[zero:]
    assert moving[-1] == final
    assert len({tuple(s) for s in moving}) >= 10, "positions did not arrive during the run"
    assert feed.frames > 3 * len(nodes) and not feed.error
    # chained over the samples, the pose ends where the drives' own final positions put it
    pose, before = project.robot.start, moving[0]
    for counts in moving[1:]:
        pose = pose_from_counts(project.robot, pose, before, counts)
        before = counts
    # near the goal: the TPDOs of the three drives arrive at different instants and are
    # interpolated to one, so the chained odometry may stray by a little from the exact pose
    goal = project.path.configurations[-1]
    assert abs(pose.x - goal.x) < 0.05 and abs(pose.y - goal.y) < 0.05
    # the script's Close ended the bus: the TPDO stays mapped on the drives (documented)
    assert not server.is_open


def test_the_tpdo_is_set_up_once_the_bus_opens_and_switched_off_after(bus, wait_until):
    project, nodes, channel, drives, server = bus
    # the drives' own TPDO4, as a user may have set it up: the feed must give it back
    setup = CanOpenServer()
    setup.open("virtual", channel)
    for k, n in enumerate(nodes):
        setup.configure_pdo(n, "tpdo", LIVE_TPDO, [(0x6041, 0, 16), (0x6061, 0, 8)],
                            transmission_type=1 + k, event_timer=0 if k else 500)
        if k == 1:   # one of them disabled
            cob = struct.unpack("<I", setup.sdo_read(n, 0x1800 + LIVE_TPDO - 1, 1))[0]
            setup.sdo_write(n, 0x1800 + LIVE_TPDO - 1, 1, struct.pack("<I", cob | 0x80000000))
    before = {n: setup.read_pdo(n, "tpdo", LIVE_TPDO) for n in nodes}
    setup.close()
    assert not before[nodes[1]].enabled and before[nodes[0]].event_timer == 500
    feed = BusPositions(server, nodes, period_ms=20)
    sampler = PositionSampler(feed.latest, 20, source=feed).start()
    assert feed.latest() is None and not feed.configured  # no bus yet: it waits
    server.open("virtual", channel)
    server.nmt_start(0)
    assert wait_until(lambda: len(sampler.samples) >= 5, timeout=60.0)
    assert sorted(feed.configured) == sorted(nodes)
    comm = 0x1800 + LIVE_TPDO - 1
    for n in nodes:
        assert server.sdo_read(n, comm, 2) == bytes([254])          # event-driven
        assert struct.unpack("<H", server.sdo_read(n, comm, 5))[0] == 20  # every 20 ms
        assert struct.unpack("<I", server.sdo_read(n, 0x1A00 + LIVE_TPDO - 1, 1))[0] == 0x60640020
    assert sampler.stop(30.0)
    for n in nodes:  # the drive's own set-up of the TPDO is back, to the bit
        assert server.read_pdo(n, "tpdo", LIVE_TPDO) == before[n]
    frames = feed.frames
    assert sampler.stop(1.0) and feed.frames == frames  # no listener any more


def test_an_sdo_answer_of_the_position_counts_and_an_unreachable_drive_is_no_error(bus):
    project, nodes, channel, drives, server = bus
    server.open("virtual", channel)
    server.sdo_timeout = 0.2  # node 99 is absent: no answer comes
    absent = BusPositions(server, [99], period_ms=25)
    assert absent.start(threading.Event())
    assert absent.configured == [] and "drive 99" in absent.error
    absent.close()
    server.sdo_timeout = 60.0  # the drives answer
    feed = BusPositions(server, nodes, period_ms=25)
    got = []
    feed.sink = got.append
    server.add_listener(feed._on_frame)
    for n in nodes:
        assert feed.latest() is None  # until every drive's position is known
        server.sdo_read(n, 0x6064, 0)  # the script's "SdoRead n 0x6064 0 i32" after homing
    server.remove_listener(feed._on_frame)
    assert feed.latest() == [0] * len(nodes)
    assert got == [[0] * len(nodes)]  # the homed start, pushed the moment it was complete


def test_positions_are_taken_at_one_instant_for_every_drive():
    from collections import namedtuple

    Frame = namedtuple("Frame", "can_id data timestamp direction rtr")
    feed = BusPositions(server=None, nodes=[1, 2], tpdo=4)

    def tpdo(node, value, t):
        feed._on_frame(Frame(0x480 + node, struct.pack("<i", value), t, "rx", False))

    tpdo(1, 100, 10.000)
    assert feed.latest() is None
    tpdo(2, 200, 10.010)
    tpdo(1, 300, 10.020)
    # drive 2 last reported at 10.010: drive 1 is interpolated there (between 100 and 300)
    assert feed.latest() == [pytest.approx(200.0), 200]
    tpdo(2, 400, 10.030)
    assert feed.latest() == [300, pytest.approx(300.0)]  # drive 2 at 10.020, between 200 and 400
    tpdo(1, 300, 10.040)  # at rest: exact integers again
    tpdo(2, 400, 10.040)
    assert feed.latest() == [300, 400]
