"""Background jobs of the *Build RRT* window: planning and RRPC off the GUI thread.

Plain Python (it lived in ``app/`` until the job control moved out of the window, see
:mod:`core.session.plan_control`); the spawned planner process therefore never imports Qt.  A job runs one function in a ``threading.Thread``; the planner's
progress callback only appends the new tree edges to an :class:`EdgeBuffer` under a lock.  The
window's GUI timer drains that buffer at a bounded rate and polls :attr:`Job.done`, so no Qt
object is ever used from the worker thread (not even a signal emit).

Cancelling: :meth:`Job.abort` sets the ``threading.Event`` the planner checks between
iterations; :meth:`Job.join` waits with a time-out so that closing the window can never hang.
"""
from __future__ import annotations

import threading
import traceback
from typing import Any, Callable

import numpy as np

from canopen import clock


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
        self.started_at = clock.monotonic()
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.result = self._fn(self.abort_event)
        except BaseException as e:  # reported in the window, never a traceback dialog
            self.error = e
            self.error_text = "".join(traceback.format_exception_only(type(e), e)).strip()
        finally:
            self.finished_at = clock.monotonic()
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


# ============================================================================ process backend
#
# The planner is pure Python + shapely: in a thread it shares the GIL with the GUI, and the
# GUI thread, which gives the GIL up around every Qt call, then waits for the planner to hand it
# back (bench/bench_build_rrt.py measured ~100 ms worst event-loop latency that way).  In a
# separate process the GUI keeps its interpreter to itself.  One long-lived worker process
# (spawned once, so the imports are paid once) runs one request at a time.


class _AbortFlag:
    """The child's view of "abort job N": the parent raises a shared counter to the id of the
    job it aborts, so a late abort can never leak into the next job (no Event to clear)."""

    def __init__(self, aborted_up_to, job_id: int):
        self._value = aborted_up_to
        self._id = job_id

    def is_set(self) -> bool:
        return self._value.value >= self._id


def _worker_main(requests, responses, aborted_up_to) -> None:  # runs in the child process
    import os as _os

    import numpy as _np

    try:  # the GUI process must win the CPU when both want it (two cores, Xvfb, ...)
        _os.nice(10)
    except (AttributeError, OSError):
        pass
    try:  # pay the imports now, not at the first Generate
        import core.planning  # noqa: F401
    except Exception:  # noqa: BLE001 - reported by the first request that needs it
        pass

    while True:
        req = requests.get()
        if req is None:
            return
        job_id, kind, payload = req
        abort = _AbortFlag(aborted_up_to, job_id)
        try:
            if kind == "plan":
                from core.planning import plan

                problem, planner, report_interval = payload

                def progress(p, _id=job_id):
                    edges = _np.asarray(p.new_edges, dtype=float).reshape(-1, 2, 2)
                    responses.put((_id, "progress", (getattr(p, "tree", 0), edges, p.iterations, p.tree_size,
                                                     p.elapsed)))

                result = plan(problem, planner, progress=progress, abort=abort, report_interval=report_interval)
            elif kind == "rrpc":
                from core.planning import optimise

                problem, path, e_max, seed = payload
                result = optimise(problem, path, e_max=e_max, seed=seed)
            elif kind == "ping":
                result = "pong"
            else:
                raise ValueError(f"unknown request {kind!r}")
            responses.put((job_id, "result", result))
        except BaseException as e:  # noqa: BLE001 - reported to the GUI as text
            text = "".join(traceback.format_exception_only(type(e), e)).strip()
            responses.put((job_id, "error", text))


