"""``mrs plan PROJECT``: plan a path headless (``docs/spec/cli.md``).

Exit 0 when a path was found, 1 when the planner stopped without one (time limit, iteration
limit, proved unsolvable), 2 for bad input.  ``--json`` prints one JSON object on stdout;
progress goes to stderr, and only when stderr is a terminal.

The printed path is the path checked: every number is printed with all its digits (x, y exactly;
theta in degrees, whose conversion back to radians is what is checked), and the final path is
checked once more exactly as printed (``"verified"``).  Run as the ``mrs`` command, a guard
thread ends the command at ``--timeout`` whatever it is doing, printing the best path it has
(``"cut_by_deadline": true``).
"""
from __future__ import annotations

import json
import math
import os
import sys

from core.planning_names import DEFAULT_PLANNER, PLANNER_NAMES as PLANNERS
from core.world.text import clean
from canopen import clock

# numpy, shapely and the planners are imported when a plan is made (``run``), so that ``mrs``
# starts quickly

DEFAULTS = {"seed": 0, "step": None, "goal_bias": 0.1, "max_iterations": None, "timeout": 10.0, "rrpc_errors": 50,
            "clearance": None}
#: seconds before ``--timeout`` at which the guard prints what the command has and ends it
GUARD_RESERVE = 0.03
#: the guard thread's longest wait: a thread's wait overflows past ~9e9 s, and --timeout may be
#: larger (1e12: a traceback of the guard thread); beyond it the supervisor alone keeps the time
GUARD_LONGEST = 1e9
#: run as the mrs command: arm the guard and end the process at once after the output (a test
#: that calls ``main()`` as the command would, in its own process, turns this off)
HARD_EXIT = True


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a path from the robot's start to its goal (exit 0 found, 1 not found)")
    p.add_argument("project", metavar="PROJECT", help=".mrp file or unpacked project folder")
    p.add_argument("--planner", choices=PLANNERS, default=DEFAULT_PLANNER, help=f"planner (default {DEFAULT_PLANNER})")
    p.add_argument("--seed", type=int, default=DEFAULTS["seed"],
                   help="random seed, any integer: the same seed gives the same path")
    p.add_argument("--step", type=float, default=DEFAULTS["step"], metavar="METRES",
                   help="RRT step (default: a fifth of the diagonal of the wall's bounding box)")
    p.add_argument("--goal-bias", type=float, default=DEFAULTS["goal_bias"], metavar="P",
                   help="probability of steering towards the goal (default 0.1)")
    p.add_argument("--max-iterations", type=int, default=DEFAULTS["max_iterations"], metavar="N",
                   help="iteration limit (default none: the time limit decides)")
    p.add_argument("--timeout", type=float, default=DEFAULTS["timeout"], metavar="SECONDS",
                   help="time limit of the whole command (default 10 s)")
    p.add_argument("--optimize", choices=("rrpc", "none"), default="rrpc", help="optimise the path (default rrpc)")
    p.add_argument("--rrpc-errors", type=int, default=DEFAULTS["rrpc_errors"], metavar="N",
                   help="RRPC's E_max: failed removals that end a pass (default 50)")
    p.add_argument("--no-shorten", dest="shorten", action="store_false",
                   help="after RRPC, do not pull an omnidirectional path taut (SHORTEN, on by default)")
    p.add_argument("--clearance", type=float, default=DEFAULTS["clearance"], metavar="METRES",
                   help="distance every motion keeps from the blocks and the wall (default: the robot's"
                        " clearance in the project, else 0)")
    p.add_argument("--out", metavar="PATH.xml", help="write the path as path.xml")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _process_age() -> float:
    """Seconds since this process started (Linux /proc), so that interpreter start-up counts
    against ``--timeout`` when this process is the ``mrs`` command itself."""
    try:
        with open("/proc/self/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        start_ticks = int(fields[19])
        with open("/proc/uptime", "rb") as f:
            uptime = float(f.read().split()[0])
        return max(0.0, uptime - start_ticks / os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, IndexError):
        return 0.0


def _usage(message: str) -> int:
    print(f"mrs plan: {message}", file=sys.stderr)
    return 2


def _check_args(args) -> str | None:
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        return "--step must be a positive number of metres"
    if not (math.isfinite(args.goal_bias) and 0 <= args.goal_bias <= 1):
        return "--goal-bias must be between 0 and 1"
    if args.max_iterations is not None and args.max_iterations < 1:
        return "--max-iterations must be at least 1"
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        return "--timeout must be a positive number of seconds"
    if args.clearance is not None and not (math.isfinite(args.clearance) and args.clearance >= 0):
        return "--clearance must be a non-negative number of metres"
    if args.rrpc_errors < 1:
        return "--rrpc-errors must be at least 1"
    if args.out is not None and not args.out.strip():
        return "--out needs a file name (got an empty one)"
    if args.out:
        from core.world.storage import PathRefused, check_output

        try:  # the one output rule: a link's target; never a device, FIFO, socket or folder
            check_output(args.out, "path file")
        except PathRefused as e:
            return f"--out {clean(args.out)}: {e}"
    return None


class _TerminalProgress:
    """One self-overwriting status line on stderr, at most a few times a second."""

    def __init__(self, stream):
        self.stream = stream
        self.shown = False
        self.last = 0.0

    def __call__(self, p) -> None:
        now = clock.monotonic()
        if now - self.last < 0.2:
            return
        self.last = now
        self.stream.write(f"\rplanning: {p.iterations} iterations, tree {p.tree_size}, {p.elapsed:.1f} s ")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def _rows(path) -> list:
    """The path as printed: [x, y, theta in degrees] with every digit."""
    return [[float(p.x), float(p.y), math.degrees(p.theta)] for p in path.configurations]


def _as_printed(rows):
    """The (N, 3) array a reader of the printed rows gets (theta back in radians)."""
    import numpy as np

    return np.array([[x, y, math.radians(t)] for x, y, t in rows], dtype=float).reshape(-1, 3)


class _Guard:
    """Ends the command at the deadline whatever it is doing (run as the ``mrs`` command only):
    prints the output prepared so far (``offer``), writes ``--out`` with its path, exits."""

    def __init__(self, args, when: float | None):
        import threading

        self.args = args
        self.lock = threading.Lock()
        self.done = False
        self.output = None  # (dict, path or None, exit code)
        self.timer = None
        self.claim = _Claim()  # the supervisor's pipe (``_supervise``), when there is one
        wait = None if when is None else max(0.0, when - clock.perf_counter())
        if wait is not None and wait <= GUARD_LONGEST:  # (a longer --timeout: the supervisor alone)
            self.timer = threading.Timer(wait, self._fire)
            self.timer.daemon = True
            try:
                self.timer.start()
            except RuntimeError:  # "can't start new thread" (a loaded machine): the supervisor alone
                self.timer = None

    def offer(self, out: dict, path, code: int) -> None:
        with self.lock:
            self.output = (dict(out, cut_by_deadline=True), path, code)

    def finish(self) -> bool:
        """The main thread takes over the output; False when the guard already printed it."""
        with self.lock:
            if self.done:
                return False
            self.done = True
        if self.timer is not None:
            self.timer.cancel()
        return True

    def _fire(self) -> None:
        with self.lock:
            if self.done or self.output is None:
                return
            self.done = True
            out, path, code = self.output
        self.claim.claim()
        self.claim.exit(_emit(self.args, out, path, code))


#: seconds before ``--timeout`` at which the supervisor (``_supervise``) ends a worker whose guard
#: did not get to run (the main thread holding the interpreter in a long C call)
SUPERVISOR_RESERVE = 0.008


class _Claim:
    """The worker's side of the supervisor's pipe: ``claim()`` before printing the output, so
    that the supervisor, at the deadline, lets it finish instead of printing its own."""

    def __init__(self, fd: int | None = None):
        self.fd = fd
        self.claimed = False

    def claim(self) -> None:
        if self.fd is not None and not self.claimed:
            self.claimed = True
            try:
                os.write(self.fd, b"x")
            except OSError:
                pass

    def exit(self, code: int) -> None:
        """End the worker: output flushed and closed, the exit code to the supervisor, which
        exits with it at once -- the kernel frees a large process's memory before it closes its
        files (a 150 000-vertex world: ~90 ms), so neither the caller nor the supervisor waits for that."""
        self.claim()
        sys.stdout.flush()
        sys.stderr.flush()
        if self.fd is not None:
            for fd in (1, 2):
                try:
                    os.close(fd)
                except OSError:
                    pass
            try:
                os.write(self.fd, bytes([code & 0xFF]))
            except OSError:
                pass
        os._exit(code)


def _supervise(args, when: float, base: dict):
    """Run as the ``mrs`` command on a system with ``fork``: the process the caller waits for
    becomes a small supervisor (forked before numpy, shapely and the planners are imported) and
    the work goes on in its child.  Nothing the child does can hold the supervisor back: should
    the child's guard thread not print by ``when`` (the interpreter held through a long C call --
    loading an extension, a GEOS or numpy call on huge input), the supervisor stops it, prints
    ``base`` (no path, ``"cut_by_deadline": true``), ends it and exits 1; otherwise it exits with
    the child's code once the child ends.  A worker that ended without handing its exit code over
    (killed there, or by anyone else) may have been inside ``atomic_write`` of ``--out``: once it
    has ended, its temporary there is removed (``_remove_worker_temporary``).  Returns the
    worker's ``_Claim`` (in the child), or None (no fork: the guard thread alone)."""
    if not hasattr(os, "fork"):
        return None
    import select
    import signal

    sys.stdout.flush()
    sys.stderr.flush()
    try:
        r, w = os.pipe()
    except OSError:
        return None
    try:
        pid = os.fork()
    except OSError:  # no process to spare (EAGAIN, ENOMEM on a loaded machine): the guard thread alone
        os.close(r)
        os.close(w)
        return None
    if pid == 0:  # the worker
        os.close(r)
        return _Claim(w)
    os.close(w)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl+C: the worker stops (and says so), we pass its code on
    claimed = False
    while not claimed:
        left = when - clock.perf_counter()
        if left <= 0:
            break
        ready, _, _ = select.select([r], [], [], min(left, 3600.0))
        if ready:
            claimed = True  # a byte (the worker prints) or the end of the pipe (the worker ended)
    if not claimed:
        os.kill(pid, signal.SIGSTOP)
        claimed = bool(select.select([r], [], [], 0)[0])  # it claimed just now: let it finish
        os.kill(pid, signal.SIGCONT if claimed else signal.SIGKILL)
    if claimed:
        data = b""
        while len(data) < 2:  # "x" (it prints), then its exit code; or the end (it exited otherwise)
            chunk = os.read(r, 2 - len(data))
            if not chunk:
                break
            data += chunk
        if len(data) == 2:
            os._exit(data[1])
        _remove_worker_temporary(args, pid)  # it ended otherwise: killed, maybe while writing --out
        code = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
        os._exit(code if code >= 0 else 1)
    code = _emit(args, dict(base, cut_by_deadline=True), None, 1)
    sys.stdout.flush()
    sys.stderr.flush()
    _remove_worker_temporary(args, pid)  # after the output: only --out waits for the worker's end
    os._exit(code)


def _remove_worker_temporary(args, pid: int) -> None:
    """The supervisor's clean-up after a worker that did not end by itself: with ``--out``, wait
    until the worker ``pid`` has ended (without reaping it, so that its pid cannot be reused
    meanwhile) and remove the temporary file of ours that it left beside ``--out`` when it was
    killed inside ``atomic_write`` (``core.world.storage.remove_temporaries_of``: only names of
    our pattern with that pid, only regular files with one link)."""
    if not getattr(args, "out", None) or not hasattr(os, "waitid"):
        return  # (without waitid the pid could be reused before we look: nothing is removed)
    try:
        os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)
        from core.world.storage import remove_temporaries_of

        remove_temporaries_of(args.out, pid)
    except Exception:  # noqa: BLE001 - a clean-up: never in the way of the exit code
        pass


