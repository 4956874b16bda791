"""Issue 15, defect 5: real EDS files (tests/data/eds/, from CANopenNode and PyPI canopen's test
set) read with the values PyPI canopen 2.4.1 reads from the same files.

PyPI canopen is never in the venv: its readings are stored in
tests/data/eds/pypi-canopen-readings.json by ``tests/canopen/make_eds_readings.py`` (which
installs it outside, into bench/.vendor/).  Every file in tests/data/eds/ must be in there.
"""
from __future__ import annotations

import glob
import json
import math
import os

import pytest

from canopen import datatypes as dt
from canopen.eds import load_eds, parse_eds

DATA = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "eds")
READINGS = json.load(open(os.path.join(DATA, "pypi-canopen-readings.json"), encoding="utf-8"))
FILES = sorted(os.path.basename(p) for p in glob.glob(os.path.join(DATA, "*.eds")) + glob.glob(os.path.join(DATA, "*.dcf")))

# Where PyPI canopen reads no value at all (its parser gives up and leaves None) but the file
# holds one, we read what CANopenNode reads.  Every such case is listed here; any other
# difference fails the test.
PYPI_READS_NOTHING = {
    ("CANopenNode-IO.eds", "2120:01"): 0x1234567890ABCDEF,      # DefaultValue=0x1234567890ABCDEFLL
    ("CANopenNode-IO.eds", "2120:02"): 0x234567890ABCDEF1,      # DefaultValue=0x234567890ABCDEF1LL
}


def from_json(v):
    if isinstance(v, dict) and "hex" in v:
        return bytes.fromhex(v["hex"])
    if isinstance(v, dict) and "float" in v:
        return float(v["float"])
    return v


def same(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        return a is not None and b is not None and math.isclose(float(a), float(b), rel_tol=1e-12)
    return a == b


def test_every_file_has_a_reference_reading():
    assert FILES and sorted(READINGS["files"]) == FILES


def _ours(od):
    out = {}
    for var in od.variables():
        out[f"{var.index:04X}:{var.subindex:02X}"] = var
    return out


@pytest.mark.parametrize("mode", ["plain", "node"])
@pytest.mark.parametrize("name", FILES)
def test_values_equal_what_pypi_canopen_reads(name, mode):
    ref = READINGS["files"][name][mode]
    node_id = READINGS["node_id"] if mode == "node" else None
    od = load_eds(os.path.join(DATA, name), node_id=node_id)
    ours = _ours(od)
    theirs = {k: v for k, v in ref.items() if int(k[:4], 16) >= 0x1000}
    assert sorted(ours) == sorted(theirs)
    # PyPI puts the used dummy mapping types in as objects 0x0001 ... 0x0007
    assert od.dummy_types == {int(k[:4], 16) for k in ref if int(k[:4], 16) < 0x1000}
    bad = []
    for key, t in theirs.items():
        v = ours[key]
        for field, mine in (("name", v.name), ("data_type", v.data_type), ("access", v.access),
                            ("pdo", v.pdo_mapping), ("min", v.low), ("max", v.high),
                            ("factor", v.factor), ("unit", v.unit)):
            if not same(mine, t[field]):
                bad.append((key, field, mine, t[field]))
        default, value = from_json(t["default"]), from_json(t["value"])
        if default is None:
            if (name, key) in PYPI_READS_NOTHING:
                want = PYPI_READS_NOTHING[(name, key)]
                if not same(v.default, want):
                    bad.append((key, "default (PyPI reads none)", v.default, want))
            elif t["relative"] and node_id is None:
                if not v.node_relative:                    # bound once the node id is known
                    bad.append((key, "relative", v.node_relative, True))
            elif v.data_type == dt.DOMAIN or dt.size_of(v.data_type) is None and v.data_type in (
                    dt.OCTET_STRING, dt.DOMAIN):
                if v.default != b"":                       # a DOMAIN default holds no data
                    bad.append((key, "default", v.default, b""))
            else:
                bad.append((key, "default (PyPI reads none)", v.default, None))
            continue
        if not same(v.default if not v.node_relative else v.value, default):
            bad.append((key, "default", v.default, default))
        want_value = value if value is not None else default
        if not same(v.value, want_value):
            bad.append((key, "value", v.value, want_value))
    assert bad == []
    assert not [w for w in od.warnings if "is not a valid" in w]


def test_the_issue_cases_read_as_pypi_canopen_and_canopennode_do():
    od = load_eds(os.path.join(DATA, "pypi-canopen-datatypes.eds"))
    assert od.find(0x200B).value == "abc\u2713"          # UNICODE_STRING: the file is UTF-8
    assert od.find(0x2012).data_type == dt.INTEGER40 and od.find(0x2012).value == -40
    assert od.find(0x201A).data_type == dt.UNSIGNED56 and od.find(0x201A).value == 56
    assert od.find(0x2012).decode(od.find(0x2012).encode(-40)) == -40


def test_leniency_on_snippets():
    text = ("[1000]\nParameterName=Name\nDataType=0x0009\nAccessType=ro\nDefaultValue=Node $NODEID\n"
            "[1001]\nParameterName=Lim\nDataType=0x0004\nAccessType=rw\nLowLimit=0x80000000\nHighLimit=0xFFFFFFFF\n"
            "DefaultValue=0xFFFFFFFE\nParameterValue=$NODEID+0x10\n"
            "[1003]\nParameterName=Arr\nObjectType=0x8\nDataType=0x0007\nAccessType=rw\nCompactSubObj=2\n"
            "DefaultValue=0x55\n")
    od = parse_eds(text, "s.eds", node_id=3)
    assert od.find(0x1000).value == "Node $NODEID" and not od.find(0x1000).node_relative
    lim = od.find(0x1001)
    assert (lim.low, lim.high, lim.default) == (-2**31, -1, -2)        # two's complement of signed hex
    assert lim.value == 0x13                                           # ParameterValue without DCF section
    assert od.find(0x1003, 1).value == 0x55 and od.find(0x1003, 2).value == 0x55
    assert od.warnings == []


@pytest.mark.parametrize("seed", range(30))
def test_mutated_real_files_give_an_od_or_an_eds_error_never_a_traceback(seed):
    import random

    from canopen import EdsError
    rng = random.Random(seed)
    name = FILES[seed % len(FILES)]
    lines = open(os.path.join(DATA, name), encoding="utf-8").read().split("\n")
    junk = ["", "=", "[", "]", "[1000]", "0x", "$NODEID", "LL", "@", ";", "\x00", "\u2713", "-", "0xFFFFFFFFFFFFFFFFFFFF",
            "DataType=0x7", "ObjectType=0x9", "SubNumber=99", "CompactSubObj=300", "DefaultValue=", "9" * 200,
            "CompactSubObj=999999999999", "SupportedObjects=99999999999", "ObjectType=0x8"]
    for _ in range(60):
        i = rng.randrange(len(lines))
        op = rng.random()
        if op < 0.3:
            del lines[i]
        elif op < 0.6:
            lines[i] = lines[i][:rng.randrange(len(lines[i]) + 1)] + rng.choice(junk)
        else:
            lines.insert(i, rng.choice(junk) if rng.random() < 0.5 else lines[rng.randrange(len(lines))])
    try:
        od = parse_eds("\n".join(lines), name, node_id=rng.choice([None, 1, 127]))
    except EdsError as e:
        assert str(e).startswith(name)
    else:
        assert all(w.startswith(name) for w in od.warnings)
