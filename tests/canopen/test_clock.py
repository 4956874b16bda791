"""The clock seam (canopen.clock): what core and canopen read elapsed time from, and how a test
puts a fake clock in without patching the ``time`` module."""
from __future__ import annotations

import ast
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from canopen import CanOpenTimeoutError, clock
from canopen.cia402 import Cia402Master

ROOT = Path(__file__).resolve().parents[2]


def test_the_real_clock_by_default():
    assert clock.current() == clock.REAL
    assert clock.REAL.monotonic is time.monotonic and clock.REAL.perf_counter is time.perf_counter
    a, b = clock.monotonic(), time.monotonic()
    assert a <= b
    p, q = clock.perf_counter(), time.perf_counter()
    assert p <= q


def test_use_installs_for_every_thread_and_puts_the_clock_back_even_on_an_error():
    readings = iter(range(100, 200))
    fake = lambda: float(next(readings))  # noqa: E731
    seen = {}
    with pytest.raises(RuntimeError):
        with clock.use(fake):
            assert time.monotonic is clock.REAL.monotonic and time.perf_counter is clock.REAL.perf_counter  # untouched
            t = threading.Thread(target=lambda: seen.update(m=clock.monotonic(), p=clock.perf_counter()))
            t.start()
            t.join()
            raise RuntimeError("inside")
    assert seen == {"m": 100.0, "p": 101.0}
    assert clock.current() == clock.REAL


def test_use_by_name_keeps_the_others_and_nests():
    with clock.use(monotonic=lambda: 5.0) as outer:
        assert clock.monotonic() == 5.0 and outer.perf_counter is time.perf_counter
        with clock.use(perf_counter=lambda: 7.0):
            assert (clock.monotonic(), clock.perf_counter()) == (5.0, 7.0)
        assert clock.perf_counter() != 7.0 and clock.monotonic() == 5.0
    assert clock.current() == clock.REAL


def test_install_returns_the_previous_clocks_and_refuses_a_non_clock():
    fake = clock.Clocks(lambda: 1.0, lambda: 2.0, lambda s: None)
    previous = clock.install(fake)
    try:
        assert previous == clock.REAL and clock.monotonic() == 1.0 and clock.perf_counter() == 2.0
    finally:
        assert clock.install(previous) is fake
    with pytest.raises(TypeError):
        clock.install((time.monotonic, time.perf_counter, time.sleep))
    with pytest.raises(TypeError):
        clock.install(clock.Clocks(time.monotonic, None, time.sleep))
    assert clock.current() == clock.REAL


class _NeverEnabled:
    """A server whose drive stays in 'switch on disabled' (statusword 0x0250)."""

    def sdo_read(self, node, index, sub):
        assert (node, index, sub) == (3, 0x6041, 0)
        return (0x0250).to_bytes(2, "little")


def test_a_canopen_wait_runs_on_the_injected_clock(fake_clock):
    """A CiA 402 wait with a 0.5 s time-out on a fake clock (1 ms a reading) with a fake sleep:
    it gives up after 0.5 s of readings, sleeping the poll period between them, in no real time."""
    sleeps = []
    with clock.use(sleep=sleeps.append):
        t0 = fake_clock.now
        with pytest.raises(CanOpenTimeoutError, match=r"drive 3: no state 'operation enabled' within 500 ms"):
            Cia402Master(_NeverEnabled(), 3, timeout=0.5, poll=0.02).wait_for_state("operation enabled")
    assert set(sleeps) == {0.02}
    # one reading sets the deadline, then one per poll; the last one is past the deadline
    assert len(sleeps) == fake_clock.readings - 2
    assert 0.5 <= fake_clock.now - t0 <= 0.5 + 2 * fake_clock.tick


def test_the_fake_clock_fixture_leaves_the_time_module_alone(fake_clock):
    before = fake_clock.readings
    time.monotonic(), time.perf_counter()
    assert fake_clock.readings == before
    clock.monotonic(), clock.perf_counter()
    assert fake_clock.readings == before + 2


def _time_readings(path: Path):
    """(line, name) of every direct read of time.monotonic / time.perf_counter / time.sleep in a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    aliases = {a.asname or a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
               if a.name == "time"}
    found = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in aliases \
                and n.attr in ("monotonic", "perf_counter", "sleep", "monotonic_ns", "perf_counter_ns"):
            found.append((n.lineno, n.attr))
        if isinstance(n, ast.ImportFrom) and n.module == "time":
            found += [(n.lineno, a.name) for a in n.names if a.name in ("monotonic", "perf_counter", "sleep")]
    return found


def test_no_module_of_core_or_canopen_reads_the_time_module_around_the_seam():
    offenders = {}
    for path in sorted([*(ROOT / "core").rglob("*.py"), *(ROOT / "canopen").rglob("*.py")]):
        if path == ROOT / "canopen" / "clock.py":
            continue
        found = _time_readings(path)
        if found:
            offenders[str(path.relative_to(ROOT))] = found
    assert offenders == {}


def test_the_seam_is_light_taking_it_loads_neither_python_can_nor_the_server():
    code = ("import sys, canopen.clock\n"
            "print(sorted(m for m in ('can', 'canopen.server', 'canopen.network', 'numpy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_public_names_of_canopen_still_import():
    import canopen

    for name in canopen.__all__:
        assert getattr(canopen, name) is not None
    assert canopen.CanOpenServer.__module__ == "canopen.server"
    assert canopen.nmt.NmtCommand is canopen.NmtCommand  # submodules as attributes, as before
    with pytest.raises(AttributeError):
        canopen.no_such_thing  # noqa: B018
