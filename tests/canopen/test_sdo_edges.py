"""Issue 15, defects 3 and 4: SDO edge cases against scripted (fault-injecting) nodes and the
simulated drive's own SDO server.  Waits are bounded by time-outs, never asserted on."""
from __future__ import annotations

import struct
import threading

import can
import pytest

from canopen import CanOpenServer, sdo as _sdo
from canopen.errors import CanOpenError, SdoAbortError, SdoTimeoutError

NODE = 5


class ScriptedNode:
    """A raw node on the channel: ``answer(data) -> list of (data) frames`` answers every SDO
    request to node NODE; ``stream`` (optional) is sent by a thread every ``period`` seconds
    once ``start_stream`` is set.  ``requests`` records what the client sent."""

    def __init__(self, channel, answer, stream=None, period=0.05, max_stream=2000, before_stream=None):
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.answer, self.stream, self.period, self.max_stream = answer, stream, period, max_stream
        self.before_stream = before_stream
        self.requests: list[bytes] = []
        self.streamed = 0
        self.start_stream = threading.Event()
        self.stop = threading.Event()
        self.streaming = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        if stream is not None:
            self._s = threading.Thread(target=self._stream, daemon=True)
            self._s.start()

    def send(self, data):
        self.bus.send(can.Message(arbitration_id=0x580 + NODE, data=data, is_extended_id=False))

    def _run(self):
        while not self.stop.is_set():
            msg = self.bus.recv(timeout=0.05)
            if msg is None or msg.arbitration_id != 0x600 + NODE:
                continue
            self.requests.append(bytes(msg.data))
            for out in self.answer(bytes(msg.data)) or []:
                self.send(out)

    def _stream(self):
        self.start_stream.wait()
        self.streaming = True
        while not self.stop.is_set() and self.streamed < self.max_stream:
            if self.before_stream is not None:
                self.before_stream()
            self.send(self.stream)
            self.streamed += 1
            self.stop.wait(self.period)
        self.streaming = False

    def close(self):
        self.stop.set()
        self._t.join(2)
        self.bus.shutdown()


@pytest.fixture
def scripted(channel):
    nodes = []

    def make(answer, **kw):
        n = ScriptedNode(channel, answer, **kw)
        nodes.append(n)
        return n
    yield make
    for n in nodes:
        n.close()


def aborts(requests):
    return [struct.unpack_from("<I", r, 4)[0] for r in requests if r[0] == 0x80]


def sent_abort(node, code, wait_until):
    """True once the client's abort ``code`` has reached the node (``wait_until``: the fixture)."""
    return wait_until(lambda: code in aborts(node.requests))


# ----------------------------------------------------------------------------- block upload fallback
def test_block_upload_falls_back_when_the_server_has_no_block_transfer(server, scripted):
    value = bytes(range(20))

    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD:                    # not supported here
            return [_sdo.abort(0x2000, 0, _sdo.ABORT_COMMAND)]
        if d[0] == 0x40:
            return [_sdo.upload_initiate_response(0x2000, 0, value)]
        if d[0] >> 5 == _sdo.CCS_UPLOAD_SEGMENT:
            t = (d[0] >> 4) & 1
            k = sum(1 for r in node.requests if r[0] >> 5 == _sdo.CCS_UPLOAD_SEGMENT) - 1
            chunk = value[7 * k:7 * k + 7]
            return [_sdo.upload_segment_response(t, chunk, 7 * k + 7 >= len(value))]
    node = scripted(answer)
    assert server.sdo_read(NODE, 0x2000, 0, block=True) == value
    assert node.requests[0][0] >> 5 == _sdo.CCS_BLOCK_UPLOAD and node.requests[1][0] == 0x40


def test_block_upload_protocol_switch_to_a_normal_upload(server, scripted):
    scripted(lambda d: [_sdo.upload_initiate_response(0x1018, 1, b"\x11\x22\x33\x44")]
             if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD else [])
    assert server.sdo_block_read(NODE, 0x1018, 1) == b"\x11\x22\x33\x44"


def test_other_aborts_of_a_block_upload_are_not_hidden(server, scripted):
    scripted(lambda d: [_sdo.abort(0x2000, 0, _sdo.ABORT_NO_OBJECT)])
    with pytest.raises(SdoAbortError) as e:
        server.sdo_block_read(NODE, 0x2000, 0)
    assert e.value.code == _sdo.ABORT_NO_OBJECT


