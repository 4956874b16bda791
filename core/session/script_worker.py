"""The Command editor's whole run in a worker process (Qt-free): :class:`ScriptWorker`.

A :class:`core.session.script_session.ScriptSession` -- the CANopen server and its bus (the
simulated drives or the real bus the user chose, opened with python-can in the child), the
script runner, the live pose from the drives' counts, the telemetry sampling -- runs in ONE
``spawn``-ed child (``core.session.processes``), so that no thread of the run is left in the
studio's process.  :class:`ScriptWorker` is the studio's side: the same attributes and methods
the Command editor uses on a ``ScriptSession`` (``parser``, ``start``, ``stop``, ``wait``,
``close``, ``poll_live``, ``end_live``, ``live_track`` ..., ``server``, ``simulated_robot``),
fed by a stream the child sends every ``FLUSH_S`` seconds in one message: the events in their
order (``step`` -- passed on in lists as ``steps`` --, ``live-started``, ``live-pose``,
``finished``), the bus monitor's frames, the simulated drives' panel rows, the telemetry's
demand and actual, and the server's state.  Nothing reads the pipe but :meth:`ScriptWorker.pump`
(the Command editor calls it from a GUI timer): there is no thread in the parent.

Requests (``stop``, a drive's attribute, ``close`` ...) go the other way.  The child quick-stops
the drives it set moving (the runner's ``stop_drives``) on Stop, on a failing step, on
``close``, on SIGTERM and SIGINT, when the pipe breaks and when the studio is gone however it died (its ``getppid``
changes, checked every ``PARENT_CHECK`` seconds, as ``core.drive.worker`` does).  A child that
dies makes the run fail with a clear message; the next run starts a fresh child.
"""
from __future__ import annotations

import collections
import os
import queue
import threading
from canopen import clock
from typing import Callable

from .drives_process import DrivesGone, RemoteNodes

__all__ = ["ScriptWorker", "WorkerGone", "FLUSH_S", "PARENT_CHECK"]

#: how often the child sends what happened (one message: events, frames, telemetry, rows) [s]
FLUSH_S = 0.05
#: how often it looks whether the studio is still there [s]
PARENT_CHECK = 0.25
#: how often the child sends the simulated drives' panel rows [s]
ROWS_S = 0.1
#: at most this many bus frames per message (a busy bus cannot flood the studio)
MAX_FRAMES = 5000
#: messages waiting for the parent to read them before the child stops adding more (they wait)
MAX_QUEUED = 40


class WorkerGone(DrivesGone):
    """The run's worker process is not there (any more)."""


# ============================================================================== the child
class _TelemetrySink:
    """canopen.telemetry.TelemetrySampler's target in the child: the samples, to be sent."""

    def __init__(self):
        self.lock = threading.Lock()
        self.samples: list[tuple] = []

    def add(self, t, node, *, demand_position=None, actual_position=None, demand_velocity=None,
            actual_velocity=None):
        with self.lock:
            self.samples.append((t, node, demand_position, actual_position, demand_velocity, actual_velocity))

    def take(self) -> list[tuple]:
        with self.lock:
            out, self.samples = self.samples, []
        return out


