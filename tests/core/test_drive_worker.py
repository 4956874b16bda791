"""core.drive.worker.DriveProcess: the drive loop in a child process ends when the studio does."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: a "studio" that starts a real-time drive in a child process, says the child's pid and dies
#: without cleaning up (SIGKILL: no atexit, no daemon-process handling)
STUDIO = r"""
import os, signal, sys
sys.path.insert(0, sys.argv[1])
from core.drive.worker import DriveProcess
from core.world.project import read_project

w = DriveProcess(read_project(os.path.join(sys.argv[1], "projects", "corridor-detour.mrp")), 1, 0.5)
w.start()
w.wait_for_snapshot(lambda snap: snap.pose is not None, 600)   # the drive is under way
print(w._proc.pid, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (not yet reaped by init) has ended
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_the_drive_child_ends_when_the_studio_is_killed(wait_until):
    proc = subprocess.Popen([sys.executable, "-c", STUDIO, str(ROOT)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    child = None
    try:
        line = proc.stdout.readline()      # (the child holds the pipe too: no read to the end)
        assert proc.wait(600) == -9, proc.stderr.read()
        child = int(line.split()[0])
        # at half real time the corridor drive takes about two minutes: the child must stop the
        # drives and end long before
        assert wait_until(lambda: not _alive(child), 60.0), f"the drive child {child} runs on without the studio"
    finally:
        if proc.poll() is None:
            proc.kill()
        if child is not None and _alive(child):
            os.kill(child, 9)
