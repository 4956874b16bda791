"""The runner of CANopen scripts: the thesis's *CommandParser*.

It compiles a source with :func:`canopen.script_table.compile_script` and runs the compiled
commands through the table's executors.  Every progress event (:class:`ScriptEvent`) and every
step result (:class:`StepResult`) carries its compiled :class:`~canopen.script_table.Command`
(``.name``, ``.args``, ``.spec``), so no caller has to parse the script text again.

Stopping a run stops the robot: when a run ends early -- cancelled, a failing step, or an
exception out of the caller's ``progress`` (Ctrl+C) -- every drive the run commanded to move
(:attr:`Command.moves_axis <canopen.script_table.Command.moves_axis>`: a target or controlword
written by SDO or PDO, a CiA 402 motion command) gets a CiA 402 quick stop
(:meth:`canopen.cia402.Cia402Master.quick_stop`), unless the parser was made with
``stop_drives=False``.  A completed run leaves the drives as the script left them.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable

from . import cia402
from .errors import CanOpenError, CanOpenTimeoutError, NotConnectedError, SdoAbortError, SdoTimeoutError
from .script_lexer import MAX_SCRIPT_CHARS, split_lines, strip_comment
from .script_table import COMMANDS, Cancelled, Command, ScriptError, Step, compile_line, compile_script
from . import clock


@dataclass
class StepResult:
    line: int
    text: str
    ok: bool
    message: str
    value: object = None          # SdoRead: the value read
    elapsed: float = 0.0          # seconds
    command: Command | None = None   # the compiled command (no need to parse ``text`` again)


@dataclass
class ScriptEvent:
    """What ``execute(progress=...)`` reports: ``kind`` is ``start`` (before a step),
    ``ok`` / ``error`` (after it), ``cancelled``, or ``quick-stop`` (after a run that ended
    early: ``value`` is the list of drives a quick stop was sent to, ``message`` says so and
    names any drive that could not be reached)."""

    kind: str
    line: int
    index: int            # 0-based index of the command
    count: int            # number of commands
    text: str
    message: str = ""
    value: object = None
    command: Command | None = None   # the compiled command of the step


@dataclass
class ScriptRun:
    results: list[StepResult] = field(default_factory=list)
    completed: bool = False
    cancelled: bool = False
    elapsed: float = 0.0
    #: the drives a quick stop was sent to when the run ended early (see the module's docstring)
    stopped: list[int] = field(default_factory=list)
    #: ``(node, message)`` of the drives the quick stop could not reach
    stop_failures: list[tuple[int, str]] = field(default_factory=list)

    def values(self) -> list[tuple[int, object]]:
        """``(line, value)`` of every step that produced a value (SdoRead)."""
        return [(r.line, r.value) for r in self.results if r.value is not None]


class CommandParser:
    """Compile and run CANopen scripts through ``server`` (a CanOpenServer, or None to only compile).

    ``redirect_open=(interface, channel)`` makes every ``Open`` use that bus instead of the one
    the script names (``mrs script run --simulate-drives`` and the Command editor's
    "simulated robot" use a virtual bus on which simulated drives answer).

    ``stop_drives`` (default True): when a run ends early (cancelled, a failing step), send a
    quick stop to every drive the run commanded to move; False leaves them running
    (``mrs script run --leave-drives-running``).
    """

    def __init__(self, server=None, *, redirect_open: tuple[str, object] | None = None,
                 bitrate: int | None = None, stop_drives: bool = True):
        self.server = server
        self.redirect_open = redirect_open
        self.stop_drives = bool(stop_drives)
        #: bit rate for ``Open`` when no ``Init`` came before it (None: the interface's default)
        self.bitrate = bitrate
        self.source = ""
        self.lines: list[str] = []          # the source lines without comments
        self.commands: list[Command] = []
        self.errors: list[tuple[int, str]] = []
        self._compiled = False
        self._bitrate: int | None = bitrate  # from Init before Open

    # -- source and compile ------------------------------------------------------------------
    def set_source(self, text: str) -> None:
        """Prepare the source: comments are removed, line numbers kept."""
        self.source = text
        self.lines = ([] if len(text) > MAX_SCRIPT_CHARS
                      else [strip_comment(line) for _, line, _ in split_lines(text)])
        self.commands, self.errors, self._compiled = [], [], False

    def compile(self) -> list[tuple[int, str]]:
        """Check every line; return every error as ``(line, message)`` (empty when the script is
        good).  Nothing is sent."""
        self.commands, self.errors = compile_script(self.source)
        self._compiled = True
        return list(self.errors)

    def set_compiled(self, source: str, commands: list[Command]) -> None:
        """Take commands another parser compiled from ``source`` without compiling again
        (the Command editor compiles once, then runs on the parser of the chosen bus)."""
        self.set_source(source)
        self.commands, self.errors, self._compiled = list(commands), [], True

    # -- execute -----------------------------------------------------------------------------
    def execute(self, progress: Callable[[ScriptEvent], None] | None = None,
                cancel: threading.Event | None = None) -> ScriptRun:
        """Run the compiled commands in order.

        ``progress(event)`` is called before (``start``) and after (``ok``/``error``) every step
        from the calling thread.  ``cancel`` (a threading.Event) stops the run between steps and
        inside ``Sleep`` and the waits; the run then returns with ``cancelled=True``.
        A failing step raises :class:`ScriptError` naming its line (``error.results`` holds the
        steps before it).  A script with compile errors raises ScriptError for the first one.
        """
        if not self._compiled:
            self.compile()
        if self.errors:
            line, message = self.errors[0]
            more = f" (and {len(self.errors) - 1} more errors)" if len(self.errors) > 1 else ""
            raise ScriptError(line, message + more)
        cancel = cancel or threading.Event()
        self._bitrate = self.bitrate
        run = ScriptRun()
        t0 = clock.monotonic()
        count = len(self.commands)
        moved: dict[int, None] = {}          # the drives the run commanded to move, in order
        i, cmd = 0, None
        try:
            for i, cmd in enumerate(self.commands):
                if cancel.is_set():
                    run.cancelled = True
                    break
                if progress:
                    progress(ScriptEvent("start", cmd.line, i, count, cmd.text, command=cmd))
                if cmd.moves_axis:
                    moved[cmd.args[0]] = None     # before the step: a failing one may have started it
                start = clock.monotonic()
                try:
                    message, value = self._run(cmd, cancel)
                except Cancelled:
                    run.cancelled = True
                    if progress:
                        progress(ScriptEvent("cancelled", cmd.line, i, count, cmd.text, "cancelled", command=cmd))
                    break
                except ScriptError as e:
                    e.results = run.results
                    run.results.append(StepResult(cmd.line, cmd.text, False, e.message, None,
                                                  clock.monotonic() - start, cmd))
                    if progress:
                        progress(ScriptEvent("error", cmd.line, i, count, cmd.text, e.message, command=cmd))
                    raise
                result = StepResult(cmd.line, cmd.text, True, message, value, clock.monotonic() - start, cmd)
                run.results.append(result)
                if progress:
                    progress(ScriptEvent("ok", cmd.line, i, count, cmd.text, message, value, command=cmd))
            else:
                run.completed = True
        except BaseException as e:           # a failing step, or the caller's progress (Ctrl+C)
            # progress gets the quick-stop event only when it did not raise itself
            self._halt(run, list(moved), progress if isinstance(e, ScriptError) else None, cmd, i, count)
            if isinstance(e, ScriptError):
                e.stopped, e.stop_failures = run.stopped, run.stop_failures
            raise
        if run.cancelled:
            self._halt(run, list(moved), progress, cmd, i, count)
        run.elapsed = clock.monotonic() - t0
        return run

    def _halt(self, run: ScriptRun, nodes: list[int], progress, cmd, index: int, count: int) -> None:
        """A run ended early: quick-stop ``nodes`` (unless ``stop_drives`` is off)."""
        if not self.stop_drives or not nodes:
            return
        run.stopped, run.stop_failures = quick_stop_drives(self.server, nodes)
        if progress and cmd is not None:
            progress(ScriptEvent("quick-stop", cmd.line, index, count, cmd.text,
                                 quick_stop_message(run.stopped, run.stop_failures), list(run.stopped),
                                 command=cmd))

    def do_command(self, command: str | Command, cancel: threading.Event | None = None) -> StepResult:
        """The thesis's *DoCommand*: run one command at once — a compiled :class:`Command`, or
        text that is compiled first.  Raises ScriptError(line, message) if it does not compile
        or fails."""
        cmd = command if isinstance(command, Command) else compile_line(command, 1)
        if cmd is None:
            raise ScriptError(1, "no command given")
        start = clock.monotonic()
        try:
            message, value = self._run(cmd, cancel or threading.Event())
        except Cancelled:
            message = "cancelled"
            if self.stop_drives and cmd.moves_axis:
                message += "; " + quick_stop_message(*quick_stop_drives(self.server, [cmd.args[0]]))
            return StepResult(cmd.line, cmd.text, False, message, None, clock.monotonic() - start, cmd)
        except ScriptError as e:
            if self.stop_drives and cmd.moves_axis:
                e.stopped, e.stop_failures = quick_stop_drives(self.server, [cmd.args[0]])
            raise
        return StepResult(cmd.line, cmd.text, True, message, value, clock.monotonic() - start, cmd)

    # -- one step ----------------------------------------------------------------------------
    def _run(self, cmd: Command, cancel: threading.Event) -> tuple[str, object]:
        server = self.server
        if server is None:
            raise ScriptError(cmd.line, "no CAN server to run the script on")
        spec = COMMANDS[cmd.name]
        if spec.needs_bus and not server.is_open:
            raise ScriptError(cmd.line, "the CAN bus is not open: use Open INTERFACE:CHANNEL first")
        try:
            return spec.execute(Step(self, server, cancel, cmd.line), *cmd.args)
        except Cancelled:
            raise
        except ScriptError:
            raise
        except SdoAbortError as e:
            raise ScriptError(cmd.line, str(e)) from None
        except (SdoTimeoutError, CanOpenTimeoutError) as e:
            msg = str(e)
            raise ScriptError(cmd.line, (msg if "time-out" in msg else f"time-out: {msg}")
                              + bus_hint(server)) from None
        except NotConnectedError:
            raise ScriptError(cmd.line, "the CAN bus is not open: use Open INTERFACE:CHANNEL first") from None
        except CanOpenError as e:
            raise ScriptError(cmd.line, str(e) + (bus_hint(server, silence=False) if spec.needs_bus else "")) from None
        except Exception as e:  # never a traceback for a user's script
            raise ScriptError(cmd.line, f"{type(e).__name__}: {e}") from None


def quick_stop_drives(server, nodes) -> tuple[list[int], list[tuple[int, str]]]:
    """Send a CiA 402 quick stop (controlword 0x02 by SDO, :meth:`Cia402Master.quick_stop`) to
    every node of ``nodes``; return the nodes it reached and ``(node, message)`` for the others.
    Never raises: a drive that does not answer must not keep the others running."""
    stopped: list[int] = []
    failures: list[tuple[int, str]] = []
    for n in nodes:
        if server is None or not server.is_open:
            failures.append((n, "the CAN bus is not open"))
            continue
        try:
            cia402.Cia402Master(server, n).quick_stop()
        except Exception as e:  # every drive gets its chance, whatever one of them does
            failures.append((n, str(e) or type(e).__name__))
        else:
            stopped.append(n)
    return stopped, failures


def bus_hint(server, silence: bool = True) -> str:
    """Why nothing may have answered: the bus problem the network saw (a lost link, a failing
    read of an adapter that was unplugged, garbage from it), or that no frame at all has come
    since the bus was opened (a wrong bit rate, no drive powered, no termination)."""
    network = getattr(server, "network", None)
    if network is None:
        return ""
    problem = getattr(network, "bus_error", None)
    if problem:
        return f" (the bus reports: {problem})"
    if silence and getattr(network, "bus", None) is not None \
            and getattr(network, "frames_received", 1) == getattr(network, "frames_at_open", 0) \
            and getattr(network, "interface", None) != "virtual":
        return (f" (no frame at all has come from {network.interface}:{network.channel} since it was opened: "
                f"check the bit rate, the wiring and the termination)")
    return ""


def quick_stop_message(stopped: list[int], failures: list[tuple[int, str]]) -> str:
    parts = []
    if stopped:
        parts.append(f"quick stop sent to drive{'s' if len(stopped) > 1 else ''} {', '.join(map(str, stopped))}")
    for n, why in failures:
        parts.append(f"drive {n} NOT stopped: {why}")
    return "; ".join(parts)
