"""Closing a network whose bus fails to shut down: the failure is logged once, and the bus is
still marked shut down, so python-can's ``BusABC.__del__`` does not shut it down again when the
object is collected (a "was not properly shut down" warning and the driver's error once more,
printed at interpreter exit)."""
from __future__ import annotations

import logging

import can
import pytest
from can.interfaces.virtual import VirtualBus

from canopen.errors import BusError
from canopen.network import Network, shutdown_bus


class FailingBus(VirtualBus):
    """A virtual bus whose driver fails to shut down (a USB adapter unplugged meanwhile)."""

    def __init__(self, *args, fail_before_base: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls = 0
        self.fail_before_base = fail_before_base

    def shutdown(self) -> None:
        self.calls += 1
        if not self.fail_before_base:
            super().shutdown()
        raise can.CanOperationError("the adapter is gone")


@pytest.mark.parametrize("fail_before_base", [True, False])
def test_a_failed_shutdown_at_close_is_not_retried_by_python_can(caplog, fail_before_base):
    bus = FailingBus(channel="close-fails", fail_before_base=fail_before_base)
    net = Network()
    net.start(bus, owns=True)
    with caplog.at_level(logging.DEBUG):
        net.close()
        net.close()  # closing a closed network does nothing
        assert bus.calls == 1
        bus.__del__()  # what the garbage collector does with the object
    assert bus.calls == 1
    messages = [r.getMessage() for r in caplog.records]
    assert sum("shutting down the CAN bus failed: the adapter is gone" in m for m in messages) == 1
    assert not any("not properly shut down" in m for m in messages)


def test_a_failed_shutdown_after_a_failed_start_is_not_retried(caplog):
    bus = FailingBus(channel="start-fails")
    other = can.Notifier(bus, [])  # python-can allows one Notifier per bus: start fails
    try:
        with caplog.at_level(logging.DEBUG), pytest.raises(BusError, match="cannot receive"):
            Network().start(bus, owns=True)
        assert bus.calls == 1
        with caplog.at_level(logging.DEBUG):
            bus.__del__()
        assert bus.calls == 1
        assert not any("not properly shut down" in r.getMessage() for r in caplog.records)
    finally:
        other.stop()


def test_shutdown_bus_never_raises_and_says_why():
    bus = FailingBus(channel="direct")
    assert shutdown_bus(bus) == "the adapter is gone"
    assert shutdown_bus(None) is None
    good = VirtualBus(channel="good")
    assert shutdown_bus(good) is None and good._is_shutdown


def test_a_bus_we_do_not_own_is_left_open():
    bus = FailingBus(channel="attached")
    net = Network()
    net.start(bus, owns=False)
    net.close()
    assert bus.calls == 0 and not bus._is_shutdown
    VirtualBus.shutdown(bus)