class PlannerProcess:
    """A long-lived child process that plans / optimises on request.

    ``submit(kind, payload, buffer)`` returns a :class:`ProcessJob` with the same face as
    :class:`Job` (``done``, ``result``, ``error``/``error_text``, ``abort()``, ``join()``).
    A reader thread in this process moves the child's progress messages into the job's
    :class:`EdgeBuffer`; the GUI never waits on the pipe.
    """

    def __init__(self) -> None:
        from core.session.processes import spawn_context

        self._ctx = spawn_context()  # never fork a process that runs Qt
        self._requests = self._ctx.Queue()
        self._responses = self._ctx.Queue()
        self._aborted_up_to = self._ctx.Value("q", 0)
        self._proc = self._ctx.Process(target=_worker_main, args=(self._requests, self._responses, self._aborted_up_to),
                                       name="build-rrt-planner", daemon=True)
        self._start_without_main()
        self._lock = threading.Lock()
        self._jobs: dict[int, ProcessJob] = {}
        self._next_id = 1
        self._closed = False
        self._reader = threading.Thread(target=self._read, name="build-rrt-reader", daemon=True)
        self._reader.start()
        self._requests.put((0, "ping", None))  # starts the queue's feeder thread now, not at the first click

    def _start_without_main(self) -> None:
        """Start the child without re-running the parent's ``__main__`` script in it (the
        worker needs only ``core.session.plan_jobs`` and ``core.planning``; the one rule:
        ``core.session.processes.start_without_main``)."""
        from core.session.processes import start_without_main

        start_without_main(self._proc)

    @property
    def alive(self) -> bool:
        return not self._closed and self._proc.is_alive()

    @property
    def child(self):
        """The child process (a ``multiprocessing`` Process), for tests that kill or join it."""
        return self._proc

    def aborted_up_to(self) -> int:
        """The highest job id whose stop flag has been raised."""
        return self._aborted_up_to.value

    def submit(self, kind: str, payload: Any, buffer: EdgeBuffer | None = None) -> "ProcessJob":
        with self._lock:
            job_id = self._next_id
            self._next_id += 1
            job = ProcessJob(self, job_id, kind, buffer)
            self._jobs[job_id] = job
        job.started_at = clock.monotonic()
        self._requests.put((job_id, kind, payload))
        return job

    def _read(self) -> None:
        import queue as _queue

        while not self._closed:
            try:
                job_id, what, data = self._responses.get(timeout=0.2)
            except _queue.Empty:
                if not self._proc.is_alive():
                    self._fail_all("the planner process ended unexpectedly")
                    return
                continue
            except (EOFError, OSError):
                self._fail_all("the planner process ended unexpectedly")
                return
            with self._lock:
                job = self._jobs.get(job_id)
            if job is None:
                continue
            if what == "progress":
                if job.buffer is not None:
                    tree, edges, iterations, tree_size, elapsed = data
                    job.buffer.push(edges, tree, iterations=iterations, tree_size=tree_size, elapsed=elapsed)
            else:
                if what == "result":
                    job.result = data
                else:
                    job.error = RuntimeError(data)
                    job.error_text = data
                job.finished_at = clock.monotonic()
                with self._lock:
                    self._jobs.pop(job_id, None)
                job.done.set()

    def _fail_all(self, text: str) -> None:
        with self._lock:
            jobs, self._jobs = list(self._jobs.values()), {}
        for job in jobs:
            job.error = RuntimeError(text)
            job.error_text = "aborted" if job.aborted else text
            job.finished_at = clock.monotonic()
            job.done.set()

    def abort(self, job_id: int) -> None:
        with self._aborted_up_to.get_lock():
            if self._aborted_up_to.value < job_id:
                self._aborted_up_to.value = job_id

    def terminate(self) -> None:
        """Kill the child now (for work that cannot be aborted, e.g. RRPC); the reader then
        ends its jobs with an error and the next use starts a new process."""
        if self._proc.is_alive():
            self._proc.terminate()

    def close(self, timeout: float = 2.0) -> bool:
        """Stop the child (abort, then ask it to quit; terminate it after ``timeout``)."""
        if self._closed:
            return True
        self.abort(self._next_id)  # every job so far
        try:
            self._requests.put(None)
        except (OSError, ValueError):
            pass
        self._proc.join(timeout)
        clean = not self._proc.is_alive()
        if not clean:
            self._proc.terminate()
            self._proc.join(1.0)
        self._closed = True
        self._fail_all("the planner process was closed")
        self._reader.join(1.0)
        for q in (self._requests, self._responses):
            q.cancel_join_thread()
            q.close()
        return clean


class ProcessJob:
    """One request to a :class:`PlannerProcess` (the face of :class:`Job`)."""

    def __init__(self, owner: PlannerProcess, job_id: int, name: str, buffer: EdgeBuffer | None):
        self._owner = owner
        self.id = job_id
        self.name = name
        self.buffer = buffer
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None
        self.error_text = ""
        self.started_at = 0.0
        self.finished_at = 0.0
        self.aborted = False

    def abort(self) -> None:
        if self.done.is_set():
            return
        self.aborted = True
        if self.name == "plan":
            self._owner.abort(self.id)  # the planner checks it every iteration
        else:
            self._owner.terminate()  # RRPC has no abort flag: stop the process

    @property
    def running(self) -> bool:
        return not self.done.is_set()

    def join(self, timeout: float = 2.0) -> bool:
        return self.done.wait(timeout)
