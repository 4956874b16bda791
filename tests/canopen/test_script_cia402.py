"""The CiA 402 commands of the script language (DriveEnable ... DriveState) against a simulated
drive moving in real time on a virtual bus.  Every wait has a generous time-out: nothing here
depends on speed (the one time-out that must fire waits for a move that cannot end in time)."""
from __future__ import annotations

import itertools
import os
import pathlib
import random
import re

import pytest

from canopen import CanOpenServer
from canopen import cia402 as c
from canopen import script as cs
from canopen.devices import SimulatedDrive
from canopen.script import CommandParser, ScriptError, compile_script
from co_helpers import GOOD_CIA402, cancel_at_line, mutate

_n = itertools.count()
LONG = 60000          # ms: the waits that must succeed


@pytest.fixture
def live():
    chan = f"script402-{os.getpid()}-{next(_n)}"
    server = CanOpenServer(sdo_timeout=30.0)
    drive = SimulatedDrive(1, "virtual", chan, time_mode="realtime", heartbeat_ms=0)
    drive.start()
    yield server, drive, chan
    server.close()
    drive.stop()


def run(server, chan, text, **kw):
    p = CommandParser(server, redirect_open=("virtual", chan))
    p.set_source("Open virtual:robot\n" + text)
    assert p.compile() == []
    return p, p.execute(**kw)


def test_enable_mode_moves_velocity_homing_disable(live):
    server, drive, chan = live
    events = []
    p, result = run(server, chan, f"""DriveState 1 expect switch-on-disabled
DriveEnable 1 {LONG}
DriveMode 1 profile-position {LONG}
DriveMove 1 400 velocity 4000 acceleration 40000 timeout {LONG}
SdoRead 1 0x6064 0 i32 expect 400
DriveMove 1 -100 relative velocity 4000 acceleration 40000 timeout {LONG}
DriveState 1 expect operation-enabled
DriveVelocity 1 500
DriveHoming 1 method 35 timeout {LONG}
DriveDisable 1 {LONG}
""", progress=events.append)
    assert result.completed
    by_line = {r.line: r for r in result.results}
    assert by_line[2].value == "switch on disabled" and "as expected" in by_line[2].message
    assert by_line[5].value == 400 and "moved to 400, at 400" in by_line[5].message
    assert by_line[7].value == 300 and "moved by -100" in by_line[7].message
    assert by_line[10].value == drive.od.get(0x607C).value        # homed on the home offset
    assert drive.state == c.READY_TO_SWITCH_ON
    assert drive.od.get(0x60FF).value == 500 and drive.od.get(0x6098).value == 35
    # the events carry the compiled command: its table row, its converted arguments
    move = next(e for e in events if e.kind == "ok" and e.line == 5)
    assert move.command.name == "DriveMove" and move.command.spec.group == "CiA 402"
    assert move.command.args == (1, 400, 4000, 40000, None, False, False, False, LONG)


def test_fault_wait_state_reset_and_quick_stop(live):
    server, drive, chan = live
    run(server, chan, f"DriveEnable 1 {LONG}\nDriveVelocity 1 2000\n")
    drive.inject_fault(0x4310)
    p, result = run(server, chan, f"""DriveWaitState 1 fault {LONG}
DriveState 1 expect fault
DriveFaultReset 1 {LONG}
DriveEnable 1 {LONG}
DriveVelocity 1 2000
DriveQuickStop 1
DriveWaitState 1 switch-on-disabled {LONG}
""")
    assert result.completed
    assert drive.state == c.SWITCH_ON_DISABLED and drive.velocity == 0


def test_expect_state_mismatch_stops_on_its_line(live):
    server, drive, chan = live
    with pytest.raises(ScriptError) as ei:
        run(server, chan, f"DriveEnable 1 {LONG}\n# the drive is enabled\nDriveState 1 expect fault\nSync\n")
    assert ei.value.line == 4
    assert ei.value.message == "expect failed: drive 1 is operation-enabled, expected fault"


def test_wait_target_time_out_names_line_and_state(live):
    server, drive, chan = live
    with pytest.raises(ScriptError) as ei:
        # 1 count/s towards 10^6 counts: target reached cannot come within 50 ms
        run(server, chan, f"DriveEnable 1 {LONG}\nDriveMove 1 1000000 velocity 1 acceleration 1000 nowait\n"
                          "DriveWaitTarget 1 50\n")
    assert ei.value.line == 4
    assert "time-out" in ei.value.message and "target reached" in ei.value.message
    assert "within 50 ms" in ei.value.message and "operation enabled" in ei.value.message