def _emit(args, out: dict, path, code: int) -> int:
    """Write ``--out`` (when a path was found) and print the output; the exit code."""
    if path is not None and args.out:
        from core.world.project import atomic_write, path_to_xml

        try:
            atomic_write(args.out, path_to_xml(path))
        except OSError as e:
            print(f"mrs plan: cannot write {clean(args.out)}: {clean(e.strerror or e)}", file=sys.stderr)
            if args.json:
                print(json.dumps(dict(out, error=f"cannot write {clean(args.out)}")))
            return 2
    if args.json:
        print(json.dumps(out))
        return code
    if out["found"]:
        print(f"found a path with {out['planner']} (seed {out['seed']}): {out['configurations']} configurations"
              + (f" (raw {out['raw_configurations']})" if args.optimize == "rrpc" else "")
              + f", {out['length_m']:.3f} m; {out['iterations']} iterations, tree {out['tree_size']},"
              f" {out['plan_time_s']:.3f} s planning"
              + (f" + {out['optimize_time_s']:.3f} s RRPC" if out["optimize_time_s"] else "")
              + (" (cut by the deadline)" if out.get("cut_by_deadline") else ""))
        for x, y, th in out["path"]:
            print(f"  {x!r} {y!r} {th!r}")
        if args.out:
            print(f"written {clean(args.out)}")
    elif out.get("stop_reason") == "unsolvable" and out.get("message"):
        print(out["message"])
    else:
        print(f"no path found with {out['planner']} (seed {out['seed']}): stopped by {out['stop_reason']} after "
              f"{out['iterations']} iterations, {out['plan_time_s']:.3f} s, tree {out['tree_size']}")
    return code


