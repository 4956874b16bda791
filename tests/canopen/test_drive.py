"""Client and simulated CiA 402 drive talking over python-can's virtual bus."""
import struct
import threading

import pytest

from canopen import (BusError, CanFrameError, CanOpenError, CanOpenServer, CanOpenTimeoutError, NodeState,
                     NotConnectedError, SdoAbortError, SdoTimeoutError)
from canopen.devices import SimulatedDrive, SimulatedRobot
from co_helpers import enable, i32, u16


def test_full_402_enable_sequence(server, drive):
    states = []
    server.sdo_write(1, 0x6060, 0, b"\x03")
    assert u16(server.sdo_read(1, 0x6041, 0)) == 0x0250          # switch on disabled
    for cw, want, name in ((0x06, 0x0231, "ready to switch on"), (0x07, 0x0233, "switched on"),
                           (0x0F, 0x0237, "operation enabled")):
        server.sdo_write(1, 0x6040, 0, cw.to_bytes(2, "little"))
        assert u16(server.sdo_read(1, 0x6041, 0)) == want
        states.append(drive.state)
        assert drive.state == name
    assert server.sdo_read(1, 0x6061, 0) == b"\x03"
    # disable operation, shutdown, disable voltage walk back down
    server.sdo_write(1, 0x6040, 0, b"\x07\x00")
    assert drive.state == "switched on"
    server.sdo_write(1, 0x6040, 0, b"\x06\x00")
    assert drive.state == "ready to switch on"
    server.sdo_write(1, 0x6040, 0, b"\x00\x00")
    assert drive.state == "switch on disabled"


def test_profile_velocity_move(server, drive):
    enable(server, mode=3)
    server.sdo_write(1, 0x6083, 0, struct.pack("<I", 10_000))      # 10 000 inc/s^2
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", 1000))        # 1000 inc/s
    drive.advance(0.05)                                             # accelerating: 0.05 s * 10 000 = 500
    assert i32(server.sdo_read(1, 0x606C, 0)) == 500
    assert not u16(server.sdo_read(1, 0x6041, 0)) & 0x0400          # target not reached yet
    drive.advance(0.05)                                             # reaches 1000 inc/s at t = 0.1 s
    assert i32(server.sdo_read(1, 0x606C, 0)) == 1000
    assert u16(server.sdo_read(1, 0x6041, 0)) == 0x0637             # target reached
    assert i32(server.sdo_read(1, 0x6064, 0)) == 50                 # 1/2 a t^2 = 50 increments
    drive.advance(1.0)
    assert i32(server.sdo_read(1, 0x6064, 0)) == 1050
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", -1000))
    drive.advance(0.2)
    assert i32(server.sdo_read(1, 0x606C, 0)) == -1000


def test_profile_position_move_reaches_target(server, drive):
    enable(server, mode=1)
    server.sdo_write(1, 0x6081, 0, struct.pack("<I", 2000))
    server.sdo_write(1, 0x6083, 0, struct.pack("<I", 4000))
    server.sdo_write(1, 0x6084, 0, struct.pack("<I", 4000))
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", 5000))
    server.sdo_write(1, 0x6040, 0, b"\x1f\x00")                    # new set-point
    sw = u16(server.sdo_read(1, 0x6041, 0))
    assert sw & 0x1000 and not sw & 0x0400                          # acknowledged, not reached
    server.sdo_write(1, 0x6040, 0, b"\x0f\x00")
    drive.advance(1.0)
    assert 0 < drive.position < 5000
    used = drive.run_until(lambda d: d.target_reached, max_time=10, step=0.05)
    assert drive.position == 5000 and i32(server.sdo_read(1, 0x6064, 0)) == 5000
    assert u16(server.sdo_read(1, 0x6041, 0)) & 0x0400
    # trapezoid: 0.5 s accelerating, 2 s at 2000 inc/s, 0.5 s braking -> 3 s in all
    assert 1.0 + used == pytest.approx(3.0, abs=0.06)
    # relative move back
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", -1500))
    server.sdo_write(1, 0x6040, 0, b"\x5f\x00")
    server.sdo_write(1, 0x6040, 0, b"\x4f\x00")
    drive.run_until(lambda d: d.target_reached, max_time=10)
    assert drive.position == 3500