# ----------------------------------------------------------------------------- short block frames
@pytest.mark.parametrize("ack", [b"", b"\xa2"])
def test_short_block_download_ack_is_aborted_with_a_canopen_error(server, scripted, ack, wait_until):
    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_DOWNLOAD and not d[0] & 1:
            return [_sdo._mux(0xA4, 0x2000, 0, bytes([4]))]
        if d[0] & 0x7F == 4 or d[0] & 0x80:                        # end of the block
            return [ack]
    node = scripted(answer)
    with pytest.raises(SdoAbortError) as e:
        server.sdo_block_write(NODE, 0x2000, 0, bytes(100))
    assert isinstance(e.value, CanOpenError) and e.value.sent_by_client
    assert sent_abort(node, _sdo.ABORT_COMMAND, wait_until)


@pytest.mark.parametrize("seg", [b"", b"\x01", b"\x81\x00"])
def test_short_block_upload_segment_is_aborted_with_a_canopen_error(server, scripted, seg, wait_until):
    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD and d[0] & 3 == 0:
            return [_sdo._mux(0xC6, 0x2000, 0, struct.pack("<I", 14))]
        if d[0] == 0xA3:
            return [seg]
    node = scripted(answer)
    with pytest.raises(SdoAbortError) as e:
        server.sdo_block_read(NODE, 0x2000, 0)
    assert e.value.sent_by_client
    assert sent_abort(node, _sdo.ABORT_COMMAND, wait_until)


def test_short_frame_at_the_block_upload_end(server, scripted, wait_until):
    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD and d[0] & 3 == 0:
            return [_sdo._mux(0xC6, 0x2000, 0, struct.pack("<I", 3))]
        if d[0] == 0xA3:
            return [b"\x81abc\x00\x00\x00\x00"]
        if d[0] == 0xA2:
            return [b"\xd1"]
    node = scripted(answer)
    with pytest.raises(SdoAbortError):
        server.sdo_block_read(NODE, 0x2000, 0)
    assert sent_abort(node, _sdo.ABORT_COMMAND, wait_until)


# ----------------------------------------------------------------------------- one deadline
class SimClock:
    """A monotonic clock that only the test moves (the SDO client's ``clock``)."""

    def __init__(self):
        self.now = 0.0
        self.lock = threading.Lock()

    def __call__(self):
        with self.lock:
            return self.now

    def advance(self, dt):
        with self.lock:
            self.now += dt


def _sim_server(channel, timeout=0.3, min_rate=100.0):
    server = CanOpenServer(sdo_timeout=timeout)
    server.sdo_client.clock = clock = SimClock()
    server.sdo_min_rate = min_rate
    server.open("virtual", channel)
    return server, clock


def test_wrong_sequence_segments_do_not_extend_the_block_upload_time_out(channel, scripted, wait_until):
    """A node that keeps sending a segment with a wrong sequence number every 50 ms (of the
    simulated clock): the 0.3 s transfer times out after about 6 of them; before, each frame
    restarted the time-out and the transfer ran as long as the node went on (200 frames)."""
    server, clock = _sim_server(channel)

    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD and d[0] & 3 == 0:
            return [_sdo._mux(0xC6, 0x2000, 0, struct.pack("<I", 100))]
        if d[0] == 0xA3:
            node.start_stream.set()
    node = scripted(answer, stream=b"\x05" + bytes(7), period=0.05, max_stream=200,
                    before_stream=lambda: clock.advance(0.05))
    try:
        with pytest.raises(SdoTimeoutError):
            server.sdo_block_read(NODE, 0x2000, 0)
        assert node.start_stream.is_set() and node.streamed < 100       # gave up while it went on
        assert sent_abort(node, _sdo.ABORT_TIMEOUT, wait_until)
    finally:
        server.close()


def _trickling_upload(scripted, clock, size, step):
    """A node that answers a segmented upload of ``size`` bytes correctly, one 7-byte segment
    per request, each after ``step`` seconds of the simulated clock."""
    data = bytes(i & 0xFF for i in range(size))
    pos = [0]

    def answer(d):
        if d[0] == 0x40:
            pos[0] = 0
            return [_sdo._mux(0x41, 0x2000, 0, struct.pack("<I", size))]
        if d[0] >> 5 == _sdo.CCS_UPLOAD_SEGMENT:
            clock.advance(step)
            chunk = data[pos[0]:pos[0] + 7]
            pos[0] += len(chunk)
            return [_sdo.upload_segment_response(d[0] >> 4 & 1, chunk, pos[0] >= size)]
    node = scripted(answer)
    return node, data


