"""The *Build RRT* window's job control without Qt: start, abort, discard, poll, results.

The window (``app.build_rrt``) is a view over one :class:`PlanController`: it asks the
controller to start a plan or an RRPC run, polls it from a GUI timer, draws what the
controller's :class:`~core.session.plan_jobs.EdgeBuffer` holds, and shows the controller's status
text.  Everything a test wants to know about a run -- which backend ran it, whether Abort is
possible, what the status line says, how long the abort took -- is decided here and can be
tested without a display (tests/core/test_plan_control.py).

States: ``idle`` -> ``plan`` or ``rrpc`` (a job runs) -> ``idle`` when :meth:`PlanController.poll`
has taken the job's result.  ``discard`` (another project opened) aborts and forgets the job, so
its result never lands in the new project.

Backends: ``"process"`` (default) runs :func:`core.planning.plan` / :func:`core.planning.optimise`
in one long-lived :class:`~core.session.plan_jobs.PlannerProcess`; ``"thread"`` runs ``plan_fn`` /
``rrpc_fn`` in a :class:`~core.session.plan_jobs.Job` thread -- always when those were replaced (tests)
and as the fall-back when no process can be started.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

from core import planning
from core.planning import PlanningProblem

from core.session.plan_jobs import EdgeBuffer, Job, PlannerProcess
from canopen import clock as _clock

IDLE, PLAN, RRPC = "idle", "plan", "rrpc"
REPORT_INTERVAL = 0.02  # seconds between the planner's progress reports
CLOSE_JOIN_TIMEOUT = 2.0

_STOP_WORDS = {"aborted": "aborted", "timeout": "time limit reached", "max-iterations": "maximum iterations reached",
               "unsolvable": "proved unsolvable (the robot fits through no passage to the goal)"}


@dataclass
class Finished:
    """What :meth:`PlanController.poll` hands back when a job has ended."""

    kind: str  # PLAN or RRPC
    result: Any  # the PlanResult / RrpcResult, None on an error or an aborted RRPC
    job: Any


def reduction_percent(result) -> float | None:
    """RRPC's reduction of the configuration count, in per cent (None without a result)."""
    if result is None or not result.raw_count:
        return None
    return 100.0 * (result.raw_count - result.count) / result.raw_count


def plan_message(result) -> tuple[str, bool]:
    """The status line for a finished plan: (text, is_error)."""
    if result.found:
        return (f"Path found by {result.planner}: {len(result.path)} configurations, "
                f"length {result.path.length():.2f} m, {result.iterations} iterations, "
                f"{result.plan_time:.2f} s.", False)
    why = _STOP_WORDS.get(result.stop_reason, result.stop_reason)
    return (f"No path: {why} after {result.iterations} iterations "
            f"({result.tree_size} configurations, {result.plan_time:.2f} s).", result.stop_reason != "aborted")


def rrpc_message(result) -> str:
    """The status line for a finished RRPC run (two facts: the count and the length)."""
    return (f"RRPC: {result.raw_count} → {result.count} configurations ({reduction_percent(result):.0f} % fewer), "
            f"length {result.raw_length:.2f} → {result.length:.2f} m, {result.time:.2f} s.")