def run(args) -> int:
    problem_msg = _check_args(args)
    if problem_msg:
        return _usage(problem_msg)
    try:
        return _run(args)
    except MemoryError:
        print("mrs plan: out of memory (the world is too large for this machine)", file=sys.stderr)
        if args.json:
            print(json.dumps({"found": False, "stop_reason": "error", "error": "out of memory"}))
        return 2


def _run(args) -> int:
    # only the mrs command itself counts its start-up; called in-process (tests, other tools,
    # "python -m pytest") the clock starts now
    standalone = getattr(args, "standalone", False)
    started = clock.perf_counter() - (_process_age() if standalone else 0.0)
    hard = standalone and HARD_EXIT
    base = {"found": False, "stop_reason": "timeout", "planner": args.planner, "seed": args.seed, "iterations": 0,
            "tree_size": 0, "plan_time_s": 0.0, "optimize_time_s": 0.0, "raw_configurations": 0,
            "configurations": 0, "length_m": None, "path": None, "cut_by_deadline": True}
    claim = None
    if hard:
        # first of all the supervisor process, then the guard thread: the imports below and
        # reading the project count against --timeout too
        claim = _supervise(args, started + args.timeout - SUPERVISOR_RESERVE, base)
        # the guard thread gets the interpreter within 1 ms of asking (default 5 ms), wherever
        # the main thread is (imports, set-up, a long pure-Python loop)
        sys.setswitchinterval(0.001)
    guard = _Guard(args, started + args.timeout - GUARD_RESERVE if hard else None)
    if claim is not None:
        guard.claim = claim
    guard.offer(base, None, 1)
    try:
        return _work(args, guard, started, hard)
    finally:
        guard.claim.claim()  # whatever is printed from here on (an error's JSON too): ours


