import os

import pytest

from canopen import EdsError, ObjectDictionaryError
from canopen import datatypes as dt
from canopen.devices.drive import drive_object_dictionary
from canopen.eds import dump_eds, load_eds, parse_eds

SHIPPED = os.path.join(os.path.dirname(__import__("canopen.devices", fromlist=["x"]).__file__), "drive.eds")


def _key(od):
    return [(v.index, v.subindex, v.name, v.data_type, v.access, v.default, v.pdo_mapping, v.node_relative,
             v.low, v.high) for v in od.variables()]


def test_shipped_drive_eds_describes_the_simulated_drive():
    od = load_eds(SHIPPED)
    assert _key(od) == _key(drive_object_dictionary())
    assert od.device_info["ProductName"] == "MRS simulated CiA 402 drive"
    assert od.find("Statusword").index == 0x6041
    assert od.find("Identity object.Vendor-ID").subindex == 1
    assert od.find(0x1018, 4).name == "Serial number"
    assert od[0x6041].data_type == dt.UNSIGNED16


def test_nodeid_values_are_bound():
    od = load_eds(SHIPPED, node_id=3)
    assert od.find("TPDO1 communication parameter.COB-ID used by TPDO").value == 0x183
    assert od.find("COB-ID EMCY").value == 0x83


def test_round_trip_dcf_with_parameter_values():
    od = drive_object_dictionary()
    od.find("Producer heartbeat time").value = 250
    text = dump_eds(od, "drive.dcf", dcf_node_id=7)
    back = parse_eds(text, "drive.dcf")
    assert back.find("Producer heartbeat time").value == 250
    assert back.find("SDO server parameter.COB-ID server to client").value == 0x580 + 7   # [DeviceComissioning]
    assert back.find("Manufacturer device name").value == "MRS simulated CiA 402 drive"
    assert back.find("User data").value == bytes(range(256)) * 4


def test_server_reads_and_writes_by_name(server, drive):
    server.add_node(1, SHIPPED)
    assert server.read(1, "Device type") == 0x00020192
    assert server.read(1, "Manufacturer device name") == "MRS simulated CiA 402 drive"
    server.write(1, "Modes of operation", 3)
    assert server.read(1, "Modes of operation display") == 3
    server.write(1, "Target position", -1234)
    assert server.read(1, 0x607A) == -1234
    with pytest.raises(ObjectDictionaryError, match="no object named 'Warp drive'"):
        server.read(1, "Warp drive")
    from canopen import CanOpenError
    with pytest.raises(CanOpenError, match="out of range for i8"):
        server.write(1, "Modes of operation", 300)
    with pytest.raises(ObjectDictionaryError, match="is a record"):
        server.read(1, "Identity object")


# what cannot be understood: an error naming file and line
BAD = [
    ("[1000]\nParameterName=x\nObjectType=0x7\nDataType=banana\nAccessType=ro\n",
     "line 4: \\[1000\\] DataType='banana' is not a number"),
    ("[1000]\nParameterName=x\nObjectType=0x7\nAccessType=ro\n", "line 1: \\[1000\\] has no DataType"),
    ("ParameterName=x\n", "no \\[Section\\] at all"),
]

# what the world's files get wrong but can be understood: a warning naming file and line
WARN = [
    ("[1000]\nParameterName=x\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=zz\n",
     "line 6: [1000] DefaultValue='zz' is not a valid UNSIGNED32"),
    ("[1000]\nParameterName=x\nDataType=0x0007\nAccessType=maybe\n", "line 4: [1000] AccessType 'maybe'"),
    ("[1000]\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\n", "line 1: [1000] has no ParameterName"),
    ("[1000]\nParameterName=x\nDataType=7\nAccessType=ro\n[1018sub1]\nParameterName=x\nDataType=0x0007\n"
     "AccessType=ro\n", "line 5: [1018sub1] is a sub-object of 0x1018"),
    ("x=1\n[1000]\nParameterName=x\nDataType=7\nAccessType=ro\n", "line 1: 'Key=Value' before the first"),
    ("[1000]\nParameterName=x\nDataType=7\nAccessType=ro\nthis is not ini\n", "line 5: expected 'Key=Value'"),
    ("[OptionalObjects]\nSupportedObjects=1\n1=0x1017\n", "line 3: [OptionalObjects] lists object 0x1017"),
    ("[1000]\nParameterName=x\nDataType=0x0007\nAccessType=ro\n[1000]\nParameterName=y\n",
     "line 5: section [1000] appears twice"),
    ("[1018]\nParameterName=Identity\nObjectType=0x9\nSubNumber=3\n[1018sub0]\nParameterName=n\n"
     "DataType=0x5\nAccessType=ro\n", "line 4: [1018] SubNumber=3 but 1 sub-objects"),
    ("[1000]\nParameterName=x\nObjectType=0x3\nDataType=0x7\nAccessType=ro\n", "line 3: [1000] ObjectType 0x3"),
    ("[1000]\nParameterName=x\nDataType=0x0099\nAccessType=ro\n", "line 3: [1000] DataType 0x0099"),
]


@pytest.mark.parametrize("text,message", BAD)
def test_bad_eds_names_file_and_line(text, message):
    with pytest.raises(EdsError, match=message) as info:
        parse_eds(text, "bad.eds")
    assert str(info.value).startswith("bad.eds")


@pytest.mark.parametrize("text,message", WARN)
def test_inconsistent_eds_is_read_with_a_warning_naming_file_and_line(text, message):
    od = parse_eds(text, "odd.eds")
    assert any(w.startswith("odd.eds line ") and message in w for w in od.warnings), od.warnings


def test_missing_eds_file(tmp_path):
    with pytest.raises(EdsError, match="cannot read EDS file .*nothere.eds"):
        load_eds(tmp_path / "nothere.eds")


def test_compact_sub_objects():
    text = ("[1003]\nParameterName=Errors\nObjectType=0x8\nDataType=0x0007\nAccessType=ro\nCompactSubObj=3\n"
            "[1003Name]\nNrOfEntries=1\n2=Second error\n")
    od = parse_eds(text, "c.eds")
    assert od.find(0x1003, 0).value == 3
    assert od.find(0x1003, 2).name == "Second error" and od.find(0x1003, 3).name == "Errors3"
