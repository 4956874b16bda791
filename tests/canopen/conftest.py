"""Fixtures for the canopen tests: a fresh virtual channel per test, a server, drives, a sniffer."""
from __future__ import annotations

import itertools
import os
import pathlib
import sys

# tests/canopen (a plain directory) would otherwise shadow the canopen package as a namespace
# package when pytest puts tests/ on sys.path; make sure the real package is found first.
_ROOT = str(pathlib.Path(__file__).resolve().parents[2])
if sys.path[:1] != [_ROOT]:
    sys.path.insert(0, _ROOT)
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import can  # noqa: E402
import pytest  # noqa: E402

from canopen import CanOpenServer  # noqa: E402
from canopen.devices import SimulatedDrive

_counter = itertools.count()


@pytest.fixture
def channel():
    """A virtual CAN channel name nobody else uses."""
    return f"test-{os.getpid()}-{next(_counter)}"


class Sniffer:
    """A raw python-can bus on the channel that records every frame others send."""

    def __init__(self, channel):
        self.bus = can.Bus(interface="virtual", channel=channel)

    def frames(self, timeout=0.2):
        """Drain: (cob, data, rtr) of every frame received until ``timeout`` of silence."""
        out = []
        while True:
            msg = self.bus.recv(timeout=timeout)
            if msg is None:
                return out
            out.append((msg.arbitration_id, bytes(msg.data), msg.is_remote_frame))

    def clear(self):
        self.frames(timeout=0.05)

    def close(self):
        self.bus.shutdown()


@pytest.fixture
def sniffer(channel):
    s = Sniffer(channel)
    yield s
    s.close()


@pytest.fixture
def server(channel):
    srv = CanOpenServer(sdo_timeout=30.0)  # only a test that expects no answer waits less (its own timeout=)
    srv.open("virtual", channel, bitrate=500_000)
    yield srv
    srv.close()


@pytest.fixture
def drive(channel, request):
    """Drive 1 on the channel, manual time, no heartbeat (quiet bus for byte-exact checks).
    With the ``server`` fixture, the server has seen the boot-up before the test starts, so
    the boot-up message cannot turn up later in a listener, trace or sniffer."""
    server = request.getfixturevalue("server") if "server" in request.fixturenames else None
    d = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    d.start()
    if server is not None:
        server.wait_bootup(1, timeout=30)
    yield d
    d.stop()
