"""CommandParser.execute / do_command against simulated CiA 402 drives on a virtual bus."""
from __future__ import annotations

import itertools
import os
import pathlib

import can
import pytest

from canopen import CanOpenServer
from co_helpers import cancel_at_line
from canopen.devices import OPERATION_ENABLED, SimulatedDrive, SimulatedRobot
from canopen.script import CommandParser, ScriptError
from canopen.trace import TraceRecorder
from core.world.project import read_project

ROOT = pathlib.Path(__file__).resolve().parents[2]
_n = itertools.count()


@pytest.fixture
def chan():
    return f"script-{os.getpid()}-{next(_n)}"


@pytest.fixture
def robot(chan):
    with SimulatedRobot((1, 2, 3), channel=chan, heartbeat_ms=100) as r:
        yield r


@pytest.fixture
def server():
    s = CanOpenServer(sdo_timeout=30.0)
    yield s
    s.close()


def run(server, text, chan=None, **kw):
    p = CommandParser(server)
    p.set_source(text.replace("CHAN", chan or ""))
    assert p.compile() == []
    return p, p.execute(**kw)


def sample_script():
    project = read_project(ROOT / "projects" / "room.mrp")
    assert project.scripts == ["scripts/drives.cos"]
    return project.script_text("scripts/drives.cos")


def test_sample_project_script_runs_end_to_end(robot, server, chan):
    text = sample_script()
    events = []
    p = CommandParser(server, redirect_open=("virtual", chan))
    p.set_source(text)
    assert p.compile() == []
    result = p.execute(progress=events.append)
    assert result.completed and not result.cancelled
    lines = [r.line for r in result.results]
    assert lines == [c.line for c in p.commands] == [2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13]
    assert all(r.ok for r in result.results)
    read = next(r for r in result.results if r.line == 9)
    assert read.value == 0x0237 and "as expected" in read.message
    kinds = [(e.kind, e.line) for e in events]
    assert kinds[:2] == [("start", 2), ("ok", 2)] and kinds[-1] == ("ok", 13)
    # every event and result carries its compiled command: nobody parses the text again
    assert all(e.command is p.commands[e.index] for e in events)
    assert [r.command for r in result.results] == p.commands
    assert read.command.name == "SdoRead" and read.command.args[:2] == (1, 0x6041)
    d1 = robot[1]
    assert d1.state == OPERATION_ENABLED
    assert d1.mode == 3 and d1.target_velocity == 1000
    assert robot[2].state != OPERATION_ENABLED       # only drive 1 was enabled
    assert not server.is_open                         # the script's Close


def test_expect_mismatch_fails_on_its_line(robot, server, chan):
    text = sample_script().replace("expect 0x0237", "expect 0x0230")
    p = CommandParser(server, redirect_open=("virtual", chan))
    p.set_source(text)
    events = []
    with pytest.raises(ScriptError) as ei:
        p.execute(progress=events.append)
    assert ei.value.line == 9
    assert "expect failed" in ei.value.message and "0x0237" in ei.value.message and "0x0230" in ei.value.message
    assert [r.line for r in ei.value.results] == [2, 3, 4, 5, 6, 7, 8, 9]
    assert events[-2].kind == "error" and events[-2].line == 9
    # drive 1 got controlwords (lines 6-8): the failing run quick-stops it (issue 15)
    assert events[-1].kind == "quick-stop" and events[-1].value == [1] == ei.value.stopped
    assert robot[1].controlword == 0x02
    assert robot[1].target_velocity == 0            # line 10 never ran


def test_sdo_abort_names_code_meaning_and_line(robot, server, chan):
    with pytest.raises(ScriptError) as ei:
        run(server, "Open virtual:CHAN\nStartRemoteNode 1\n\nSdoRead 1 0x5555 0 u16\nSync\n", chan)
    assert ei.value.line == 4
    assert "0x06020000" in ei.value.message and "object does not exist" in ei.value.message


def test_sdo_write_abort(robot, server, chan):
    with pytest.raises(ScriptError) as ei:
        run(server, "Open virtual:CHAN\nSdoWrite 1 0x6041 0 u16 5   // statusword is read only\n", chan)
    assert ei.value.line == 2 and "SDO abort 0x0601" in ei.value.message


def test_time_out_names_line(chan):
    quick = CanOpenServer(sdo_timeout=0.5)  # node 9 never answers: the time-out is the point here
    try:
        with pytest.raises(ScriptError) as ei:
            run(quick, "Open virtual:CHAN\n# no node 9 here\nSdoRead 9 0x1000 0 u32\n", chan)
    finally:
        quick.close()
    assert ei.value.line == 3 and "time-out" in ei.value.message and "node 9" in ei.value.message


def test_wait_bootup_time_out(server, chan):
    with pytest.raises(ScriptError) as ei:
        run(server, "Open virtual:CHAN\nWaitBootup 9 50\n", chan)
    assert ei.value.line == 2 and "time-out" in ei.value.message and "50 ms" in ei.value.message


def test_bus_not_open(server):
    with pytest.raises(ScriptError) as ei:
        run(server, "# nothing opened\nSleep 0\nSync\n")
    assert ei.value.line == 3 and "not open" in ei.value.message


