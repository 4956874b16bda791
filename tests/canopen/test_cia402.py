"""canopen.cia402: the statusword decoding against every state of the simulated drive, and
the master helper driving a real-time simulated drive (waits bounded by time-outs)."""
from __future__ import annotations

import pytest

from canopen import CanOpenServer
from canopen import cia402 as c
from canopen.devices import SimulatedDrive
from canopen.devices.drive import _STATE_BITS


@pytest.mark.parametrize("state", c.STATES)
def test_state_of_reads_every_state_whatever_the_other_bits(state):
    for other in (0x0000, 0x0200 | 0x0400, 0xFF80 & ~0x0040 & ~0x0020):
        assert c.state_of(_STATE_BITS[state] | (other & ~0x6F)) == state


def test_mode_numbers():
    assert c.mode_number("profile position") == 1 and c.mode_number("velocity") == 3 and c.mode_number(6) == 6
    with pytest.raises(c.CanOpenError, match="unknown"):
        c.mode_number("teleport")


@pytest.fixture
def live(channel):
    server = CanOpenServer(sdo_timeout=2.0)
    server.open("virtual", channel)
    drive = SimulatedDrive(1, "virtual", channel, time_mode="realtime", heartbeat_ms=0)
    drive.start()
    server.wait_bootup(1, timeout=5)
    yield server, drive
    drive.stop()
    server.close()


def test_enable_move_velocity_homing_and_fault(live):
    server, drive = live
    m = c.Cia402Master(server, 1, timeout=20)
    assert m.state == c.SWITCH_ON_DISABLED
    m.enable()
    assert m.state == c.OPERATION_ENABLED == drive.state
    m.move_to(400, velocity=4000, acceleration=40000)
    assert m.position == 400 == drive.position and m.target_reached()
    m.move_to(-100, relative=True, velocity=4000, acceleration=40000)
    assert drive.position == 300
    m.set_velocity(500)
    assert m.op_mode == c.MODE_PROFILE_VELOCITY and drive.target_velocity == 500
    m.homing()
    assert drive.position == drive.od.get(0x607C).value
    drive.inject_fault(0x4310)
    m.wait_for_state(c.FAULT)
    m.enable()                                   # resets the fault on the way
    assert m.state == c.OPERATION_ENABLED
    m.disable()
    assert drive.state == c.READY_TO_SWITCH_ON
