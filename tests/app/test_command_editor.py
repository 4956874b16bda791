"""pytest-qt tests of the Command editor: typing, compile marks, runs on the simulated robot,
stop, failing steps, find/replace, completion, files and project scripts, bus monitor."""
from __future__ import annotations

import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
# tests/canopen (no __init__.py) would shadow the canopen package when tests/ is on sys.path
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import can  # noqa: E402
import pytest  # noqa: E402
from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtWidgets import QMessageBox  # noqa: E402

from app import messages  # noqa: E402

from app.command_editor import CommandEditor  # noqa: E402
from app.command_editor.highlighter import FORMATS  # noqa: E402
from canopen.devices import OPERATION_ENABLED, QUICK_STOP_ACTIVE  # noqa: E402
from core.session.engine import MobileRobotEngine  # noqa: E402
from core.world.model import Path, Pose  # noqa: E402

T = 30_000   # ms: every wait has this time-out (generous: the machine may be loaded)


@pytest.fixture
def engine():
    e = MobileRobotEngine()
    e.open(ROOT / "projects" / "room.mrp")
    return e


@pytest.fixture
def window(qtbot, engine, monkeypatch):
    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    w = CommandEditor(engine)
    qtbot.addWidget(w)
    w.show()
    qtbot.waitExposed(w)
    yield w
    w.shutdown()
    w.editor.document().setModified(False)     # closing must not ask about unsaved changes


def type_script(qtbot, w, text):
    w.editor.clear()
    w.editor.setFocus()
    for line in text.splitlines():
        qtbot.keyClicks(w.editor, line)
        if w.editor.completer.popup().isVisible():
            w.editor.completer.popup().hide()
        qtbot.keyClick(w.editor, Qt.Key.Key_Return)


GOOD = """# drive 2 to Operation enabled
Open virtual:robot
StartRemoteNode 2
SdoWrite 2 0x6060 0 i8 3
SdoWrite 2 0x6040 0 u16 0x06
SdoWrite 2 0x6040 0 u16 0x07
SdoWrite 2 0x6040 0 u16 0x0F
SdoRead 2 0x6041 0 u16 expect 0x0237
SdoWrite 2 0x60FF 0 i32 500
Sync
"""


def test_type_compile_and_find_errors_on_their_lines(qtbot, window):
    lines = ["# a script with two errors"] + ["Sync"] * 29
    lines[20] = "SdoWrite 1 0x6040 0 u16 0x1FFFF"     # line 21
    lines[27] = "Snyc // typo"                       # line 28
    type_script(qtbot, window, "\n".join(lines[:30]))
    assert window.text().splitlines()[20] == "SdoWrite 1 0x6040 0 u16 0x1FFFF"
    errors = window.compile()
    assert [line for line, _ in errors] == [21, 28]
    assert sorted(window.editor.error_lines()) == [21, 28]
    texts = [window.errors_list.item(i).text() for i in range(window.errors_list.count())]
    assert texts[0].startswith("line 21: SdoWrite: VALUE 0x1FFFF does not fit u16")
    assert texts[1].startswith("line 28: unknown command 'Snyc'")
    # clicking an entry jumps to its line
    window.editor.go_to_line(1)
    item = window.errors_list.item(1)
    rect = window.errors_list.visualItemRect(item)
    qtbot.mouseClick(window.errors_list.viewport(), Qt.MouseButton.LeftButton, pos=rect.center())
    assert window.editor.current_line() == 28
    # fixing the lines clears the marks (re-compiled shortly after the edit)
    window.set_text(window.text().replace("0x1FFFF", "0x1F").replace("Snyc", "Sync"), modified=True)
    assert window.compile() == []
    assert window.editor.error_lines() == {} and window.errors_list.count() == 0


def test_edit_recompiles_marked_script(qtbot, window):
    window.set_text("Sync\nSleep x\n")
    window.compile()
    assert list(window.editor.error_lines()) == [2]
    cursor = window.editor.textCursor()
    cursor.movePosition(cursor.MoveOperation.End)
    window.editor.setTextCursor(cursor)
    qtbot.keyClick(window.editor, Qt.Key.Key_Backspace)
    qtbot.keyClick(window.editor, Qt.Key.Key_Backspace)
    qtbot.keyClicks(window.editor, "5")
    qtbot.waitUntil(lambda: window.editor.error_lines() == {}, timeout=T)


