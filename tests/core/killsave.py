"""SIGKILL during a folder save: the project must always read back whole, old or new.

Used by ``tests/core/test_folder_save_kill.py`` (a handful of trials) and
``bench/kill_folder_save.py`` (100 or more).  Two ways to kill:

* ``step``: the child counts the file-system calls of the save (``os.open``, ``os.rename``,
  ``os.fsync``, ``os.mkdir``, ``os.unlink``, ``os.rmdir``, ``os.chmod``) and SIGKILLs itself
  just before call number N -- every crash point of the save, deterministically (the suite);
* ``loop``: the child saves old and new alternately until it is killed; ``bench/kill_folder_save.py``
  SIGKILLs it after a random delay (the hostile-user trials of issue 14).

Run as a script, this module is the child: ``killsave.py FOLDER step N`` or ``FOLDER loop``.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
COUNTED = ("open", "rename", "replace", "fsync", "mkdir", "unlink", "rmdir", "chmod")


def projects():
    """Two versions of one project that differ in every entry (and in the entries they hold)."""
    from core.world.model import Pose
    from core.world.project import read_project

    old = read_project(ROOT / "projects" / "room.mrp", check=False)
    old.files["scripts/only-in-old.cos"] = b"old\n"
    new = read_project(ROOT / "projects" / "room.mrp", check=False)
    new.name = "room, edited"
    new.robot.start = Pose(1.25, 1.0, 0.0)
    new.world.blocks[0].name = "moved"
    new.resources.materials[0].color = "#123456"
    new.files = {k: v + b"\n# new\n" for k, v in new.files.items()}
    new.files["only-in-new.txt"] = b"new\n"
    return old, new


def entries_of(project) -> dict[str, bytes]:
    from core.world.project import project_entries

    return project_entries(project)


def _child(folder: Path, mode: str, n: int) -> None:
    from core.world.project import save_project

    old, new = projects()
    if mode == "step":
        calls = [0]

        def counting(fn):
            def wrapper(*a, **k):
                calls[0] += 1
                if calls[0] == n:
                    os.kill(os.getpid(), signal.SIGKILL)
                return fn(*a, **k)
            return wrapper

        for name in COUNTED:
            setattr(os, name, counting(getattr(os, name)))
        save_project(new, folder, folder=True)
        print(calls[0], flush=True)  # how many calls a whole save made
        return
    print("ready", flush=True)
    while True:
        save_project(new, folder, folder=True)
        save_project(old, folder, folder=True)


def run_child(folder: Path, *args: str, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, __file__, str(folder), *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def prepare(folder: Path) -> tuple[dict, dict]:
    from core.world.project import save_project

    old, new = projects()
    save_project(old, folder, folder=True)
    return entries_of(old), entries_of(new)


def read_back(folder: Path, old: dict, new: dict) -> str:
    """``"old"`` or ``"new"``; AssertionError when the folder reads as a mix or missing, when the
    read changed anything on disk, or when the next save's recovery leaves a temporary."""
    from core.world.project import project_entries, read_project, recover

    listing = sorted(p.name for p in folder.parent.iterdir())
    got = project_entries(read_project(folder, check=False))  # read-only: changes nothing
    assert got in (old, new), f"a mix of old and new: {sorted(k for k in got if got[k] != old.get(k))}"
    assert sorted(p.name for p in folder.parent.iterdir()) == listing, "the read changed the folder"
    recover(folder)  # what the next save does first
    left = [p.name for p in folder.parent.iterdir() if p.name.startswith("." + folder.name + ".")]
    assert not left, f"temporaries left after the next save's recovery: {left}"
    again = project_entries(read_project(folder, check=False))
    assert again == got, "recovery gave another project than the read"
    return "old" if got == old else "new"


def steps(folder: Path) -> int:
    """How many counted calls one whole save makes."""
    p = run_child(folder, "step", "0")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    return int(out.split()[-1])


def kill_at_step(folder: Path, n: int) -> None:
    p = run_child(folder, "step", str(n))
    _, err = p.communicate(timeout=120)
    assert p.returncode == -signal.SIGKILL, f"the child was not killed at step {n}: {p.returncode} {err[-500:]}"


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    _child(Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 0)