def test_no_server():
    p = CommandParser(None)
    p.set_source("Sync\n")
    with pytest.raises(ScriptError, match="line 1: no CAN server"):
        p.execute()


def test_nmt_waits_pdo_sync_send(robot, server, chan):
    sniff = can.Bus(interface="virtual", channel=chan)
    try:
        text = """Init 500k
Open virtual:CHAN
ResetNode 2
WaitBootup 2 30000
StopRemoteNode 2
WaitState 2 stopped 30000
StartRemoteNode 0
WaitState 1 operational 30000
WaitState 2 operational 30000
EnterPreOperational 3
WaitState 3 pre-operational 30000
ResetCommunication 3
WaitBootup 3 30000
StartRemoteNode 1
SdoWrite 1 0x1400 2 u8 1          // RPDO1 synchronous
SdoWrite 1 0x6040 0 u16 0x06
PdoWrite 1 1 0x07 0x00            // switch on, taken at the SYNC
Sync
SdoRead 1 0x6041 0 u16 expect 0x0233
Send 0x123 0xDE 0xAD
"""
        p, result = run(server, text, chan)
        assert result.completed
        assert robot[1].state == "switched on"
        assert server.bitrate == 500_000
        seen = set()
        for _ in range(2000):
            m = sniff.recv(timeout=0.5)
            if m is None:
                break
            seen.add((m.arbitration_id, bytes(m.data)))
            if (0x123, b"\xde\xad") in seen:
                break
        assert (0x123, b"\xde\xad") in seen
        assert (0x000, bytes([0x81, 2])) in seen      # ResetNode 2
        assert (0x201, b"\x07\x00") in seen           # the RPDO
        assert (0x080, b"") in seen                   # the SYNC
    finally:
        sniff.shutdown()


def test_lss_commands(server, chan):
    with SimulatedDrive(node_id=4, channel=chan) as drive:
        text = """Open virtual:CHAN
LssSwitchGlobal configuration
LssSetNodeId 9
LssSetBitTiming 2
LssStore
LssSwitchGlobal waiting
"""
        p, result = run(server, text, chan)
        assert result.completed
        assert drive.stored_config["node_id"] == 9
        assert [r.message for r in result.results][1:] == [
            "LSS switched to configuration", "LSS node-ID 9", "LSS bit timing 2 (500k)",
            "LSS configuration stored", "LSS switched to waiting"]


def test_cancel_during_sleep(server, chan):
    p = CommandParser(server)
    p.set_source(f"Open virtual:{chan}\nSleep 600000\nSync\n")
    run_ = cancel_at_line(p, 2)
    assert run_.cancelled and not run_.completed
    assert [r.line for r in run_.results] == [1]


def test_cancel_during_wait(server, chan):
    p = CommandParser(server)
    p.set_source(f"Open virtual:{chan}\nWaitBootup 9 600000\n")
    assert cancel_at_line(p, 2).cancelled


def test_do_command(robot, server, chan):
    p = CommandParser(server)
    assert p.do_command(f"Open virtual:{chan}").ok
    r = p.do_command("SdoRead 2 0x1000 0 u32")
    assert r.ok and r.value == 0x00020192
    assert p.do_command("SdoWrite 2 0x6060 0 i8 1").ok
    assert robot[2].mode == 1
    with pytest.raises(ScriptError, match="line 1: SDO abort 0x06020000"):
        p.do_command("SdoRead 2 0x5555 0 u8")


def test_redirect_open_uses_the_simulated_bus(robot, server, chan):
    p = CommandParser(server, redirect_open=("virtual", chan))
    p.set_source("Open socketcan:can0\nSdoRead 3 0x1018 4 u32\n")
    result = p.execute()
    assert "instead of socketcan:can0" in result.results[0].message
    assert result.results[1].value == robot[3].od.get(0x1018, 4).value


def test_trace_recorder_writes_asc(robot, server, chan, tmp_path):
    rec = TraceRecorder(tmp_path / "trace.asc")
    server.add_listener(rec)
    run(server, "Open virtual:CHAN\nSdoRead 1 0x1000 0 u32\nSync\n", chan)
    server.close()
    rec.close()
    frames = list(can.ASCReader(str(tmp_path / "trace.asc")))
    ids = [m.arbitration_id for m in frames]
    assert 0x601 in ids and 0x581 in ids and 0x080 in ids
    assert rec.count == len(frames)
    with pytest.raises(Exception, match="cannot record"):
        TraceRecorder(tmp_path / "trace.unknown-extension")


def test_f32_expect_compares_as_stored(server, chan):
    from canopen.devices import drive_object_dictionary   # it has no REAL32 object: add one
    from canopen import datatypes as dt

    od = drive_object_dictionary()
    od.add_var(0x2100, "Gain", dt.REAL32, "rw", 0.0)
    with SimulatedDrive(node_id=6, channel=chan, od=od):
        p, result = run(server, "Open virtual:CHAN\nSdoWrite 6 0x2100 0 f32 0.1\nSdoRead 6 0x2100 0 f32 expect 0.1\n",
                        chan)
        assert result.completed
        assert result.results[-1].value == pytest.approx(0.1)
