"""``run_drive`` in a child process, streaming poses, scans and events (Qt-free).

In a thread of the studio's process the drive loop (pure Python: the CAN bus simulation, the
sensor, the maps, the planners) shares the GIL with the GUI, and the event loop waits for it
(``bench/bench_drive_gui.py`` measures the lateness of a 10 ms timer both ways).  A
:class:`DriveProcess` runs the loop in a ``spawn``-ed child (as Build RRT's planner does,
``core.session.plan_jobs``) and has the face of the thread worker the window used:
``start``, ``pause``, ``resume``, ``abort``, ``is_alive``, ``join``, ``take() -> (snapshot,
events)``, ``paused``, ``result``, ``error``.

The child sends at most one snapshot per ``SNAPSHOT_PERIOD`` of wall-clock time (the latest
pose and scan hits, the seen polygons when they changed, the current path when it changed), every
event, and at the end the ``DriveResult``.  Pause, abort and the speed factor live in shared
values the child reads at every scan: pausing holds the simulated clock, abort quick-stops the
drives (``run_drive``'s ``cancel``); so does the studio's end (the child's parent changes when
the studio dies, however it died), and the child then ends.  A reader thread in the parent moves the messages into the
snapshot under a lock; the GUI only ever calls :meth:`take`.
"""
from __future__ import annotations

import threading
import traceback
from dataclasses import dataclass, field

import numpy as np

from canopen import clock
from core.session.processes import spawn_context, start_without_main
from core.world.model import Path, Project

__all__ = ["DriveProcess", "DriveThread", "Snapshot", "SNAPSHOT_PERIOD", "TRAJECTORY_STEP"]

#: the child sends a snapshot at most this often (seconds of wall-clock time)
SNAPSHOT_PERIOD = 0.03
#: the driven trajectory as the window draws it: points at least 1 cm apart (a drive streams a
#: pose per control period, thousands a run; the picture needs no more than this)
TRAJECTORY_STEP = 0.01


@dataclass
class Snapshot:
    time: float = 0.0
    pose: object = None
    hits: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    seen: list = field(default_factory=list)
    path: Path | None = None
    trajectory: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    seq: int = 0


class _Pacer:
    """The observer's pause and pacing (both workers): waits while paused, and keeps simulated
    time at ``speed`` times the wall clock (``speed`` 0: as fast as possible)."""

    def __init__(self, cancelled, running, speed: float):
        self.cancelled, self.running, self.speed = cancelled, running, float(speed)
        self.wall0, self.sim0 = clock.monotonic(), 0.0
        self.on_pause = None

    def wait(self, sim_time: float) -> None:
        if not self.running():
            if self.on_pause:
                self.on_pause(True)
            while not self.running() and not self.cancelled():
                clock.sleep(0.02)
            self.wall0, self.sim0 = clock.monotonic(), sim_time
            if self.on_pause:
                self.on_pause(False)
        if self.speed > 0:
            due = self.wall0 + (sim_time - self.sim0) / self.speed
            while not self.cancelled() and self.running():
                left = due - clock.monotonic()
                if left <= 0:
                    break
                clock.sleep(min(left, 0.02))


# ============================================================================== the child
def _child(project: Project, seed: int, speed: float, flags, out,
           trajectory_step: float = 0.0) -> None:  # runs in the child process
    import os

    try:  # the GUI must win the CPU when both want it
        os.nice(5)
    except (AttributeError, OSError):
        pass
    from core.drive.loop import DriveSetupError, run_drive

    parent = os.getppid()
    # the studio asked, or it is gone (killed, crashed): the loop's cancel quick-stops the
    # drives and the child ends; it never drives on for nobody
    cancelled = lambda: flags[0] != 0 or os.getppid() != parent   # noqa: E731
    running = lambda: flags[1] != 0            # noqa: E731
    pacer = _Pacer(cancelled, running, speed)
    pacer.on_pause = lambda p: out.put(("paused", p))
    state = {"sent": 0.0, "seen": None, "path": None, "traj": [], "last": None}
    step2 = float(trajectory_step) ** 2

    def observe(kind: str, data: dict) -> None:
        if kind != "scan":
            out.put(("event", data["event"]))
            return
        pose = data["pose"]
        last = state["last"]
        if last is None or (pose.x - last[0]) ** 2 + (pose.y - last[1]) ** 2 >= step2:
            state["traj"].append((pose.x, pose.y))
            state["last"] = (pose.x, pose.y)
        now = clock.monotonic()
        if now - state["sent"] >= SNAPSHOT_PERIOD:
            state["sent"] = now
            seen = data["seen"]
            seen_msg = None if seen is state["seen"] else list(seen)
            state["seen"] = seen
            path = data["path"]
            path_msg = path if path is not state["path"] else None
            state["path"] = path
            traj, state["traj"] = state["traj"], []
            out.put(("scan", (data["time"], pose, data["scan"].points(), seen_msg, path_msg, traj)))
        pacer.wait(data["time"])

    try:
        result = run_drive(project, seed=seed, cancel=cancelled, observer=observe)
        if os.getppid() != parent:    # nobody reads the pipe: exit without waiting to flush it
            out.cancel_join_thread()
            return
        out.put(("result", result))
    except DriveSetupError as e:
        out.put(("error", str(e)))
    except BaseException as e:  # noqa: BLE001 - shown in the log, never a crash of the studio
        out.put(("error", "".join(traceback.format_exception_only(type(e), e)).strip()))