def test_sync_time_mode_moves_on_each_sync(channel):
    server = CanOpenServer()
    server.open("virtual", channel)
    drive = SimulatedDrive(2, "virtual", channel, time_mode="sync", heartbeat_ms=0)
    drive.start()
    try:
        enable(server, node=2, mode=3)
        server.sdo_write(2, 0x1006, 0, struct.pack("<I", 100_000))   # 100 ms per SYNC
        server.sdo_write(2, 0x6083, 0, struct.pack("<I", 1_000_000))
        server.sdo_write(2, 0x60FF, 0, struct.pack("<i", 100))
        for _ in range(10):
            server.sync()
        server.sdo_read(2, 0x1000, 0)                                 # SDO after the SYNCs: all handled
        assert drive.sim_time == pytest.approx(1.0)
        assert i32(server.sdo_read(2, 0x6064, 0)) == 100
    finally:
        drive.stop()
        server.close()


def test_quick_stop_and_fault_reset(server, drive):
    enable(server, mode=3)
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", 1000))
    drive.advance(0.5)
    server.sdo_write(1, 0x6040, 0, b"\x02\x00")                    # quick stop
    assert drive.state == "quick stop active"
    drive.advance(0.1)                                              # 200 000 inc/s^2 ramp: stopped
    assert drive.velocity == 0 and drive.state == "switch on disabled"
    drive.inject_fault(0x4310)
    assert drive.state == "fault" and u16(server.sdo_read(1, 0x6041, 0)) == 0x0218
    assert server.sdo_read(1, 0x603F, 0) == struct.pack("<H", 0x4310)
    server.sdo_write(1, 0x6040, 0, b"\x80\x00")                    # fault reset
    assert drive.state == "switch on disabled"
    fault = server.wait_emergency(1, timeout=30)
    assert fault.error_code == 0x4310 and fault.meaning == "drive excess temperature"
    emcy = server.wait_emergency(1, timeout=30)
    assert emcy.is_reset and server.sdo_read(1, 0x1001, 0) == b"\x00"


def test_sdo_abort_for_missing_object_and_subindex(server, drive):
    with pytest.raises(SdoAbortError) as info:
        server.sdo_read(1, 0x5555, 0)
    assert info.value.code == 0x06020000
    assert info.value.meaning == "object does not exist in the object dictionary"
    assert "0x06020000 object does not exist" in str(info.value)
    with pytest.raises(SdoAbortError) as info:
        server.sdo_read(1, 0x1018, 9)
    assert info.value.code == 0x06090011
    with pytest.raises(SdoAbortError) as info:
        server.sdo_write(1, 0x6041, 0, b"\x00\x00")
    assert info.value.code == 0x06010002 and "read only" in str(info.value)
    # the server is still usable
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)


def test_wrong_data_length_and_bad_values(server, drive):
    with pytest.raises(SdoAbortError) as info:
        server.sdo_write(1, 0x6040, 0, b"\x0f")                     # u16 written with 1 byte
    assert info.value.code == 0x06070013
    with pytest.raises(SdoAbortError) as info:
        server.sdo_write(1, 0x6040, 0, b"\x0f\x00\x00")
    assert info.value.code == 0x06070012
    with pytest.raises(SdoAbortError) as info:
        server.sdo_write(1, 0x6060, 0, b"\x07")                     # unsupported mode
    assert info.value.code == 0x06090030
    with pytest.raises(CanFrameError, match="bytes"):
        server.sdo_write(1, 0x6060, 0, 3)
    with pytest.raises(CanFrameError, match="index"):
        server.sdo_read(1, 0x10000, 0)
    with pytest.raises(CanFrameError, match="node id 0"):
        server.sdo_read(0, 0x1000, 0)
    assert server.sdo_read(1, 0x6060, 0) == b"\x00"


