"""Background jobs of the *Build RRT* window: planning and RRPC off the GUI thread.

Nothing here touches Qt.  A job runs one function in a ``threading.Thread``; the planner's
progress callback only appends the new tree edges to an :class:`EdgeBuffer` under a lock.  The
window's GUI timer drains that buffer at a bounded rate and polls :attr:`Job.done`, so no Qt
object is ever used from the worker thread (not even a signal emit).

Cancelling: :meth:`Job.abort` sets the ``threading.Event`` the planner checks between
iterations; :meth:`Job.join` waits with a time-out so that closing the window can never hang.
"""
from __future__ import annotations

import threading
import time
import traceback
from typing import Any, Callable

import numpy as np


class EdgeBuffer:
    """Tree edges pushed by the worker thread, drained by the GUI thread (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._chunks: list[tuple[int, np.ndarray]] = []
        self.pushed = 0  # edges pushed in total
        self.iterations = 0
        self.tree_size = 0
        self.elapsed = 0.0

    def push(self, edges: np.ndarray, tree: int = 0, *, iterations: int = 0, tree_size: int = 0,
             elapsed: float = 0.0) -> None:
        arr = np.asarray(edges, dtype=float).reshape(-1, 2, 2)
        with self._lock:
            if len(arr):
                # copy: the planner may reuse its array for the next report
                self._chunks.append((int(tree), arr.copy()))
                self.pushed += len(arr)
            self.iterations = iterations
            self.tree_size = tree_size
            self.elapsed = elapsed

    def drain(self) -> dict[int, np.ndarray]:
        """Everything pushed since the last drain, concatenated per tree."""
        with self._lock:
            chunks, self._chunks = self._chunks, []
        out: dict[int, list[np.ndarray]] = {}
        for tree, arr in chunks:
            out.setdefault(tree, []).append(arr)
        return {t: np.concatenate(a) for t, a in out.items()}

    def progress_callback(self, progress: Any) -> None:
        """A ``core.planning`` progress callback (``Progress`` object) feeding this buffer."""
        self.push(progress.new_edges, getattr(progress, "tree", 0), iterations=progress.iterations,
                  tree_size=progress.tree_size, elapsed=progress.elapsed)


class Job:
    """``fn(abort_event)`` run in a daemon thread; the result or the error is kept for the GUI."""

    def __init__(self, fn: Callable[[threading.Event], Any], name: str = "job"):
        self._fn = fn
        self.name = name
        self.abort_event = threading.Event()
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None
        self.error_text: str = ""
        self.started_at = 0.0
        self.finished_at = 0.0
        self._thread = threading.Thread(target=self._run, name=f"build-rrt-{name}", daemon=True)

    def start(self) -> "Job":
        self.started_at = time.monotonic()
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.result = self._fn(self.abort_event)
        except BaseException as e:  # reported in the window, never a traceback dialog
            self.error = e
            self.error_text = "".join(traceback.format_exception_only(type(e), e)).strip()
        finally:
            self.finished_at = time.monotonic()
            self.done.set()

    def abort(self) -> None:
        self.abort_event.set()

    @property
    def running(self) -> bool:
        return self._thread.is_alive() and not self.done.is_set()

    def join(self, timeout: float = 2.0) -> bool:
        """Wait for the thread; True when it has ended within ``timeout`` seconds."""
        if self._thread.ident is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()