class PlanController:
    """One plan / RRPC job at a time, on a process or a thread backend; see the module text.

    ``status`` is the latest ``(text, is_error)``; every change is also passed to each callable
    in ``status_listeners``.  ``clock`` (seconds) measures the abort latency.
    """

    def __init__(self, backend: str = "process", *, clock: Callable[[], float] = _clock.monotonic,
                 report_interval: float = REPORT_INTERVAL):
        self.backend = backend
        self.clock = clock
        self.report_interval = report_interval
        #: replaceable (tests): a replaced function runs on the thread backend
        self.plan_fn: Callable = planning.plan
        self.rrpc_fn: Callable = planning.optimise
        self.job: Any = None
        self.kind = IDLE
        self.buffer: EdgeBuffer | None = None
        self.process: PlannerProcess | None = None
        self.plan_result = None
        self.rrpc_result = None
        self.last_abort_latency: float | None = None  # seconds from abort() to the job's end
        self._abort_at: float | None = None
        self.status: tuple[str, bool] = ("", False)
        self.status_listeners: list[Callable[[str, bool], None]] = []

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> str:
        return IDLE if self.job is None else self.kind

    @property
    def busy(self) -> bool:
        """True from the start of a job until :meth:`poll` has taken its result."""
        return self.job is not None

    @property
    def can_abort(self) -> bool:
        """RRPC in a thread cannot be stopped (it has no abort flag); everything else can."""
        return self.busy and not (self.kind == RRPC and isinstance(self.job, Job))

    def _say(self, text: str, error: bool = False) -> None:
        self.status = (text, error)
        for listener in list(self.status_listeners):
            listener(text, error)

    # ------------------------------------------------------------------ backend
    def ensure_process(self) -> PlannerProcess | None:
        """The child process of the process backend (started on first use, restarted if it
        died); None on the thread backend (then also after a failed start)."""
        if self.backend != "process":
            return None
        if self.process is None or not self.process.alive:
            try:
                self.process = PlannerProcess()
            except (OSError, ValueError) as e:  # no processes here: use a thread
                self.backend = "thread"
                self.process = None
                self._say(f"Planning in a thread (no worker process: {e}).")
        return self.process

    def _process_for(self, fn: Callable, real: Callable) -> PlannerProcess | None:
        return self.ensure_process() if fn is real else None

    # ------------------------------------------------------------------ transitions
    def start_plan(self, problem: PlanningProblem, planner: str) -> bool:
        """Start planning; False when a job runs already."""
        if self.busy:
            return False
        self.plan_result = self.rrpc_result = None
        buffer = EdgeBuffer()
        plan_fn, interval = self.plan_fn, self.report_interval
        proc = self._process_for(plan_fn, planning.plan)
        if proc is not None:
            job = proc.submit(PLAN, (problem, planner, interval), buffer)
        else:
            def work(abort):
                return plan_fn(problem, planner, progress=buffer.progress_callback, abort=abort,
                               report_interval=interval)

            job = Job(work, PLAN).start()
        self.buffer = buffer
        self._begin(job, PLAN)
        self._say(f"Planning with {planner} (seed {problem.seed})…")
        return True

    def start_optimise(self, problem: PlanningProblem, raw_path, e_max: int, seed: int) -> bool:
        """Start RRPC on ``raw_path``; False when a job runs already."""
        if self.busy or raw_path is None:
            return False
        self.rrpc_result = None
        rrpc_fn = self.rrpc_fn
        proc = self._process_for(rrpc_fn, planning.optimise)
        if proc is not None:
            job = proc.submit(RRPC, (problem, raw_path, e_max, seed))
        else:
            job = Job(lambda abort: rrpc_fn(problem, raw_path, e_max=e_max, seed=seed), RRPC).start()
        self.buffer = None
        self._begin(job, RRPC)
        self._say(f"Optimising with RRPC (E_max {e_max})…")
        return True

    def _begin(self, job, kind: str) -> None:
        self.job, self.kind = job, kind
        self._abort_at = None

    def abort(self) -> bool:
        """Ask the running job to stop (a plan ends within one iteration); True when asked."""
        job = self.job
        if job is None or job.done.is_set() or not self.can_abort:
            return False
        self._abort_at = self.clock()
        job.abort()
        self._say("Aborting…")
        return True

    def discard(self, why: str = "another project was opened") -> bool:
        """Abort the running job and forget it (its result must not land anywhere); True when
        there was one."""
        job = self.job
        if job is None:
            return False
        kind = self.kind
        job.abort()
        self.job, self.buffer, self._abort_at = None, None, None
        self.kind = IDLE
        self._say(f"{'Planning' if kind == PLAN else 'Optimisation'} stopped: {why}.")
        return True

    def forget_results(self) -> None:
        self.plan_result = self.rrpc_result = None

    def poll(self) -> Finished | None:
        """The finished job's outcome once (then the controller is idle), else None."""
        job = self.job
        if job is None or not job.done.is_set():
            return None
        kind = self.kind
        self.job, self.kind = None, IDLE
        if self._abort_at is not None:
            self.last_abort_latency = self.clock() - self._abort_at
            self._abort_at = None
        if kind == PLAN:
            self.buffer = None
            if job.error is not None:
                self._say(f"Planning failed: {job.error_text}", True)
                return Finished(kind, None, job)
            self.plan_result, self.rrpc_result = job.result, None
            self._say(*plan_message(job.result))
            return Finished(kind, job.result, job)
        if getattr(job, "aborted", False) and job.error is not None:
            self._say("Optimisation aborted.")
            return Finished(kind, None, job)
        if job.error is not None:
            self._say(f"Optimisation failed: {job.error_text}", True)
            return Finished(kind, None, job)
        self.rrpc_result = job.result
        self._say(rrpc_message(job.result))
        return Finished(kind, job.result, job)

    def shutdown(self, timeout: float = CLOSE_JOIN_TIMEOUT) -> bool:
        """Abort a running job, wait for it and stop the process (bounded); True when all ended."""
        job = self.job
        ok = True
        if job is not None:
            job.abort()
            ok = job.join(timeout)
            self.job, self.buffer, self.kind = None, None, IDLE
        if self.process is not None:
            ok = self.process.close(timeout) and ok
            self.process = None
        return ok