def test_timeout_when_node_is_silent(server):
    with pytest.raises(SdoTimeoutError) as info:
        server.sdo_read(9, 0x1000, 0, timeout=0.1)
    assert "node 9" in str(info.value) and "100 ms" in str(info.value)
    assert isinstance(info.value, CanOpenError)
    with pytest.raises(CanOpenTimeoutError, match="boot-up"):
        server.wait_bootup(9, timeout=0.1)
    with pytest.raises(CanOpenTimeoutError, match="no report at all"):
        server.wait_state(9, "operational", timeout=0.2)


def test_segmented_transfer_of_1kib_domain(server, drive):
    original = server.sdo_read(1, 0x2000, 0)
    assert original == bytes(range(256)) * 4
    blob = bytes((i * 7 + 3) & 0xFF for i in range(1024))
    server.sdo_write(1, 0x2000, 0, blob)
    assert drive.od.get(0x2000).value == blob
    assert server.sdo_read(1, 0x2000, 0) == blob


def test_block_transfer_of_1kib_domain(server, drive):
    blob = bytes((i * 13 + 1) & 0xFF for i in range(1024))
    server.sdo_write(1, 0x2000, 0, blob, block=True)
    assert drive.od.get(0x2000).value == blob
    assert server.sdo_read(1, 0x2000, 0, block=True) == blob
    for size in (0, 1, 6, 7, 8):                                    # edge sizes around 7
        data = bytes((i * 31 + size) & 0xFF for i in range(size))
        assert len(data) == size
        server.sdo_block_write(1, 0x2000, 0, data)
        assert server.sdo_block_read(1, 0x2000, 0) == data


def _block_frames(frames, cob):
    """The frames of one block transfer sent on ``cob``: (first, segments in between, last)."""
    mine = [d for c, d, rtr in frames if c == cob and not rtr]
    return mine[0], mine[1:-1], mine[-1]


