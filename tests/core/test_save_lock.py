"""Two processes saving one project at the same time: the advisory lock (``core.world.project.save_lock``)
lets one save and tells the other, clearly, that nothing was written."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from core.world.model import new_project as sample_project
from core.world.project import ProjectError, SaveLocked, project_entries, read_project, save_lock, save_project

ROOT = Path(__file__).resolve().parents[2]
HOLD = """
import sys
from core.world.project import save_lock
with save_lock(sys.argv[1]):
    print("locked", flush=True)
    sys.stdin.read()  # until the test closes our stdin
"""


def holder(target: Path) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(target)], cwd=ROOT, stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked", p.stderr.read()
    return p


def release(p: subprocess.Popen) -> None:
    p.stdin.close()
    assert p.wait(timeout=120) == 0, p.stderr.read()


@pytest.mark.parametrize("folder", [True, False])
def test_a_save_while_another_process_saves_is_refused_and_writes_nothing(tmp_path, folder):
    target = tmp_path / ("proj" if folder else "proj.mrp")
    old = sample_project()
    save_project(old, target, folder=folder)
    before = project_entries(read_project(target, check=False))
    new = sample_project()
    new.name = "changed"
    p = holder(target)
    try:
        with pytest.raises(SaveLocked) as e:
            save_project(new, target, folder=folder)
        msg = str(e.value)
        assert str(target) in msg and f"another process (pid {p.pid}) is saving this project" in msg
        assert "nothing was written" in msg and isinstance(e.value, ProjectError)
        assert project_entries(read_project(target, check=False)) == before  # reading is not locked
    finally:
        release(p)
    save_project(new, target, folder=folder)  # free again
    assert read_project(target, check=False).name == "changed"
    assert sorted(x.name for x in tmp_path.iterdir()) == [target.name]  # no lock file left


def test_the_lock_file_a_killed_saver_leaves_is_no_obstacle_and_is_cleaned_up(tmp_path):
    target = tmp_path / "proj"
    save_project(sample_project(), target, folder=True)
    stale = tmp_path / ".proj.lock"
    stale.write_text("999999")  # nobody holds its lock (the kernel released it with the process)
    read_project(target, check=False)  # a read changes nothing
    assert stale.read_text() == "999999"
    save_project(sample_project(), target, folder=True)  # a save takes it over and removes it
    assert sorted(x.name for x in tmp_path.iterdir()) == ["proj"]


def test_one_process_holding_the_lock_refuses_its_own_second_save(tmp_path):
    """The lock is per open of the lock file, so a second save in the same process (another
    thread, say) is refused too rather than interleaved."""
    target = tmp_path / "proj"
    save_project(sample_project(), target, folder=True)
    with save_lock(target):
        with pytest.raises(SaveLocked, match=f"pid {os.getpid()}"):
            save_project(sample_project(), target, folder=True)
    save_project(sample_project(), target, folder=True)