def test_a_node_slower_than_the_minimum_rate_is_cut_off(channel, scripted, wait_until):
    """Every segment comes within the 0.3 s step limit, but at 7 bytes per 0.2 s (35 B/s) the
    transfer falls behind its deadline (0.3 s + 1/100 s per byte moved) after 3 segments; a
    per-step time-out alone would let it run for all 100 segments (20 s)."""
    server, clock = _sim_server(channel)
    node, _ = _trickling_upload(scripted, clock, 700, 0.2)
    try:
        with pytest.raises(SdoTimeoutError):
            server.sdo_read(NODE, 0x2000, 0)
        segments = sum(1 for r in node.requests if r[0] >> 5 == _sdo.CCS_UPLOAD_SEGMENT)
        assert 3 <= segments <= 4
        assert sent_abort(node, _sdo.ABORT_TIMEOUT, wait_until)
    finally:
        server.close()


@pytest.mark.parametrize("min_rate, step", [(100.0, 0.05), (None, 0.2)])
def test_a_long_transfer_has_the_time_its_size_needs(channel, scripted, min_rate, step):
    """700 bytes at 140 B/s take 5 s of the simulated clock, far beyond the 0.3 s time-out:
    the deadline grows with the bytes moved, so the transfer completes.  With ``min_rate``
    None only the step limit is left (the 35 B/s node of the test above then completes)."""
    server, clock = _sim_server(channel, min_rate=min_rate)
    _, data = _trickling_upload(scripted, clock, 700, step)
    try:
        assert server.sdo_read(NODE, 0x2000, 0) == data
        assert clock() == pytest.approx(100 * step)
    finally:
        server.close()


def test_a_stalled_transfer_ends_after_the_step_limit_not_the_slack(channel, scripted, wait_until):
    """After 630 bytes at full speed a block upload has 6.3 s of slack; the node then only
    sends frames that move nothing (a wrong sequence number every 50 ms of the simulated
    clock): the time-out comes after 0.3 s without progress, not after the slack."""
    server, clock = _sim_server(channel)

    def answer(d):
        if d[0] >> 5 == _sdo.CCS_BLOCK_UPLOAD and d[0] & 3 == 0:
            return [_sdo._mux(0xC6, 0x2000, 0, struct.pack("<I", 700))]
        if d[0] == 0xA3:
            node.start_stream.set()
            return [bytes([seq]) + bytes(7) for seq in range(1, 91)]
    node = scripted(answer, stream=b"\x05" + bytes(7), period=0.05, max_stream=400,
                    before_stream=lambda: clock.advance(0.05))
    try:
        with pytest.raises(SdoTimeoutError):
            server.sdo_block_read(NODE, 0x2000, 0)
        assert node.streamed < 60                 # the slack alone would take 126 of them
        assert sent_abort(node, _sdo.ABORT_TIMEOUT, wait_until)
    finally:
        server.close()


# ----------------------------------------------------------------------------- the drive's SDO server
def _raw(channel):
    return can.Bus(interface="virtual", channel=channel)


def _recv(bus, cob, wait_until):
    """The next frame with COB-ID ``cob`` (``wait_until``: the fixture)."""
    got = []

    def arrived():
        msg = bus.recv(timeout=0.1)
        if msg is not None and msg.arbitration_id == cob:
            got.append(bytes(msg.data))
        return bool(got)

    if not wait_until(arrived):
        raise AssertionError(f"no frame 0x{cob:03X}")
    return got[0]


def test_zero_byte_block_download_as_pypi_canopen_sends_it(server, drive, channel, wait_until):
    """PyPI canopen sends an empty block download as initiate + end frame (no segment).  The
    server hears these answers too, maybe later than the raw bus: its next read must skip them."""
    bus = _raw(channel)
    try:
        bus.send(can.Message(arbitration_id=0x601, data=_sdo.block_download_initiate(0x2000, 0, 0),
                             is_extended_id=False))
        assert _recv(bus, 0x581, wait_until)[0] == 0xA4
        bus.send(can.Message(arbitration_id=0x601, data=_sdo.block_download_end(7, _sdo.crc16_ccitt(b"")),
                             is_extended_id=False))
        assert _recv(bus, 0x581, wait_until)[0] == 0xA1
    finally:
        bus.shutdown()
    assert server.sdo_read(1, 0x2000, 0) == b""          # written, and the server is free again