@pytest.mark.parametrize("size", [888, 889, 890, 1778, 1779])
def test_block_transfer_across_the_127_segment_block_boundary(server, drive, sniffer, size):
    """127 segments of 7 bytes = 889 bytes fill one block exactly: 889 bytes go in one block
    whose last segment is number 127; 890 need a second block with one segment (sequence
    numbers start again at 1); 1778 = two full blocks.  Both directions, checked on the bus."""
    data = bytes((i * 7 + size) & 0xFF for i in range(size))
    assert len(data) == size
    segments = -(-size // 7)
    want = [(k % 127) + 1 for k in range(segments)]
    want[-1] |= 0x80                                               # the last segment's flag
    tail = size - 7 * (segments - 1)                               # bytes in the last segment
    sniffer.clear()
    server.sdo_block_write(1, 0x2000, 0, data)
    first, segs, end = _block_frames(sniffer.frames(), 0x601)
    assert first[0] & 0xE0 == 0xC0 and int.from_bytes(first[4:8], "little") == size
    assert [s[0] for s in segs] == want
    assert b"".join(s[1:] for s in segs)[:size] == data
    assert end[0] == 0xC1 | ((7 - tail) << 2)                     # n = bytes of the last segment unused
    assert drive.od.get(0x2000).value == data
    sniffer.clear()
    assert server.sdo_block_read(1, 0x2000, 0) == data
    frames = sniffer.frames()
    first, segs, end = _block_frames(frames, 0x581)
    assert [s[0] for s in segs] == want
    assert b"".join(s[1:] for s in segs)[:size] == data
    assert end[0] == 0xC1 | ((7 - tail) << 2)
    acks = [d for c, d, rtr in frames if c == 0x601 and d[0] == 0xA2]
    assert [a[1] for a in acks] == [127] * (segments // 127) + ([segments % 127] if segments % 127 else [])


def test_parallel_sdo_to_three_drives(channel):
    server = CanOpenServer()
    server.open("virtual", channel)
    with SimulatedRobot((1, 2, 3), "virtual", channel, time_mode="manual", heartbeat_ms=0) as robot:
        errors = []

        def worker(node):
            try:
                for i in range(30):
                    server.sdo_write(node, 0x607A, 0, struct.pack("<i", node * 1000 + i))
                    assert i32(server.sdo_read(node, 0x607A, 0)) == node * 1000 + i
                assert server.sdo_read(node, 0x2000, 0) == bytes(range(256)) * 4
            except Exception as exc:   # pragma: no cover - reported below
                errors.append(exc)

        threads = [threading.Thread(target=worker, args=(n,)) for n in (1, 2, 3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
        assert not errors
        assert [d.target_position for d in robot] == [1029, 2029, 3029]
    server.close()


def test_nmt_states_seen_by_server(server, drive):
    server.nmt_reset_node(1)
    server.wait_bootup(1, timeout=30)
    assert server.node_state(1) is NodeState.PRE_OPERATIONAL
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)      # by node guarding (heartbeat is off)
    assert drive.nmt_state is NodeState.OPERATIONAL
    server.nmt_stop(1)
    server.wait_state(1, NodeState.STOPPED, timeout=30)
    with pytest.raises(SdoTimeoutError):                 # no SDO in stopped
        server.sdo_read(1, 0x1000, 0, timeout=0.1)
    server.nmt_start(0)
    server.wait_state(1, "operational", timeout=30)
    with pytest.raises(CanOpenError, match="unknown NMT state"):
        server.wait_state(1, "running", timeout=0.1)


def test_reset_node_restores_defaults(server, drive):
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", 42))
    server.nmt_reset_node(1)
    server.wait_bootup(1, timeout=30)
    assert i32(server.sdo_read(1, 0x607A, 0)) == 0


def test_bus_that_cannot_be_opened_leaves_server_usable(channel, drive):
    server = CanOpenServer()
    with pytest.raises(BusError, match="cannot open CAN bus socketcan:nope"):
        server.open("socketcan", "nope")
    assert not server.is_open
    with pytest.raises(BusError, match="cannot open CAN bus nosuchthing:x"):
        server.open("nosuchthing", "x")
    with pytest.raises(NotConnectedError, match="not open"):
        server.sdo_read(1, 0x1000, 0)
    with pytest.raises(CanOpenError, match="not a CANopen bit rate"):
        server.open("virtual", channel, bitrate=123_456)
    server.open("virtual", channel, bitrate=250_000)
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)
    server.init(500_000)                     # virtual: the rate is recorded, the bus stays open
    assert server.bitrate == 500_000 and server.is_open
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)
    server.close()
    server.close()


class _BusOffBus:
    """A python-can bus whose controller went bus-off: every send fails."""

    import can as _can

    def __init__(self):
        self.channel_info = "fake"
        self.sent = 0

    def send(self, msg, timeout=None):
        self.sent += 1
        raise self._can.CanOperationError("Transmit buffer full / controller is bus-off")

    def recv(self, timeout=None):
        threading.Event().wait(timeout or 0)  # a controller in bus-off: only error frames, slowly
        return self._can.Message(arbitration_id=0x40, is_error_frame=True, is_extended_id=False)

    def shutdown(self):
        pass


def test_bus_off_gives_clear_error_and_server_recovers(channel, drive):
    server = CanOpenServer()
    server.attach(_BusOffBus())
    with pytest.raises(BusError, match="bus-off"):
        server.sdo_read(1, 0x1000, 0)
    with pytest.raises(BusError):
        server.nmt_start(1)
    assert "bus-off" in server.bus_error
    server.open("virtual", channel)           # recover on a working bus
    assert server.bus_error is None
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)
    server.close()


def test_close_wakes_up_waiting_requests(channel, wait_until):
    server = CanOpenServer(sdo_timeout=120.0)  # only the close may end the request
    server.open("virtual", channel)
    result = {}

    def reader():
        try:
            server.sdo_read(3, 0x1000, 0)
        except CanOpenError as exc:
            result["error"] = exc

    t = threading.Thread(target=reader)
    t.start()
    assert wait_until(lambda: bool(server.network.waiters))
    server.close()
    t.join(timeout=30)
    assert isinstance(result.get("error"), NotConnectedError)