def test_run_good_script_on_simulated_robot(qtbot, window):
    window.set_text(GOOD)
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        assert window.run("simulated")
    outcome = blocker.args[0]
    assert outcome.status == "completed", outcome.message
    robot = window.simulated_robot
    assert robot is not None and [d.node_id for d in robot] == [1, 2, 3]
    assert robot[2].state == OPERATION_ENABLED and robot[2].target_velocity == 500
    assert robot[1].state != OPERATION_ENABLED
    log = "\n".join(window.log_lines)
    assert "line    8  SdoRead 2 0x6041 0 u16 expect 0x0237  ✓ node 2 0x6041:0 = 0x0237 (567) as expected" in log
    assert "finished: 9 steps" in log
    assert window.editor.running_line() is None and not window.editor.isReadOnly()
    # the bus monitor saw the traffic, decoded
    qtbot.waitUntil(lambda: any(r[3] == "SDO" for r in window.monitor.rows()), timeout=T)
    rows = window.monitor.rows()
    assert any("NMT start remote node, node 2" in r[5] for r in rows)
    assert any(r[3] == "SYNC" for r in rows)
    # the drives panel shows the simulated drives' states
    window.drives_dock.show()
    window.drives_dock.raise_()
    qtbot.waitUntil(lambda: window.drives_panel.table.rowCount() == 3, timeout=T)

    def row():
        return [window.drives_panel.table.item(1, c).text() for c in range(4)]

    # the panel refreshes from the drives' heartbeats: wait for the state the run left, not for
    # the first refresh (under load it may still show the boot-up's pre-operational)
    expected = ["2", "operational", "operation enabled", "profile velocity"]
    try:
        qtbot.waitUntil(lambda: row() == expected, timeout=T)
    except qtbot.TimeoutError:
        assert row() == expected
    window.monitor.filter_edit.setText("heartbeat")
    qtbot.waitUntil(lambda: bool(window.monitor.rows()) and all("heartbeat" in r[5] or "boot-up" in r[5]
                                                          for r in window.monitor.rows()), timeout=T)


def test_current_line_highlighted_while_running_and_stop(qtbot, window):
    window.set_text("Open virtual:robot\n\nSleep 600000   // a long wait\nSync\n")
    assert window.run("simulated")
    qtbot.waitUntil(lambda: window.editor.running_line() == 3, timeout=T)
    assert window.act_stop.isEnabled() and not window.act_run.isEnabled()
    assert window.editor.isReadOnly()
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        window.act_stop.trigger()
    assert blocker.args[0].status == "cancelled"
    assert not window.is_running() and window.act_run.isEnabled()
    assert any("stopped by the user" in line for line in window.log_lines)
    assert window.editor.running_line() is None


def test_failing_step_stops_and_is_marked(qtbot, window):
    window.set_text("Sync 1\n")
    window.compile()
    window.set_text(GOOD.replace("expect 0x0237", "expect 0x0200"))
    # loading a text does not schedule a re-compile that would wipe the run's marks
    assert not window.recompile_pending()
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        window.run("simulated")
    outcome = blocker.args[0]
    assert outcome.status == "failed" and outcome.line == 8
    assert window.failed_line == 8
    assert list(window.editor.error_lines()) == [8]
    assert window.errors_list.item(0).text().startswith("line 8: expect failed")
    assert window.editor.current_line() == 8
    assert window.simulated_robot[2].target_velocity == 0        # line 9 never ran
    assert any(line.startswith("— failed at line 8") for line in window.log_lines)


def test_sdo_abort_is_marked(qtbot, window):
    window.set_text("Open virtual:robot\nSdoRead 3 0x5555 0 u16\n")
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        window.run("simulated")
    assert blocker.args[0].line == 2 and "0x06020000 object does not exist" in blocker.args[0].message
    assert list(window.editor.error_lines()) == [2]


def test_run_refuses_compile_errors(qtbot, window):
    window.set_text("Open virtual:robot\nSleep soon\n")
    assert not window.run("simulated")
    assert not window.is_running()
    assert list(window.editor.error_lines()) == [2]