def test_drive_sdo_server_aborts_a_transfer_the_client_left(server, drive, channel, wait_until):
    drive._sdo.timeout = 0.2
    bus = _raw(channel)
    try:
        bus.send(can.Message(arbitration_id=0x601, data=_sdo._mux(0x21, 0x2000, 0, struct.pack("<I", 100)),
                             is_extended_id=False))
        assert _recv(bus, 0x581, wait_until)[0] == 0x60
        # ... and the client goes silent: the drive gives up on its own
        d = _recv(bus, 0x581, wait_until)
        assert d[0] == 0x80 and _sdo.parse_mux(d) == (0x2000, 0)
        assert struct.unpack_from("<I", d, 4)[0] == _sdo.ABORT_TIMEOUT
    finally:
        bus.shutdown()
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)


# ----------------------------------------------------------------------------- defect 4
def test_read_and_write_by_index_without_an_object_dictionary(server, drive):
    assert 1 not in server.nodes
    assert server.read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)
    server.write(1, 0x6060, b"\x03", 0)
    assert server.read(1, 0x6061, 0) == b"\x03"
    with pytest.raises(CanOpenError, match="no object dictionary"):
        server.read(1, "Statusword")


class _FlakyBus:
    """Error frames (bus-off), then the controller recovers and frames flow again."""

    def __init__(self):
        self.channel_info = "flaky"
        self.script = [can.Message(arbitration_id=0x40, is_error_frame=True, is_extended_id=False)] * 3
        self.recovered = threading.Event()

    def send(self, msg, timeout=None):
        pass

    def recv(self, timeout=None):
        if self.script:
            return self.script.pop(0)
        if self.recovered.wait(timeout or 0):
            return can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False)
        return None

    def shutdown(self):
        pass


def test_bus_error_is_cleared_when_the_bus_recovers(wait_until):
    server = CanOpenServer()
    bus = _FlakyBus()
    server.attach(bus)
    try:
        assert wait_until(lambda: server.bus_error is not None)
        assert server.bus_error == "bus-off"
        bus.recovered.set()
        server.wait_state(1, "operational", timeout=60)
        assert server.bus_error is None and server.last_bus_error == "bus-off"
    finally:
        server.close()


# ----------------------------------------------------------------------------- scan
def test_scan_asks_all_nodes_at_once_and_finds_the_drives(channel, sniffer):
    from canopen.devices import SimulatedRobot

    server = CanOpenServer(sdo_timeout=1.0)
    server.open("virtual", channel)
    try:
        with SimulatedRobot((3, 64, 127), "virtual", channel, time_mode="manual", heartbeat_ms=0):
            for n in (3, 64, 127):
                server.wait_bootup(n, timeout=5)
            sniffer.clear()
            assert server.scan(timeout=1.0) == [3, 64, 127]
            frames = sniffer.frames()
            requests = [cob - 0x600 for cob, data, _ in frames if 0x601 <= cob <= 0x67F]
            assert sorted(requests) == list(range(1, 128))          # every node asked once
            assert sorted(cob - 0x580 for cob, _, _ in frames if 0x581 <= cob <= 0x5FF) == [3, 64, 127]
            assert server.scan([64, 64, 3], timeout=1.0) == [3, 64]
            assert server.sdo_read(64, 0x1000, 0) == struct.pack("<I", 0x00020192)
    finally:
        server.close()


def test_frames_are_dispatched_by_cob_id(server, sniffer):
    """A waiter for a COB-ID is offered the frames with that COB-ID only."""
    seen = []
    with server.network.waiter(lambda f: seen.append(f.can_id) or f.data == b"\x02", (0x585,)) as w:
        assert w in server.network.handlers(0x585) and w not in server.network.handlers(0x586)
        for cob, data in ((0x586, b"\x01"), (0x185, b"\x01"), (0x585, b"\x01"), (0x705, b"\x05"),
                          (0x585, b"\x02")):
            sniffer.bus.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
        frame = w.queue.get(timeout=5)
    assert frame.can_id == 0x585 and frame.data == b"\x02"
    assert seen == [0x585, 0x585]
    assert w not in server.network.handlers(0x585) and w not in server.network.waiters


def test_an_initiate_skips_answers_of_another_kind_for_the_same_object(server, scripted):
    """A stale block-download answer about 0x2000:0 (another master's, or a late one) is not
    taken for the answer to an upload of 0x2000:0."""
    def answer(d):
        if d[0] == 0x40:
            return [_sdo._mux(0xA4, 0x2000, 0, bytes([127])), _sdo.upload_initiate_response(0x2000, 0, b"\x2a")]
    scripted(answer)
    assert server.sdo_read(NODE, 0x2000, 0) == b"\x2a"
