"""The studio's robot link: Send to robot... sends the project's path to a control unit on
127.0.0.1 (simulated drives), the live robot follows the telemetry in the 3D view, the status
bar shows the link, and the E-STOP (button, Esc, Space) stops the drives whether or not a job
runs.  The GUI thread never waits for the link (connecting runs in a worker thread)."""
from __future__ import annotations

import os

import pytest
from PySide6.QtCore import QSettings, Qt
from PySide6.QtWidgets import QDialog

from app.main_window import MainWindow
from app.robot_link import SendToRobotDialog
from canopen import cia402
from core.robot.server import RobotServer
from core.session.engine import MobileRobotEngine
from core.world.project import read_project

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ROOM = os.path.join(ROOT, "projects", "room.mrp")
TOKEN = b"studio-robot-link-test-token-0123"
WAIT = 60_000

pytestmark = pytest.mark.gl


@pytest.fixture
def control_unit():
    s = RobotServer(read_project(ROOM), simulate=[1, 2, 3], token=TOKEN, time_scale=10.0,
                    keepalive_timeout=30.0, heartbeat_timeout=30.0, sdo_timeout=30.0).start()
    yield s
    s.close()


@pytest.fixture
def window(qtbot, tmp_path):
    settings = QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat)
    w = MainWindow(MobileRobotEngine(), settings, auto_rotate=False)
    qtbot.addWidget(w)
    w.show()
    w.open_project(ROOM, confirm=False)
    yield w
    w.robot_link.disconnect()


@pytest.fixture
def token_file(tmp_path):
    f = tmp_path / "token"
    f.write_bytes(TOKEN)
    f.chmod(0o600)
    return str(f)


def _send(window, monkeypatch, address, token_file, watch=False):
    def fake_exec(dlg):
        assert isinstance(dlg, SendToRobotDialog)
        dlg.address.setText(address)
        dlg.token_file.setText(token_file)
        dlg.watch_only.setChecked(watch)
        return QDialog.DialogCode.Accepted

    monkeypatch.setattr(SendToRobotDialog, "exec", fake_exec)
    window.act_send_to_robot.trigger()


def test_menu_entry_status_bar_and_estop_are_there(window):
    menus = {a.text().replace("&", ""): a.menu() for a in window.menuBar().actions() if a.menu()}
    assert window.act_send_to_robot in menus["Simulation"].actions()
    assert window.robot_status.estop_button.isVisible()
    assert window.robot_status.label.text() == "Robot: not connected"
    keys = sorted(sc.key().toString() for sc in window.estop_shortcuts)
    assert keys == ["Esc", "Space"]
    window.robot_status.estop_button.click()          # no link: says so, sends nothing
    assert "not connected" in window.robot_status.label.text() and window.robot_link.estops_sent == 0


def test_send_runs_the_job_and_the_live_robot_follows(window, control_unit, token_file, monkeypatch, qtbot):
    _send(window, monkeypatch, control_unit.url, token_file)
    link = window.robot_link
    qtbot.waitUntil(lambda: link.state == "running", timeout=WAIT)
    qtbot.waitUntil(lambda: control_unit.job is not None and control_unit.job.done.is_set(), timeout=WAIT * 2)
    assert control_unit.job.state == "reached"
    qtbot.waitUntil(lambda: "reached" in window.robot_status.label.text(), timeout=WAIT)
    goal = control_unit.job.goal
    qtbot.waitUntil(lambda: window.view.robot_pose().distance(goal) < 0.005, timeout=WAIT)
    assert len(window.view.live_track()) > 10


def test_estop_button_and_keys_stop_the_drives(window, control_unit, token_file, monkeypatch, qtbot):
    window.activateWindow()
    qtbot.waitUntil(window.isActiveWindow, timeout=WAIT)      # shortcuts go to the active window
    _send(window, monkeypatch, control_unit.url, token_file)
    link = window.robot_link
    qtbot.waitUntil(lambda: any(d.velocity != 0 for d in control_unit.sim), timeout=WAIT)
    qtbot.keyClick(window.view, Qt.Key.Key_Space)
    qtbot.waitUntil(lambda: all(d.velocity == 0 and d.state != cia402.OPERATION_ENABLED for d in control_unit.sim),
                    timeout=WAIT)
    assert control_unit.last_stop["reason"].startswith("E-stop from the controller")
    qtbot.waitUntil(lambda: control_unit.job.done.is_set(), timeout=WAIT)
    assert control_unit.job.state == "stopped"
    # no job running: the button and Esc still send a quick stop
    n = len(control_unit.stops)
    window.robot_status.estop_button.click()
    qtbot.waitUntil(lambda: len(control_unit.stops) > n, timeout=WAIT)
    qtbot.keyClick(window.view, Qt.Key.Key_Escape)
    qtbot.waitUntil(lambda: len(control_unit.stops) > n + 1, timeout=WAIT)
    assert link.estops_sent == 3


def test_a_wrong_token_is_shown_and_the_gui_stays_free(window, control_unit, tmp_path, monkeypatch, qtbot):
    bad = tmp_path / "bad"
    bad.write_bytes(b"definitely-not-the-right-token")
    bad.chmod(0o600)
    _send(window, monkeypatch, control_unit.url, str(bad))
    assert window.robot_link.state == "connecting"       # the trigger returned at once
    qtbot.waitUntil(lambda: window.robot_link.state == "error", timeout=WAIT)
    assert "authentication failed" in window.robot_status.label.text()
    world = tmp_path / "open"
    world.write_bytes(TOKEN)
    world.chmod(0o644)
    _send(window, monkeypatch, control_unit.url, str(world))
    qtbot.waitUntil(lambda: window.robot_link.state == "error", timeout=WAIT)
    assert "readable or writable by everyone" in window.robot_status.label.text()
    assert control_unit.job is None and control_unit.stops == []