def test_send_raw_frames_and_listener(server, sniffer):
    seen = []
    server.add_listener(seen.append)
    server.send(0x201, b"\x01\x02")
    server.send(0x7FF, [])
    with pytest.raises(CanFrameError, match="got 9"):
        server.send(0x201, bytes(9))
    with pytest.raises(CanFrameError, match="0x800"):
        server.send(0x800, b"")
    assert sniffer.frames(0.1) == [(0x201, b"\x01\x02", False), (0x7FF, b"", False)]
    assert [(f.can_id, f.data, f.direction) for f in seen] == [(0x201, b"\x01\x02", "tx"), (0x7FF, b"", "tx")]
    server.remove_listener(seen.append)


def test_listener_sees_request_before_answer(server, drive):
    seen = []
    server.add_listener(lambda f: seen.append((f.direction, f.can_id)))
    for _ in range(50):
        server.sdo_read(1, 0x6041, 0)
    assert seen == [("tx", 0x601), ("rx", 0x581)] * 50


def test_realtime_robot_reaches_target(channel, wait_until):
    """Wall-clock drives (the studio's default): wait, with a time-out, until target reached."""
    server = CanOpenServer()
    server.open("virtual", channel)
    with SimulatedRobot((1, 2, 3), "virtual", channel, heartbeat_ms=50) as robot:
        server.nmt_start(0)
        for node in (1, 2, 3):
            server.wait_state(node, "operational", timeout=30)
            enable(server, node, mode=1)
            server.sdo_write(node, 0x6081, 0, struct.pack("<I", 100_000))
            server.sdo_write(node, 0x607A, 0, struct.pack("<i", node * 1000))
            server.sdo_write(node, 0x6040, 0, b"\x1f\x00")
            server.sdo_write(node, 0x6040, 0, b"\x0f\x00")
        pending = {1, 2, 3}

        def all_reached():
            pending.difference_update({n for n in pending if u16(server.sdo_read(n, 0x6041, 0)) & 0x0400})
            return not pending

        assert wait_until(all_reached)
        assert [i32(server.sdo_read(n, 0x6064, 0)) for n in (1, 2, 3)] == [1000, 2000, 3000]
        assert [d.position for d in robot] == [1000, 2000, 3000]
        assert {server.node_state(n) for n in (1, 2, 3)} == {NodeState.OPERATIONAL}
    server.close()


def test_realtime_robot_keeps_one_clock_for_its_drives(channel, wait_until):
    """The drives of a realtime robot move together: whenever they are read, every axis has seen
    the same simulated time (they used to tick on their own threads and, on a loaded machine,
    lagged each other, which made odometry from their positions stray)."""
    with SimulatedRobot((1, 2, 3), "virtual", channel, heartbeat_ms=0) as robot:
        assert wait_until(lambda: min(robot.sim_times()) > 0.05)
        seen = set()
        for _ in range(200):
            times = robot.sim_times()
            assert len(set(times)) == 1, times
            seen.add(times[0])
        assert len(robot.positions()) == 3 and robot.positions([3, 1]) == [robot[3].position, robot[1].position]
        robot.advance(1.0)                      # an explicit step moves every axis together too
        assert len(set(robot.sim_times())) == 1
    assert all(d.time_mode == "manual" for d in robot)   # only the robot's clock moves them


def test_node_guarding_detects_lost_node_and_life_guarding(channel):
    server = CanOpenServer()
    server.open("virtual", channel)
    drive = SimulatedDrive(4, "virtual", channel, time_mode="manual", heartbeat_ms=0).start()
    lost = threading.Event()
    try:
        server.start_node_guarding(4, guard_time=0.05, life_time_factor=2, on_lost=lambda n: lost.set())
        assert server.sdo_read(4, 0x100C, 0) == struct.pack("<H", 50)
        server.wait_state(4, "pre-operational", timeout=30)
        assert not server.guarding_lost(4)
        server.stop_node_guarding(4)                   # the master goes quiet: the node notices
        emcy = server.wait_emergency(4, timeout=30)
        assert emcy.error_code == 0x8130 and "life guard" in emcy.meaning
        server.start_node_guarding(4, guard_time=0.05, life_time_factor=2,
                                   on_lost=lambda n: lost.set(), configure=False)
        drive.stop()                                   # the node goes silent: the master notices
        assert lost.wait(timeout=30)
        assert server.guarding_lost(4)
    finally:
        server.close()
        drive.stop()