def _work(args, guard, started: float, hard: bool) -> int:
    from core import planning
    from core.planning import PlanningProblem, plan
    from core.planning.paths import path_length
    from core.cli.check import load_or_report

    from core.motion.validator import keep_next, take

    keep_next()  # the check of the project keeps its prepared world for the plan (``take`` below)
    project = load_or_report(args.project)
    if project is None:
        guard.finish()
        return 2
    # the whole command honours --timeout: set-up and search get what start-up left, minus a
    # reserve for the output; RRPC (and shortening) run until the same deadline at the latest
    deadline = started + args.timeout - min(0.1, 0.02 * args.timeout)
    budget = max(0.01, deadline - clock.perf_counter())
    problem = PlanningProblem.from_project(project, seed=args.seed, step=args.step, goal_bias=args.goal_bias,
                                           max_iterations=args.max_iterations, timeout=budget,
                                           clearance=args.clearance, options={"prove": True})
    # the world reading the project prepared (to check the start and the goal), prepared once
    problem.validator = take(problem.world, problem.robot, problem.clearance_m())
    progress = _TerminalProgress(sys.stderr) if sys.stderr.isatty() else None
    try:
        result = plan(problem, args.planner, progress=progress, report_interval=0.2)
    finally:
        if progress is not None:
            progress.close()
    if result.message and not (result.stop_reason == "unsolvable" and not args.json):
        print(f"mrs plan: {result.message}", file=sys.stderr)
    raw_count = len(result.path) if result.found else 0
    out = {
        "found": result.found,
        "stop_reason": result.stop_reason,
        "planner": result.planner,
        "seed": args.seed,
        "iterations": result.iterations,
        "tree_size": result.tree_size,
        "plan_time_s": round(result.plan_time, 6),
        "optimize_time_s": 0.0,
        "raw_configurations": raw_count,
        "configurations": 0,
        "length_m": None,
        "path": None,
        "clearance_m": problem.clearance_m(),
        # the search ended by the time limit (found or not, another run may differ)
        "cut_by_deadline": result.stop_reason == "timeout",
    }
    if result.message:
        out["message"] = result.message

    def with_path(path, cut: bool, verified: bool | None = None) -> dict:
        rows = _rows(path)
        o = dict(out, configurations=len(rows), length_m=path_length(_as_printed(rows)), path=rows,
                 cut_by_deadline=bool(out["cut_by_deadline"] or cut))
        if verified is not None:
            o["verified"] = verified
        return o

    path = result.path
    if result.found:
        guard.offer(with_path(path, True), path, 0)
    cut = False
    if result.found and args.optimize == "rrpc":
        opt = planning.optimise(problem, result.path, e_max=args.rrpc_errors, seed=args.seed, deadline=deadline,
                                shorten=getattr(args, "shorten", True))
        out["optimize_time_s"] = round(opt.time, 6)
        cut = bool(getattr(opt, "cut_by_deadline", False))
        opt.path.planner, opt.path.seed = result.planner, args.seed
        candidates = [opt.path, path]
    else:
        candidates = [path] if result.found else []
    final, verified = None, None
    if candidates:
        # the path exactly as printed passes the exact check (else the one before the optimisation)
        from core.planning.space import problem_validator

        v = problem_validator(problem)
        for c in candidates:
            if v.path_valid(_as_printed(_rows(c))):
                final, verified = c, True
                break
        if final is None:
            final, verified = candidates[0], False
            print("mrs plan: the path as printed fails the exact check (rounding); please report this",
                  file=sys.stderr)
    final_out = with_path(final, cut, verified) if final is not None else out
    if not guard.finish():  # the guard printed and is ending the process
        clock.sleep(3600)
    guard.claim.claim()
    code = _emit(args, final_out, final, 0 if result.found else 1)
    if hard:  # the mrs command: done now (the interpreter's tear-down would overrun --timeout)
        guard.claim.exit(code)
    return code
