"""The thesis's kind of adapter and CAN over the network, end to end: simulated drives behind an
slcan (Lawicel) adapter emulated on a pseudo-terminal, driven through python-can's ``slcan``
interface; and served by python-can-remote, reached with ``Open remote:ws://...``.  An
unplugged adapter, garbage on the line and a wrong bit rate give clear errors and a stop."""
from __future__ import annotations

import itertools
import os
import pathlib
import subprocess
import sys
import threading

import pytest

from canopen import CanOpenServer
from canopen.devices import OPERATION_ENABLED, SimulatedRobot
from canopen.devices.slcan_pty import SlcanPty
from canopen.script import CommandParser, ScriptError
from core.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[2]
_n = itertools.count()


def _chan():
    return f"slcan-test-{os.getpid()}-{next(_n)}"


def _devices(*options):
    """``python -m canopen.devices`` in a child; returns (process, its first line)."""
    proc = subprocess.Popen([sys.executable, "-m", "canopen.devices", "--status", "0", *options], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line:
        proc.kill()
        pytest.fail(f"python -m canopen.devices printed nothing: {proc.stderr.read()}")
    return proc, line.strip()


def _end(proc):
    proc.terminate()
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:  # pragma: no cover
        proc.kill()
        proc.wait()


def test_room_script_runs_through_an_slcan_adapter_on_a_pty(tmp_path, capsys):
    """The README's chain with --bus slcan:/dev/pts/N: the exported room script (waits for the
    drives, checks every position) passes against drives behind the emulated adapter."""
    proc, line = _devices("--nodes", "1", "2", "3", "--slcan-pty")
    try:
        assert line.startswith("simulated drives 1, 2, 3 behind an slcan adapter (500k) on /dev/")
        pty = line.split()[-1]
        assert os.path.exists(pty)
        out = tmp_path / "room.cos"
        assert main(["export-script", str(ROOT / "projects" / "room.mrp"), "--out", str(out),
                     "--time-scale", "20"]) == 0
        capsys.readouterr()
        assert main(["script", "run", str(out), "--bus", f"slcan:{pty}", "-q"]) == 0, capsys.readouterr().err
    finally:
        _end(proc)
    assert proc.returncode == 0


@pytest.fixture
def adapter():
    """Drives 1 and 2 on a private virtual bus behind an emulated slcan adapter at 500k."""
    channel = _chan()
    with SimulatedRobot((1, 2), "virtual", channel) as robot, SlcanPty("virtual", channel, bitrate=500_000) as pty:
        yield robot, pty


def _run(text, pty, progress=None):
    server = CanOpenServer(sdo_timeout=5.0)
    try:
        p = CommandParser(server, redirect_open=("slcan", pty.path))
        p.set_source(text)
        assert p.compile() == []
        return p.execute(progress=progress)
    finally:
        server.close()


def test_a_wrong_bit_rate_is_named_and_nothing_moves(adapter):
    robot, pty = adapter
    with pytest.raises(ScriptError) as e:
        _run("Open virtual:robot\nInit 250k\nDriveEnable 1\nDriveVelocity 1 5000\n", pty)
    assert e.value.line == 3
    assert "no frame at all has come from slcan:" in e.value.message and "check the bit rate" in e.value.message
    assert robot[1].state != OPERATION_ENABLED and robot[1].velocity == 0
    assert pty.frames_to_bus == 0 and pty.status & 0x20        # the adapter saw a bus error


def test_garbage_on_the_serial_line_is_survived_and_recorded(adapter):
    """ASCII noise from the adapter (lines that are no slcan frame, a frame line with bad hex)
    and garbage sent to it: the frames around it still get through, no traceback; the master's
    network recorded the receive error."""
    robot, pty = adapter
    server = CanOpenServer(sdo_timeout=5.0)
    try:
        server.open("slcan", pty.path, bitrate=500_000)
        assert server.sdo_read(1, 0x1000, 0) == bytes.fromhex("92010200")
        for noise in (b"tZZZ8GG\r", b"hello\r", b"t1238\r", b"\r\r"):
            pty.inject(noise)
        errors_before = pty.errors
        fd = os.open(pty.path, os.O_WRONLY | os.O_NOCTTY)
        try:
            os.write(fd, b"QQQ\rt7FF9\r")                   # garbage to the adapter
        finally:
            os.close(fd)
        assert server.sdo_read(2, 0x1000, 0) == bytes.fromhex("92010200")
        assert "receive error" in (server.network.last_bus_error or server.network.bus_error or "")
        assert pty.errors >= errors_before + 2                                     # answered BEL, twice
        assert server.sdo_read(1, 0x1018, 4) == (0x1001).to_bytes(4, "little")
    finally:
        server.close()


def test_binary_garbage_that_wedges_the_slcan_reader_ends_the_run(adapter):
    """A non-ASCII byte from the adapter: python-can's slcan reader (4.6) keeps it in its buffer
    and fails on every read from then on.  The link counts as lost: the running step ends at
    once with a clear message, and the drive it set moving is reported not stopped."""
    robot, pty = adapter
    started = threading.Event()

    def progress(ev):
        if ev.kind == "start" and ev.command.name == "Sleep":
            started.set()
            pty.inject(b"\xff\xfe\r")
    with pytest.raises(ScriptError) as e:
        _run("Open virtual:robot\nInit 500k\nDriveEnable 1\nDriveVelocity 1 5000\nSleep 600000\n", pty, progress)
    assert started.is_set()
    assert e.value.line == 5 and e.value.message.startswith("the CAN bus is lost (receive error:")
    assert [n for n, _ in e.value.stop_failures] == [1] or e.value.stopped == [1]


def test_the_adapter_unplugged_ends_the_run_with_a_clear_error(adapter):
    """The pty closes while the script sleeps with a drive moving: the run ends at once (not
    after the Sleep's 10 minutes) naming the lost bus, and says the drive could not be stopped."""
    robot, pty = adapter
    sleeping = threading.Event()

    def progress(ev):
        if ev.kind == "start" and ev.command.name == "Sleep":
            sleeping.set()
    out = {}

    def work():
        try:
            out["run"] = _run("Open virtual:robot\nInit 500k\nDriveEnable 1\nDriveVelocity 1 5000\nSleep 600000\n",
                              pty, progress)
        except ScriptError as e:
            out["error"] = e
    t = threading.Thread(target=work, daemon=True)
    t.start()
    assert sleeping.wait(120)
    assert robot[1].state == OPERATION_ENABLED
    pty.close()
    t.join(120)
    assert not t.is_alive()
    e = out["error"]
    assert e.line == 5 and e.message.startswith("the CAN bus is lost (receive error:")
    assert e.stopped == [] and [n for n, _ in e.stop_failures] == [1]


def test_drives_served_over_the_network_with_python_can_remote(tmp_path, capsys):
    proc, line = _devices("--nodes", "1", "2", "3", "--remote", "0")
    try:
        assert line.startswith("simulated drives 1, 2, 3 served by python-can-remote on remote:ws://127.0.0.1:")
        url = line.split("remote:", 1)[1]
        f = tmp_path / "net.cos"
        f.write_text(f"Open remote:{url}\nInit 500k\n"
                     + "".join(f"SdoRead {n} 0x1000 0 u32 expect 0x00020192\n" for n in (1, 2, 3))
                     + "DriveEnable 3\nDriveMove 3 2000 velocity 20000 acceleration 100000\n"
                       "SdoRead 3 0x6064 0 i32 expect 2000\nClose\n")
        capsys.readouterr()
        assert main(["script", "run", str(f), "-q"]) == 0, capsys.readouterr().err
        # and a script written for virtual:robot, redirected with --bus
        g = tmp_path / "redirected.cos"
        g.write_text("Open virtual:robot\nSdoRead 2 0x1018 4 u32 expect 0x1002\n")
        assert main(["script", "run", str(g), "--bus", f"remote:{url}", "-q"]) == 0, capsys.readouterr().err
    finally:
        _end(proc)


def test_devices_command_line_checks_the_fronts(capsys):
    from canopen.devices.__main__ import main as devices

    assert devices(["--remote", "70000"]) == 2
    assert "--remote 70000 is not a TCP port" in capsys.readouterr().err
    assert devices(["--drive-speed", "0"]) == 2
    with pytest.raises(SystemExit):
        devices(["--remote", "1", "--slcan-pty"])      # one front at a time (argparse)
