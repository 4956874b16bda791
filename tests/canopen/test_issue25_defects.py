"""Issue 25's seven CANopen defects, each pinned: two mapped sub-objects of one name, a node
built from a real EDS without the optional objects, a block upload whose last two segments
arrive swapped, a segmented transfer with every server frame duplicated, an initiate answer
about another object (test_drive.py), CompactSubObj=255, and DataType 0x40's limits."""
from __future__ import annotations

import logging
import pathlib
import random
import struct

import pytest

from canopen import CanOpenServer, sdo as _sdo
from canopen import datatypes as dt
from canopen.devices import SimulatedDrive, SimulatedNode, drive_object_dictionary
from canopen.devices.sdo_server import SdoServer
from canopen.eds import dump_eds, load_eds, parse_eds

from test_sdo_edges import NODE, ScriptedNode  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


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


REAL_EDS = sorted((ROOT / "tests" / "data" / "eds").glob("*.eds"))


# ----------------------------------------------------------------------------- 1: same names
def _demo_device_shape(tmp_path) -> pathlib.Path:
    """An EDS shaped like CANopenDemo's demoDevice.eds: ARRAY 2110h "INTEGER32 values" whose
    sub-objects 1 and 2 are both called "int32" and PDO-mappable; written by our EDS writer
    from the simulated drive's dictionary plus that array, then read back."""
    od = drive_object_dictionary()
    od.add_record(0x2110, "INTEGER32 values", [(1, "int32", dt.INTEGER32, "rw", 0),
                                               (2, "int32", dt.INTEGER32, "rw", 0)], object_type=8)
    for sub in (1, 2):
        od.get(0x2110, sub).pdo_mapping = True
    path = tmp_path / "demoDevice-shape.eds"
    path.write_text(dump_eds(od, path.name))
    return path


def test_pdo_values_keep_two_mapped_sub_objects_of_the_same_name(tmp_path, channel, wait_until):
    od = load_eds(_demo_device_shape(tmp_path))
    assert od.get(0x2110, 1).name == od.get(0x2110, 2).name == "int32"
    server = CanOpenServer()
    server.open("virtual", channel)
    node = SimulatedNode(4, "virtual", channel, od=od).start()
    try:
        server.add_node(4, od)
        server.sdo_write(4, 0x2110, 1, struct.pack("<i", -7))
        server.sdo_write(4, 0x2110, 2, struct.pack("<i", 123456))
        pdo = server.configure_pdo(4, "tpdo", 4, [(0x2110, 1), (0x2110, 2)], transmission_type=1)
        assert [o.name for o in pdo.objects] == ["INTEGER32 values.int32 (0x2110:1)",
                                                 "INTEGER32 values.int32 (0x2110:2)"]
        server.nmt_start(4)
        server.wait_state(4, "operational", timeout=30)

        def received():
            server.sync()
            return server.pdo_values(4).get("INTEGER32 values.int32 (0x2110:2)") == 123456
        assert wait_until(received)
        assert server.pdo_values(4)["INTEGER32 values.int32 (0x2110:1)"] == -7
    finally:
        node.stop()
        server.close()


# ----------------------------------------------------------------------------- 2: optional objects
@pytest.mark.parametrize("eds", REAL_EDS, ids=lambda p: p.name)
def test_a_node_from_a_real_eds_without_optional_objects_runs_quietly(eds, channel, caplog, wait_until):
    """The real EDS files, and each without 100Ch/100Dh/1017h/1005h/1014h/1003h/1001h (a
    device need not have them): the node boots, answers SDO, its ticks log no error."""
    od = load_eds(eds)
    for index in (0x100C, 0x100D, 0x1017, 0x1005, 0x1014, 0x1003, 0x1001):
        od.objects.pop(index, None)
    assert od.get(0x100C) is None and od.get(0x1017) is None
    server = CanOpenServer()
    server.open("virtual", channel)
    caplog.set_level(logging.WARNING)
    node = SimulatedNode(9, "virtual", channel, od=od, tick=0.001).start()
    try:
        first = next(v for v in od.variables() if v.readable and v.size)
        assert len(server.sdo_read(9, first.index, first.subindex, timeout=30)) == first.size
        server.nmt_start(9)
        node.emergency(0x1000)                                   # no 1001h/1003h/1014h: still an EMCY
        assert wait_until(lambda: node.frames_in >= 2)
        ticks = node.frames_out
        assert server.sdo_read(9, 0x1018, 1, timeout=30) if od.get(0x1018, 1) else True
        assert node.frames_out > ticks
    finally:
        node.stop()
        server.close()
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR or "Traceback" in r.getMessage()]
    assert errors == []


