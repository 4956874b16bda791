"""``mrs plan``'s supervisor and ``--out``: a worker killed while it writes the path (inside
``atomic_write``, paused there by the tests-only ``MRS_TEST_PAUSE_IN_WRITE``) leaves nothing
beside the output -- the supervisor removes that worker's temporary once the worker has ended --
and nothing else is touched: look-alike names, another process's temporary, links, folders."""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
from pathlib import Path as FsPath

import pytest

from canopen.files import PAUSE_ENV

ROOT = FsPath(__file__).resolve().parents[2]
ROOM = str(ROOT / "projects" / "room.mrp")

pytestmark = pytest.mark.skipif(not hasattr(os, "fork") or not hasattr(os, "waitid"), reason="POSIX supervisor")


def _paused(wait_until, where: FsPath) -> tuple[int, FsPath]:
    """The writer's pid and temporary, once it is paused inside atomic_write."""
    assert wait_until(lambda: where.exists(), timeout=300), "the writer never reached atomic_write"
    pid, tmp = where.read_text().split(" ", 1)
    return int(pid), FsPath(tmp)


def _plant(folder: FsPath, name: str, pid: int) -> list[FsPath]:
    """Files and folders a user (or another process) has beside the output, with the worker's pid
    in look-alike names: none of them is ours to remove."""
    user = folder / "user.txt"
    user.write_text("the user's file")
    made = [user]
    for n in (f".{name}.{pid}.mrs-abc.tmp",              # KIND too short
              f".{name}.{pid}.mrs-abcdefgh.tmp.keep",    # a suffix after ours
              f"{name}.{pid}.mrs-abcdefgh.tmp",          # no leading dot
              f".{name}.{pid + 1}.mrs-abcdefgh.tmp",     # another process's (its pid differs)
              f".{name}x.{pid}.mrs-abcdefgh.tmp",        # beside another output name
              f".{name}.{pid}.mrs-ABCDEFG-.tmp"):        # a character we never use
        (folder / n).write_text("keep")
        made.append(folder / n)
    link = folder / f".{name}.{pid}.mrs-symlnk12.tmp"    # our exact pattern, but a symbolic link
    link.symlink_to(user)
    hard = folder / f".{name}.{pid}.mrs-hardln12.tmp"    # our pattern, but a second link to a file
    os.link(user, hard)
    new = folder / f".{name}.{pid}.mrs-new-abcdefgh.tmp"  # a folder save's folder: not --out's
    new.mkdir()
    (new / "photo.jpg").write_text("y")
    return made + [link, hard, new / "photo.jpg"]


