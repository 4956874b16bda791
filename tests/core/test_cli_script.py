"""mrs script check / run and mrs export-script (docs/spec/cli.md)."""
from __future__ import annotations

import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
# tests/canopen (no __init__.py) would shadow the canopen package when tests/ is on sys.path
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import can  # noqa: E402
import pytest  # noqa: E402

from core.cli import main  # noqa: E402
from core.world.model import Path, Pose  # noqa: E402
from core.world.project import path_to_xml, read_project  # noqa: E402


@pytest.fixture
def sample(tmp_path):
    project = read_project(ROOT / "projects" / "room.mrp")
    f = tmp_path / "drives.cos"
    f.write_text(project.script_text("scripts/drives.cos"))
    return f


def test_check_ok(sample, capsys):
    assert main(["script", "check", str(sample)]) == 0
    assert "ok (12 commands)" in capsys.readouterr().out


def test_check_reports_every_error_with_file_and_line(tmp_path, capsys):
    lines = ["Sync"] * 30
    lines[20] = "SdoWrite 1 0x6040 0 u16 0x1FFFF"
    lines[27] = "Snyc"
    f = tmp_path / "bad.cos"
    f.write_text("\n".join(lines))
    assert main(["script", "check", str(f)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2
    assert err[0].startswith(f"{f}:21: SdoWrite: VALUE 0x1FFFF does not fit u16")
    assert err[1].startswith(f"{f}:28: unknown command 'Snyc'")


def test_check_unreadable_files(tmp_path, capsys):
    assert main(["script", "check", str(tmp_path / "missing.cos")]) == 2
    assert "cannot read" in capsys.readouterr().err
    f = tmp_path / "latin.cos"
    f.write_bytes(b"Sync\n# caf\xe9\n")
    assert main(["script", "check", str(f)]) == 2
    assert f"{f}:2: not UTF-8" in capsys.readouterr().err


def test_script_without_subcommand(capsys):
    assert main(["script"]) == 2


def test_run_on_simulated_drives_with_trace(sample, tmp_path, capsys):
    trace = tmp_path / "trace.asc"
    assert main(["script", "run", str(sample), "--simulate-drives", "1,2,3", "--log", str(trace)]) == 0
    out = capsys.readouterr().out
    assert f"{sample}:9: SdoRead  1 0x6041 0 u16 expect 0x0237  ->  node 1 0x6041:0 = 0x0237 (567) as expected" in out
    assert "12 steps ok" in out
    ids = [m.arbitration_id for m in can.ASCReader(str(trace))]
    assert 0x000 in ids and 0x601 in ids and 0x581 in ids and 0x080 in ids


def test_run_failing_step_exits_1_naming_the_line(sample, capsys):
    sample.write_text(sample.read_text().replace("expect 0x0237", "expect 0x1234"))
    assert main(["script", "run", str(sample), "--simulate-drives", "1,2,3", "-q"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"{sample}:9: expect failed")


def test_run_with_compile_errors_exits_2(tmp_path, capsys):
    f = tmp_path / "bad.cos"
    f.write_text("Open virtual:x\nSleep soon\n")
    assert main(["script", "run", str(f), "--simulate-drives", "1"]) == 2
    assert f"{f}:2: Sleep: MS 'soon' is not a number" in capsys.readouterr().err


@pytest.mark.parametrize("nodes, message", [("1,x", "'x' is not a node id"), ("0", "out of range"),
                                            ("1,1", "given twice"), (",", "give node ids")])
def test_run_bad_simulate_drives(sample, capsys, nodes, message):
    assert main(["script", "run", str(sample), "--simulate-drives", nodes]) == 2
    assert message in capsys.readouterr().err


def test_run_bus_that_cannot_open(tmp_path, capsys):
    f = tmp_path / "s.cos"
    f.write_text("# a real interface that is not there\nOpen socketcan:no-such-can-device-here\nSync\n")
    assert main(["script", "run", str(f)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"{f}:2: cannot open CAN bus socketcan:no-such-can-device-here")


def _hand_path(tmp_path):
    project = read_project(ROOT / "projects" / "room.mrp")
    r = project.robot
    path = Path([r.start, Pose(5, 1.2, 0.5), Pose(8.5, 2.0, 1.0), r.goal])
    f = tmp_path / "path.xml"
    f.write_bytes(path_to_xml(path))
    return f


def test_export_script_then_run_it(tmp_path, capsys):
    out = tmp_path / "room.cos"
    path = _hand_path(tmp_path)
    assert main(["export-script", str(ROOT / "projects" / "room.mrp"), "--path", str(path), "--out", str(out),
                 "--time-scale", "40", "--no-verify"]) == 0
    assert "motions for drives [1, 2, 3]" in capsys.readouterr().out
    assert "expect" not in out.read_text().split("# motion 1/")[1]    # --no-verify: no position checks
    assert main(["script", "check", str(out)]) == 0
    assert main(["script", "run", str(out), "--simulate-drives", "1,2,3", "-q"]) == 0


def test_export_script_plans_when_the_project_has_no_path(tmp_path, capsys):
    out = tmp_path / "narrow.cos"
    assert main(["export-script", str(ROOT / "projects" / "narrow.mrp"), "--out", str(out)]) == 0
    assert out.read_text().startswith("# generated by Mobile Robot Studio from project")


def test_export_script_bad_input(tmp_path, capsys):
    room = str(ROOT / "projects" / "room.mrp")
    assert main(["export-script", room, "--path", str(tmp_path / "none.xml"), "--out", str(tmp_path / "x.cos")]) == 2
    assert "cannot read" in capsys.readouterr().err
    bad = tmp_path / "bad.xml"
    bad.write_text("<path><configuration x='1'/>\n</pat>")
    assert main(["export-script", room, "--path", str(bad), "--out", str(tmp_path / "x.cos")]) == 2
    assert "bad.xml:" in capsys.readouterr().err
    assert main(["export-script", str(tmp_path / "nothing.mrp"), "--out", str(tmp_path / "x.cos")]) == 2
    assert main(["export-script", room, "--path", str(_hand_path(tmp_path)), "--bus", "nosuch:x",
                 "--out", str(tmp_path / "x.cos")]) == 2
    assert "unknown CAN interface" in capsys.readouterr().err
    assert not (tmp_path / "x.cos").exists()


def test_run_and_check_print_untrusted_text_escaped(tmp_path, capsys):
    """The file name and the script's words reach the terminal through core.world.text.clean: an
    escape sequence in the file name and a bidi mark in a channel name are shown, not obeyed."""
    f = tmp_path / "evil\x1b[2J.cos"
    f.write_text("Open virtual:ro\u200fbot\nSync\n", encoding="utf-8")
    assert main(["script", "check", str(f)]) == 0
    assert main(["script", "run", str(f), "--simulate-drives", "1"]) == 0
    f.write_text("Open virtual:x\nSdoRead 1 0x1000 0 u8 expect \u200e1\n", encoding="utf-8")
    assert main(["script", "run", str(f), "--simulate-drives", "1"]) == 2
    captured = capsys.readouterr()
    text = captured.out + captured.err
    assert "\x1b" not in text and "\u200f" not in text and "\u200e" not in text
    assert "evil\\x1b[2J.cos:1: Open virtual:ro\\u200fbot  ->  opened virtual:" in captured.out
    assert "evil\\x1b[2J.cos: ok (2 commands)" in captured.out
    assert "evil\\x1b[2J.cos:2: SdoRead: expected VALUE" in captured.err


def test_export_script_a_drive_name_cannot_add_a_command(tmp_path, capsys):
    """Issue 15: a newline in a drive's name (from the project file) must not end the comment
    the name is written in, or the line after it would run as a command."""
    from core.world.project import save_project

    project = read_project(ROOT / "projects" / "room.mrp")
    project.robot.drives[0].name = "left\nSdoWrite 1 0x6040 0 u16 0\n#"
    room = tmp_path / "evil.mrp"
    save_project(project, room)
    out = tmp_path / "evil.cos"
    assert main(["export-script", str(room), "--path", str(_hand_path(tmp_path)), "--out", str(out)]) == 0
    text = out.read_text()
    from canopen.script import compile_script

    commands, errors = compile_script(text)
    assert errors == []
    assert not [c for c in commands if c.args[:3] == (1, 0x6040, 0) and c.args[-1] == 0]
    assert "left\\u000aSdoWrite 1 0x6040 0 u16 0\\u000a#" in text


def _interrupted_run(tmp_path, *options, sigint_ignored=False):
    """``mrs script run`` of a script that sets simulated drive 1 moving and sleeps, in a child
    process that gets Ctrl+C (SIGINT) once the move has started; returns (exit code, stderr, trace)."""
    import signal
    import subprocess

    script = tmp_path / "move.cos"
    script.write_text("Open virtual:robot\nSdoWrite 1 0x605A 0 i16 6\nDriveEnable 1\nDriveVelocity 1 5000\n"
                      "Sleep 600000\n")
    trace = tmp_path / "trace.asc"
    proc = subprocess.Popen([sys.executable, "-m", "core.cli", "script", "run", str(script), "--simulate-drives", "1",
                             "--log", str(trace), *options], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None)
    try:
        for line in proc.stdout:                     # each step's line is flushed when it is done
            if "DriveVelocity 1 5000  ->" in line:
                break
        else:
            pytest.fail(f"the run ended early: {proc.wait(60)} {proc.stderr.read()}")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err, trace.read_text()


def test_ctrl_c_cancels_the_run_and_quick_stops_the_drives(tmp_path):
    code, err, trace = _interrupted_run(tmp_path)
    assert code == 130
    assert "move.cos: interrupted after 4 steps; quick stop sent to drive 1" in err and "Traceback" not in err
    assert "2B 40 60 00 02 00" in trace.upper()      # the SDO write of controlword 0x0002 to node 1


def test_ctrl_c_stops_the_drives_even_when_sigint_was_inherited_ignored(tmp_path):
    """A process started in the background of a non-interactive shell (nohup, ``cmd &`` in a
    script, a test runner so started) inherits SIGINT ignored, and Python then installs no
    KeyboardInterrupt handler: the run went on after Ctrl+C.  ``mrs script run`` takes SIGINT
    itself."""
    code, err, trace = _interrupted_run(tmp_path, sigint_ignored=True)
    assert code == 130
    assert "quick stop sent to drive 1" in err and "2B 40 60 00 02 00" in trace.upper()


def test_ctrl_c_with_leave_drives_running(tmp_path):
    code, err, trace = _interrupted_run(tmp_path, "--leave-drives-running")
    assert code == 130 and "move.cos: interrupted after 4 steps\n" in err
    assert "quick stop sent" not in err and "2B 40 60 00 02 00" not in trace.upper()


def test_a_failing_step_says_which_drives_were_stopped(tmp_path, capsys):
    f = tmp_path / "fail.cos"
    f.write_text("Open virtual:robot\nDriveEnable 1\nDriveVelocity 1 5000\nSdoRead 1 0x1000 0 u32 expect 0\n")
    assert main(["script", "run", str(f), "--simulate-drives", "1", "-q"]) == 1
    err = capsys.readouterr().err
    assert "fail.cos:4: expect failed" in err and "fail.cos:4: quick stop sent to drive 1" in err
    assert main(["script", "run", str(f), "--simulate-drives", "1", "-q", "--leave-drives-running"]) == 1
    assert "quick stop" not in capsys.readouterr().err