def test_cancel_during_wait_target(live):
    server, drive, chan = live
    p = CommandParser(server, redirect_open=("virtual", chan))
    p.set_source(f"Open virtual:robot\nDriveEnable 1 {LONG}\n"
                 "DriveMove 1 1000000 velocity 1 acceleration 1000 nowait\nDriveWaitTarget 1 600000\nSync\n")
    run_ = cancel_at_line(p, 4)
    assert run_.cancelled and [r.line for r in run_.results] == [1, 2, 3]


def test_drive_commands_need_an_open_bus():
    server = CanOpenServer()
    try:
        p = CommandParser(server)
        p.set_source("DriveEnable 1\n")
        with pytest.raises(ScriptError, match="line 1: the CAN bus is not open"):
            p.execute()
    finally:
        server.close()


def test_the_editor_words_come_from_the_table():
    """The highlighter and completion take KEYWORDS: every option and choice of the CiA 402 rows."""
    for word in ("velocity", "acceleration", "deceleration", "relative", "queued", "nowait", "timeout",
                 "method", "profile-position", "pv", "homing", "operation-enabled", "fault", "expect"):
        assert word in cs.KEYWORDS
    assert not set(cs.KEYWORDS) & set(cs.TYPES)


# ----------------------------------------------------------------------------- fuzz of the arguments
_WORDS = ["0", "1", "-1", "127", "128", "0x7FFFFFFF", "0x80000000", "-0x80000000", "0xFFFFFFFF", "0x100000000",
          "1.5", "1e999", "nan", "9" * 90, "1" + "0" * 400, "x", "", "velocity", "acceleration", "deceleration",
          "relative", "queued", "nowait", "timeout", "method", "expect", "profile-position", "pp", "PV", "hm",
          "homing", "fault", "operation-enabled", "switch-on-disabled", "Operation-Enabled", "3600000",
          "3600001", "-128", "-129", "\xe9", "\u0663", "//", "#"]
_DRIVE = [name for name, spec in cs.COMMANDS.items() if spec.group == "CiA 402"]


def _check(text):
    commands, errors = compile_script(text)       # must not raise
    n_lines = len(text.split("\n"))
    for line, msg in errors:
        assert 1 <= line <= n_lines and len(msg) < 600
        assert "cannot compile this line" not in msg, msg
    for cmd in commands:
        spec = cmd.spec
        assert spec.group == "CiA 402" and len(cmd.args) == len(spec.args)
        assert 1 <= cmd.args[0] <= 127
        for arg, value in zip(spec.args, cmd.args):
            if arg.name == "MS" and value is not None:
                assert 1 <= value <= cs.MAX_MS
            if arg.name == "POSITION" or arg.name == "VELOCITY":
                assert -2**31 <= value < 2**31
            if arg.name in ("V", "A", "D") and value is not None:
                assert 0 <= value < 2**32
            if arg.flag:
                assert value in (True, False)
            if arg.name == "STATE" and value is not None:
                assert value in c.STATES


def _mutate(rng, line):
    return " ".join(mutate(rng, line.split(), _WORDS, 1))


@pytest.mark.parametrize("seed", range(30))
def test_fuzz_cia402_arguments_never_raise(seed):
    rng = random.Random(7000 + seed)
    lines = []
    for _ in range(400):
        words = [rng.choice(_DRIVE)] + [rng.choice(_WORDS) for _ in range(rng.randrange(0, 12))]
        lines.append(" ".join(words))
    lines += [_mutate(rng, rng.choice(GOOD_CIA402)) for _ in range(200)]
    rng.shuffle(lines)
    _check("\n".join(lines))


# ----------------------------------------------------------------------------- the spec
SPEC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "spec" / "canopen-script.md"


def _spec_blocks():
    return re.findall(r"```\n(.*?)```", SPEC.read_text(encoding="utf-8"), re.S)


def test_the_spec_documents_every_command_of_the_table():
    text = SPEC.read_text(encoding="utf-8")
    for spec in cs.TABLE:
        assert re.search(rf"`{spec.name}\b", text), spec.name
    for spec in cs.TABLE:
        if spec.group == "CiA 402":
            assert f"`{spec.usage}`" in text, spec.usage     # the usage as the table derives it


def test_the_spec_examples_compile_and_the_cia402_one_runs(live):
    server, drive, chan = live
    blocks = _spec_blocks()
    assert len(blocks) >= 2
    for block in blocks:
        assert compile_script(block)[1] == []
    cia = next(b for b in blocks if "DriveMove" in b)
    p, result = run(server, chan, cia.replace("Open virtual:robot\n", "", 1))
    assert result.completed and drive.position == 2000