def test_a_worker_killed_while_it_writes_out_leaves_no_temporary(tmp_path, wait_until):
    out = tmp_path / "path.xml"
    out.write_text("the old path")
    paused = tmp_path / "paused"
    env = dict(os.environ, **{PAUSE_ENV: str(paused)}, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "core.cli", "plan", ROOM, "--timeout", "1e9", "--seed", "1",
                             "--max-iterations", "100000", "--out", str(out), "--json"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        worker, tmp = _paused(wait_until, paused)
        assert worker != proc.pid  # the work goes on in the supervisor's child
        assert tmp.parent == tmp_path and tmp.name.startswith(f".path.xml.{worker}.mrs-") and tmp.exists()
        keep = _plant(tmp_path, "path.xml", worker)
        os.kill(worker, signal.SIGKILL)  # killed inside atomic_write (by anyone: here, by us)
        proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1
    assert not tmp.exists()
    assert out.read_text() == "the old path"
    assert all(os.path.lexists(p) for p in keep)
    assert sorted(os.listdir(tmp_path)) == sorted(["path.xml", "paused"] + [p.name for p in keep
                                                                           if p.parent == tmp_path]
                                                  + [f".path.xml.{worker}.mrs-new-abcdefgh.tmp"])


def test_the_supervisor_that_ends_its_worker_at_the_deadline_removes_its_temporary(tmp_path, wait_until):
    """The deadline path itself (``_supervise`` run in a forked process, its clock reading past the
    deadline once the test says so): the worker, paused inside atomic_write without having claimed
    the output, is stopped and killed; the supervisor prints the "no path" object and removes
    exactly that worker's temporary."""
    import core.cli.plan as plan_cli

    out = tmp_path / "path.xml"
    out.write_text("the old path")
    paused, go, printed = tmp_path / "paused", tmp_path / "go", tmp_path / "stdout"
    child = os.fork()
    if child == 0:  # pragma: no cover - runs in the forked process, which never returns
        try:
            from canopen import clock
            from core.world.storage import atomic_write

            fd = os.open(printed, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            sys.stdout = os.fdopen(1, "w")
            clock.install(clock.Clocks(clock.REAL.monotonic, lambda: 1e9 if os.path.exists(go) else 0.0,
                                       clock.REAL.sleep))
            args = argparse.Namespace(json=True, out=str(out), optimize="rrpc")
            plan_cli._supervise(args, 1.0, {"found": False, "stop_reason": "timeout", "path": None})
            os.environ[PAUSE_ENV] = str(paused)  # the worker, which never claims the output
            atomic_write(out, b"the new path")
        finally:
            os._exit(99)
    try:
        worker, tmp = _paused(wait_until, paused)
        assert tmp.exists() and tmp.name.startswith(f".path.xml.{worker}.mrs-")
        keep = _plant(tmp_path, "path.xml", worker)
        go.write_text("")  # the supervisor's clock is past the deadline now
        _, status = os.waitpid(child, 0)
    finally:
        try:
            os.kill(child, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert os.waitstatus_to_exitcode(status) == 1
    assert json.loads(printed.read_text()) == {"found": False, "stop_reason": "timeout", "path": None,
                                               "cut_by_deadline": True}
    assert not tmp.exists() and out.read_text() == "the old path"
    assert all(os.path.lexists(p) for p in keep)


def test_remove_temporaries_of_removes_only_that_pids_files(tmp_path):
    from core.world.storage import remove_temporaries_of

    pid = 424242
    ours = tmp_path / f".p.xml.{pid}.mrs-abcd_123.tmp"
    ours.write_text("x")
    keep = _plant(tmp_path, "p.xml", pid)
    assert remove_temporaries_of(tmp_path / "p.xml", pid) == [ours]
    assert not ours.exists() and all(os.path.lexists(p) for p in keep)
    link = tmp_path / "out-link.xml"
    link.symlink_to(tmp_path / "p.xml")  # --out through a link: the temporary is beside its target
    ours.write_text("x")
    assert remove_temporaries_of(link, pid) == [ours]


_NO_FORK = """
import errno, os, sys, threading
def no_fork():
    raise BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable")
os.fork = no_fork          # a machine at its process limit
if sys.argv[1] == "no-thread":
    def no_thread(self):
        raise RuntimeError("can't start new thread")
    threading.Timer.start = no_thread
sys.argv = ["mrs"] + sys.argv[2:]
from core.cli import main
sys.exit(main())
"""


@pytest.mark.parametrize("also", ["", "no-thread"])
def test_no_process_or_thread_to_spare_is_not_an_error(also):
    """When fork fails (EAGAIN / ENOMEM on a loaded machine) the command plans without a
    supervisor (the guard thread alone), and without a guard thread when none can start either:
    the plan's own JSON, not an internal error."""
    r = subprocess.run([sys.executable, "-c", _NO_FORK, also or "-", "plan", ROOM, "--timeout", "1e9", "--seed", "1",
                        "--max-iterations", "100000", "--json"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    out = json.loads(r.stdout)
    assert r.returncode == 0 and out["found"] is True and "error" not in out, (r.returncode, out, r.stderr[-2000:])


@pytest.mark.parametrize("timeout", ["1e12", "1e300"])
def test_a_huge_timeout_is_no_traceback(timeout):
    """A --timeout beyond what a thread can wait (~9e9 s) used to kill the guard thread with an
    OverflowError traceback on stderr; the supervisor alone keeps such a time."""
    r = subprocess.run([sys.executable, "-m", "core.cli", "plan", ROOM, "--timeout", timeout, "--seed", "1",
                        "--max-iterations", "100000", "--json"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0 and json.loads(r.stdout)["found"] is True
    assert "Traceback" not in r.stderr and "Exception" not in r.stderr, r.stderr[-2000:]