# ============================================================================== the parent
class _Base:
    def __init__(self, project: Project, seed: int, speed: float):
        self.project = project
        self.seed = int(seed)
        self.speed = float(speed)
        self.paused = False
        self.result = None
        self.error: str | None = None
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)   # a new snapshot or event, or the end
        self._events: list = []
        self._snapshot = Snapshot()
        # the driven trajectory: a buffer that doubles when full (no copy of the whole
        # trajectory per message); a snapshot holds a view of its first rows
        self._traj = np.empty((1024, 2))
        self._traj_n = 0

    def take(self) -> tuple[Snapshot, list]:
        with self._lock:
            events, self._events = self._events, []
            return self._snapshot, events

    def wait_for_snapshot(self, predicate, timeout: float) -> bool:
        """Block until ``predicate(snapshot)`` holds or the drive has ended (True), or ``timeout``
        seconds passed (False)."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self._snapshot) or self._ended, timeout)

    _ended = False

    def _end(self) -> None:
        with self._changed:
            self._ended = True
            self._changed.notify_all()

    def _scan(self, t, pose, hits, seen, path, traj) -> None:
        if len(traj):
            add = np.asarray(traj, dtype=float).reshape(-1, 2)
            n = self._traj_n + len(add)
            if n > len(self._traj):     # a new buffer: views held by older snapshots stay valid
                grown = np.empty((max(n, 2 * len(self._traj)), 2))
                grown[:self._traj_n] = self._traj[:self._traj_n]
                self._traj = grown
            self._traj[self._traj_n:n] = add
            self._traj_n = n
        with self._lock:
            old = self._snapshot
            self._snapshot = Snapshot(time=t, pose=pose, hits=np.asarray(hits).reshape(-1, 2),
                                      seen=old.seen if seen is None else seen,
                                      path=old.path if path is None else path,
                                      trajectory=self._traj[:self._traj_n], seq=old.seq + 1)
            self._changed.notify_all()

    def _event(self, ev) -> None:
        with self._lock:
            self._events.append(ev)
            self._changed.notify_all()


class DriveProcess(_Base):
    """``run_drive`` in a spawned child process (module doc).  ``trajectory_step``: the driven
    trajectory is streamed as points at least this far apart [m] (0: every pose)."""

    def __init__(self, project: Project, seed: int, speed: float, *, trajectory_step: float = TRAJECTORY_STEP):
        super().__init__(project, seed, speed)
        self._ctx = spawn_context()              # never fork a process that runs Qt
        self._flags = self._ctx.Array("b", [0, 1], lock=False)   # cancel, running
        self._out = self._ctx.Queue()
        self._proc = self._ctx.Process(target=_child, args=(project, self.seed, self.speed, self._flags, self._out,
                                                                    float(trajectory_step)),
                                       name="drive-with-sensing", daemon=True)
        self._reader = threading.Thread(target=self._read, name="drive-with-sensing-reader", daemon=True)

    def start(self) -> None:
        start_without_main(self._proc)
        self._reader.start()

    def pause(self) -> None:
        self._flags[1] = 0

    def resume(self) -> None:
        self._flags[1] = 1

    def abort(self) -> None:
        self._flags[0] = 1
        self._flags[1] = 1

    def is_alive(self) -> bool:
        return self._reader.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._reader.join(timeout)
        if self._reader.is_alive():       # the child does not answer: it cannot be left driving
            self._proc.terminate()
            self._reader.join(2.0)

    def _read(self) -> None:
        import queue

        try:
            while True:
                try:
                    what, data = self._out.get(timeout=0.2)
                except queue.Empty:
                    if not self._proc.is_alive():
                        try:                      # its last words may still be in the pipe
                            what, data = self._out.get(timeout=0.5)
                        except queue.Empty:
                            if self.result is None and self.error is None:
                                self.error = "the drive process ended unexpectedly"
                            return
                    else:
                        continue
                except (EOFError, OSError):
                    self.error = self.error or "the drive process ended unexpectedly"
                    return
                if what == "scan":
                    self._scan(*data)
                elif what == "event":
                    self._event(data)
                elif what == "paused":
                    self.paused = bool(data)
                elif what == "result":
                    self.result = data
                    return
                elif what == "error":
                    self.error = data
                    return
        finally:
            self._end()
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.terminate()
            self._out.cancel_join_thread()
            self._out.close()


class DriveThread(_Base):
    """The same in a thread of this process (for comparison in ``bench/bench_drive_gui.py``)."""

    def __init__(self, project: Project, seed: int, speed: float):
        super().__init__(project, seed, speed)
        self.cancel = threading.Event()
        self._running = threading.Event()
        self._running.set()
        self._thread = threading.Thread(target=self._main, name="drive-with-sensing", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def abort(self) -> None:
        self.cancel.set()
        self._running.set()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def _main(self) -> None:
        from core.drive.loop import DriveSetupError, run_drive

        pacer = _Pacer(self.cancel.is_set, self._running.is_set, self.speed)
        pacer.on_pause = lambda p: setattr(self, "paused", p)

        def observe(kind, data):
            if kind != "scan":
                self._event(data["event"])
                return
            pose = data["pose"]
            self._scan(data["time"], pose, data["scan"].points(), list(data["seen"]), data["path"],
                       [(pose.x, pose.y)])
            pacer.wait(data["time"])

        try:
            self.result = run_drive(self.project, seed=self.seed, cancel=self.cancel, observer=observe)
        except DriveSetupError as e:
            self.error = str(e)
        except Exception as e:  # noqa: BLE001 - shown in the log
            self.error = f"{type(e).__name__}: {e}"