def test_periodic_work_without_the_optional_objects_raises_nothing():
    """The tick itself (no thread, no bus): guarding, heartbeat and event TPDOs with none of
    their objects."""
    od = drive_object_dictionary()
    for index in (0x100C, 0x100D, 0x1017, 0x1800, 0x1801, 0x1A00):
        od.objects.pop(index, None)
    node = SimulatedNode(3, od=od)
    node._boot()
    node._on_nmt(1, 0)          # operational
    for k in range(50):
        node._periodic(float(k))


# ----------------------------------------------------------------------------- 3 + 4: our server, mutated
def _drive_sdo_server(mutate):
    """An ``answer`` for the scripted node: the simulated drive's own SDO server, its answers
    passed through ``mutate(request, answers) -> answers``."""
    drive = SimulatedDrive(NODE, channel="unused-by-design", time_mode="manual")
    srv = SdoServer(drive)
    return lambda d: mutate(d, srv.handle(d)), drive


def test_block_upload_with_the_last_two_segments_swapped_completes(server, scripted):
    """The block upload of 2000h (1024 bytes: a block of 127 segments, then one of 20) whose
    last two segments arrive in the wrong order: we acknowledge the segments received in
    sequence, the server resends the rest, the data is complete."""
    swapped = []

    def mutate(request, answers):
        if len(answers) > 1 and answers[-1][0] & 0x80 and not swapped:
            swapped.append(True)
            answers = answers[:-2] + [answers[-1], answers[-2]]
        return answers
    answer, drive = _drive_sdo_server(mutate)
    node = scripted(answer)
    assert server.sdo_read(NODE, 0x2000, 0, block=True, timeout=30) == bytes(range(256)) * 4
    assert swapped
    acks = [r for r in node.requests if r[0] == 0xA2]
    assert len(acks) == 3 and acks[1][1] == 18          # 20 segments, the 19th and 20th swapped: 18 in sequence


@pytest.mark.parametrize("what", ["upload", "download"])
def test_segmented_transfer_with_every_server_frame_duplicated_completes(server, scripted, what):
    answer, drive = _drive_sdo_server(lambda request, answers: [a for a in answers for _ in (0, 1)])
    node = scripted(answer)
    data = bytes(random.Random(3).randrange(256) for _ in range(1024))
    if what == "download":
        server.sdo_write(NODE, 0x2000, 0, data, timeout=30)
        assert drive.od.get(0x2000).value == data
    assert server.sdo_read(NODE, 0x2000, 0, timeout=30) == (data if what == "download" else bytes(range(256)) * 4)
    assert server.sdo_read(NODE, 0x1000, 0, timeout=30) == struct.pack("<I", 0x00020192)   # the next transfer too
    assert not [r for r in node.requests if r[0] == 0x80]     # no abort


# ----------------------------------------------------------------------------- 6 + 7: EDS reading
_COMPACT = """[FileInfo]
FileName=compact.eds
[DeviceInfo]
VendorName=test
[MandatoryObjects]
SupportedObjects=1
1=0x1000
[1000]
ParameterName=Device type
ObjectType=0x7
DataType=0x0007
AccessType=ro
DefaultValue=0
PDOMapping=0
[ManufacturerObjects]
SupportedObjects=2
1=0x2200
2=0x2300
[2200]
ParameterName=Lots of values
ObjectType=0x8
DataType=0x0005
AccessType=rw
DefaultValue=7
PDOMapping=0
CompactSubObj=255
[2300]
ParameterName=Vendor type
ObjectType=0x7
DataType=0x0040
AccessType=rw
LowLimit=0x10
HighLimit=0x7F
DefaultValue=
PDOMapping=0
"""


def test_compact_sub_obj_255_is_read_whole():
    od = parse_eds(_COMPACT, "compact.eds")
    rec = od.objects[0x2200]
    assert od.get(0x2200, 0).value == 255 and len(rec.subs) == 256
    assert od.get(0x2200, 255).value == 7 and od.get(0x2200, 255).data_type == dt.UNSIGNED8


def test_an_unknown_data_type_read_as_domain_keeps_its_limits():
    od = parse_eds(_COMPACT, "compact.eds")
    var = od.get(0x2300)
    assert var.data_type == dt.DOMAIN
    assert (var.low, var.high) == (0x10, 0x7F)
    again = parse_eds(dump_eds(od, "again.eds"), "again.eds")     # and the writer keeps them too
    assert (again.get(0x2300).low, again.get(0x2300).high) == (0x10, 0x7F)
