"""Stopping a run stops the robot (issue 15): when a script run is cancelled or a step fails,
every drive the run set moving gets a CiA 402 quick stop, unless the parser was made with
``stop_drives=False``.  Simulated drives move in real time on a virtual bus; every check waits
for a condition with a generous time-out (nothing here depends on speed)."""
from __future__ import annotations

import itertools
import os
import threading

import pytest

from canopen import CanOpenServer
from canopen import cia402 as c
from canopen.devices import SimulatedRobot
from canopen.script import CommandParser, ScriptError
from co_helpers import cancel_at_line

_n = itertools.count()
FAR = 1_000_000       # a target the drive cannot reach before the cancel (200 s at 5000/s)


@pytest.fixture
def bus():
    chan = f"script-stop-{os.getpid()}-{next(_n)}"
    server = CanOpenServer(sdo_timeout=30.0)
    robot = SimulatedRobot((1, 2), channel=chan, time_mode="realtime", heartbeat_ms=0).start()
    yield server, robot, chan
    server.close()
    robot.stop()


def parser(server, chan, body, **kw):
    p = CommandParser(server, redirect_open=("virtual", chan), **kw)
    p.set_source("Open virtual:robot\n" + body)
    assert p.compile() == []
    return p


def stands_in_quick_stop(drive):
    return drive.state == c.QUICK_STOP_ACTIVE and drive.velocity == 0


# each body sets drive 1 moving towards FAR in another way, then sleeps (the cancel comes there)
HOLD = "SdoWrite 1 0x605A 0 i16 6\n"          # quick stop option 6: ramp down and stay in quick stop active
MOVES = {
    "DriveMove nowait": "DriveEnable 1\nDriveMode 1 pp\nDriveMove 1 {far} velocity 5000 nowait\n",
    "DriveVelocity": "DriveEnable 1\nDriveVelocity 1 5000\n",
    "target by SDO": ("SdoWrite 1 0x6060 0 i8 1\nSdoWrite 1 0x6040 0 u16 0x06\nSdoWrite 1 0x6040 0 u16 0x07\n"
                      "SdoWrite 1 0x6040 0 u16 0x0F\nSdoWrite 1 0x6081 0 u32 5000\nSdoWrite 1 0x607A 0 i32 {far}\n"
                      "SdoWrite 1 0x6040 0 u16 0x3F\n"),
    # RPDO2 of the simulated drive: controlword 0x003F, target position 0x000F4240 = FAR
    "target by RPDO": ("DriveEnable 1\nDriveMode 1 pp\nSdoWrite 1 0x6081 0 u32 5000\n"
                       "PdoWrite 1 2 0x3F 0x00 0x40 0x42 0x0F 0x00\n"),
}


@pytest.mark.parametrize("how", list(MOVES))
def test_cancel_quick_stops_a_moving_drive(bus, wait_until, how):
    server, robot, chan = bus
    body = HOLD + MOVES[how].format(far=FAR) + "Sleep 600000\n"
    sleep_line = body.count("\n") + 1             # the Open line comes first
    events = []
    p = parser(server, chan, body)
    run = cancel_at_line(p, sleep_line, events=events)
    drive = robot[1]
    assert run.cancelled and not run.completed
    assert run.stopped == [1] and run.stop_failures == []
    assert wait_until(lambda: stands_in_quick_stop(drive)), (drive.state, drive.velocity)
    assert drive.controlword == c.CW_QUICK_STOP
    assert abs(drive.position) < FAR
    stop = [e for e in events if e.kind == "quick-stop"]
    assert len(stop) == 1 and stop[0].value == [1] and stop[0].message == "quick stop sent to drive 1"
    assert stop[0].line == sleep_line


def test_only_the_drives_the_run_set_moving_are_stopped(bus, wait_until):
    server, robot, chan = bus
    first = parser(server, chan, "DriveEnable 2\nDriveMode 2 pp\n").execute()
    assert first.completed and first.stopped == []          # a completed run stops nothing
    p = parser(server, chan, HOLD + "DriveEnable 1\nDriveVelocity 1 4000\nDriveState 2 expect operation-enabled\n"
               "SdoRead 2 0x6064 0 i32\nSleep 600000\n")
    run = cancel_at_line(p, 7)
    assert run.stopped == [1]
    assert wait_until(lambda: stands_in_quick_stop(robot[1]))
    assert robot[2].state == c.OPERATION_ENABLED            # only read: left as it was