def test_late_sdo_answer_of_timed_out_transfer_is_skipped(server):
    """A read of 0x1008 times out (the node is slow); its answer comes late, just before the
    answer to the next read (0x1000): skipped, because that transfer timed out here."""
    import can
    from canopen.errors import SdoTimeoutError
    responder = can.Bus(interface="virtual", channel=server.channel)
    done = threading.Event()

    def serve():
        while not done.is_set():
            msg = responder.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id == 0x607 and msg.data[:4] == bytes.fromhex("40 00 10 00"):
                responder.send(can.Message(arbitration_id=0x587, is_extended_id=False,
                                           data=bytes.fromhex("4F 08 10 00 01 00 00 00")))   # late, 0x1008
                responder.send(can.Message(arbitration_id=0x587, is_extended_id=False,
                                           data=bytes.fromhex("43 00 10 00 92 01 02 00")))   # the answer

    t = threading.Thread(target=serve)
    t.start()
    try:
        with pytest.raises(SdoTimeoutError):
            server.sdo_read(7, 0x1008, 0, timeout=0.05)        # no answer to this one in time
        assert server.sdo_read(7, 0x1000, 0) == struct.pack("<I", 0x00020192)
    finally:
        done.set()
        t.join(timeout=30)
        responder.shutdown()


def test_an_answer_about_another_object_is_reported_at_once(server, wait_until):
    """An initiate answer of the right kind naming another object (no transfer of it timed out
    here): an error naming both objects at once, not a time-out after the whole wait (as PyPI
    canopen does); the client aborts the transfer."""
    import can
    from canopen.errors import SdoError, SdoTimeoutError
    responder = can.Bus(interface="virtual", channel=server.channel)
    done = threading.Event()
    seen = []

    def serve():
        while not done.is_set():
            msg = responder.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id == 0x607:
                seen.append(bytes(msg.data))
                if msg.data[0] == 0x40:
                    responder.send(can.Message(arbitration_id=0x587, is_extended_id=False,
                                               data=bytes.fromhex("43 01 10 00 92 01 02 00")))   # 0x1001, not 0x1000

    t = threading.Thread(target=serve)
    t.start()
    try:
        with pytest.raises(SdoError) as e:
            server.sdo_read(7, 0x1000, 0, timeout=60.0)
        assert not isinstance(e.value, SdoTimeoutError)
        assert "node 7 answered for object 0x1001:0 instead of 0x1000:0" in str(e.value)
        assert wait_until(lambda: seen and seen[-1][0] == 0x80)     # the client's abort
    finally:
        done.set()
        t.join(timeout=30)
        responder.shutdown()


def test_sync_producer_drives_sync_mode(channel, wait_until):
    server = CanOpenServer()
    server.open("virtual", channel)
    drive = SimulatedDrive(1, "virtual", channel, time_mode="sync", heartbeat_ms=0).start()
    try:
        counters = []
        server.add_listener(lambda f: f.can_id == 0x080 and counters.append(f.data))
        server.start_sync(0.005, counter_overflow=3)
        assert wait_until(lambda: drive.sim_time >= 0.1)   # 10 SYNCs x 10 ms (1006h)
        server.stop_sync()
        assert counters[:4] == [b"\x01", b"\x02", b"\x03", b"\x01"]
    finally:
        drive.stop()
        server.close()


def test_init_before_open_sets_the_rate(channel):
    server = CanOpenServer()
    server.init(125_000)
    server.open("virtual", channel)
    assert server.bitrate == 125_000 and server.is_open
    with pytest.raises(CanOpenError, match="not a CANopen bit rate"):
        server.init(42)
    assert server.bitrate == 125_000
    server.close()


