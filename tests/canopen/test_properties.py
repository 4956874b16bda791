"""Property tests: any payload survives every SDO protocol; frames and EDS files round-trip."""
import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from canopen import CanMessage, CanOpenMessage
from canopen import datatypes as dt
from canopen.devices.drive import drive_object_dictionary
from canopen.eds import dump_eds, parse_eds

FIXTURES = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FIXTURES
@given(payload=st.binary(min_size=0, max_size=300), protocol=st.sampled_from(["auto", "segmented", "block"]))
def test_any_payload_survives_sdo(server, drive, payload, protocol):
    if protocol == "block":
        server.sdo_write(1, 0x2000, 0, payload, block=True)
        assert drive.od.get(0x2000).value == payload
        assert server.sdo_read(1, 0x2000, 0, block=True) == payload
    else:
        server.sdo_write(1, 0x2000, 0, payload, segmented=protocol == "segmented" or None)
        assert drive.od.get(0x2000).value == payload
        assert server.sdo_read(1, 0x2000, 0) == payload


@settings(max_examples=200, deadline=None)
@given(cob=st.integers(0, 0x7FF), data=st.binary(max_size=8))
def test_frames_round_trip(cob, data):
    m = CanMessage(cob, data)
    assert CanMessage.from_can(m.to_can()) == m
    co = CanOpenMessage.from_cob_id(cob, data)
    assert co.cob_id == cob and CanOpenMessage.from_can(co.to_can()) == co


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([dt.INTEGER8, dt.INTEGER16, dt.INTEGER32, dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32,
                        dt.INTEGER64, dt.UNSIGNED64, dt.INTEGER24, dt.UNSIGNED24]), st.data())
def test_integer_types_round_trip(data_type, data):
    lo, hi = dt.limits(data_type)
    value = data.draw(st.integers(lo, hi))
    raw = dt.encode(data_type, value)
    assert len(raw) == dt.size_of(data_type) and dt.decode(data_type, raw) == value


@settings(max_examples=20, deadline=None)
@given(heartbeat=st.integers(0, 0xFFFF), target=st.integers(-(1 << 31), (1 << 31) - 1),
       name=st.text(st.characters(min_codepoint=32, max_codepoint=126, blacklist_characters=";"), min_size=1,
                    max_size=30).map(str.strip).filter(bool))
def test_eds_round_trip(heartbeat, target, name):
    od = drive_object_dictionary(heartbeat_ms=heartbeat, name=name)
    od.find("Target position").default = target
    back = parse_eds(dump_eds(od), "p.eds")
    assert back.find("Producer heartbeat time").default == heartbeat
    assert back.find("Target position").default == target
    assert back.find(0x1008).default == name
    assert struct.pack("<i", back.find(0x607A).default) == struct.pack("<i", target)


def _write(drive, index, fmt, value):
    drive.write_object(drive.od.get(index), struct.pack(fmt, value))


@settings(max_examples=40, deadline=None)
@given(target=st.integers(-50_000, 50_000), start=st.integers(-5000, 5000),
       velocity=st.integers(2_000, 50_000), accel=st.integers(10_000, 500_000))
def test_profile_position_reaches_any_target_on_a_trapezoid(target, start, velocity, accel):
    """Without a bus: the drive's object interface, its state machine and its axis.  The drawn
    values bound the simulated move to 55 000 / 2 000 + 50 000 / 10 000 = 32.5 s (3 250 steps),
    so no example can run for long (an unbounded draw once simulated a 421 s move)."""
    from canopen.devices import SimulatedDrive
    drive = SimulatedDrive(1, time_mode="manual")
    drive._pos = float(start)
    _write(drive, 0x6060, "<b", 1)
    for cw in (0x06, 0x07, 0x0F):
        _write(drive, 0x6040, "<H", cw)
    assert drive.state == "operation enabled"
    _write(drive, 0x6081, "<I", velocity)
    _write(drive, 0x6083, "<I", accel)
    _write(drive, 0x6084, "<I", accel)
    _write(drive, 0x607A, "<i", target)
    _write(drive, 0x6040, "<H", 0x1F)
    _write(drive, 0x6040, "<H", 0x0F)
    d = abs(target - start)
    ideal = d / velocity + velocity / accel if d >= velocity ** 2 / accel else 2 * (d / accel) ** 0.5
    used = drive.run_until(lambda dr: dr.target_reached, max_time=ideal * 1.05 + 0.1, step=0.01)
    assert drive.position == target and drive.velocity == 0
    assert used >= ideal - 0.011
