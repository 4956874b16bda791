import struct

import pytest

from canopen import CanOpenError, SdoAbortError
from canopen.devices.drive import drive_object_dictionary
from co_helpers import enable


def test_rpdo_controls_the_drive_and_tpdo_reports(server, drive):
    server.add_node(1, drive_object_dictionary())
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)
    server.sdo_write(1, 0x6060, 0, b"\x03")
    for cw in (6, 7, 0xF):
        server.pdo_write(1, 1, struct.pack("<H", cw))               # RPDO1 = controlword
    server.sdo_read(1, 0x1000, 0)                                    # the RPDOs were handled before this
    assert drive.state == "operation enabled"
    server.pdo_write(1, 3, struct.pack("<Hi", 0x0F, 500))            # RPDO3 = controlword + target velocity
    server.sdo_read(1, 0x1000, 0)
    assert drive.target_velocity == 500
    tpdo1 = server.read_pdo(1, "tpdo", 1)
    assert [o.name for o in tpdo1.objects] == ["Statusword"] and tpdo1.cob_id == 0x181
    tpdo2 = server.read_pdo(1, "tpdo", 2)
    assert tpdo2.transmission_type == 1 and [o.name for o in tpdo2.objects] == ["Statusword", "Position actual value"]
    drive.advance(1.0)
    server.sync()                                                    # synchronous TPDO2/3 answer the SYNC
    data = server.wait_pdo(1, 2, timeout=30)
    statusword, position = struct.unpack("<Hi", data)
    assert position == drive.position and statusword & 0x0037 == 0x0037
    # decoded values are kept per node
    server.sync()
    server.wait_pdo(1, 2, timeout=30)
    assert server.pdo_values(1)["Position actual value"] == drive.position


def test_rpdo_with_sync_transmission_type_waits_for_sync(server, drive):
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)
    server.sdo_write(1, 0x1402, 2, b"\x01")                          # RPDO3 synchronous
    enable(server)
    server.pdo_write(1, 3, struct.pack("<Hi", 0x0F, 777))
    server.sdo_read(1, 0x1000, 0)
    assert drive.target_velocity == 0                                # buffered until SYNC
    server.sync()
    server.sdo_read(1, 0x1000, 0)
    assert drive.target_velocity == 777


def test_configure_pdo_mapping(server, drive):
    server.add_node(1, drive_object_dictionary())
    pdo = server.configure_pdo(1, "tpdo", 4, ["Velocity actual value", "Modes of operation display"],
                               transmission_type=1)
    assert [o.name for o in pdo.objects] == ["Velocity actual value", "Modes of operation display"]
    assert pdo.length == 5 and pdo.enabled and pdo.cob_id == 0x481
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)
    enable(server, mode=3)
    server.sdo_write(1, 0x60FF, 0, struct.pack("<i", 300))
    drive.advance(1.0)
    server.sync()
    data = server.wait_pdo(1, 4, timeout=30)
    assert struct.unpack("<ib", data) == (300, 3)
    rpdo = server.configure_pdo(1, "rpdo", 4, ["Controlword", "Target velocity"])
    server.send_pdo(1, 4, {"Controlword": 0x0F, "Target velocity": -50})
    server.sdo_read(1, 0x1000, 0)
    assert drive.target_velocity == -50 and rpdo.length == 6


def test_bad_pdo_mappings_are_refused(server, drive):
    server.add_node(1, drive_object_dictionary())
    with pytest.raises(SdoAbortError) as info:                       # 1008h is a string: not mappable
        server.sdo_write(1, 0x1A00, 1, struct.pack("<I", 0x10080008))
    assert info.value.code == 0x06040041
    with pytest.raises(CanOpenError, match="at most 8"):
        server.configure_pdo(1, "tpdo", 1, ["Position actual value", "Velocity actual value", "Statusword"])
    with pytest.raises(CanOpenError, match="PDO number must be 1 to 4"):
        server.pdo_write(1, 5, b"")
    with pytest.raises(CanOpenError, match="no known mapping"):
        server.send_pdo(1, 2, {})