def test_broken_device_code_answers_general_error(channel, server):
    class Broken(SimulatedDrive):
        def after_write(self, var, value, old):
            if var.index == 0x607A:
                raise RuntimeError("bug in the device")
            super().after_write(var, value, old)

    drive = Broken(3, "virtual", channel, time_mode="manual", heartbeat_ms=0).start()
    try:
        with pytest.raises(SdoAbortError) as info:
            server.sdo_write(3, 0x607A, 0, struct.pack("<i", 1))
        assert info.value.code == 0x08000000 and info.value.meaning == "general error"
        assert server.sdo_read(3, 0x1000, 0) == struct.pack("<I", 0x00020192)
    finally:
        drive.stop()


def test_identify_scan_and_state_callbacks(channel):
    server = CanOpenServer(sdo_timeout=30.0)
    server.open("virtual", channel)
    events = []
    server.on_node_state(lambda node, state, bootup: events.append((node, str(state), bootup)))
    with SimulatedRobot((2, 5), "virtual", channel, time_mode="manual", heartbeat_ms=0):
        server.wait_bootup(2, timeout=2)
        server.wait_bootup(5, timeout=2)
        assert server.scan(range(1, 7), timeout=0.5) == [2, 5]
        info = server.identify(5)
        assert info == {"device_type": 0x00020192, "name": "MRS simulated CiA 402 drive",
                        "vendor_id": 0x004D5253, "product_code": 0x0402, "revision": 0x00010000, "serial": 0x1005}
        server.nmt_start(5)
        server.wait_state(5, "operational", timeout=30)
        server.wait_state(5, "operational", timeout=30)     # a second wait: state already fresh
    assert sorted(events[:2]) == [(2, "pre-operational", True), (5, "pre-operational", True)]
    assert (5, "operational", False) in events
    assert events.count((5, "operational", False)) == 1   # reported once per change
    server.close()


def test_software_position_limit_stops_velocity_mode(server, drive):
    server.sdo_write(1, 0x607D, 2, struct.pack("<i", 300))
    enable(server, mode=3)
    server.sdo_write(1, 0x6083, 0, struct.pack("<I", 1_000_000))
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", 1000))
    drive.advance(1.0)
    assert drive.position == 300 and drive.velocity == 0
    assert u16(server.sdo_read(1, 0x6041, 0)) & 0x0800          # internal limit active
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", -1000))     # away from the limit is allowed
    drive.advance(0.1)
    assert drive.position < 300 and not u16(server.sdo_read(1, 0x6041, 0)) & 0x0800


@pytest.mark.parametrize("cw, ignore, first_goes_to", [
    (0x1F, False, 5000),      # bit 5 = 0: the move to 5000 ends first, then the new set-point
    (0x3F, False, 1000),      # bit 5 = 1 "change set immediately": the target changes at once
    (0x1F, True, 1000),       # the switch for the earlier behaviour: bit 5 ignored, always at once
])
def test_change_set_immediately_bit_5(server, drive, cw, ignore, first_goes_to):
    drive.ignore_change_set_immediately = ignore
    enable(server, mode=1)
    server.sdo_write(1, 0x6081, 0, struct.pack("<I", 2000))
    server.sdo_write(1, 0x6083, 0, struct.pack("<I", 4000))
    server.sdo_write(1, 0x6084, 0, struct.pack("<I", 4000))
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", 5000))
    server.sdo_write(1, 0x6040, 0, b"\x1f\x00")
    server.sdo_write(1, 0x6040, 0, b"\x0f\x00")
    drive.advance(1.0)                                     # under way, at about 1500
    assert 1000 < drive.position < 5000
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", 1000))
    server.sdo_write(1, 0x6040, 0, bytes([cw, 0]))
    server.sdo_write(1, 0x6040, 0, bytes([cw & ~0x10, 0]))
    peak = drive.position
    for _ in range(400):                                   # 8 s of simulated time at most
        drive.advance(0.02)
        peak = max(peak, drive.position)
        if drive.target_reached and drive.position == 1000:
            break
    assert drive.position == 1000                          # the new set-point is reached in every case
    assert (peak == 5000) == (first_goes_to == 5000)
