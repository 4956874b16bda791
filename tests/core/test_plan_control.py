"""The Build RRT window's job control (core.session.plan_control), without Qt.

Planners are bounded by iterations and a fixed seed; waits have generous time-outs; the abort
latency is measured on a counting clock, so nothing here depends on the machine's speed.
"""
from __future__ import annotations

import copy
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from core import planning
from core.world.model import Block
from core.session.plan_control import IDLE, PLAN, RRPC, PlanController, plan_message, reduction_percent
from core.session.plan_jobs import Job
from core.planning import PlanningProblem
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
ROOM = ROOT / "projects" / "room.mrp"
WAIT = 120.0


def _problem(project, *, seed=3, iterations=20_000) -> PlanningProblem:
    r = project.robot
    return PlanningProblem(world=copy.deepcopy(project.world), robot=copy.deepcopy(r), start=r.start, goal=r.goal,
                           seed=seed, step=0.4, max_iterations=iterations, timeout=1e9)


def _enclosed(project):
    """The room with the goal corner (9, 7) cut off by a ring of two blocks and the wall."""
    p = copy.deepcopy(project)
    p.world.blocks.append(Block(name="ring-bottom", points=[(7.8, 5.8), (10.5, 5.8), (10.5, 6.0), (7.8, 6.0)]))
    p.world.blocks.append(Block(name="ring-left", points=[(7.8, 5.8), (8.0, 5.8), (8.0, 8.5), (7.8, 8.5)]))
    return p


@pytest.fixture(scope="module")
def room():
    return read_project(ROOM)


class CountingClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1.0
        return self.t


def _finish(ctl: PlanController, wait_until):
    assert wait_until(lambda: ctl.job is None or ctl.job.done.is_set(), timeout=WAIT)
    return ctl.poll()