def test_run_on_chosen_bus(qtbot, window):
    """Bus target: every Open goes to the chosen interface/channel, opened in the run's worker
    process (a virtual bus of this process reached over python-can-remote on loopback, on which
    the window's own simulated drives are not listening, so only raw traffic is checked)."""
    from canopen.devices.__main__ import _RemoteFront

    channel = "command-editor-bus-test"
    sniff = can.Bus(interface="virtual", channel=channel)
    front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
    try:
        window.set_target("bus", "remote", front.url, 250_000)
        assert window.interface_combo.isEnabled()
        window.set_text("Open socketcan:can0\nSend 0x123 1 2 3\n")
        with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
            window.run()
        assert blocker.args[0].status == "completed"
        assert window.server.bitrate == 250_000
        got = sniff.recv(timeout=30)
        assert got is not None and got.arbitration_id == 0x123 and bytes(got.data) == b"\x01\x02\x03"
        assert any("instead of socketcan:can0" in line for line in window.log_lines)
    finally:
        front.close()
        sniff.shutdown()


def test_do_command_line(qtbot, window):
    window.set_target("simulated")
    window.set_text("Open virtual:robot\n")
    with qtbot.waitSignal(window.runFinished, timeout=T):
        window.run()
    window.command_line.setText("SdoRead 1 0x1000 0 u32")
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        qtbot.keyClick(window.command_line, Qt.Key.Key_Return)
    assert blocker.args[0].single and blocker.args[0].status == "completed"
    assert "0x00020192" in window.log_lines[-1]
    assert not window.do_command("Bogus 1")
    assert "unknown command" in window.log_lines[-1]


def test_completion_of_command_names(qtbot, window):
    window.editor.clear()
    window.editor.setFocus()
    qtbot.keyClicks(window.editor, "sdow")
    popup = window.editor.completer.popup()
    qtbot.waitUntil(popup.isVisible, timeout=T)
    assert window.editor.completer.currentCompletion() == "SdoWrite"
    window.editor.insert_completion(window.editor.completer.currentCompletion())
    assert window.text() == "SdoWrite "


def _formats(window, line):
    """The highlighter's colours of ``line`` as {(start, length): colour name}."""
    window.set_text(line + "\n")
    block = window.editor.document().firstBlock()
    window.editor.highlighter.rehighlightBlock(block)
    return {(r.start, r.length): r.format.foreground().color().name() for r in block.layout().formats()}


def test_highlighting_formats(qtbot, window):
    text = "SdoRead 1 0x6041 0 u16 expect 0x0237  // comment"
    fmts = _formats(window, text)
    assert fmts[(0, 7)] == FORMATS["command"].foreground().color().name()
    assert fmts[(text.index("0x6041"), 6)] == FORMATS["number"].foreground().color().name()
    assert fmts[(text.index("u16"), 3)] == FORMATS["type"].foreground().color().name()
    assert fmts[(text.index("expect"), 6)] == FORMATS["keyword"].foreground().color().name()
    assert fmts[(text.index("//"), len(text) - text.index("//"))] == FORMATS["comment"].foreground().color().name()


def test_find_and_replace(qtbot, window):
    window.set_text("SdoWrite 1 0x6040 0 u16 6\nSdoWrite 1 0x6040 0 u16 7\nSync\n")
    window.act_replace.trigger()
    bar = window.find_bar
    assert bar.isVisible()
    bar.find_edit.setText("SdoWrite 1")
    bar.replace_edit.setText("SdoWrite 2")
    assert bar.find_next()
    assert window.editor.textCursor().selectedText() == "SdoWrite 1"
    assert bar.replace()            # replaces the first, finds the second
    assert window.text().splitlines()[:2] == ["SdoWrite 2 0x6040 0 u16 6", "SdoWrite 1 0x6040 0 u16 7"]
    assert bar.replace_all() == 1
    assert window.text().count("SdoWrite 2") == 2
    bar.find_edit.setText("nothing like this")
    assert not bar.find_next() and bar.status.text() == "not found"
    qtbot.keyClick(bar.find_edit, Qt.Key.Key_Escape)
    assert not bar.isVisible()


