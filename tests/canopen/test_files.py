"""The one input-file rule (canopen.files): the EDS and trace readers, like the project and
script readers of core, refuse devices, FIFOs and folders without opening them for a read that
could block, and read at most the limit."""
from __future__ import annotations

import os

import pytest

from canopen.eds import EdsError, load_eds
from canopen.errors import CanOpenError
from canopen.files import FileRefused, read_regular
from canopen.trace import read_trace


@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "pipe.eds"
    os.mkfifo(p)
    return p


def test_an_eds_path_that_is_a_fifo_a_device_or_a_folder_is_refused_with_the_path(fifo, tmp_path):
    for path, what in ((fifo, "a FIFO"), ("/dev/null", "a device"), (tmp_path, "a folder")):
        with pytest.raises(EdsError) as e:
            load_eds(path)
        assert str(path) in str(e.value) and what in str(e.value)


def test_a_trace_path_that_is_a_fifo_is_refused(tmp_path):
    p = tmp_path / "trace.asc"
    os.mkfifo(p)
    with pytest.raises(CanOpenError, match="a FIFO, not a trace"):
        read_trace(p)


def test_read_regular_reads_at_most_the_limit(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"x" * 11)
    assert read_regular(p, 11) == b"x" * 11
    with pytest.raises(FileRefused, match="larger than 10 bytes"):
        read_regular(p, 10)
    with pytest.raises(FileNotFoundError):
        read_regular(tmp_path / "missing", 10)


def test_a_real_eds_still_reads(tmp_path):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "data" / "eds"
    eds = sorted(root.glob("*.eds"))[0]
    assert len(load_eds(eds)) > 0


def test_save_eds_goes_through_the_output_rule(fifo, tmp_path):
    """The EDS writer, like the telemetry CSV: a FIFO, a device or a folder is refused without
    being opened, a link's target is written, and what is written reads back the same."""
    from pathlib import Path

    from canopen.eds import dump_eds, save_eds

    root = Path(__file__).resolve().parents[1] / "data" / "eds"
    od = load_eds(sorted(root.glob("*.eds"))[0])
    for path, what in (("/dev/null", "a device"), (tmp_path, "a folder"), (fifo, "a FIFO")):
        with pytest.raises(FileRefused, match=what):
            save_eds(od, path)  # (a FIFO opened for writing would block: it is never opened)
    real = tmp_path / "real.eds"
    link = tmp_path / "drive.eds"
    link.symlink_to(real)
    save_eds(od, link)
    assert link.is_symlink() and b"\r\n" in real.read_bytes()
    again = load_eds(real)
    assert sorted(again.objects) == sorted(od.objects)
    assert dump_eds(again, "real.eds") == dump_eds(load_eds(link), "real.eds")