def _child(conn, channel_prefix: str, live_period_ms: int) -> None:  # runs in the child process
    from .script_session import RunOutcome, ScriptSession

    import signal

    from .processes import parent_watch

    def interrupted(signum, frame):
        raise KeyboardInterrupt

    # SIGTERM (multiprocessing ends daemon children so when the studio exits; kill) and SIGINT
    # (Ctrl+C in the studio's terminal): the drives are stopped below, not abandoned
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, interrupted)
    parent_alive = parent_watch()
    # everything goes out through one sender thread: the loop below keeps reading the parent's
    # requests (Stop, close) whatever the parent does with the stream -- a loop blocked on a full
    # pipe while the parent blocks sending it a large script would be a deadlock
    outbox: queue.Queue = queue.Queue()
    broken = threading.Event()

    def sender():
        while True:
            msg = outbox.get()
            if msg is None:
                return
            try:
                conn.send(msg)
            except Exception:  # noqa: BLE001 - the pipe is broken: the studio is gone
                broken.set()
                return

    threading.Thread(target=sender, name="script-worker-send", daemon=True).start()
    send = outbox.put
    events: collections.deque = collections.deque()     # (kind, data) in their order, from any thread
    frames: collections.deque = collections.deque(maxlen=50_000)
    sink = _TelemetrySink()
    state = {"sampler": None, "rows_at": 0.0, "last_state": None, "running": False}

    def on_event(kind, data):
        if kind == "live-pose":
            s = session
            data = (data[0], data[1], list(s.live_counts) if s.live_counts is not None else None,
                    len(s.live_track), s.live_deviation_max)
        events.append((kind, data))

    session = ScriptSession(on_event=on_event, live_period_ms=live_period_ms, channel_prefix=channel_prefix)
    session.open_server().add_listener(frames.append)     # deque.append: safe from the bus's threads

    def server_state():
        srv = session.server
        robot = session.simulated_robot
        return {"is_open": bool(srv is not None and srv.is_open),
                "interface": getattr(srv, "interface", None), "channel": getattr(srv, "channel", None),
                "bitrate": getattr(srv, "bitrate", None),
                "sim_nodes": tuple(session.sim_nodes) if robot is not None else None,
                "sim_bus": session.sim_bus, "on_sim_bus": session.on_simulated_bus(),
                "sim_pid": getattr(robot, "pid", None) if robot is not None else None}

    def stop_telemetry():
        sampler, state["sampler"] = state["sampler"], None
        if sampler is not None:
            sampler.stop()          # its last reading: the drives at the end of the run

    def flush(force: bool = False) -> None:
        session.poll_live()
        evs = []
        finished = False
        while events:
            kind, data = events.popleft()
            if kind == "finished":
                finished = True
                session.end_live()                  # the last samples, before "finished"
                stop_telemetry()
                evs.extend(_drain(events))
                state["running"] = False
            evs.append((kind, data))
            if finished:
                break
        batch = {}
        if evs:
            batch["events"] = evs
        if frames:
            fs = []
            while frames and len(fs) < MAX_FRAMES:
                fs.append(frames.popleft())
            batch["frames"] = fs
        samples = sink.take()
        if samples:
            batch["telemetry"] = samples
        now = clock.monotonic()
        robot = session.simulated_robot
        if robot is not None and (now - state["rows_at"] >= ROWS_S or finished or force):
            state["rows_at"] = now
            try:
                batch["rows"] = _rows(robot)
            except Exception:  # noqa: BLE001 - drives gone: the panel shows none
                batch["rows"] = []
        st = server_state()
        if st != state["last_state"]:
            state["last_state"] = st
            batch["state"] = st
        if batch or force:
            send(("batch", batch))

    def run(spec) -> None:
        try:
            session.robot, session.path = spec["robot"], spec["path"]
            parser = session.parser(simulated_nodes=spec["simulated_nodes"], redirect_open=spec["redirect_open"],
                                    bitrate=spec["bitrate"], stop_drives=spec["stop_drives"],
                                    drive_speed=spec["drive_speed"])
            parser.set_source(spec["source"])
            errors = parser.compile()
            if errors:
                line, message = errors[0]
                events.append(("finished", RunOutcome("failed", line, message, None, [], False)))
                return
            state["running"] = True
            session.start(parser, single_command=spec["single_command"], prelude=spec["prelude"],
                          live=spec["live"])
            robot = session.simulated_robot
            if session.live_active() and spec["simulated_nodes"] is not None and robot is not None:
                from canopen.telemetry import TelemetrySampler

                nodes = list(session.live_nodes)
                read = lambda: {n: robot[n].telemetry() for n in nodes}  # noqa: E731
                state["sampler"] = TelemetrySampler(read, sink, 0.01).start()
        except Exception as e:  # noqa: BLE001 - never lose a run without a word
            state["running"] = False
            events.append(("finished", RunOutcome("failed", None, f"cannot start: {type(e).__name__}: {e}",
                                                  None, [], spec.get("single_command") is not None)))

    def answer(msg):
        from .drives_process import _answer

        robot = session.simulated_robot
        if robot is None:
            raise LookupError("no simulated drives")
        return _answer(robot, msg)

    try:
        send(("ready", os.getpid()))
        next_flush = clock.monotonic()
        while parent_alive() and not broken.is_set():
            wait = max(0.0, min(next_flush - clock.monotonic(), PARENT_CHECK))
            if conn.poll(wait):
                msg = conn.recv()
                kind = msg[0]
                if kind == "close":
                    break
                if kind == "run":
                    run(msg[1])
                elif kind == "stop":
                    session.stop()
                elif kind == "ask":
                    seq, req = msg[1], msg[2]
                    try:
                        send(("answer", seq, "ok", answer(req)))
                    except Exception as e:  # noqa: BLE001 - the request failed, not the run
                        send(("answer", seq, "error", f"{type(e).__name__}: {e}"))
                elif kind == "simulate":
                    session.simulate(msg[1], msg[2])
                elif kind == "stop-simulation":
                    session.stop_simulation()
                elif kind == "disconnect":
                    if session.server is not None and not session.is_running():
                        session.server.close()
                elif kind == "flush":
                    flush(force=True)
                    continue
            if clock.monotonic() >= next_flush:
                if outbox.qsize() < MAX_QUEUED:     # else the parent is behind: one batch later
                    flush()
                next_flush = clock.monotonic() + FLUSH_S
    except (EOFError, OSError, KeyboardInterrupt, BrokenPipeError):
        pass                        # the studio is gone (or ended us): stop the drives
    except BaseException as e:  # noqa: BLE001 - say why, then stop the drives
        send(("failed", f"{type(e).__name__}: {e}"))
    finally:
        # a run still going is cancelled: the runner quick-stops the drives it set moving
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, signal.SIG_IGN)     # (a second signal must not cut that short)
        stop_telemetry()
        session.close(wait=10.0)
        send(None)