def test_opens_the_project_script_and_follows_the_engine(qtbot, window, engine):
    from app.bridge import bridge_for

    bridge = bridge_for(engine)
    assert window.project_href == "scripts/drives.cos"              # the project's script, at once
    assert window.text() == engine.project.script_text("scripts/drives.cos")
    with qtbot.waitSignal(bridge.changed, timeout=T, check_params_cb=lambda e: e == "project"):
        engine.open(ROOT / "projects" / "differential.mrp")           # a project without scripts
    assert window.project_href is None and window.text().startswith("# CANopen script")
    with qtbot.waitSignal(bridge.changed, timeout=T, check_params_cb=lambda e: e == "project"):
        engine.open(ROOT / "projects" / "maze.mrp")
    assert window.project_href == "scripts/drives.cos"
    window.set_text("Sync\n", modified=True)                        # an edited text stays
    with qtbot.waitSignal(bridge.changed, timeout=T, check_params_cb=lambda e: e == "project"):
        engine.open(ROOT / "projects" / "room.mrp")
    assert window.text() == "Sync\n" and window.isWindowModified()


def test_open_save_files_and_project_scripts(qtbot, window, engine, tmp_path):
    assert window.open_project_script("scripts/drives.cos")
    assert "Open virtual:robot" in window.text()
    assert "scripts/drives.cos" in window.windowTitle()
    f = tmp_path / "copy.cos"
    assert window.save_file(str(f))
    assert f.read_text() == engine.project.script_text("scripts/drives.cos")
    window.set_text("Sync\n", modified=True)
    assert window.isWindowModified()
    assert window.save_to_project("scripts/extra.cos")
    assert engine.project.scripts[-1] == "scripts/extra.cos" and engine.dirty
    assert engine.project.script_text("scripts/extra.cos") == "Sync\n"
    assert not window.save_to_project("../outside.cos")
    assert not window.save_to_project("scripts/x.txt")
    assert window.open_file(str(f)) and window.file_path == str(f)
    assert not window.open_file(str(tmp_path / "missing.cos"))
    bad = tmp_path / "bad.cos"
    bad.write_bytes(b"Sync\n\xff\n")
    assert not window.open_file(str(bad))
    assert "bad.cos:2: not UTF-8" in window.log_lines[-1]
    # saved project round trip keeps the script
    out = tmp_path / "saved.mrp"
    engine.save(out)
    engine.open(out)
    assert engine.project.script_text("scripts/extra.cos") == "Sync\n"


def test_generate_from_path_opens_it_and_runs(qtbot, window, engine):
    engine.set_path(None)                             # the sample ships a path: without one
    assert not window.generate_from_path()
    assert "no planned path" in window.log_lines[-1]
    r = engine.robot
    engine.set_path(Path([r.start, Pose(1.6, 1.3, 0.3)]))
    assert window.generate_from_path(time_scale=4, margin_ms=500)   # generous: the drives tick in real time
    text = window.text()
    assert text.startswith("# generated by Mobile Robot Studio") and "PdoWrite 3 1 0x1F 0x00" in text
    assert window.project_href == "scripts/path.cos" and window.isWindowModified()
    assert window.compile() == []
    paths = []
    window.odometryReady.connect(paths.append)
    with qtbot.waitSignal(window.runFinished, timeout=30000) as blocker:
        window.run("simulated")
    outcome = blocker.args[0]
    assert outcome.status == "completed", outcome.message
    assert window.odometry is not None
    end = window.odometry[-1]
    assert end.distance(Pose(1.6, 1.3, 0.3)) < 0.01
    assert len(paths) == 1      # emitted before runFinished
    odo_path = paths[0]
    assert odo_path.planner == "odometry" and odo_path.configurations[-1].distance(end) < 1e-9
    # the live pose from the simulated drives followed the robot to the goal
    assert window.live_track and window.live_track[-1].distance(Pose(1.6, 1.3, 0.3)) < 0.02
    label = window.pose_label.text()
    x, y = (float(v) for v in re.match(r"robot x=([-\d.]+) y=([-\d.]+)", label).groups())
    assert abs(x - 1.6) < 0.02 and abs(y - 1.3) < 0.02
    assert any("pose from the drives" in line for line in window.log_lines)


def test_monitor_records_trace(qtbot, window, tmp_path):
    trace = tmp_path / "monitor.asc"
    window.set_text(GOOD)
    window.open_server()
    window.monitor.start_recording(str(trace))
    assert window.monitor.recording()
    with qtbot.waitSignal(window.runFinished, timeout=T):
        window.run("simulated")
    assert window.monitor.stop_recording() == str(trace)
    ids = {m.arbitration_id for m in can.ASCReader(str(trace))}
    assert {0x000, 0x602, 0x582, 0x080} <= ids


