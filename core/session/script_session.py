"""``ScriptSession``: one run of a CANopen script with everything around it, Qt-free.

It owns what both ``mrs script run`` (``core.cli.script``) and the studio's Command editor
(``app.command_editor``) used to build each by itself:

- the :class:`canopen.CanOpenServer` (created on first use, closed by :meth:`close`);
- the simulated robot (:class:`canopen.devices.SimulatedRobot`, CiA 402 drives on a virtual
  channel of its own) when the run is on simulated drives;
- the run itself, in a worker thread (:meth:`start`) or in the calling thread with Ctrl+C
  cancelling it (:meth:`run`); a cancelled or failing run quick-stops every drive it set moving
  (``CommandParser(stop_drives=True)``, ``canopen.script_runner``);
- the live pose while the run moves the robot's drives (:class:`core.drive.live_pose.PositionSampler`
  over the simulated drives or over their TPDOs on a bus) turned into poses and their distance
  from the planned path;
- the odometry after the run (the robot's pose from the drives' positions the script read).

Events go out through one callback ``on_event(kind, data)``, called from the worker thread
for ``step`` (a :class:`canopen.script_runner.ScriptEvent`) and ``finished`` (a
:class:`RunOutcome`), and from the thread that calls :meth:`poll_live` for ``live-started``
(None) and ``live-pose`` (``(pose, deviation)``).  The Command editor forwards them to Qt
signals (``app.command_editor.runner``); the CLI prints them.  An error while computing the
odometry is not hidden: the outcome's ``odometry_error`` says what failed.
"""
from __future__ import annotations

import itertools
import math
import os
import threading
from dataclasses import dataclass, field
from typing import Callable

_channels = itertools.count(1)


class ScriptFileError(Exception):
    """A script file that cannot be read as a script: ``line`` (None: the whole file) and
    ``message``; ``unreadable``: the operating system refused it (``message`` is its reason)."""

    def __init__(self, line: int | None, message: str, unreadable: bool = False):
        super().__init__(message)
        self.line, self.message, self.unreadable = line, message, unreadable


def read_script(path) -> str:
    """A script file's text, read as the compiler takes it (UTF-8, a BOM dropped), never more
    bytes than the compiler would look at; :class:`ScriptFileError` if it cannot be."""
    from canopen.script import MAX_SCRIPT_CHARS

    from core.world.storage import PathRefused, read_input

    limit = 4 * MAX_SCRIPT_CHARS          # UTF-8: at most 4 bytes a character
    try:  # the one input rule: a regular file (a FIFO would block, /dev/zero never end), bounded
        data = read_input(path, limit, "script")
    except PathRefused as e:
        if "larger than" in str(e):
            raise ScriptFileError(None, f"the script is larger than {limit // (1024 * 1024)} MiB; "
                                        f"split it into smaller scripts") from None
        raise ScriptFileError(None, str(e)) from None
    except OSError as e:
        raise ScriptFileError(None, str(e.strerror or e), unreadable=True) from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ScriptFileError(data[:e.start].count(b"\n") + 1, "not UTF-8 text") from None


@dataclass
class RunOutcome:
    status: str                 # "completed", "cancelled" or "failed"
    line: int | None = None     # the failing (or cancelled) line
    message: str = ""
    run: object = None          # canopen.script.ScriptRun (None when the step failed)
    results: list = None        # the step results (also for a failed run)
    single: bool = False        # a DoCommand line, not the editor's script
    stopped: list = field(default_factory=list)        # drives a quick stop was sent to
    stop_failures: list = field(default_factory=list)  # (node, why) of drives that could not be stopped
    #: after a completed run of a generated script: the robot's poses from the drives' positions
    odometry: list | None = None
    odometry_path: object = None  # the same as a core.world.model.Path
    final_error: float | None = None  # the last odometry pose's distance from the goal [m]
    goal: object = None         # the pose it should have reached
    odometry_error: str = ""    # why the odometry could not be computed ("" if it could, or was not asked)


