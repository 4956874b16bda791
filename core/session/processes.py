"""Starting the studio's worker processes (Qt-free): one rule for every ``spawn``-ed child.

Build RRT's planner (``core.session.plan_jobs.PlannerProcess``), *Drive with sensing*
(``core.drive.worker.DriveProcess``), the Command editor's run (``core.session.script_worker.
ScriptWorker``, the whole ScriptSession) and its simulated drives alone
(``core.session.drives_process.DrivesProcess``) each run in a child process so that they never
share the GUI's interpreter (and its GIL).  A child that drives hardware watches its parent
(:func:`parent_watch`) and stops when the studio is gone, however it died.
"""
from __future__ import annotations

import sys
import types

__all__ = ["parent_watch", "spawn_context", "start_without_main"]


def spawn_context():
    """The ``multiprocessing`` context of every worker: ``spawn`` (never fork a process that runs Qt)."""
    import multiprocessing as mp

    return mp.get_context("spawn")


def start_without_main(proc) -> None:
    """Start a ``spawn`` child without re-running the parent's ``__main__`` script in it.

    ``spawn`` normally imports the parent's main module in the child (the reason for the
    ``if __name__ == "__main__"`` rule); the workers need only their own modules, so an
    unguarded script that opens the window must not run twice.
    """
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        proc.start()
    finally:
        if main is not None:
            sys.modules["__main__"] = main


def parent_watch():
    """In a child: a function that tells whether the parent that started it is still there
    (its parent process id unchanged: a child whose parent died, even by SIGKILL, is adopted
    by another process).  Called every fraction of a second by the child's loop."""
    import os

    parent = os.getppid()
    return lambda: os.getppid() == parent