def _drain(events) -> list:
    out = []
    while events:
        out.append(events.popleft())
    return out


def _rows(robot) -> list[tuple]:
    from .drives_process import drive_rows

    return drive_rows(robot)


# ============================================================================== the parent
class RunSpec:
    """What :meth:`ScriptWorker.parser` returns: the parser's options and the compiled script,
    for the child to build the real ``CommandParser`` from (the same API the window uses:
    ``set_compiled``, ``commands``, ``redirect_open``)."""

    def __init__(self, simulated_nodes, redirect_open, bitrate, stop_drives, drive_speed):
        self.simulated_nodes = tuple(simulated_nodes) if simulated_nodes is not None else None
        self.redirect_open = redirect_open
        self.bitrate, self.stop_drives, self.drive_speed = bitrate, stop_drives, float(drive_speed)
        self.source = ""
        self.commands: list = []

    def set_source(self, source: str) -> None:
        from canopen.script import CommandParser

        p = CommandParser(None)
        p.set_source(source)
        p.compile()
        self.set_compiled(p.source, p.commands)

    def set_compiled(self, source: str, commands) -> None:
        self.source, self.commands = source, list(commands)


class WorkerServer:
    """The child's CanOpenServer as the studio sees it: its state (``is_open``, ``interface``,
    ``channel``, ``bitrate``) and its frames (``add_listener``: called from :meth:`ScriptWorker.pump`)."""

    def __init__(self):
        self.is_open = False
        self.interface = self.channel = self.bitrate = None
        self.listeners: list[Callable] = []

    def add_listener(self, callback) -> None:
        self.listeners.append(callback)

    def remove_listener(self, callback) -> None:
        if callback in self.listeners:
            self.listeners.remove(callback)

    def close(self) -> None:
        """Nothing here: the child's bus is closed by the child (``ScriptWorker.close``)."""


class WorkerDrives(RemoteNodes):
    """The simulated drives in the worker, used like a SimulatedRobot: ``robot[n]`` (attributes
    read from the child on access), iteration, ``rows()`` (the panel's rows the child last sent:
    no request), ``pid``, ``is_alive()``."""

    def __init__(self, worker: "ScriptWorker", nodes):
        self._worker, self.nodes = worker, tuple(nodes)
        self.row_cache: list[tuple] = []

    @property
    def pid(self):
        return self._worker.pid

    def is_alive(self) -> bool:
        return self._worker.is_alive() and self._worker.simulated_robot is self

    def _ask(self, *msg, timeout: float = 30.0):
        return self._worker._ask(*msg, timeout=timeout)

    def rows(self, timeout: float = 1.0) -> list[tuple]:
        return list(self.row_cache)



