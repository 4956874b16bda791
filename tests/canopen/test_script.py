"""CommandParser compile tests: every command, every argument error, comments, numbers, lines.
Nothing here touches a bus."""
from __future__ import annotations

import pytest

from canopen.script import (COMMANDS, TABLE, CommandParser, ScriptError, compile_line, compile_script, parse_bitrate,
                            parse_int, strip_comment)


def compile_text(text):
    p = CommandParser(None)
    p.set_source(text)
    return p, p.compile()


# ----------------------------------------------------------------------------- lexing
@pytest.mark.parametrize("text, value", [
    ("0", 0), ("12", 12), ("-12", -12), ("+7", 7), ("0x6040", 0x6040), ("0X1f", 0x1F), ("-0x10", -16),
    ("0b1010", 10), ("0B11", 3), ("-0b1", -1), ("007", 7),
])
def test_numbers_in_all_bases(text, value):
    assert parse_int(text) == value


@pytest.mark.parametrize("text", ["", "x", "0x", "0b2", "1.5", "12a", "0xG1", "--1", "1e3"])
def test_bad_numbers(text):
    with pytest.raises(ValueError, match="not a number"):
        parse_int(text)


@pytest.mark.parametrize("text, value", [("500000", 500_000), ("500k", 500_000), ("500K", 500_000),
                                         ("1M", 1_000_000), ("1m", 1_000_000), ("125k", 125_000),
                                         ("10k", 10_000), ("800k", 800_000), ("0.5M", 500_000)])
def test_bitrates(text, value):
    assert parse_bitrate(text) == value


@pytest.mark.parametrize("text", ["300k", "2M", "500", "fast", "1G"])
def test_bad_bitrates(text):
    with pytest.raises(ValueError):
        parse_bitrate(text)


def test_both_comment_styles_and_blank_lines():
    text = ("# a whole-line hash comment\n"
            "// a whole-line slash comment\n"
            "\n"
            "   \n"
            "Sync # trailing hash\n"
            "Sync // trailing slashes\n"
            "Open slcan:/dev/ttyUSB0   // a single slash in a channel is not a comment\n"
            "Sleep 5#no space\n"
            "Sleep 6//no space\n")
    p, errors = compile_text(text)
    assert errors == []
    assert [(c.line, c.name) for c in p.commands] == [(5, "Sync"), (6, "Sync"), (7, "Open"), (8, "Sleep"),
                                                      (9, "Sleep")]
    assert p.commands[2].args == ("slcan", "/dev/ttyUSB0")
    assert p.commands[3].args == (5,) and p.commands[4].args == (6,)
    assert strip_comment("Sync // x # y") == "Sync "
    assert strip_comment("Sync # x // y") == "Sync "


def test_set_source_removes_comments_and_keeps_line_numbers():
    p = CommandParser(None)
    p.set_source("Sync // one\n\n# two\nSleep 1\n")
    assert p.lines == ["Sync ", "", "", "Sleep 1"]
    assert p.compile() == []
    assert [c.line for c in p.commands] == [1, 4]


def test_command_names_are_case_insensitive():
    p, errors = compile_text("sdowrite 1 0x6040 0 U16 0x0F\nSDOREAD 1 0x6041 0 u16 EXPECT 0x0237\nsYnC\n"
                             "startremotenode 0\nwaitstate 1 Operational\nlssswitchglobal Configuration\n")
    assert errors == []
    assert [c.name for c in p.commands] == ["SdoWrite", "SdoRead", "Sync", "StartRemoteNode", "WaitState",
                                            "LssSwitchGlobal"]
    assert p.commands[1].args == (1, 0x6041, 0, "u16", 0x0237, None)