def test_a_long_generated_script_loads_highlighted_and_compiles(qtbot, window, engine, none_refs):
    """16 000 highlighted lines: many thousands of Qt calls, and None stays safe on any PySide6
    (see app/qt_workarounds.py)."""
    from core.drive.drives import export_script

    r = engine.robot
    configs = [r.start] + [Pose(1 + (i % 8), 1 + (i * 3 % 6), (i % 8) * 0.4) for i in range(1, 99)] + [r.goal]
    text = export_script(engine.project, Path(configs))
    assert text.count("\n") > 15000
    with none_refs():  # the Qt calls: loading and highlighting every line
        window.set_text(text)
        assert window.editor.blockCount() > 15000
    # outside the block: a compile replaces the last one's 16 000 commands, and freeing them gives
    # back the references to None they held (no leak, but it would look like one)
    assert window.compile() == []
    # highlighted to the end: the last command line carries the command format
    doc = window.editor.document()
    block = doc.lastBlock()
    while not block.text().strip():
        block = block.previous()
    command = FORMATS["command"].foreground().color().name()
    assert any(f.start == 0 and f.format.foreground().color().name() == command for f in block.layout().formats())


def test_close_asks_about_unsaved_changes(qtbot, window, monkeypatch):
    window.set_text("Sync\n", modified=True)
    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Cancel)
    assert not window.close() and window.isVisible()
    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    assert window.close() and not window.isVisible()


def test_cia402_commands_highlighted_and_run_on_the_simulated_robot(qtbot, window):
    """The CiA 402 rows of the command table: their words are highlighted and completed (taken
    from the table), and a run moves drive 1; the live pose starts because the compiled
    commands move an axis (no search in the script text)."""
    text = "DriveMove 1 400 velocity 4000 relative nowait  // comment"
    fmts = _formats(window, text)
    assert fmts[(0, 9)] == FORMATS["command"].foreground().color().name()
    for word in ("velocity", "relative", "nowait"):
        assert fmts[(text.index(word), len(word))] == FORMATS["keyword"].foreground().color().name()
    words = window.editor.completer.model().stringList()
    assert {"DriveEnable", "DriveMove", "operation-enabled", "nowait"} <= set(words)

    started = []
    window.liveStarted.connect(lambda: started.append(True))
    window.set_text("Open virtual:robot\nDriveEnable 1 60000\nDriveMode 1 pp 60000\n"
                    "DriveMove 1 400 velocity 4000 acceleration 40000 timeout 60000\n"
                    "DriveState 1 expect operation-enabled\n")
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        assert window.run("simulated")
    outcome = blocker.args[0]
    assert outcome.status == "completed", outcome.message
    assert window.simulated_robot[1].position == 400 == outcome.run.results[3].value
    assert outcome.run.results[3].command.name == "DriveMove"
    assert started == [True]
    assert any("drive 1: moved to 400, at 400" in line for line in window.log_lines)


def test_do_command_of_a_comment_only_says_so(qtbot, window):
    assert not window.do_command("// nothing here")
    assert "no command given" in window.log_lines[-1]


@pytest.mark.parametrize("stop_drives", [True, False])
def test_stop_quick_stops_the_drives_the_run_set_moving(qtbot, window, stop_drives):
    """Stop ends the script and (by default) the motion: drive 1, set moving by DriveVelocity,
    gets a quick stop; unchecking *Quick-stop drives on Stop or error* leaves it running."""
    assert window.act_stop_drives.isChecked()
    window.act_stop_drives.setChecked(stop_drives)
    window.set_text("Open virtual:robot\nSdoWrite 1 0x605A 0 i16 6\nDriveEnable 1 60000\nDriveVelocity 1 5000\n"
                    "Sleep 600000\n")
    assert window.run("simulated")
    qtbot.waitUntil(lambda: window.editor.running_line() == 5, timeout=T)
    drive = window.simulated_robot[1]
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        window.act_stop.trigger()
    outcome = blocker.args[0]
    assert outcome.status == "cancelled"
    if stop_drives:
        assert outcome.run.stopped == [1]
        qtbot.waitUntil(lambda: drive.state == QUICK_STOP_ACTIVE and drive.velocity == 0, timeout=T)
        assert "— quick stop sent to drive 1" in window.log_lines
    else:
        assert outcome.run.stopped == []
        at_stop = drive.position
        qtbot.waitUntil(lambda: drive.position > at_stop + 50, timeout=T)    # still moving
        assert drive.state == OPERATION_ENABLED
        assert not any("quick stop" in line for line in window.log_lines)


