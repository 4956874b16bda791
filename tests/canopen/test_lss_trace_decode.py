import struct

import pytest

from canopen import CanMessage, CanOpenError, CanOpenServer, CanOpenTimeoutError, LssError
from canopen.decode import classify, describe
from canopen.devices import SimulatedDrive, SimulatedRobot
from canopen.trace import read_trace


def test_lss_changes_node_id_after_reset_communication(channel):
    server = CanOpenServer()
    server.open("virtual", channel)
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0).start()
    try:
        server.lss_switch_global("configuration")
        assert server.lss_inquire_node_id() == 1
        vendor, product, revision, serial = server.lss_inquire_identity()
        assert (vendor, product, serial) == (0x004D5253, 0x0402, 0x1001)
        server.lss_set_node_id(10)
        server.lss_set_bit_timing(3)
        server.lss_store()
        with pytest.raises(LssError, match="bit timing not supported"):
            server.lss_set_bit_timing(9)
        server.lss_switch_global("waiting")
        server.nmt_reset_communication(1)
        server.wait_bootup(10, timeout=30)
        assert drive.node_id == 10 and drive.stored_config == {"node_id": 10, "bit_timing": 3}
        assert server.sdo_read(10, 0x1200, 2) == struct.pack("<I", 0x58A)
        # the identity is the device's: the reset kept the serial number (it used to fall back
        # to the EDS default, 0, so the selective switch to the slave found nobody)
        server.lss_switch_selective(vendor, product, revision, serial)
        assert server.lss_inquire_node_id() == 10
        server.lss_switch_global("waiting")
        with pytest.raises(CanOpenError, match="unknown LSS mode"):
            server.lss_switch_global("sideways")
    finally:
        drive.stop()
        server.close()


def test_lss_selective_switch_and_no_answer(channel):
    server = CanOpenServer(timeout=30.0)
    server.open("virtual", channel)
    with SimulatedRobot((1, 2), "virtual", channel, time_mode="manual", heartbeat_ms=0) as robot:
        with pytest.raises(CanOpenTimeoutError, match="no LSS slave answered"):
            server.lss_set_node_id(5, timeout=0.2)                    # nobody in configuration mode
        server.lss_switch_selective(*robot[2].identity())
        assert server.lss_inquire_node_id() == 2                      # only drive 2 answers
        server.lss_switch_global("waiting")
    server.close()


def test_trace_candump_and_asc_round_trip(server, drive, tmp_path):
    for suffix in (".log", ".asc"):
        path = tmp_path / f"trace{suffix}"
        server.start_trace(path)
        server.nmt_start(1)
        server.sdo_read(1, 0x1000, 0)
        server.send(0x701, rtr=True, data=b"\x00")
        server.wait_frame(0x701, timeout=30)
        n = server.stop_trace()
        frames = read_trace(path)
        assert n == len(frames) >= 5
        # the drive's TPDOs after the NMT start come whenever its thread runs: leave them out
        frames = [f for f in frames if not 0x181 <= f.can_id <= 0x4FF]
        assert (frames[0].can_id, frames[0].data) == (0x000, b"\x01\x01")
        assert (frames[1].can_id, frames[1].data) == (0x601, bytes.fromhex("40 00 10 00 00 00 00 00"))
        assert (frames[2].can_id, frames[2].data) == (0x581, bytes.fromhex("43 00 10 00 92 01 02 00"))
        assert any(f.rtr and f.can_id == 0x701 for f in frames)
        if suffix == ".asc":
            assert [f.direction for f in frames[:3]] == ["tx", "tx", "rx"]


def test_replay_sends_recorded_frames(server, drive, sniffer, tmp_path):
    path = tmp_path / "t.log"
    server.start_trace(path)
    server.sdo_write(1, 0x607A, 0, struct.pack("<i", 99))
    server.stop_trace()
    sniffer.clear()
    drive.od.get(0x607A).value = 0
    sent = server.replay(path, speed=None)
    assert sent == 2
    frames = sniffer.frames()
    assert frames[0] == (0x601, bytes.fromhex("23 7A 60 00 63 00 00 00"), False)
    assert drive.target_position == 99                                 # the replayed write reached the drive


def test_bad_trace_files(tmp_path):
    with pytest.raises(CanOpenError, match="use a file ending in"):
        read_trace(tmp_path / "x.txt")
    with pytest.raises(CanOpenError, match="no such file"):
        read_trace(tmp_path / "missing.log")


