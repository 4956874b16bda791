"""Run a compiled script off the GUI thread; report every step through Qt signals."""
from __future__ import annotations

import threading
from dataclasses import dataclass

from PySide6.QtCore import QObject, Signal

from canopen.script import Command, CommandParser, ScriptError


@dataclass
class RunOutcome:
    status: str                 # "completed", "cancelled" or "failed"
    line: int | None = None     # the failing (or cancelled) line
    message: str = ""
    run: object = None          # canopen.script.ScriptRun (None when the step failed)
    results: list = None        # the step results (also for a failed run)
    single: bool = False        # a DoCommand line, not the editor's script


class ScriptRunner(QObject):
    """``start(parser)`` runs ``parser.execute`` in a thread.  ``step(ScriptEvent)`` and
    ``finished(RunOutcome)`` arrive on the GUI thread (queued: the runner lives there)."""

    step = Signal(object)
    finished = Signal(object)

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self._thread: threading.Thread | None = None
        self._cancel = threading.Event()

    def is_running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, parser: CommandParser, *, single_command: Command | str | None = None,
              prelude: list[str] | tuple[str, ...] = ()) -> None:
        """``single_command``: one compiled command (or its text) run as a DoCommand instead of
        the parser's script.  ``prelude``: commands run (as DoCommands) before it, e.g. the Open
        of the simulated robot's bus; a failing one ends the run with its message."""
        if self.is_running():
            raise RuntimeError("a script is already running")
        self._cancel = threading.Event()
        cancel = self._cancel

        def work():
            outcome: RunOutcome
            try:
                if single_command is not None:
                    for pre in prelude:
                        r = parser.do_command(pre, cancel=cancel)
                        if not r.ok:
                            raise ScriptError(1, f"{pre}: {r.message}")
                    r = parser.do_command(single_command, cancel=cancel)
                    outcome = RunOutcome("completed" if r.ok else "cancelled", 1, r.message, None, [r], True)
                else:
                    run = parser.execute(progress=self.step.emit, cancel=cancel)
                    last = run.results[-1].line if run.results else None
                    outcome = RunOutcome("cancelled" if run.cancelled else "completed", last,
                                         "", run, run.results)
            except ScriptError as e:
                outcome = RunOutcome("failed", e.line, e.message, None, list(e.results),
                                     single_command is not None)
            except Exception as e:  # never lose a run without a word
                outcome = RunOutcome("failed", None, f"{type(e).__name__}: {e}", None, [],
                                     single_command is not None)
            self.finished.emit(outcome)

        self._thread = threading.Thread(target=work, name="command-editor-run", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._cancel.set()

    def wait(self, timeout: float | None = None) -> bool:
        t = self._thread
        if t is None:
            return True
        t.join(timeout)
        return not t.is_alive()
