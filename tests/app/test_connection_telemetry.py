"""The connection dialog (interface, channel, bit rate, Test = a scan listing each node with its
device type and 1008h name, remembered per user) and the telemetry plots (per drive: demanded
and actual position and velocity, following error; CSV beside the trace)."""
from __future__ import annotations

import csv
import itertools
import os
import pathlib

import pytest
from PySide6.QtCore import QSettings

from app.command_editor.connection import KEY_CHANNEL, KEY_INTERFACE, ConnectionDialog
from app.command_editor.window import CommandEditor
from app.telemetry_plot import TelemetryPlot
from canopen.devices import SimulatedRobot
from core.session.engine import MobileRobotEngine

ROOT = pathlib.Path(__file__).resolve().parents[2]
T = 60_000
_n = itertools.count()


@pytest.fixture
def settings(tmp_path):
    return QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)


def test_test_lists_every_node_with_device_type_and_name(qtbot, settings):
    channel = f"conn-{os.getpid()}-{next(_n)}"
    with SimulatedRobot((2, 5, 9), "virtual", channel):
        dlg = ConnectionDialog(settings)
        qtbot.addWidget(dlg)
        dlg.set_values("virtual", channel, 250_000)
        dlg.test()
        assert not dlg.btn_test.isEnabled()            # the scan runs off the GUI thread
        qtbot.waitUntil(lambda: not dlg.busy(), timeout=T)
    rows = [[dlg.nodes_table.item(r, c).text() for c in range(3)] for r in range(dlg.nodes_table.rowCount())]
    assert rows == [[str(n), "0x00020192", "MRS simulated CiA 402 drive"] for n in (2, 5, 9)]
    assert dlg.status.text() == "3 node(s) answered"


def test_nobody_answering_and_a_bus_that_cannot_open_are_said_plainly(qtbot, settings):
    dlg = ConnectionDialog(settings)
    qtbot.addWidget(dlg)
    dlg.set_values("virtual", f"empty-{os.getpid()}-{next(_n)}", 500_000)
    dlg.test()
    qtbot.waitUntil(lambda: not dlg.busy(), timeout=T)
    assert dlg.nodes_table.rowCount() == 0 and "no node answered" in dlg.status.text()
    dlg.set_values("socketcan", "no-such-can-device-here", 500_000)
    dlg.test()
    qtbot.waitUntil(lambda: not dlg.busy(), timeout=T)
    assert "cannot open CAN bus socketcan:no-such-can-device-here" in dlg.status.text()


def test_the_choice_is_remembered(qtbot, settings):
    dlg = ConnectionDialog(settings)
    qtbot.addWidget(dlg)
    dlg.set_values("slcan", "/dev/ttyACM0", 250_000)
    dlg.accept()
    assert settings.value(KEY_INTERFACE) == "slcan" and settings.value(KEY_CHANNEL) == "/dev/ttyACM0"
    again = ConnectionDialog(settings)
    qtbot.addWidget(again)
    assert again.values() == ("slcan", "/dev/ttyACM0", 250_000)


def test_detect_runs_off_the_gui_thread(qtbot, settings, monkeypatch):
    import can

    monkeypatch.setattr(can, "detect_available_configs", lambda *a, **k: [{"interface": "virtual", "channel": "x1"}])
    dlg = ConnectionDialog(settings)
    qtbot.addWidget(dlg)
    dlg.detect()
    qtbot.waitUntil(lambda: not dlg.busy(), timeout=T)
    assert dlg.detected.count() == 1 and dlg.detected.itemText(0) == "virtual:x1"
    dlg._use_detected(0)
    assert dlg.values()[:2] == ("virtual", "x1")