def test_a_failing_step_quick_stops_the_drives(bus, wait_until):
    server, robot, chan = bus
    p = parser(server, chan, HOLD + "DriveEnable 1\nDriveVelocity 1 -3000\nDriveEnable 2\nDriveVelocity 2 3000\n"
               "SdoRead 1 0x1000 0 u32 expect 0\nSleep 600000\n")
    with pytest.raises(ScriptError) as info:
        p.execute()
    assert info.value.line == 7 and "expect failed" in info.value.message
    assert info.value.stopped == [1, 2] and info.value.stop_failures == []
    assert wait_until(lambda: stands_in_quick_stop(robot[1]))
    # drive 2 has quick stop option 2 (the default): it ramps down, then switches off
    assert wait_until(lambda: robot[2].state == c.SWITCH_ON_DISABLED and robot[2].velocity == 0)


def test_cancel_inside_a_waiting_drive_move(bus, wait_until):
    server, robot, chan = bus
    drive = robot[1]
    p = parser(server, chan, HOLD + f"DriveEnable 1\nDriveMode 1 pp\nDriveMove 1 {FAR} velocity 5000 timeout 3600000\n")
    cancel, out = threading.Event(), {}
    t = threading.Thread(target=lambda: out.update(run=p.execute(cancel=cancel)))
    t.start()
    assert wait_until(lambda: drive.velocity > 0)            # the move is under way
    cancel.set()
    t.join(60)
    assert not t.is_alive() and out["run"].cancelled and out["run"].stopped == [1]
    assert wait_until(lambda: stands_in_quick_stop(drive))


def test_a_cancelled_single_command_stops_its_drive(bus, wait_until):
    server, robot, chan = bus
    drive = robot[1]
    p = parser(server, chan, HOLD + "DriveEnable 1\nDriveMode 1 pp\n")
    assert p.execute().completed
    cancel, out = threading.Event(), {}
    t = threading.Thread(target=lambda: out.update(r=p.do_command(f"DriveMove 1 {FAR} velocity 5000", cancel)))
    t.start()
    assert wait_until(lambda: drive.velocity > 0)
    cancel.set()
    t.join(60)
    assert not t.is_alive()
    r = out["r"]
    assert not r.ok and r.message == "cancelled; quick stop sent to drive 1"
    assert wait_until(lambda: stands_in_quick_stop(drive))


def test_leave_drives_running_when_asked(bus, wait_until):
    server, robot, chan = bus
    drive = robot[1]
    p = parser(server, chan, HOLD + "DriveEnable 1\nDriveVelocity 1 5000\nSleep 600000\n", stop_drives=False)
    run = cancel_at_line(p, 5)
    assert run.cancelled and run.stopped == [] and run.stop_failures == []
    at_cancel = drive.position
    assert wait_until(lambda: drive.position > at_cancel + 50)   # still moving after the run ended
    assert drive.state == c.OPERATION_ENABLED


def test_a_closed_bus_is_reported_not_raised(bus):
    server, robot, chan = bus
    p = parser(server, chan, "DriveEnable 1\nDriveVelocity 1 500\nClose\nSleep 600000\n")
    run = cancel_at_line(p, 5)
    assert run.cancelled and run.stopped == []
    assert run.stop_failures == [(1, "the CAN bus is not open")]
    assert robot[1].state == c.OPERATION_ENABLED                 # could not be reached: said so


def test_moves_axis_names_what_sets_an_axis_moving():
    from canopen.script import compile_script

    commands, errors = compile_script(
        "SdoWrite 1 0x6040 0 u16 6\nSdoWrite 1 0x607A 0 i32 5\nSdoWrite 1 0x60FF 0 i32 5\nPdoWrite 2 1 0x1F 0\n"
        "DriveEnable 3\nDriveMove 4 1\nDriveVelocity 5 1\nDriveHoming 6\n"
        "SdoWrite 1 0x6081 0 u32 5\nSdoRead 1 0x6040 0 u16\nDriveState 3\nDriveQuickStop 3\nDriveMode 3 pp\n"
        "Send 0x201 0x1F 0\nSync\n")
    assert errors == []
    assert [cmd.moves_axis for cmd in commands] == [True] * 8 + [False] * 7


def test_an_exception_out_of_progress_stops_the_drives_and_is_kept(bus, wait_until):
    """Ctrl+C in a caller that runs the script on its own thread arrives as an exception out of
    ``progress``: the drives are stopped and that exception, not another, reaches the caller."""
    server, robot, chan = bus
    p = parser(server, chan, HOLD + "DriveEnable 1\nDriveVelocity 1 5000\nSleep 600000\n")

    def progress(ev):
        if ev.kind == "start" and ev.command.name == "Sleep":
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        p.execute(progress=progress)
    assert wait_until(lambda: stands_in_quick_stop(robot[1]))