class ScriptSession:
    """Server, simulated robot, live pose and odometry around script runs.

    ``robot`` (a ``core.world.model.Robot``) and ``path`` (its planned ``Path``, or None) give
    the live pose and the odometry; without a robot with drives there is neither.
    ``on_event(kind, data)``: see the module docstring.  ``live_period_ms``: how often the
    drives' positions are sampled during a run.  ``drives_in_child``: simulated drives run in a
    child process (:class:`core.session.drives_process.DrivesProcess`; the Command editor's
    ``run_mode="child"``, docs/command-editor.md) and are reached over loopback, else in threads
    of this process.  The studio runs a whole ScriptSession in a worker process instead
    (:class:`core.session.script_worker.ScriptWorker`, its default)."""

    def __init__(self, robot=None, path=None, *, on_event: Callable[[str, object], None] | None = None,
                 live_period_ms: int = 25, channel_prefix: str = "mrs-script", drives_in_child: bool = False):
        self.robot = robot
        self.path = path
        self.on_event = on_event
        self.live_period_ms = int(live_period_ms)
        self.channel_prefix = channel_prefix
        self.server = None              # canopen.CanOpenServer, created on first use
        self.simulated_robot = None     # canopen.devices.SimulatedRobot (or a DrivesProcess) while simulated drives are used
        self.sim_channel: str | None = None
        #: the simulated drives in a child process (core.session.drives_process), not in this one
        self.drives_in_child = bool(drives_in_child)
        self.sim_bus: tuple[str, str] | None = None     # (interface, channel) of the simulated drives
        self.sim_nodes: tuple[int, ...] = ()
        self.sim_speed: float = 1.0
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()
        self._done = threading.Event()
        self.outcome: RunOutcome | None = None
        # the live pose
        self._sampler = None
        self.live_nodes: list[int] = []
        self.live_track: list = []      # poses from the drives while the run moves them
        self.live_counts: list | None = None  # the drives' positions of the last live pose [counts]
        self.live_deviation = float("nan")
        self.live_deviation_max = 0.0
        # the drives' positions the script itself read (SdoRead NODE 0x6064, after each motion of a
        # generated script): exact anchors for the live pose (see _take_counts)
        self._anchor_lock = threading.Lock()
        self._reads: dict[int, list[int]] = {}
        self._anchors: list[tuple[list, object]] = []   # (counts, pose), from the homed start on
        self._anchored_reads = 0                          # read groups taken into account

    # ------------------------------------------------------------------ events
    def _emit(self, kind: str, data=None) -> None:
        if self.on_event is not None:
            self.on_event(kind, data)

    # ------------------------------------------------------------------ the bus and the drives
    def open_server(self):
        """The session's CanOpenServer (created on the first call)."""
        if self.server is None:
            from canopen import CanOpenServer

            self.server = CanOpenServer()
        return self.server

    def simulate(self, nodes, speed: float = 1.0) -> str:
        """Simulated CiA 402 drives with these node ids on a virtual channel of their own (the
        same robot again if the nodes and ``speed`` did not change); returns the channel.
        ``speed``: the fraction of the demanded profile velocity the drives reach (a real drive
        limited by its own 607Fh, current limit or following error)."""
        nodes = tuple(int(n) for n in nodes)
        if self.simulated_robot is not None and (self.sim_nodes != nodes or self.sim_speed != speed):
            self.stop_simulation()
        if self.simulated_robot is not None and not self._simulation_alive():
            self.stop_simulation()                      # its process died (or the option changed): a fresh one
        if self.simulated_robot is None:
            if self.drives_in_child:
                from .drives_process import DrivesProcess

                self.simulated_robot = DrivesProcess(nodes, speed).start()
                self.sim_bus = self.simulated_robot.bus
                self.sim_channel = self.sim_bus[1]
            else:
                from canopen.devices import SimulatedRobot

                self.sim_channel = f"{self.channel_prefix}-{os.getpid()}-{next(_channels)}"
                self.simulated_robot = SimulatedRobot(nodes, interface="virtual", channel=self.sim_channel,
                                                      speed=speed).start()
                self.sim_bus = ("virtual", self.sim_channel)
            self.sim_nodes, self.sim_speed = nodes, speed
        return self.sim_channel

    def _simulation_alive(self) -> bool:
        """The simulated robot is still usable: where ``drives_in_child`` wants it, its process alive."""
        alive = getattr(self.simulated_robot, "is_alive", None)
        if (alive is not None) != self.drives_in_child:
            return False
        return alive is None or alive()

    def stop_simulation(self) -> None:
        if self.simulated_robot is not None:
            robot, self.simulated_robot = self.simulated_robot, None
            if hasattr(robot, "is_alive") and self.on_bus(self.sim_bus):   # a DrivesProcess
                self.server.close()          # its bus (a connection to the child) goes with the drives
            robot.stop()
            self.sim_bus = None

    def on_bus(self, bus) -> bool:
        """Is the server open on ``bus`` (``(interface, channel)``)?"""
        server = self.server
        if bus is None or server is None or not server.is_open:
            return False
        return server.interface == bus[0] and bus[1] in str(server.channel)

    def on_simulated_bus(self) -> bool:
        """Is the server open on the simulated robot's virtual bus?"""
        return self.simulated_robot is not None and self.on_bus(self.sim_bus)

    def parser(self, *, simulated_nodes=None, redirect_open: tuple[str, object] | None = None,
               bitrate: int | None = None, stop_drives: bool = True, drive_speed: float = 1.0):
        """A CommandParser on the session's server: with ``simulated_nodes`` every Open goes to
        the simulated drives (which are started), with ``redirect_open`` to that bus, else to
        the bus the script names (the simulated drives are then stopped)."""
        from canopen.script import CommandParser

        server = self.open_server()
        if simulated_nodes is not None:
            self.simulate(simulated_nodes, drive_speed)
            return CommandParser(server, redirect_open=self.sim_bus, stop_drives=stop_drives)
        self.stop_simulation()
        return CommandParser(server, redirect_open=redirect_open, bitrate=bitrate, stop_drives=stop_drives)

    # ------------------------------------------------------------------ running
    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, parser, *, single_command=None, prelude=(), live: bool = True) -> None:
        """Run ``parser``'s compiled script (or ``single_command``, a Command or its text, as a
        DoCommand after the ``prelude`` commands) in a worker thread.  ``step`` events come
        from that thread, then one ``finished`` event with the :class:`RunOutcome`.  ``live``:
        sample the drives' positions when the script moves the robot's drives."""
        if self.is_running():
            raise RuntimeError("a script is already running")
        self._cancel = threading.Event()
        self.outcome = None
        if single_command is None and live:
            self._start_live(parser)
        cancel = self._cancel
        done = self._done = threading.Event()

        def work():
            try:
                outcome = self._execute(parser, single_command, prelude, cancel)
                # the sampler's last reading (the drives' positions at the end) is taken here,
                # before "finished": the GUI thread's end_live() then only collects it.  Stopped
                # from the GUI thread with a short join, a loaded machine lost that reading
                self.stop_live(timeout=60.0)
                self.outcome = outcome
                self._emit("finished", outcome)
            finally:
                done.set()

        self._thread = threading.Thread(target=work, name="script-session-run", daemon=True)
        self._thread.start()

    def run(self, parser, *, on_interrupt: Callable[[], None] | None = None) -> RunOutcome:
        """Run ``parser``'s script in a worker thread and wait for it in this one: Ctrl+C here
        (KeyboardInterrupt) cancels the run, which then quick-stops the drives (``on_interrupt``
        is called first, e.g. to say so).  Returns the outcome (also sent as ``finished``)."""
        # Ctrl+C must stop a robot whatever the parent did: a process started in the background of
        # a non-interactive shell inherits SIGINT *ignored*, and Python then installs no
        # KeyboardInterrupt handler (the run went on after Ctrl+C); SIGTERM (kill, a service
        # manager) stops it the same way
        restore = _interrupt_on_signals()
        try:
            self.start(parser, live=False)
            done = self._done
            # an Event, not Thread.join: a join interrupted by KeyboardInterrupt may return early
            # the next time
            try:
                done.wait()
            except KeyboardInterrupt:
                if on_interrupt is not None:
                    on_interrupt()
                self.stop()
                done.wait()
        finally:
            restore()
        return self.outcome

    def _execute(self, parser, single_command, prelude, cancel) -> RunOutcome:
        from canopen.script import ScriptError

        single = single_command is not None
        try:
            if single:
                for pre in prelude:
                    r = parser.do_command(pre, cancel=cancel)
                    if not r.ok:
                        raise ScriptError(1, f"{pre}: {r.message}")
                r = parser.do_command(single_command, cancel=cancel)
                return RunOutcome("completed" if r.ok else "cancelled", 1, r.message, None, [r], True)
            run = parser.execute(progress=self._on_step, cancel=cancel)
            last = run.results[-1].line if run.results else None
            outcome = RunOutcome("cancelled" if run.cancelled else "completed", last, "", run, run.results,
                                 stopped=list(run.stopped), stop_failures=list(run.stop_failures))
            if outcome.status == "completed":
                self._odometry(outcome)
            return outcome
        except ScriptError as e:
            return RunOutcome("failed", e.line, e.message, None, list(e.results), single,
                              stopped=list(e.stopped), stop_failures=list(e.stop_failures))
        except Exception as e:  # never lose a run without a word
            return RunOutcome("failed", None, f"{type(e).__name__}: {e}", None, [], single)

    def stop(self) -> None:
        """Cancel the run (between steps and inside waits); the runner then quick-stops the
        drives it set moving (unless the parser was made with ``stop_drives=False``)."""
        self._cancel.set()

    def wait(self, timeout: float | None = None) -> bool:
        t = self._thread
        if t is None:
            return True
        t.join(timeout)
        return not t.is_alive()

    def close(self, wait: float = 10.0) -> None:
        """Stop the run (waiting up to ``wait`` seconds for its quick stop), the live pose, the
        bus and the simulated drives."""
        self.stop_live()
        if self.is_running():
            self.stop()
            self.wait(wait)
        if self.server is not None:
            self.server.close()
        self.stop_simulation()

    # ------------------------------------------------------------------ the live pose
    def drive_nodes(self) -> list[int]:
        return [d.node for d in self.robot.drives] if self.robot is not None else []

    def _start_live(self, parser) -> None:
        """Sample the drives' positions during a run that moves them (a compiled command that
        sets a drive moving, ``Command.moves_axis``): the simulated robot's drives directly, on
        a bus their TPDOs (core.drive.live_pose.BusPositions sets them up once the script has
        opened the bus)."""
        self.stop_live()
        self.live_track = []
        self.live_counts = None
        self.live_deviation = float("nan")
        redirect = getattr(parser, "redirect_open", None)
        simulated = self.simulated_robot is not None and redirect == self.sim_bus
        nodes = live_nodes_for(self.drive_nodes(), parser.commands, self.sim_nodes if simulated else None)
        if not nodes:
            return
        from core.drive.live_pose import BusPositions, PositionSampler

        if simulated:
            robot = self.simulated_robot
            self._sampler = PositionSampler(lambda: robot.positions(nodes), self.live_period_ms)
        else:
            feed = BusPositions(self.open_server(), nodes, period_ms=self.live_period_ms)
            self._sampler = PositionSampler(feed.latest, self.live_period_ms, source=feed)
        self.live_nodes = nodes
        self.live_deviation_max = 0.0
        with self._anchor_lock:
            self._reads = {n: [] for n in nodes}
            self._anchors = []
            self._anchored_reads = 0
        self._emit("live-started", None)
        self._sampler.start()

    def live_active(self) -> bool:
        return self._sampler is not None

    def stop_live(self, timeout: float = 2.0) -> None:
        """Stop sampling (the samples taken stay for :meth:`poll_live`); waits up to ``timeout``
        seconds for the sampler's last reading."""
        if self._sampler is not None:
            self._sampler.stop(timeout)

    def poll_live(self) -> int:
        """Turn every sample taken since the last call into a pose (``live-pose`` events, from
        the calling thread); returns how many poses were added."""
        sampler = self._sampler
        if sampler is None:
            return 0
        n = 0
        for counts in sampler.take():
            n += self._take_counts(counts)
        return n

    def end_live(self) -> None:
        """After the run: stop sampling, take the last samples, forget the sampler."""
        if self._sampler is not None:
            self.stop_live()
            self.poll_live()
            self._sampler = None

    def _start_pose(self):
        path = self.path
        return path.configurations[0] if path is not None and path.configurations else self.robot.start

    def _on_step(self, ev) -> None:
        """A step event of the run (worker thread): note the drives' positions the script read,
        then pass the event on."""
        cmd = getattr(ev, "command", None)
        if (ev.kind == "ok" and cmd is not None and cmd.name == "SdoRead" and ev.value is not None
                and len(cmd.args) > 1 and cmd.args[1] == 0x6064):
            self._note_position(cmd.args[0], ev.value)
        self._emit("step", ev)

    def _note_position(self, node: int, value) -> None:
        """One drive's position read by the script.  Once every drive has been read once more, the
        counts of that moment are an anchor: its pose is chained from the previous anchor, as the
        odometry after the run does (exact when the reads are the motions' ends, as in a
        generated script); the anchors start at the homed start (every drive at 0)."""
        from core.drive.drives import pose_from_counts

        with self._anchor_lock:
            reads = self._reads.get(node)
            if reads is None:
                return
            reads.append(int(value))
            k = min(len(v) for v in self._reads.values())
            while k > self._anchored_reads:
                counts = [self._reads[n][self._anchored_reads] for n in self.live_nodes]
                self._anchored_reads += 1
                if self._anchors:
                    before, pose = self._anchors[-1]
                    self._anchors.append((counts, pose_from_counts(self.robot, pose, before, counts)))
                elif all(c == 0 for c in counts):
                    self._anchors.append((counts, self._start_pose()))

    def _take_counts(self, counts: list) -> int:
        from core.drive.drives import pose_from_counts
        from core.drive.playback import distance_to_path

        added = 0
        if all(c == 0 for c in counts):          # every drive homed at the start pose
            self.live_track = [self._start_pose()]
            self.live_counts = counts
            added = 1
        elif self.live_counts is not None and counts != self.live_counts:
            # from the newest anchor (the drives' positions the script read at a motion's end)
            # when there is one: the wheels move in proportion within a motion, so the pose is
            # exact however far apart the samples are (a loaded machine); chained from sample to
            # sample, a gap across a motion's end made an error that added up
            with self._anchor_lock:
                anchor = self._anchors[-1] if self._anchors else None
            if anchor is not None:
                p = pose_from_counts(self.robot, anchor[1], anchor[0], counts)
            else:
                p = pose_from_counts(self.robot, self.live_track[-1], self.live_counts, counts)
            self.live_track.append(p)
            self.live_counts = counts
            added = 1
        if self.live_track:
            p = self.live_track[-1]
            dev = distance_to_path(self.path, p.x, p.y)
            if dev == dev:  # not NaN: there is a planned path
                self.live_deviation_max = max(self.live_deviation_max, dev)
            self.live_deviation = dev
            self._emit("live-pose", (p, dev))
        return added

    # ------------------------------------------------------------------ odometry
    def _odometry(self, outcome: RunOutcome) -> None:
        """After a completed run of a generated script: the robot's pose from the drives' actual
        positions the script read (``SdoRead NODE 0x6064``).  A script that read none has no
        odometry (not an error); a failure while computing it is reported in the outcome."""
        nodes = self.drive_nodes()
        if not nodes:
            return
        from core.drive.drives import odometry, odometry_path, positions_from_run

        try:
            samples = positions_from_run(outcome.run, nodes)
            if len(samples) < 2:
                return
            start = self._start_pose()
            outcome.odometry = odometry(self.robot, start, samples)
            outcome.odometry_path = odometry_path(self.robot, start, samples)
        except Exception as e:  # shown by the caller, never swallowed
            outcome.odometry, outcome.odometry_path = None, None
            outcome.odometry_error = f"the pose from the drives could not be computed: {type(e).__name__}: {e}"
            return
        p = outcome.odometry[-1]
        g = self.path.configurations[-1] if self.path is not None and self.path.configurations else self.robot.goal
        outcome.goal = g
        outcome.final_error = math.hypot(p.x - g.x, p.y - g.y)


__all__ = ["RunOutcome", "ScriptFileError", "ScriptSession", "live_nodes_for", "read_script"]


def live_nodes_for(nodes, commands, simulated_nodes=None) -> list[int]:
    """The drives whose live pose a run samples (none: no live pose): the robot's drive
    ``nodes`` when the compiled ``commands`` set a drive moving (``Command.moves_axis``) and,
    on simulated drives (``simulated_nodes``), all of them are simulated.  One rule for the
    run in this process and in the worker (``core.session.script_worker``)."""
    nodes = list(nodes)
    if not nodes or not any(c.moves_axis for c in commands):
        return []
    if simulated_nodes is not None and not set(nodes) <= set(simulated_nodes):
        return []
    return nodes


def _interrupt_on_signals():
    """SIGINT and SIGTERM raise KeyboardInterrupt in the main thread (whatever handler was
    inherited); returns the function that puts the earlier handlers back.  Off the main thread
    (the studio's worker) it does nothing."""
    import signal

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, interrupt)
        except (ValueError, OSError):  # pragma: no cover - not the main thread / no such signal
            pass

    def restore():
        for sig, handler in old.items():
            try:
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
            except (ValueError, OSError):  # pragma: no cover
                pass
    return restore
