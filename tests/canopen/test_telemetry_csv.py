"""The telemetry CSV goes through the one output rule (canopen.files: the rule core's storage
re-uses): atomic, symbolic links followed, devices, FIFOs and folders refused without being
opened, a failure mid-write leaves the old file and no temporary."""
from __future__ import annotations

import csv
import errno
import os
import random
import stat
import subprocess
import sys

import pytest

from canopen import files
from canopen.errors import CanOpenError
from canopen.telemetry import FIELDS, DriveTelemetry


def _telemetry(seed: int) -> DriveTelemetry:
    rng = random.Random(seed)
    nodes = rng.sample(range(1, 128), rng.randint(1, 4))
    tel = DriveTelemetry(nodes)
    for i in range(rng.randint(1, 300)):
        for n in nodes:
            tel.add(i * 0.01, n, demand_position=rng.randint(-10**6, 10**6), actual_position=rng.randint(-10**6, 10**6),
                    demand_velocity=rng.uniform(-1e4, 1e4) if rng.random() < 0.8 else None,
                    actual_velocity=rng.uniform(-1e4, 1e4))
    return tel


def _dead_pid() -> int:
    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return int(p.stdout)


@pytest.mark.parametrize("seed", range(5))
def test_the_csv_is_written_whole_and_reads_back(tmp_path, seed):
    tel = _telemetry(seed)
    target = tmp_path / "run-telemetry.csv"
    target.write_text("old\n")
    assert tel.write_csv(target) == str(target)
    rows = list(csv.reader(target.read_text().splitlines()))
    assert tuple(rows[0]) == FIELDS and len(rows) - 1 == len(tel)
    assert sorted(os.listdir(tmp_path)) == ["run-telemetry.csv"]  # no temporary left


def test_a_fifo_a_device_or_a_folder_is_refused_with_the_path_and_left_as_it_was(tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    tel = _telemetry(1)
    for path, what in ((fifo, "a FIFO"), ("/dev/null", "a device"), (tmp_path, "a folder")):
        with pytest.raises(CanOpenError) as e:
            tel.write_csv(path)  # a FIFO opened for writing would block: it is never opened
        assert str(path) in str(e.value) and what in str(e.value)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    with pytest.raises(CanOpenError, match="does not exist"):
        tel.write_csv(tmp_path / "no-such-folder" / "t.csv")
    assert sorted(os.listdir(tmp_path)) == ["pipe.csv"]


def test_a_symbolic_link_is_followed_and_stays(tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    tel = _telemetry(2)
    assert tel.write_csv(link) == str(real)
    assert link.is_symlink() and real.read_text() == tel.csv_text()


def test_a_failure_mid_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "t.csv"
    target.write_text("the old telemetry\n")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(CanOpenError, match="No space left on device") as e:
        _telemetry(3).write_csv(target)
    assert str(target) in str(e.value)
    assert target.read_text() == "the old telemetry\n"
    assert sorted(os.listdir(tmp_path)) == ["t.csv"]


def test_stale_temporaries_of_a_dead_writer_go_and_nothing_else(tmp_path):
    """The next write removes what a killed writer left (our name, its pid gone, a regular file
    with one link); a live process's temporary and every look-alike stay."""
    target = tmp_path / "t.csv"
    dead, live = _dead_pid(), os.getpid()
    ours = tmp_path / f".t.csv.{dead}.mrs-abcd_123.tmp"
    keep = [tmp_path / f".t.csv.{live}.mrs-abcd_123.tmp",       # a live process's (ours)
            tmp_path / f".t.csv.{dead}.mrs-abc.tmp",            # not our pattern
            tmp_path / f".t.csv.{dead}.mrs-abcd_123.tmp.bak",
            tmp_path / f"t.csv.{dead}.mrs-abcd_123.tmp",
            tmp_path / f".other.csv.{dead}.mrs-abcd_123.tmp"]   # beside another target
    for p in [ours, *keep]:
        p.write_text("x")
    linked = tmp_path / f".t.csv.{dead}.mrs-linked12.tmp"      # a second link to a user's file
    os.link(keep[-1], linked)
    folder = tmp_path / f".t.csv.{dead}.mrs-folder12.tmp"      # a folder by that name
    folder.mkdir()
    (folder / "photo.jpg").write_text("y")
    _telemetry(4).write_csv(target)
    assert not ours.exists()
    assert all(p.exists() for p in keep) and linked.exists() and (folder / "photo.jpg").exists()
