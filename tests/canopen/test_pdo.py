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