# ----------------------------------------------------------------------------- every command, good
GOOD = [
    ("Open virtual:robot", "Open", ("virtual", "robot")),
    ("Open socketcan:can0", "Open", ("socketcan", "can0")),
    ("Open pcan:PCAN_USBBUS1", "Open", ("pcan", "PCAN_USBBUS1")),
    ("Open slcan:/dev/ttyUSB0", "Open", ("slcan", "/dev/ttyUSB0")),
    ("Open virtual", "Open", ("virtual", None)),
    ("Init 500k", "Init", (500_000,)),
    ("Init 1M", "Init", (1_000_000,)),
    ("Init 250000", "Init", (250_000,)),
    ("Close", "Close", ()),
    ("Sleep 100", "Sleep", (100,)),
    ("Sleep 0", "Sleep", (0,)),
    ("Send 0x201 1 2 0xFF 0b1", "Send", (0x201, bytes([1, 2, 255, 1]))),
    ("Send 0x7FF", "Send", (0x7FF, b"")),
    ("Send 0 1 2 3 4 5 6 7 8", "Send", (0, bytes(range(1, 9)))),
    ("StartRemoteNode 1", "StartRemoteNode", (1,)),
    ("StartRemoteNode 0", "StartRemoteNode", (0,)),
    ("StopRemoteNode 127", "StopRemoteNode", (127,)),
    ("EnterPreOperational 0x02", "EnterPreOperational", (2,)),
    ("ResetNode 3", "ResetNode", (3,)),
    ("ResetCommunication 0", "ResetCommunication", (0,)),
    ("WaitBootup 1", "WaitBootup", (1, 5000)),
    ("WaitBootup 1 250", "WaitBootup", (1, 250)),
    ("WaitState 2 operational", "WaitState", (2, "operational", 5000)),
    ("WaitState 2 pre-operational 100", "WaitState", (2, "pre-operational", 100)),
    ("WaitState 2 stopped 0x64", "WaitState", (2, "stopped", 100)),
    ("Sync", "Sync", ()),
    ("SdoWrite 1 0x6060 0 i8 -3", "SdoWrite", (1, 0x6060, 0, "i8", -3)),
    ("SdoWrite 1 0x6040 0 u16 0x0F", "SdoWrite", (1, 0x6040, 0, "u16", 15)),
    ("SdoWrite 1 0x607A 0 i32 -2147483648", "SdoWrite", (1, 0x607A, 0, "i32", -2147483648)),
    ("SdoWrite 1 0x6081 0 u32 0xFFFFFFFF", "SdoWrite", (1, 0x6081, 0, "u32", 0xFFFFFFFF)),
    ("SdoWrite 1 0x2000 255 u8 0b11111111", "SdoWrite", (1, 0x2000, 255, "u8", 255)),
    ("SdoWrite 1 0x2000 1 i16 -32768", "SdoWrite", (1, 0x2000, 1, "i16", -32768)),
    ("SdoWrite 1 0x2002 0 f32 1.5", "SdoWrite", (1, 0x2002, 0, "f32", 1.5)),
    ("SdoWrite 1 0x2002 0 f32 -2e3", "SdoWrite", (1, 0x2002, 0, "f32", -2000.0)),
    ("SdoWrite 1 0x2002 0 f32 7", "SdoWrite", (1, 0x2002, 0, "f32", 7.0)),
    ("SdoRead 1 0x6041 0 u16", "SdoRead", (1, 0x6041, 0, "u16", None, None)),
    ("SdoRead 1 0x6041 0 u16 expect 0x0237", "SdoRead", (1, 0x6041, 0, "u16", 0x0237, None)),
    ("SdoRead 1 0x6064 0 i32 expect -5", "SdoRead", (1, 0x6064, 0, "i32", -5, None)),
    ("SdoRead 1 0x6064 0 i32 within 20 expect -5", "SdoRead", (1, 0x6064, 0, "i32", -5, 20)),
    ("PdoWrite 1 1 0x0F 0x00", "PdoWrite", (1, 1, b"\x0f\x00")),
    ("PdoWrite 5 4 1 2 3 4 5 6 7 8", "PdoWrite", (5, 4, bytes(range(1, 9)))),
    ("LssSwitchGlobal configuration", "LssSwitchGlobal", ("configuration",)),
    ("LssSwitchGlobal waiting", "LssSwitchGlobal", ("waiting",)),
    ("LssSetNodeId 5", "LssSetNodeId", (5,)),
    ("LssSetNodeId 255", "LssSetNodeId", (255,)),
    ("LssSetBitTiming 2", "LssSetBitTiming", (2,)),
    ("LssStore", "LssStore", ()),
    # CiA 402 (canopen.cia402.Cia402Master)
    ("DriveEnable 1", "DriveEnable", (1, 5000)),
    ("DriveEnable 2 250", "DriveEnable", (2, 250)),
    ("DriveDisable 3", "DriveDisable", (3, 5000)),
    ("DriveQuickStop 127", "DriveQuickStop", (127,)),
    ("DriveFaultReset 1 100", "DriveFaultReset", (1, 100)),
    ("DriveMode 1 profile-position", "DriveMode", (1, 1, 5000)),
    ("DriveMode 1 PV 200", "DriveMode", (1, 3, 200)),
    ("DriveMode 1 hm", "DriveMode", (1, 6, 5000)),
    ("DriveMode 1 -1", "DriveMode", (1, -1, 5000)),
    ("DriveMove 1 5000", "DriveMove", (1, 5000, None, None, None, False, False, False, 5000)),
    ("DriveMove 1 -0x10 velocity 2000 acceleration 4000", "DriveMove",
     (1, -16, 2000, 4000, None, False, False, False, 5000)),
    ("DriveMove 2 100 NoWait relative deceleration 9 timeout 60000 queued velocity 0xFFFFFFFF", "DriveMove",
     (2, 100, 0xFFFFFFFF, None, 9, True, True, True, 60000)),
    ("DriveVelocity 1 -1000", "DriveVelocity", (1, -1000)),
    ("DriveHoming 1", "DriveHoming", (1, None, 5000)),
    ("DriveHoming 1 method 35 timeout 20000", "DriveHoming", (1, 35, 20000)),
    ("DriveHoming 1 timeout 10 method -3", "DriveHoming", (1, -3, 10)),
    ("DriveWaitTarget 1", "DriveWaitTarget", (1, 5000)),
    ("DriveWaitTarget 1 30000", "DriveWaitTarget", (1, 30000)),
    ("DriveWaitState 1 operation-enabled", "DriveWaitState", (1, "operation enabled", 5000)),
    ("DriveWaitState 1 Switch-On-Disabled 10", "DriveWaitState", (1, "switch on disabled", 10)),
    ("DriveState 1", "DriveState", (1, None)),
    ("DriveState 1 expect fault", "DriveState", (1, "fault")),
]


