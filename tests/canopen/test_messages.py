import can
import pytest

from canopen import CanFrameError, CanMessage, CanOpenError, CanOpenMessage, FunctionCode


def test_can_message_round_trip_through_python_can():
    m = CanMessage(0x601, b"\x40\x41\x60\x00\x00\x00\x00\x00")
    pc = m.to_can()
    assert pc.arbitration_id == 0x601 and not pc.is_extended_id and bytes(pc.data) == m.data
    assert CanMessage.from_can(pc) == m


def test_rtr_frame_keeps_dlc():
    m = CanMessage(0x701, rtr=True, dlc=1)
    pc = m.to_can()
    assert pc.is_remote_frame and pc.dlc == 1 and len(pc.data) == 0
    back = CanMessage.from_can(pc)
    assert back.rtr and back.dlc == 1


@pytest.mark.parametrize("cob", [0x800, -1, 0xFFFF])
def test_out_of_range_identifier_is_refused(cob):
    with pytest.raises(CanFrameError, match="identifier"):
        CanMessage(cob, b"")


def test_nine_data_bytes_are_refused():
    with pytest.raises(CanFrameError, match="0 to 8 data bytes, got 9"):
        CanMessage(0x123, bytes(9))


def test_text_data_is_refused_with_clear_message():
    with pytest.raises(CanFrameError, match="bytes"):
        CanMessage(0x123, "hello")
    with pytest.raises(CanFrameError, match="0..255"):
        CanMessage(0x123, [1, 2, 300])


def test_extended_frames_are_not_can_2_0a():
    with pytest.raises(CanFrameError, match="29-bit"):
        CanMessage.from_can(can.Message(arbitration_id=0x18FF0001, is_extended_id=True))


@pytest.mark.parametrize("cob,data,says", [(0x800, b"", "identifier"), (0x123, bytes(9), "0 to 8 data bytes, got 9"),
                                            (0x123, "text", "not text"), ("0x123", b"", "must be an integer")])
def test_a_bad_frame_is_a_canopen_error_and_never_reaches_the_bus(server, sniffer, cob, data, says):
    """A caller that handles CanOpenError (as docs/canopen.md says every error of the package is)
    catches a bad frame given to the server; it is a ValueError too; nothing is sent."""
    sniffer.clear()
    try:
        server.send(cob, data)
    except CanOpenError as e:
        caught = e
    else:  # pragma: no cover - the assertion below reports it
        caught = None
    assert type(caught) is CanFrameError and isinstance(caught, ValueError)
    assert says in str(caught)
    server.send(0x123, b"\x01")                                   # the server still sends good frames
    assert sniffer.frames() == [(0x123, b"\x01", False)]


def test_canopen_message_splits_cob_id():
    m = CanOpenMessage.from_cob_id(0x581, bytes(8))
    assert m.function == FunctionCode.SDO_TX and m.node_id == 1 and m.cob_id == 0x581
    assert CanOpenMessage(FunctionCode.RPDO1, 5, b"\x0f\x00").cob_id == 0x205
    assert CanOpenMessage.from_can(m.to_can()) == m
    assert "SDO_TX node 1" in str(m)


@pytest.mark.parametrize("fc,node", [(16, 1), (-1, 1), (1, 128), (1, -1)])
def test_canopen_message_range(fc, node):
    with pytest.raises(CanFrameError):
        CanOpenMessage(fc, node)