@pytest.mark.parametrize("cob,data,rtr,text", [
    (0x000, b"\x01\x00", False, "NMT start remote node, all nodes"),
    (0x000, b"\x82\x05", False, "NMT reset communication, node 5"),
    (0x080, b"", False, "SYNC"),
    (0x081, bytes.fromhex("10 23 03 00 00 00 00 00"), False, "EMCY node 1: 0x2310 continuous over-current"),
    (0x601, bytes.fromhex("40 41 60 00 00 00 00 00"), False, "SDO request to node 1: read 0x6041:0"),
    (0x581, bytes.fromhex("4B 41 60 00 37 02 00 00"), False, "SDO response from node 1: value 0x6041:0 = 37 02"),
    (0x601, bytes.fromhex("2B 40 60 00 0F 00 00 00"), False, "SDO request to node 1: write 0x6040:0 = 0F 00"),
    (0x581, bytes.fromhex("80 34 12 00 00 00 02 06"), False,
     "SDO response from node 1: abort 0x1234:0 0x06020000 object does not exist"),
    (0x201, b"\x0f\x00", False, "RPDO1 node 1: 0F 00"),
    (0x282, b"\x37\x02", False, "TPDO2 node 2: 37 02"),
    (0x701, b"\x00", False, "boot-up node 1"),
    (0x703, b"\x05", False, "heartbeat node 3: operational"),
    (0x701, b"", True, "node guarding request, node 1"),
    (0x7E5, bytes.fromhex("11 05 00 00 00 00 00 00"), False, "LSS master: configure node-ID 5"),
    (0x7E4, bytes.fromhex("11 00 00 00 00 00 00 00"), False, "LSS slave: configure node-ID: success"),
    (0x123, b"\x01", False, "CAN 0x123 [1] 01"),
    (0x601, b"\x40", False, "SDO request to node 1 (malformed, 1 bytes)"),
])
def test_describe(cob, data, rtr, text):
    frame = CanMessage(cob, data, rtr, 1 if rtr else None)
    assert describe(frame).startswith(text)
    assert describe(frame.to_can()).startswith(text)                  # python-can messages too


def test_classify():
    assert classify(CanMessage(0x080)) == "SYNC"
    assert classify(CanMessage(0x5FF, bytes(8))) == "SDO"
    assert classify(CanMessage(0x481, b"")) == "TPDO4"
    assert classify(CanMessage(0x100, bytes(6))) == "TIME"


def test_devices_command_line(channel, capsys):
    from canopen.devices.__main__ import main
    assert main(["--channel", channel, "--nodes", "4", "5", "--duration", "0.1", "--status", "0.05"]) == 0
    out = capsys.readouterr().out
    assert "simulated drives 4, 5 on virtual:" in out and "drive 5: NMT pre-operational" in out
    assert main(["--interface", "socketcan", "--channel", "nope", "--duration", "0"]) == 1
    assert "cannot open CAN bus socketcan:nope" in capsys.readouterr().err
    assert main(["--nodes", "200"]) == 2


def test_lss_fast_scan_finds_unconfigured_slaves_one_by_one(channel):
    """Two unconfigured slaves (node-ID 255): fast scan finds the one with the smaller identity,
    it gets a node-ID, then the other; then nobody answers.  (Identities with few 1 bits: each
    1 bit costs one answer time-out, which is the protocol.)"""
    server = CanOpenServer(timeout=1.0)
    server.open("virtual", channel)
    drives = [SimulatedDrive(255, "virtual", channel, time_mode="manual", heartbeat_ms=0, serial=s) for s in (0x30, 0x21)]
    for d in drives:
        d.od.get(0x1018, 1).value, d.od.get(0x1018, 2).value, d.od.get(0x1018, 3).value = 0x5, 0x2, 0x1
        d.start()
    try:
        assert server.lss_fast_scan(timeout=0.25) == (0x5, 0x2, 0x1, 0x21)
        server.lss_set_node_id(20)                      # only the selected slave is in configuration mode
        server.lss_switch_global("waiting")
        server.wait_bootup(20, timeout=5)
        assert drives[1].node_id == 20 and drives[0].node_id == 255
        assert server.lss_fast_scan(timeout=0.25) == (0x5, 0x2, 0x1, 0x30)
        server.lss_set_node_id(21)
        server.lss_switch_global("waiting")
        server.wait_bootup(21, timeout=5)
        assert server.lss_fast_scan(timeout=0.2) is None
    finally:
        for d in drives:
            d.stop()
        server.close()