@pytest.mark.parametrize("text, name, args", GOOD)
def test_every_command_compiles(text, name, args):
    cmd = compile_line(text, 7)
    assert (cmd.line, cmd.name, cmd.args) == (7, name, args)


def test_the_good_list_covers_every_command():
    assert {name for _, name, _ in GOOD} == set(COMMANDS)


# ----------------------------------------------------------------------------- every argument error
BAD = [
    ("Frobnicate 1", "unknown command 'Frobnicate'"),
    ("SdoWrit 1 0x6040 0 u16 6", "did you mean SdoWrite?"),
    ("Open", "Open: missing INTERFACE[:CHANNEL]"),
    ("Open virtual:robot extra", "Open: too many arguments"),
    ("Open nosuchbus:x", "Open: unknown CAN interface 'nosuchbus'"),
    ("Open virtual:", "Open: CHANNEL after ':' is empty"),
    ("Open :robot", "Open: INTERFACE is empty"),
    ("Init", "Init: missing BITRATE"),
    ("Init 300k", "Init: BITRATE 300k is not a CANopen bit rate"),
    ("Init fast", "Init: BITRATE 'fast' is not a bit rate"),
    ("Init 500k 1M", "Init: too many arguments"),
    ("Close now", "Close: too many arguments: 'now'"),
    ("Sleep", "Sleep: missing MS"),
    ("Sleep -1", "Sleep: MS -1 is out of range (0 ... 3600000)"),
    ("Sleep 1.5", "Sleep: MS '1.5' is not a number"),
    ("Sleep 1 2", "Sleep: too many arguments"),
    ("Send", "Send: missing COBID"),
    ("Send 0x800 1", "Send: COBID 0x800 is out of range (0 ... 0x7FF)"),
    ("Send -1", "Send: COBID -1 is out of range"),
    ("Send 0x201 256", "Send: BYTE 256 is out of range (0 ... 255)"),
    ("Send 0x201 -1", "Send: BYTE -1 is out of range"),
    ("Send 0x201 x", "Send: BYTE 'x' is not a number"),
    ("Send 0x201 1 2 3 4 5 6 7 8 9", "Send: at most 8 data bytes, got 9"),
    ("StartRemoteNode", "StartRemoteNode: missing NODE"),
    ("StartRemoteNode 128", "StartRemoteNode: NODE 128 is out of range (0 ... 127)"),
    ("StopRemoteNode -1", "StopRemoteNode: NODE -1 is out of range"),
    ("EnterPreOperational one", "EnterPreOperational: NODE 'one' is not a number"),
    ("ResetNode 1 2", "ResetNode: too many arguments: '2'"),
    ("ResetCommunication", "ResetCommunication: missing NODE"),
    ("WaitBootup", "WaitBootup: missing NODE"),
    ("WaitBootup 0", "WaitBootup: NODE 0 is out of range (1 ... 127)"),
    ("WaitBootup 1 0", "WaitBootup: MS 0 is out of range (1 ... 3600000)"),
    ("WaitBootup 1 100 3", "WaitBootup: too many arguments"),
    ("WaitState 1", "WaitState: missing STATE"),
    ("WaitState 1 running", "WaitState: STATE 'running' is unknown"),
    ("WaitState 1 operational x", "WaitState: MS 'x' is not a number"),
    ("WaitState 200 operational", "WaitState: NODE 200 is out of range"),
    ("Sync 1", "Sync: too many arguments: '1'"),
    ("SdoWrite 1 0x6040 0 u16", "SdoWrite: missing VALUE"),
    ("SdoWrite 1 0x6040", "SdoWrite: missing SUB TYPE VALUE"),
    ("SdoWrite", "SdoWrite: missing NODE INDEX SUB TYPE VALUE"),
    ("SdoWrite 1 0x6040 0 u16 6 7", "SdoWrite: too many arguments: '7'"),
    ("SdoWrite 0 0x6040 0 u16 6", "SdoWrite: NODE 0 is out of range (1 ... 127)"),
    ("SdoWrite 128 0x6040 0 u16 6", "SdoWrite: NODE 128 is out of range"),
    ("SdoWrite 1 0x10000 0 u16 6", "SdoWrite: INDEX 0x10000 is out of range (0 ... 0xFFFF)"),
    ("SdoWrite 1 six 0 u16 6", "SdoWrite: INDEX 'six' is not a number"),
    ("SdoWrite 1 0x6040 256 u16 6", "SdoWrite: SUB 256 is out of range (0 ... 255)"),
    ("SdoWrite 1 0x6040 0 u64 6", "SdoWrite: TYPE 'u64' is unknown (use i8, i16, i32, u8, u16, u32, f32)"),
    ("SdoWrite 1 0x6040 0 u16 0x10000", "SdoWrite: VALUE 0x10000 does not fit u16 (0 ... 65535)"),
    ("SdoWrite 1 0x6040 0 u16 -1", "SdoWrite: VALUE -1 does not fit u16"),
    ("SdoWrite 1 0x6060 0 i8 128", "SdoWrite: VALUE 128 does not fit i8 (-128 ... 127)"),
    ("SdoWrite 1 0x6060 0 i8 -129", "SdoWrite: VALUE -129 does not fit i8"),
    ("SdoWrite 1 0x607A 0 i32 0x80000000", "SdoWrite: VALUE 0x80000000 does not fit i32"),
    ("SdoWrite 1 0x6081 0 u32 0x100000000", "SdoWrite: VALUE 0x100000000 does not fit u32"),
    ("SdoWrite 1 0x6040 0 u8 256", "SdoWrite: VALUE 256 does not fit u8 (0 ... 255)"),
    ("SdoWrite 1 0x6040 0 i16 40000", "SdoWrite: VALUE 40000 does not fit i16"),
    ("SdoWrite 1 0x6040 0 u16 1.5", "SdoWrite: VALUE '1.5' is not a number"),
    ("SdoWrite 1 0x2002 0 f32 abc", "SdoWrite: VALUE 'abc' is not a number"),
    ("SdoWrite 1 0x2002 0 f32 1e39", "SdoWrite: VALUE 1e39"),
    ("SdoRead 1 0x6041 0", "SdoRead: missing TYPE"),
    ("SdoRead 1 0x6041 0 u16 expect", "SdoRead: missing VALUE after expect"),
    ("SdoRead 1 0x6041 0 u16 equals 5", "SdoRead: expected 'expect VALUE' or 'within WINDOW' after TYPE, got 'equals'"),
    ("SdoRead 1 0x6041 0 u16 expect 1 2", "SdoRead: expected 'within WINDOW' after expect, got '2'"),
    ("SdoRead 1 0x6041 0 u16 expect 1 within -1", "SdoRead: WINDOW -1 is out of range"),
    ("SdoRead 1 0x6041 0 u16 expect 0x10000", "SdoRead: expected VALUE 0x10000 does not fit u16"),
    ("SdoRead 1 0x6041 0 str", "SdoRead: TYPE 'str' is unknown"),
    ("SdoRead 0 0x6041 0 u16", "SdoRead: NODE 0 is out of range"),
    ("PdoWrite 1 1", "PdoWrite: missing BYTE"),
    ("PdoWrite 1", "PdoWrite: missing N BYTE"),
    ("PdoWrite 1 0 1", "PdoWrite: N 0 is out of range (1 ... 4)"),
    ("PdoWrite 1 5 1", "PdoWrite: N 5 is out of range (1 ... 4)"),
    ("PdoWrite 0 1 1", "PdoWrite: NODE 0 is out of range (1 ... 127)"),
    ("PdoWrite 1 1 300", "PdoWrite: BYTE 300 is out of range"),
    ("PdoWrite 1 1 1 2 3 4 5 6 7 8 9", "PdoWrite: at most 8 data bytes, got 9"),
    ("LssSwitchGlobal", "LssSwitchGlobal: missing configuration|waiting"),
    ("LssSwitchGlobal sleeping", "LssSwitchGlobal: MODE 'sleeping' is unknown (use configuration or waiting)"),
    ("LssSwitchGlobal waiting now", "LssSwitchGlobal: too many arguments"),
    ("LssSetNodeId", "LssSetNodeId: missing N"),
    ("LssSetNodeId 0", "LssSetNodeId: N 0 is out of range (1 ... 127, or 255 for unconfigured)"),
    ("LssSetNodeId 128", "LssSetNodeId: N 128 is out of range"),
    ("LssSetNodeId x", "LssSetNodeId: N 'x' is not a number"),
    ("LssSetBitTiming", "LssSetBitTiming: missing INDEX"),
    ("LssSetBitTiming 9", "LssSetBitTiming: INDEX 9 is out of range (0 ... 8)"),
    ("LssStore 1", "LssStore: too many arguments"),
    ("DriveEnable", "DriveEnable: missing NODE (usage: DriveEnable NODE [MS])"),
    ("DriveEnable 0", "DriveEnable: NODE 0 is out of range (1 ... 127)"),
    ("DriveEnable 1 0", "DriveEnable: MS 0 is out of range (1 ... 3600000)"),
    ("DriveEnable 1 5 6", "DriveEnable: too many arguments: '6'"),
    ("DriveDisable 128", "DriveDisable: NODE 128 is out of range"),
    ("DriveQuickStop 1 100", "DriveQuickStop: too many arguments: '100'"),
    ("DriveFaultReset x", "DriveFaultReset: NODE 'x' is not a number"),
    ("DriveMode 1", "DriveMode: missing MODE"),
    ("DriveMode 1 teleport", "DriveMode: MODE 'teleport' is unknown (use profile-position, profile-velocity"),
    ("DriveMode 1 128", "DriveMode: MODE 128 is out of range (-128 ... 127)"),
    ("DriveMove 1", "DriveMove: missing POSITION"),
    ("DriveMove 1 0x80000000", "DriveMove: POSITION 0x80000000 does not fit i32"),
    ("DriveMove 1 1.5", "DriveMove: POSITION '1.5' is not a number"),
    ("DriveMove 1 10 velocity", "DriveMove: missing V after velocity"),
    ("DriveMove 1 10 velocity -1", "DriveMove: V -1 does not fit u32"),
    ("DriveMove 1 10 acceleration 0x100000000", "DriveMove: A 0x100000000 does not fit u32"),
    ("DriveMove 1 10 relative relative", "DriveMove: 'relative' is given twice"),
    ("DriveMove 1 10 fast", "DriveMove: expected 'velocity V', 'acceleration A', 'deceleration D', 'relative', "
                            "'queued', 'nowait' or 'timeout MS' after POSITION, got 'fast'"),
    ("DriveMove 1 10 timeout 0", "DriveMove: MS 0 is out of range"),
    ("DriveVelocity 1", "DriveVelocity: missing VELOCITY"),
    ("DriveVelocity 1 -0x80000001", "DriveVelocity: VELOCITY -0x80000001 does not fit i32"),
    ("DriveHoming 1 method 200", "DriveHoming: M 200 is out of range (-128 ... 127)"),
    ("DriveHoming 1 35", "DriveHoming: expected 'method M' or 'timeout MS' after NODE, got '35'"),
    ("DriveWaitTarget 1 x", "DriveWaitTarget: MS 'x' is not a number"),
    ("DriveWaitState 1", "DriveWaitState: missing STATE"),
    ("DriveWaitState 1 running", "DriveWaitState: STATE 'running' is unknown (use not-ready-to-switch-on, "),
    ("DriveState 1 expect", "DriveState: missing STATE after expect"),
    ("DriveState 1 expect enabled", "DriveState: STATE 'enabled' is unknown"),
    ("DriveState 1 operation-enabled", "DriveState: expected 'expect STATE' after NODE, got 'operation-enabled'"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_every_argument_error(text, message):
    # the bad line sits on line 3 of a script between good lines: the error names line 3 only
    p, errors = compile_text(f"Open virtual:robot\n# comment\n{text}   // trailing comment\nSync\n")
    assert len(errors) == 1, errors
    line, msg = errors[0]
    assert line == 3
    assert message in msg
    assert [c.line for c in p.commands] == [1, 4]


def test_bad_list_covers_every_command():
    named = {t.split()[0] for t, _ in BAD}
    assert set(COMMANDS) <= named


def test_errors_on_lines_21_and_28_are_both_reported():
    """The thesis's figure 31: two syntax errors, both reported with their lines."""
    lines = ["# drive 1 to Operation enabled"] + ["Sync"] * 30
    lines[20] = "SdoWrite 1 0x6040 0 u16 0x1FFFF   // line 21: value too big"
    lines[27] = "SdoRaed 1 0x6041 0 u16           // line 28: typo"
    errors = compile_text("\n".join(lines))[1]
    assert [line for line, _ in errors] == [21, 28]
    assert "does not fit u16" in errors[0][1]
    assert "unknown command 'SdoRaed'" in errors[1][1] and "SdoRead" in errors[1][1]


def test_all_errors_collected_and_nothing_sent():
    class Server:  # any call would be a send
        def __getattr__(self, name):
            raise AssertionError(f"compile called server.{name}")

    p = CommandParser(Server())
    p.set_source("Sync 1\nSleep x\nOpen\nSdoRead 1 2 3 u99\n")
    errors = p.compile()
    assert [line for line, _ in errors] == [1, 2, 3, 4]


def test_execute_refuses_a_script_with_compile_errors():
    p = CommandParser(None)
    p.set_source("Sync\nSleep x\nSync 2\n")
    with pytest.raises(ScriptError) as ei:
        p.execute()
    assert ei.value.line == 2 and "and 1 more errors" in ei.value.message
    assert str(ei.value).startswith("line 2: ")


def test_compile_script_function_and_commands_text():
    commands, errors = compile_script("Sync  // x\n  Sleep 3\n")
    assert errors == []
    assert [(c.line, c.text) for c in commands] == [(1, "Sync"), (2, "Sleep 3")]


def test_do_command_rejects_bad_text():
    p = CommandParser(None)
    with pytest.raises(ScriptError, match="line 1: unknown command"):
        p.do_command("Hello")
    with pytest.raises(ScriptError, match="no command"):
        p.do_command("   // only a comment")


def test_spec_example_compiles():
    text = """# bring drive 1 to Operation enabled and move in profile velocity mode
Open virtual:robot
Init 500k
StartRemoteNode 1
SdoWrite 1 0x6060 0 i8 3          // modes of operation: profile velocity
SdoWrite 1 0x6040 0 u16 0x06      // shutdown
SdoWrite 1 0x6040 0 u16 0x07      // switch on
SdoWrite 1 0x6040 0 u16 0x0F      // enable operation
SdoRead  1 0x6041 0 u16 expect 0x0237
SdoWrite 1 0x60FF 0 i32 1000      // target velocity
Sync
Sleep 100
Close
"""
    p, errors = compile_text(text)
    assert errors == []
    assert len(p.commands) == 12 and p.commands[0].line == 2 and p.commands[-1].line == 13


def test_one_command_table_for_compile_and_run():
    """Every row of the table holds its arguments, help and executor; the runner has no step of
    its own (compile and execute both read the table), and the usage is derived from the
    arguments."""
    assert not [name for name in dir(CommandParser) if name.startswith("_x_")]
    for spec in TABLE:
        assert COMMANDS[spec.name] is spec
        assert callable(spec.execute) and spec.help
        assert spec.usage == f"{spec.name} {' '.join(a.usage for a in spec.args)}".strip()
    assert COMMANDS["SdoRead"].syntax == "NODE INDEX SUB TYPE [expect VALUE] [within WINDOW]"
    assert COMMANDS["Send"].syntax == "COBID [BYTE ...]"
    assert COMMANDS["PdoWrite"].syntax == "NODE N BYTE ..."


def test_a_new_row_is_compiled_and_run_from_the_table_alone(monkeypatch):
    """Adding a command is adding one row: the compiler, the usage errors and the runner pick it up."""
    from canopen import script_table as st

    calls = []
    row = st.CommandSpec("Poke", "CAN", (st.node(), st.integer("COUNT", 1, 3, optional=True, default=1),),
                         "test row", lambda step, n, count: (calls.append((n, count)) or f"poked {n}", count),
                         needs_bus=False)
    monkeypatch.setitem(st.COMMANDS, "Poke", row)
    monkeypatch.setitem(st._BY_KEY, "poke", row)
    commands, errors = compile_script("poke 5 2\nPoke 0\nPoke 1 2 3\n")
    assert [(c.name, c.args) for c in commands] == [("Poke", (5, 2))]
    assert errors == [(2, "Poke: NODE 0 is out of range (1 ... 127)"),
                      (3, "Poke: too many arguments: '3' (usage: Poke NODE [COUNT])")]

    class Server:
        is_open = False
    r = CommandParser(Server()).do_command(commands[0])
    assert r.ok and r.value == 2 and r.message == "poked 5" and calls == [(5, 2)]