def test_an_odometry_error_is_shown(qtbot, window, engine, monkeypatch):
    """The pose from the drives failing to compute is shown in the log and the status bar,
    not swallowed (the run itself completed)."""
    import core.drive.drives as drives

    def broken(*a, **k):
        raise ValueError("bad counts")

    window.set_run_mode("thread")       # the patch is in this process: so must the run be
    monkeypatch.setattr(drives, "odometry", broken)
    r = engine.robot
    engine.set_path(Path([r.start, Pose(1.2, 1.1, 0.1)]))
    assert window.generate_from_path(time_scale=5, margin_ms=300)
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        window.run("simulated")
    assert blocker.args[0].status == "completed"
    assert window.odometry is None
    assert any("could not be computed: ValueError: bad counts" in line for line in window.log_lines)
    assert "bad counts" in window.statusBar().currentMessage()


@pytest.mark.parametrize("mode", ["worker", "child"])
def test_the_simulated_drives_run_in_a_child_and_the_panel_shows_their_states(qtbot, window, mode):
    """In the worker (the default: the whole run) or with ``run_mode="child"`` (the simulated
    drives alone) the simulated drives are not threads of the studio: they run in a child process
    (the *Simulated drives* panel shows the states read from it, the telemetry dock fills from
    it), which ends with the window."""
    import os
    import threading

    window.set_run_mode(mode)
    assert window.runner.in_worker == (mode == "worker")
    window.set_text("Open virtual:robot\nDriveEnable 1 60000\nDriveMode 1 pp 60000\n"
                    "DriveMove 1 400 velocity 4000 acceleration 40000 timeout 60000\n")
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        assert window.run("simulated")
    assert blocker.args[0].status == "completed", blocker.args[0].message
    robot = window.simulated_robot
    assert robot.pid != os.getpid() and robot.is_alive()
    assert not any(t.name.startswith(("sim-", "simulated")) for t in threading.enumerate())
    window.drives_dock.show()
    window.drives_panel.refresh()
    table = window.drives_panel.table
    assert table.rowCount() == len(robot)
    row = [table.item(0, c).text() for c in range(table.columnCount())]
    assert row[0] == "1" and row[2] == OPERATION_ENABLED and row[3] == "profile position" and row[4] == "400"
    assert len(window.telemetry_plot.telemetry) > 0
    window.close()
    qtbot.waitUntil(lambda: not robot.is_alive(), timeout=T)
    assert window.simulated_robot is None


def test_the_run_is_in_a_worker_and_a_killed_worker_fails_the_run_then_the_next_works(qtbot, window):
    """The default: the whole run in a worker process (no thread of it in the studio's); the
    worker killed mid-run fails the run with a message, and the next run gets a fresh worker."""
    import os
    import signal
    import threading

    assert window.runner.in_worker
    before = {t.ident for t in threading.enumerate()}
    window.set_text("Open virtual:robot\nDriveEnable 1 60000\nDriveVelocity 1 2000\nSleep 600000\n")
    assert window.run("simulated")
    qtbot.waitUntil(lambda: window.editor.running_line() == 4, timeout=T)
    assert {t.ident for t in threading.enumerate()} <= before
    pid = window.session.pid
    assert pid != os.getpid()
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        os.kill(pid, signal.SIGKILL)
    outcome = blocker.args[0]
    assert outcome.status == "failed" and "worker process ended (killed by signal 9)" in outcome.message
    assert "worker process ended" in window.statusBar().currentMessage()
    assert not window.is_running() and window.act_run.isEnabled() and not window.editor.isReadOnly()
    window.set_text(GOOD)
    with qtbot.waitSignal(window.runFinished, timeout=T) as blocker:
        assert window.run("simulated")
    assert blocker.args[0].status == "completed", blocker.args[0].message
    assert window.session.pid != pid