def test_telemetry_plot_draws_and_exports_csv_beside_the_trace(qtbot, tmp_path):
    plot = TelemetryPlot()
    qtbot.addWidget(plot)
    plot.start([1, 2])
    for k in range(50):
        t = k * 0.02
        for n in (1, 2):
            plot.telemetry.add(t, n, demand_position=1000 * t, actual_position=900 * t, demand_velocity=1000,
                               actual_velocity=900)
    plot.refresh()
    xs, ys = plot._curves[1]["following_error"].getData()
    assert len(xs) == 50 and ys[-1] == pytest.approx(100 * 0.98)
    assert "largest following error" in plot.summary.text()
    plot.trace_source = lambda: str(tmp_path / "run.asc")
    assert plot.default_csv_path() == str(tmp_path / "run-telemetry.csv")
    written = plot.export_csv(plot.default_csv_path())
    with open(written) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time_s", "node", "demand_position", "actual_position", "demand_velocity",
                       "actual_velocity", "following_error"]
    assert len(rows) == 101 and rows[-1][1] == "2" and float(rows[-1][6]) == pytest.approx(98.0)


def test_a_bus_feed_without_demand_plots_the_actual_only(qtbot):
    plot = TelemetryPlot()
    qtbot.addWidget(plot)
    plot.start([1, 2, 3], None, 0.025)
    for k in range(10):
        plot.add_counts([10 * k, -5 * k, 0], t=k * 0.025)
    plot.refresh()
    assert plot.telemetry.series(1, "demand_position") == ([], [])
    t, v = plot.telemetry.series(1, "actual_velocity")
    assert v and v[-1] == pytest.approx(400.0)                 # 10 counts per 25 ms
    assert "actual positions only" in plot.summary.text()


def test_a_run_on_the_simulated_robot_fills_the_telemetry(qtbot, monkeypatch):
    from app import messages
    from PySide6.QtWidgets import QMessageBox

    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    engine = MobileRobotEngine()
    engine.open(ROOT / "projects" / "room.mrp")
    w = CommandEditor(engine)
    qtbot.addWidget(w)
    w.show()
    try:
        w.set_text("Open virtual:robot\nDriveEnable 1\nDriveMove 1 3000 velocity 6000 acceleration 20000\n")
        with qtbot.waitSignal(w.runFinished, timeout=T) as blocker:
            assert w.run("simulated")
        assert blocker.args[0].status == "completed", blocker.args[0].message
        qtbot.waitUntil(lambda: bool(w.telemetry_plot.telemetry.series(1, "actual_position")[1]), timeout=T)
        _, actual = w.telemetry_plot.telemetry.series(1, "actual_position")
        _, demand = w.telemetry_plot.telemetry.series(1, "demand_position")
        assert max(actual) == 3000 and demand and max(demand) == 3000
        assert w.telemetry_dock.windowTitle() == "Telemetry"
    finally:
        w.shutdown()
        w.editor.document().setModified(False)


@pytest.mark.parametrize("front", ["slcan", "remote"])
def test_the_command_editor_drives_them_through_slcan_and_remote(qtbot, monkeypatch, front):
    """The bus box (or the connection dialog's choice) with python-can's slcan interface on an
    emulated adapter, and with python-can-remote: a script written for virtual:robot runs."""
    from app import messages
    from PySide6.QtWidgets import QMessageBox
    from canopen.devices.__main__ import _RemoteFront
    from canopen.devices.slcan_pty import SlcanPty

    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    channel = f"front-{os.getpid()}-{next(_n)}"
    engine = MobileRobotEngine()
    engine.open(ROOT / "projects" / "room.mrp")
    with SimulatedRobot((1, 2, 3), "virtual", channel):
        if front == "slcan":
            srv = SlcanPty("virtual", channel, bitrate=500_000).start()
            iface, chan = "slcan", srv.path
        else:
            srv = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
            iface, chan = "remote", srv.url
        w = CommandEditor(engine)
        qtbot.addWidget(w)
        try:
            w.set_target("bus", iface, chan, 500_000)
            w.set_text("Open virtual:robot\nSdoRead 2 0x1000 0 u32 expect 0x00020192\n"
                       "DriveEnable 3\nDriveMove 3 1500 velocity 20000 acceleration 100000\n")
            with qtbot.waitSignal(w.runFinished, timeout=T) as blocker:
                assert w.run()
            assert blocker.args[0].status == "completed", blocker.args[0].message
            assert any(f"opened {iface}:{chan} (instead of virtual:robot)" in line for line in w.log_lines)
        finally:
            w.shutdown()
            w.editor.document().setModified(False)
            srv.close()