def test_the_controller_modules_do_not_import_qt():
    code = ("import sys, core.session.plan_control, core.session.plan_jobs, core.session.editor_document, core.drive.live_pose; "
            "assert not any(m.split('.')[0] in ('PySide6', 'shiboken6', 'pyqtgraph', 'app') for m in sys.modules), "
            "sorted(m for m in sys.modules if m.startswith(('PySide6', 'app')))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


def test_a_plan_on_the_thread_backend_goes_idle_plan_idle_with_its_result(room, wait_until):
    ctl = PlanController("thread")
    said = []
    ctl.status_listeners.append(lambda text, error: said.append((text, error)))
    assert ctl.state == IDLE and not ctl.busy
    assert ctl.start_plan(_problem(room), "rrt")
    assert ctl.state == PLAN and ctl.busy and ctl.can_abort and isinstance(ctl.job, Job)
    assert said[-1] == ("Planning with rrt (seed 3)…", False)
    assert not ctl.start_plan(_problem(room), "rrt")  # one job at a time
    done = _finish(ctl, wait_until)
    assert done.kind == PLAN and done.result is ctl.plan_result and done.result.found
    assert ctl.state == IDLE and ctl.poll() is None  # the outcome is handed back once
    assert said[-1] == plan_message(done.result) and said[-1][0].startswith("Path found by rrt: ")
    assert ctl.buffer is None
    # the same seed on the same problem gives the same path
    again = PlanController("thread")
    assert again.start_plan(_problem(room), "rrt")
    assert _finish(again, wait_until).result.path.as_array().tolist() == done.result.path.as_array().tolist()


def test_progress_reaches_the_buffer_while_the_plan_runs(room, wait_until):
    ctl = PlanController("thread")
    assert ctl.start_plan(_problem(_enclosed(room), seed=5, iterations=10_000_000), "rrt")
    buffer = ctl.buffer
    assert wait_until(lambda: buffer.pushed > 50, timeout=WAIT)
    assert ctl.busy and ctl.poll() is None
    ctl.shutdown(WAIT)
    assert not ctl.busy and ctl.process is None


def test_abort_ends_the_plan_and_its_latency_is_measured_on_the_clock(room, wait_until):
    clock = CountingClock()
    ctl = PlanController("thread", clock=clock)
    assert ctl.start_plan(_problem(_enclosed(room), seed=5, iterations=10_000_000), "rrt")
    assert wait_until(lambda: ctl.buffer.pushed > 0, timeout=WAIT)
    assert ctl.abort()
    assert ctl.status == ("Aborting…", False) and ctl.job.abort_event.is_set()
    done = _finish(ctl, wait_until)
    assert done.result.stop_reason == "aborted" and not done.result.found
    assert ctl.last_abort_latency == 1.0  # one clock reading after the abort's own
    text, error = ctl.status
    assert text.startswith("No path: aborted after ") and not error
    assert not ctl.abort()  # nothing runs any more


def test_discard_forgets_the_job_so_its_result_never_lands(room, wait_until):
    ctl = PlanController("thread")
    assert ctl.start_plan(_problem(_enclosed(room), seed=5, iterations=10_000_000), "rrt")
    job = ctl.job
    assert ctl.discard()
    assert ctl.state == IDLE and ctl.job is None and ctl.buffer is None
    assert ctl.status == ("Planning stopped: another project was opened.", False)
    assert job.join(WAIT) and job.result.stop_reason == "aborted"
    assert ctl.poll() is None and ctl.plan_result is None
    assert not ctl.discard()


def test_a_failing_planner_is_a_status_line_not_a_traceback(room, wait_until):
    ctl = PlanController("process")

    def broken(problem, planner, **_):
        raise ValueError("step must be positive")

    ctl.plan_fn = broken  # a replaced function runs in a thread, never in the process
    assert ctl.start_plan(_problem(room), "rrt")
    assert isinstance(ctl.job, Job) and ctl.process is None
    done = _finish(ctl, wait_until)
    assert done.result is None and ctl.plan_result is None
    assert ctl.status == ("Planning failed: ValueError: step must be positive", True)


def test_rrpc_on_a_thread_cannot_be_aborted_and_reports_both_counts(room, wait_until):
    ctl = PlanController("thread")
    assert ctl.start_plan(_problem(room), "rrt")
    raw = _finish(ctl, wait_until).result.path
    assert ctl.start_optimise(_problem(room), raw, e_max=30, seed=3)
    assert ctl.state == RRPC and not ctl.can_abort and not ctl.abort()
    assert ctl.status == ("Optimising with RRPC (E_max 30)…", False)
    done = _finish(ctl, wait_until)
    r = done.result
    assert done.kind == RRPC and r is ctl.rrpc_result and ctl.plan_result is not None
    assert r.raw_count == len(raw) and r.count <= r.raw_count
    assert planning.path_is_valid(room.world, room.robot, r.path)
    text, error = ctl.status
    assert not error and text.startswith(f"RRPC: {r.raw_count} → {r.count} configurations (")
    assert f"{reduction_percent(r):.0f} % fewer" in text and reduction_percent(None) is None


def test_no_worker_process_falls_back_to_a_thread_and_says_so(room, wait_until, monkeypatch):
    import core.session.plan_control as pc

    def no_process():
        raise OSError("no processes here")

    monkeypatch.setattr(pc, "PlannerProcess", no_process)
    ctl = PlanController("process")
    assert ctl.ensure_process() is None
    assert ctl.backend == "thread" and ctl.status == ("Planning in a thread (no worker process: no processes here).",
                                                      False)
    assert ctl.start_plan(_problem(room), "rrt") and isinstance(ctl.job, Job)
    assert _finish(ctl, wait_until).result.found


def test_the_process_backend_plans_aborts_and_closes(room, wait_until):
    ctl = PlanController("process")
    try:
        assert ctl.start_plan(_problem(room), "rrt")
        assert type(ctl.job).__name__ == "ProcessJob" and ctl.process.alive
        found = _finish(ctl, wait_until).result
        assert found.found
        assert ctl.start_plan(_problem(_enclosed(room), seed=5, iterations=10_000_000), "rrt")
        assert wait_until(lambda: ctl.buffer.pushed > 0, timeout=WAIT)
        assert ctl.abort()
        assert _finish(ctl, wait_until).result.stop_reason == "aborted"
        process = ctl.process
    finally:
        assert ctl.shutdown(WAIT)
    assert ctl.process is None and not process.alive
    assert wait_until(lambda: not any(t.name == "build-rrt-reader" and t.is_alive() for t in threading.enumerate()),
                      timeout=WAIT)