def test_short_rpdo_gives_emcy(server, drive):
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=30)
    server.pdo_write(1, 2, b"\x0f")                                  # RPDO2 needs 6 bytes
    emcy = server.wait_emergency(1, timeout=30)
    assert emcy.error_code == 0x8210 and "length error" in emcy.meaning


def test_bit_level_mapping_and_dummy_entries(channel, server):
    """1-bit BOOLEAN entries and a dummy entry, both ways (issue 15)."""
    from canopen import datatypes as dt
    from canopen.devices import SimulatedDrive
    from canopen.pdo import pack_bits, unpack_bits

    od = drive_object_dictionary()
    od.add_var(0x2100, "Flag A", dt.BOOLEAN, "rw", 0, pdo=True)
    od.add_var(0x2101, "Flag B", dt.BOOLEAN, "rw", 0, pdo=True)
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0, od=od)
    drive.start()
    try:
        server.wait_bootup(1, timeout=5)
        server.add_node(1, od.copy())
        # RPDO4: Flag A (bit 0), a 1-bit dummy (bit 1), Flag B (bit 2), then the 16-bit controlword
        rpdo = server.configure_pdo(1, "rpdo", 4, ["Flag A", (0x0001, 0, 1), "Flag B", "Controlword"])
        assert [o.bits for o in rpdo.objects] == [1, 1, 1, 16] and rpdo.length == 3
        server.nmt_start(1)
        server.wait_state(1, "operational", timeout=2)
        server.send_pdo(1, 4, {"Flag A": 0, "Flag B": 1, "Controlword": 0x0006})
        server.sdo_read(1, 0x1000, 0)                                 # handled before this answer
        assert drive.od.get(0x2100).value == 0 and drive.od.get(0x2101).value == 1
        assert drive.state == "ready to switch on"
        # TPDO4: Flag B, Flag A, Statusword: 1 + 1 + 16 bits in 3 bytes
        tpdo = server.configure_pdo(1, "tpdo", 4, ["Flag B", "Flag A", "Statusword"], transmission_type=1)
        server.sync()
        data = server.wait_pdo(1, 4, timeout=2)
        assert len(data) == 3
        b, a, sw = unpack_bits(data, [1, 1, 16])
        assert (b, a) == (1, 0) and sw == drive.statusword
        assert tpdo.decode(data) == {"Flag B": 1, "Flag A": 0, "Statusword": drive.statusword}
    finally:
        drive.stop()
    assert pack_bits([(1, 1), (3, 0b101), (4, 0xF)]) == bytes([0b11111011])
    assert unpack_bits(bytes([0b11111011]), [1, 3, 4]) == [1, 0b101, 0xF]


def test_periodic_rpdo_and_per_tpdo_callback(server, drive, wait_until):
    """start_pdo sends an RPDO every period (values from a callable); on_tpdo calls back for
    one TPDO with its decoded values.  Waits are bounded by time-outs, not asserted on."""
    import threading
    import time

    server.add_node(1, drive_object_dictionary())
    server.nmt_start(1)
    server.wait_state(1, "operational", timeout=2)
    enable(server, mode=3)
    server.read_pdo(1, "rpdo", 3)                                    # controlword + target velocity
    got = []
    seen = threading.Event()
    server.read_pdo(1, "tpdo", 2)
    server.on_tpdo(1, 2, lambda values, frame: (got.append(values), seen.set()))
    target = {"v": 10}
    server.start_pdo(1, 3, lambda: {"Controlword": 0x0F, "Target velocity": target["v"]}, period=0.01)
    try:
        def until(cond):                                             # wait for it, with a time-out
            return wait_until(lambda: cond() or (server.sdo_read(1, 0x1000, 0) and False), 60.0)
        assert until(lambda: drive.target_velocity == 10)
        target["v"] = 25                                             # the next transmissions carry it
        assert until(lambda: drive.target_velocity == 25)
    finally:
        server.stop_pdo(1, 3)
    server.sync()
    assert seen.wait(5)
    assert "Position actual value" in got[0] and "Statusword" in got[0]
    with pytest.raises(CanOpenError, match="no known mapping"):
        server.start_pdo(1, 4, {"x": 1}, period=0.1)