class ScriptWorker:
    """A ScriptSession in a worker process, used as one (see the module docstring).

    ``on_event(kind, data)`` is called from :meth:`pump` (the caller's thread) with ``steps``
    (a list of :class:`canopen.script_runner.ScriptEvent`, in order), ``live-started`` (None),
    ``live-pose`` (``(pose, deviation)``), ``telemetry`` (a list of ``(t, node, demand position,
    actual position, demand velocity, actual velocity)``) and ``finished`` (a RunOutcome)."""

    def __init__(self, robot=None, path=None, *, on_event: Callable[[str, object], None] | None = None,
                 live_period_ms: int = 25, channel_prefix: str = "mrs-script", drives_in_child: bool = False,
                 start_timeout: float = 120.0):
        self.robot, self.path = robot, path
        self.on_event = on_event
        self.live_period_ms = int(live_period_ms)
        self.channel_prefix = channel_prefix
        #: (kept for ScriptSession's callers: the simulated drives are in the worker process already)
        self.drives_in_child = bool(drives_in_child)
        self.start_timeout = float(start_timeout)
        self.server: WorkerServer | None = None
        self.simulated_robot: WorkerDrives | None = None
        self.sim_nodes: tuple[int, ...] = ()
        self.sim_bus = None
        self.outcome = None
        self.live_nodes: list[int] = []
        self.live_track: list = []
        self.live_counts: list | None = None
        self.live_deviation = float("nan")
        self.live_deviation_max = 0.0
        self._live = False
        self._running = False
        self._state: dict = {}
        self._proc = None
        self._conn = None
        self._ready = False
        self._seq = 0
        self._backlog: collections.deque = collections.deque()
        self._poses = 0

    # ------------------------------------------------------------------ the child
    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def is_alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def prestart(self) -> "ScriptWorker":
        """Start the child now (its interpreter and imports take a second or two) without waiting
        for it: the first run then does not wait on the GUI thread."""
        if not self.is_alive():
            self._spawn()
        return self

    def _spawn(self) -> None:
        from .processes import spawn_context, start_without_main

        self._discard()
        ctx = spawn_context()
        mine, theirs = ctx.Pipe()
        proc = ctx.Process(target=_child, args=(theirs, self.channel_prefix, self.live_period_ms),
                           name="mrs-script-run", daemon=True)
        start_without_main(proc)
        theirs.close()
        self._proc, self._conn, self._ready = proc, mine, False
        self._started_at = clock.monotonic()
        self._state = {}
        self.server = self.server or WorkerServer()

    def _discard(self) -> None:
        """Forget a child that is gone (its pipe closed)."""
        if self._conn is not None:
            try:
                self._conn.close()
            except OSError:
                pass
        self._proc, self._conn, self._ready = None, None, False
        self._backlog.clear()
        if self.simulated_robot is not None:
            self.simulated_robot = None
        if self.server is not None:
            self.server.is_open = False

    def _send(self, *msg) -> None:
        if self._conn is None:
            raise WorkerGone("the run's worker process has ended")
        try:
            self._conn.send(msg)
        except (OSError, ValueError):
            raise WorkerGone("the run's worker process has ended") from None

    def _recv(self, timeout: float):
        """One message from the child within ``timeout`` s, or None; WorkerGone if it ended."""
        conn = self._conn
        if conn is None:
            raise WorkerGone("the run's worker process has ended")
        try:
            if not conn.poll(timeout):
                if self._proc is not None and not self._proc.is_alive() and not conn.poll(0):
                    raise WorkerGone(self._death())
                return None
            return conn.recv()
        except (EOFError, OSError):
            raise WorkerGone(self._death()) from None

    def _death(self) -> str:
        proc = self._proc
        code = None
        if proc is not None:
            proc.join(1.0)
            code = proc.exitcode
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        return f"the run's worker process ended ({how})"

    # ------------------------------------------------------------------ the stream
    def pump(self, max_messages: int = 200) -> int:
        """Read what the child sent and pass it on (``on_event``); returns how many live poses
        arrived.  Never blocks.  A child that died fails the run (``finished``)."""
        self._poses = 0
        n = 0
        while self._backlog and n < max_messages:
            self._handle(self._backlog.popleft())
            n += 1
        while self._conn is not None and n < max_messages:
            try:
                msg = self._recv(0)
            except WorkerGone as e:
                self._gone(str(e))
                break
            if msg is None:
                break
            self._handle(msg)
            n += 1
        return self._poses

    def _gone(self, message: str) -> None:
        running = self._running
        self._discard()
        if running:
            from .script_session import RunOutcome

            self._running = False
            self._live = False
            self.outcome = RunOutcome("failed", None, f"{message}: the run is lost; the drives it drove are "
                                      "stopped by their own heartbeat or guarding only", None, [], False)
            self._emit("finished", self.outcome)

    def _emit(self, kind, data) -> None:
        if self.on_event is not None:
            self.on_event(kind, data)

    def _handle(self, msg) -> None:
        kind = msg[0]
        if kind == "ready":
            self._ready = True
            return
        if kind == "failed":
            self._gone(f"the run's worker process failed: {msg[1]}")
            return
        if kind == "answer":
            return          # a late answer to a request that timed out
        if kind != "batch":
            return
        batch = msg[1]
        st = batch.get("state")
        if st is not None:
            self._apply_state(st)
        frames = batch.get("frames")
        if frames and self.server is not None:
            for cb in list(self.server.listeners):
                for f in frames:
                    cb(f)
        rows = batch.get("rows")
        if rows is not None and self.simulated_robot is not None:
            self.simulated_robot.row_cache = rows
        samples = batch.get("telemetry")
        if samples:
            self._emit("telemetry", samples)
        steps: list = []
        for kind, data in batch.get("events", ()):
            if kind == "step":
                steps.append(data)
                continue
            if steps:
                self._emit("steps", steps)
                steps = []
            if kind == "live-started":
                self.live_track, self.live_counts = [], None
                self.live_deviation, self.live_deviation_max = float("nan"), 0.0
                self._emit("live-started", None)
            elif kind == "live-pose":
                pose, dev, counts, length, dev_max = data
                del self.live_track[max(0, length - 1):]
                self.live_track.append(pose)
                self.live_counts, self.live_deviation, self.live_deviation_max = counts, dev, dev_max
                self._poses += 1
                self._emit("live-pose", (pose, dev))
            elif kind == "finished":
                self._running = False
                self.outcome = data
                self._emit("finished", data)
        if steps:
            self._emit("steps", steps)

    def _apply_state(self, st: dict) -> None:
        self._state = st
        srv = self.server
        if srv is not None:
            srv.is_open, srv.interface, srv.channel, srv.bitrate = (st["is_open"], st["interface"], st["channel"],
                                                                   st["bitrate"])
        nodes = st["sim_nodes"]
        self.sim_bus = st["sim_bus"]
        if nodes is None:
            self.simulated_robot = None
        elif self.simulated_robot is None or self.simulated_robot.nodes != tuple(nodes):
            self.simulated_robot = WorkerDrives(self, nodes)
        self.sim_nodes = tuple(nodes or ())

    def _ask(self, *msg, timeout: float = 30.0):
        """One request to the child, its answer within ``timeout`` s (else WorkerGone); what
        else the child sends meanwhile is kept for the next :meth:`pump`."""
        if self._conn is None or not self.is_alive():
            raise WorkerGone("the run's worker process has ended")
        self._seq += 1
        seq = self._seq
        self._send("ask", seq, msg)
        end = clock.monotonic() + timeout
        while True:
            left = end - clock.monotonic()
            if left <= 0:
                raise WorkerGone("the run's worker process does not answer")
            got = self._recv(min(left, 0.5))
            if got is None:
                continue
            if got[0] == "answer" and got[1] == seq:
                _, _, kind, value = got
                if kind == "ok":
                    return value
                raise AttributeError(value)
            self._backlog.append(got)

    # ------------------------------------------------------------------ as a ScriptSession
    def open_server(self) -> WorkerServer:
        if self.server is None:
            self.server = WorkerServer()
        if not self.is_alive():
            self._spawn()
        return self.server

    def on_simulated_bus(self) -> bool:
        return bool(self._state.get("on_sim_bus")) and self.is_alive()

    def parser(self, *, simulated_nodes=None, redirect_open=None, bitrate=None, stop_drives: bool = True,
               drive_speed: float = 1.0) -> RunSpec:
        return RunSpec(simulated_nodes, redirect_open, bitrate, stop_drives, drive_speed)

    def simulate(self, nodes, speed: float = 1.0) -> None:
        """Simulated drives in the child (as ``ScriptSession.simulate``; a run's parser does it too)."""
        self.open_server()
        self._send("simulate", tuple(int(n) for n in nodes), float(speed))

    def stop_simulation(self) -> None:
        if self._conn is not None:
            try:
                self._send("stop-simulation")
            except WorkerGone:
                pass

    def disconnect(self) -> None:
        """Close the child's bus (between runs)."""
        if self._conn is not None:
            try:
                self._send("disconnect")
            except WorkerGone:
                pass

    def drive_nodes(self) -> list[int]:
        return [d.node for d in self.robot.drives] if self.robot is not None else []

    def is_running(self) -> bool:
        return self._running

    def start(self, parser: RunSpec, *, single_command=None, prelude=(), live: bool = True) -> None:
        """Start the run in the child (a fresh child if the last one died); the events then come
        from :meth:`pump`."""
        from .script_session import live_nodes_for

        if self._running:
            raise RuntimeError("a script is already running")
        self.pump()
        if not self.is_alive():
            self._spawn()
        self.outcome = None
        nodes = live_nodes_for(self.drive_nodes(), parser.commands, parser.simulated_nodes) \
            if single_command is None and live else []
        self._live = bool(nodes)
        if self._live:
            self.live_nodes = nodes
            self.live_track, self.live_counts = [], None
            self.live_deviation, self.live_deviation_max = float("nan"), 0.0
        spec = {"robot": self.robot, "path": self.path, "simulated_nodes": parser.simulated_nodes,
                "redirect_open": parser.redirect_open, "bitrate": parser.bitrate,
                "stop_drives": parser.stop_drives, "drive_speed": parser.drive_speed, "source": parser.source,
                "single_command": single_command, "prelude": list(prelude), "live": live}
        self._running = True
        try:
            self._send("run", spec)
        except WorkerGone as e:
            self._gone(str(e))

    def stop(self) -> None:
        """Cancel the run in the child: its runner quick-stops the drives it set moving."""
        if self._running and self._conn is not None:
            try:
                self._send("stop")
            except WorkerGone as e:
                self._gone(str(e))

    def wait(self, timeout: float | None = None) -> bool:
        """Pump until the run has finished (True) or ``timeout`` s have passed (False)."""
        end = None if timeout is None else clock.monotonic() + timeout
        while self._running:
            left = None if end is None else end - clock.monotonic()
            if left is not None and left <= 0:
                return False
            try:
                msg = self._recv(0.05 if left is None else min(0.05, left))
            except WorkerGone as e:
                self._gone(str(e))
                break
            if msg is not None:
                self._backlog.append(msg)
            self.pump()
        return True

    def live_active(self) -> bool:
        return self._live

    def stop_live(self, timeout: float = 2.0) -> None:
        """(The child stops sampling at the run's end.)"""

    def poll_live(self) -> int:
        return self.pump()

    def end_live(self) -> None:
        self.pump()
        self._live = False

    def close(self, wait: float = 10.0) -> None:
        """Stop the run (the child quick-stops its drives), the bus and the simulated drives, and
        end the child (killed if it has not ended within ``wait`` s)."""
        proc = self._proc
        if proc is None:
            return
        try:
            if self._running:
                self._send("stop")
            self._send("close")
        except WorkerGone:
            pass
        # keep reading (and dropping) what it still sends: a child blocked on a full pipe would
        # not see "close", nor quick-stop its drives, before it is killed
        end = clock.monotonic() + wait
        conn = self._conn
        while proc.is_alive() and clock.monotonic() < end:
            try:
                if conn is not None and conn.poll(0.05):
                    conn.recv()
                elif conn is None:
                    proc.join(0.05)
            except (EOFError, OSError):
                conn = None
        if proc.is_alive():
            proc.kill()
            proc.join(wait)
        self._running = self._live = False
        self._discard()
