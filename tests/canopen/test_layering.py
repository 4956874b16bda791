"""Issue 15, layering: the bus is received through python-can's Notifier, frames go to the
services by COB-ID / function code, the services live in their own modules."""
from __future__ import annotations

import threading

import can
import pytest

from canopen import CanOpenServer
from canopen.errors import CanOpenError


class _FailingBus:
    """``recv`` fails (a driver error) until ``healed`` is set, then delivers a heartbeat."""

    channel_info = "failing"

    def __init__(self):
        self.failures = 0
        self.healed = threading.Event()
        self.delivered = False

    def fileno(self):
        raise NotImplementedError

    def send(self, msg, timeout=None):
        pass

    def recv(self, timeout=None):
        if not self.healed.is_set():
            self.failures += 1
            raise can.CanOperationError("the adapter went away")
        if not self.delivered:
            self.delivered = True
            return can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False)
        self.healed.wait(timeout or 0)
        return None

    def shutdown(self):
        pass


def test_a_receive_error_does_not_end_the_notifier(wait_until):
    """python-can's Notifier ends its thread on an exception from recv unless a listener's
    on_error handles it: ours records the error, backs off and goes on, so the frame that
    comes after the errors is received and the error clears."""
    server = CanOpenServer()
    bus = _FailingBus()
    server.attach(bus)
    try:
        assert wait_until(lambda: bus.failures >= 3)                 # it kept calling recv
        assert server.bus_error == "receive error: the adapter went away"
        bus.healed.set()
        server.wait_state(1, "operational", timeout=60)
        assert server.bus_error is None
        assert server.last_bus_error == "receive error: the adapter went away"
        assert isinstance(server.network._notifier, can.Notifier)
    finally:
        server.close()


def test_each_service_is_dispatched_its_cob_ids_only(server):
    """The dispatch table: for every 11-bit COB-ID, the services whose handler it reaches."""
    net = server.network
    owners = {"nmt": server.nmt_master._on_frame, "emcy": server.emcy_consumer._on_frame,
              "pdo": server.pdo_maps._on_default}
    for cob in range(0x800):
        got = {name for name, h in owners.items() if h in net.handlers(cob)}
        want = set()
        if 0x700 <= cob <= 0x77F:
            want.add("nmt")
        if 0x080 <= cob <= 0x0FF:
            want.add("emcy")
        if cob >> 7 in (3, 5, 7, 9):
            want.add("pdo")
        assert got == want, hex(cob)
    assert len(net.handlers(0x585)) == 0          # nobody waits for an SDO answer now


def test_a_tpdo_at_a_configured_cob_id_gets_an_exact_entry(server, drive):
    """A TPDO moved outside the default ranges (here into the RPDO ranges of other nodes)."""
    pdo = server.configure_pdo(1, "tpdo", 4, [(0x6041, 0, 16)], cob_id=0x221, transmission_type=1)
    assert pdo.cob_id == 0x221
    assert server.pdo_maps._on_frame in server.network.handlers(0x221)
    pdo = server.configure_pdo(1, "tpdo", 4, [(0x6041, 0, 16)], cob_id=0x321, transmission_type=1)
    assert server.pdo_maps._on_frame not in server.network.handlers(0x221)     # moved away
    assert server.pdo_maps._on_frame in server.network.handlers(0x321)


def test_wait_for_reception_as_in_pypi_canopen(server, drive, wait_until):
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)
    node = server.node(1)
    tpdo2 = node.tpdo[2]                                     # read over SDO at first use
    assert tpdo2.transmission_type == 1 and node.tpdo[2] is tpdo2
    assert tpdo2.wait_for_reception(0.05) is None            # synchronous: nothing without SYNC
    result = {}
    t = threading.Thread(target=lambda: result.update(ts=tpdo2.wait_for_reception(60)))
    t.start()
    assert wait_until(lambda: server.sync() or not t.is_alive())
    t.join()
    assert isinstance(result["ts"], float) and result["ts"] > 0
    assert "0x6064:0" in server.pdo_values(1)                # decoded (no OD: by index)
    with pytest.raises(CanOpenError, match="not received"):
        node.rpdo[1].wait_for_reception(0.01)


def test_a_handler_may_close_the_server(channel, wait_until):
    """A callback runs in the Notifier's thread; closing the server there must not try to
    join that thread (RuntimeError) but stop the Notifier and close the bus."""
    server = CanOpenServer()
    server.open("virtual", channel)
    closed = []
    server.on_node_state(lambda node, state, bootup: (server.close(), closed.append(node)))
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        bus.send(can.Message(arbitration_id=0x705, data=b"\x05", is_extended_id=False))
        assert wait_until(lambda: closed == [5])
        assert not server.is_open and server.network._notifier is None
    finally:
        bus.shutdown()
        server.close()


def test_attaching_a_bus_that_has_a_notifier_is_a_clear_error(channel):
    from canopen.errors import BusError

    bus = can.Bus(interface="virtual", channel=channel)
    notifier = can.Notifier(bus, [], timeout=0.05)
    server = CanOpenServer()
    try:
        with pytest.raises(BusError, match="cannot receive from the CAN bus"):
            server.attach(bus)
        assert not server.is_open
        notifier.stop()
        server.attach(bus)                         # now it can
        assert server.is_open
    finally:
        server.close()
        notifier.stop()
        bus.shutdown()
