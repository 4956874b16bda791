"""Byte-exact frames as CiA 301 / CiA 305 write them, checked on the wire."""
import struct

import pytest

from canopen import CanOpenServer, lss, nmt, sdo
from canopen.devices import SimulatedDrive



def _by_direction(frames):
    """Each direction's frames in order: python-can's virtual bus hands a frame to each bus in
    turn, so a fast answer may reach the sniffer before the request it answers (a loaded machine)."""
    return {cob: [f for f in frames if f[0] == cob] for cob in sorted({f[0] for f in frames})}


def test_sdo_expedited_download_and_upload_bytes(server, drive, sniffer):
    server.sdo_write(1, 0x6060, 0, b"\x03")
    server.sdo_write(1, 0x6040, 0, b"\x06\x00")
    server.sdo_write(1, 0x1017, 0, struct.pack("<H", 0))
    assert server.sdo_read(1, 0x6041, 0) == b"\x31\x02"
    assert _by_direction(sniffer.frames()) == _by_direction([
        (0x601, bytes.fromhex("2F 60 60 00 03 00 00 00"), False),
        (0x581, bytes.fromhex("60 60 60 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("2B 40 60 00 06 00 00 00"), False),
        (0x581, bytes.fromhex("60 40 60 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("2B 17 10 00 00 00 00 00"), False),
        (0x581, bytes.fromhex("60 17 10 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("40 41 60 00 00 00 00 00"), False),
        (0x581, bytes.fromhex("4B 41 60 00 31 02 00 00"), False),
    ])


def test_sdo_expedited_four_bytes(server, drive, sniffer):
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", -2))
    assert server.sdo_read(1, 0x1000, 0) == struct.pack("<I", 0x00020192)
    assert _by_direction(sniffer.frames()) == _by_direction([
        (0x601, bytes.fromhex("23 7A 60 00 FE FF FF FF"), False),
        (0x581, bytes.fromhex("60 7A 60 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("40 00 10 00 00 00 00 00"), False),
        (0x581, bytes.fromhex("43 00 10 00 92 01 02 00"), False),
    ])


def test_sdo_segmented_upload_bytes(server, drive, sniffer):
    name = server.sdo_read(1, 0x1008, 0)
    assert name == b"MRS simulated CiA 402 drive"      # 27 bytes = 3 x 7 + 6
    frames = sniffer.frames()
    assert frames[0] == (0x601, bytes.fromhex("40 08 10 00 00 00 00 00"), False)
    assert frames[1] == (0x581, bytes.fromhex("41 08 10 00 1B 00 00 00"), False)
    assert frames[2] == (0x601, bytes.fromhex("60 00 00 00 00 00 00 00"), False)
    assert frames[3] == (0x581, b"\x00MRS sim", False)
    assert frames[4] == (0x601, bytes.fromhex("70 00 00 00 00 00 00 00"), False)
    assert frames[5] == (0x581, b"\x10ulated ", False)
    assert frames[6] == (0x601, bytes.fromhex("60 00 00 00 00 00 00 00"), False)
    assert frames[7] == (0x581, b"\x00CiA 402", False)
    assert frames[8] == (0x601, bytes.fromhex("70 00 00 00 00 00 00 00"), False)
    # last segment: toggle 1, n = 1 unused byte, c = 1  ->  0x10 | 1 << 1 | 1
    assert frames[9] == (0x581, b"\x13 drive\x00", False)
    assert len(frames) == 10


def test_sdo_segmented_download_bytes(server, drive, sniffer):
    payload = bytes(range(1, 17))                      # 16 bytes = 7 + 7 + 2
    server.sdo_write(1, 0x2000, 0, payload)
    assert _by_direction(sniffer.frames()) == _by_direction([
        (0x601, bytes.fromhex("21 00 20 00 10 00 00 00"), False),
        (0x581, bytes.fromhex("60 00 20 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("00 01 02 03 04 05 06 07"), False),
        (0x581, bytes.fromhex("20 00 00 00 00 00 00 00"), False),
        (0x601, bytes.fromhex("10 08 09 0A 0B 0C 0D 0E"), False),
        (0x581, bytes.fromhex("30 00 00 00 00 00 00 00"), False),
        # toggle 0, n = 5 unused, c = 1  ->  5 << 1 | 1 = 0x0B
        (0x601, bytes.fromhex("0B 0F 10 00 00 00 00 00"), False),
        (0x581, bytes.fromhex("20 00 00 00 00 00 00 00"), False),
    ])
    assert drive.od.get(0x2000).value == payload


def test_sdo_abort_bytes(server, drive, sniffer):
    from canopen import SdoAbortError
    with pytest.raises(SdoAbortError) as info:
        server.sdo_read(1, 0x1234, 0)
    assert info.value.code == 0x06020000
    assert _by_direction(sniffer.frames()) == _by_direction([
        (0x601, bytes.fromhex("40 34 12 00 00 00 00 00"), False),
        (0x581, bytes.fromhex("80 34 12 00 00 00 02 06"), False),
    ])


@pytest.mark.parametrize("method,cs", [("nmt_start", 0x01), ("nmt_stop", 0x02), ("nmt_pre_operational", 0x80),
                                       ("nmt_reset_node", 0x81), ("nmt_reset_communication", 0x82)])
@pytest.mark.parametrize("node", [0, 1, 127])
def test_every_nmt_command_bytes(server, sniffer, method, cs, node):
    getattr(server, method)(node)
    assert sniffer.frames(0.1) == [(0x000, bytes([cs, node]), False)]


def test_nmt_bad_node_is_refused_and_server_stays_usable(server, sniffer):
    from canopen import CanFrameError
    with pytest.raises(CanFrameError, match="0 \\(all nodes\\) to 127"):
        server.nmt_start(128)
    server.nmt_start(0)
    assert sniffer.frames(0.1) == [(0x000, b"\x01\x00", False)]


def test_bootup_heartbeat_and_state_bytes(channel, sniffer):
    server = CanOpenServer()
    server.open("virtual", channel)
    drive = SimulatedDrive(5, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    try:
        drive.start()
        server.wait_bootup(5, timeout=30)
        server.sdo_write(5, 0x1017, 0, struct.pack("<H", 20))       # heartbeat every 20 ms
        server.nmt_start(5)
        server.wait_state(5, "operational", timeout=30)
        server.nmt_stop(5)
        server.wait_state(5, "stopped", timeout=30)
        server.nmt_pre_operational(5)
        server.wait_state(5, "pre-operational", timeout=30)
    finally:
        drive.stop()
        server.close()
    frames = [f for f in sniffer.frames() if f[0] == 0x705 and not f[2]]
    assert frames[0] == (0x705, b"\x00", False)                      # boot-up
    states = [f[1] for f in frames[1:]]
    assert b"\x05" in states and b"\x04" in states and b"\x7f" in states
    assert states.index(b"\x05") < states.index(b"\x04") < len(states) - 1 - states[::-1].index(b"\x7f") + 1


def test_node_guarding_toggles(server, drive, sniffer):
    assert str(server.guard(1)) == "pre-operational"
    assert str(server.guard(1)) == "pre-operational"
    frames = sniffer.frames()
    assert frames == [(0x701, b"", True), (0x701, b"\x7f", False), (0x701, b"", True), (0x701, b"\xff", False)]


def test_emcy_bytes_and_decoding(server, drive, sniffer):
    drive.inject_fault(0x2310, register_bits=0x02)
    emcy = server.wait_emergency(1, timeout=30)
    assert (emcy.error_code, emcy.error_register) == (0x2310, 0x03)
    assert emcy.meaning == "continuous over-current"
    assert emcy.register_bits == ["generic error", "current"]
    assert "0x2310 continuous over-current" in str(emcy)
    assert sniffer.frames() == [(0x081, bytes.fromhex("10 23 03 00 00 00 00 00"), False)]
    # the error register and the error history follow
    assert server.sdo_read(1, 0x1001, 0) == b"\x03"
    assert server.sdo_read(1, 0x1003, 0) == b"\x01"
    assert server.sdo_read(1, 0x1003, 1) == struct.pack("<I", 0x2310)


def test_sync_and_time_bytes(server, sniffer):
    import datetime
    server.sync()
    server.sync(counter=7)
    server.send_time(datetime.datetime(1984, 1, 2, 0, 0, 1, tzinfo=datetime.timezone.utc))
    assert sniffer.frames(0.1) == [(0x080, b"", False), (0x080, b"\x07", False),
                                   (0x100, struct.pack("<IH", 1000, 1), False)]


def test_lss_bytes(server, drive, sniffer):
    server.lss_switch_global("configuration")
    server.lss_set_node_id(5)
    server.lss_set_bit_timing(2)
    server.lss_store()
    server.lss_switch_global("waiting")
    assert _by_direction(sniffer.frames()) == _by_direction([
        (0x7E5, bytes.fromhex("04 01 00 00 00 00 00 00"), False),
        (0x7E5, bytes.fromhex("11 05 00 00 00 00 00 00"), False),
        (0x7E4, bytes.fromhex("11 00 00 00 00 00 00 00"), False),
        (0x7E5, bytes.fromhex("13 00 02 00 00 00 00 00"), False),
        (0x7E4, bytes.fromhex("13 00 00 00 00 00 00 00"), False),
        (0x7E5, bytes.fromhex("17 00 00 00 00 00 00 00"), False),
        (0x7E4, bytes.fromhex("17 00 00 00 00 00 00 00"), False),
        (0x7E5, bytes.fromhex("04 00 00 00 00 00 00 00"), False),
    ])


def test_frame_builders_match_the_standard():
    assert sdo.download_initiate(0x6040, 0, b"\x0f\x00") == bytes.fromhex("2B 40 60 00 0F 00 00 00")
    assert sdo.download_initiate(0x6060, 0, b"\x01") == bytes.fromhex("2F 60 60 00 01 00 00 00")
    assert sdo.download_initiate(0x1234, 1, b"\x01\x02\x03") == bytes.fromhex("27 34 12 01 01 02 03 00")
    assert sdo.download_initiate(0x2000, 0, bytes(1024)) == bytes.fromhex("21 00 20 00 00 04 00 00")
    assert sdo.upload_initiate_response(0x1000, 0, b"\x92\x01\x02\x00") == bytes.fromhex("43 00 10 00 92 01 02 00")
    assert sdo.abort(0x6041, 0, 0x06010002) == bytes.fromhex("80 41 60 00 02 00 01 06")
    assert nmt.nmt_frame(nmt.NmtCommand.RESET_NODE, 0) == b"\x81\x00"
    assert lss.switch_selective(lss.CS_SWITCH_SELECTIVE_SERIAL, 0x12345678) == bytes.fromhex("43 78 56 34 12 00 00 00")
    assert sdo.crc16_ccitt(b"123456789") == 0x31C3     # CRC-16/XMODEM check value


def test_block_crc_matches_the_bit_by_bit_definition_on_random_data_and_when_chained():
    import random

    rnd = random.Random(7)
    for n in (0, 1, 7, 8, 889, 1024):
        data = bytes(rnd.randrange(256) for _ in range(n))
        assert sdo.crc16_ccitt(data) == sdo._crc16_ccitt_reference(data)
        half = n // 2
        assert sdo.crc16_ccitt(data[half:], sdo.crc16_ccitt(data[:half])) == sdo.crc16_ccitt(data)
