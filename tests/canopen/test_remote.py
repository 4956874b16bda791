"""canopen.remote: the PyPI-canopen-shaped face (node.sdo["..."].raw, sdo.open, nmt.state, emcy)."""
from __future__ import annotations

import os
import struct

import pytest

from canopen import CanOpenError, ObjectDictionaryError
from canopen.eds import parse_eds

SHIPPED = os.path.join(os.path.dirname(__import__("canopen.devices", fromlist=["x"]).__file__), "drive.eds")


def test_sdo_by_name_and_index(server, drive):
    node = server.node(1, SHIPPED)
    assert node.od is server.nodes[1]
    assert node.sdo["Device type"].raw == 0x00020192
    assert node.sdo[0x1018]["Serial number"].raw == drive.od.get(0x1018, 4).value
    assert node.sdo[0x1018][4].raw == drive.od.get(0x1018, 4).value
    node.sdo["Modes of operation"].raw = 3
    assert node.sdo["Modes of operation display"].read() == 3
    assert node.sdo[0x6041].data == server.sdo_read(1, 0x6041, 0)
    with pytest.raises(CanOpenError, match="out of range"):
        node.sdo["Modes of operation"].raw = 300
    with pytest.raises(ObjectDictionaryError):
        node.sdo["no such object"]


def test_phys_uses_the_eds_factor(server, drive):
    od = parse_eds("[6064]\nParameterName=Position actual value\nDataType=0x0004\nAccessType=ro\nFactor=0.001\n"
                   "Unit=m\n[607A]\nParameterName=Target position\nDataType=0x0004\nAccessType=rw\nFactor=0.001\n",
                   "scaled.eds")
    node = server.node(1, od)
    node.sdo["Target position"].phys = 1.5
    assert server.sdo_read(1, 0x607A, 0) == struct.pack("<i", 1500)
    assert node.sdo["Target position"].phys == pytest.approx(1.5)
    assert node.sdo["Position actual value"].od.unit == "m"


def test_without_an_object_dictionary_values_are_bytes(server, drive):
    node = server.node(1)
    assert node.sdo[0x1000].raw == struct.pack("<I", 0x00020192)
    assert node.sdo[0x1018][4].raw == struct.pack("<I", drive.od.get(0x1018, 4).value)
    with pytest.raises(ObjectDictionaryError, match="by index"):
        node.sdo["Statusword"]


@pytest.mark.parametrize("block", [False, True])
def test_sdo_open_reads_and_writes_large_objects(server, drive, block):
    node = server.node(1, SHIPPED)
    blob = bytes((i * 31 + 7) & 0xFF for i in range(3000))
    with node.sdo.open(0x2000, 0, "wb", block_transfer=block) as f:
        for i in range(0, len(blob), 500):
            f.write(blob[i:i + 500])
    assert drive.od.get(0x2000).value == blob
    with node.sdo.open("User data", 0, "rb", block_transfer=block) as f:
        assert f.read(10) == blob[:10]
        assert f.read() == blob[10:]
    with node.sdo.open(0x1008, 0, "r") as f:
        assert f.read() == "MRS simulated CiA 402 drive"


def test_nmt_state_and_emcy(server, drive):
    node = server.node(1)
    node.nmt.state = "OPERATIONAL"
    node.nmt.wait_for_state("operational", timeout=5)
    assert node.nmt.state == "OPERATIONAL"
    with pytest.raises(CanOpenError, match="unknown"):
        node.nmt.state = "DANCING"
    drive.inject_fault(0x4310)
    e = node.emcy.wait(0x4310, timeout=5)
    assert e.node_id == 1 and e.error_code == 0x4310
    assert [a.error_code for a in node.emcy.active] == [0x4310]
