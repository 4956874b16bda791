"""The Command editor's Qt face of its run: a :class:`core.session.script_worker.ScriptWorker`
(the whole run in a worker process, the studio's default) or a
:class:`core.session.script_session.ScriptSession` in this process (``mode="thread"``, or
``"child"`` for the simulated drives alone in a child): their events as Qt signals on the GUI
thread."""
from __future__ import annotations

from PySide6.QtCore import QObject, QTimer, Signal

from core.session.script_session import RunOutcome, ScriptSession
from core.session.script_worker import ScriptWorker

#: where the run goes: ``worker`` (all of it in a worker process: the studio's default, see
#: docs/command-editor.md for the measurement), ``thread`` (in threads of the studio's process),
#: ``child`` (in threads, the simulated drives alone in a child process)
MODES = ("worker", "thread", "child")
DEFAULT_MODE = "worker"
#: how often the GUI thread reads the worker's stream [ms]: every live pose arrives (sampled
#: every 25 ms in the worker), two or three a turn, so the 3D view repaints once for them
PUMP_MS = 50


class ScriptRunner(QObject):
    """``session`` runs the scripts; ``steps(list of ScriptEvent)`` and ``finished(RunOutcome)``
    arrive on the GUI thread (from the worker's stream read by a GUI timer, or queued from the
    run's thread), ``liveStarted()`` and ``livePose(pose, deviation)`` on the GUI thread, and
    ``telemetry(samples)`` with the simulated drives' demand and actual sampled in the worker."""

    steps = Signal(object)
    finished = Signal(object)
    liveStarted = Signal()
    livePose = Signal(object, float)
    telemetry = Signal(object)

    def __init__(self, parent: QObject | None = None, session=None, mode: str | None = None):
        super().__init__(parent)
        self._timer = QTimer(self)
        self._timer.setInterval(PUMP_MS)
        self._timer.timeout.connect(self._pump)
        self.session = None
        self.mode = None
        if session is not None:
            self._use(session, "worker" if isinstance(session, ScriptWorker) else "thread")
        else:
            self.set_mode(mode or DEFAULT_MODE)

    def set_mode(self, mode: str) -> None:
        """Where the next runs go (``MODES``); the current session is closed (not during a run)."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, not {mode!r}")
        if mode == self.mode:
            return
        if self.session is not None:
            if self.session.is_running():
                raise RuntimeError("a script is running")
            self.session.close()
        if mode == "worker":
            session = ScriptWorker(channel_prefix="command-editor")
        else:
            session = ScriptSession(channel_prefix="command-editor", drives_in_child=mode == "child")
        self._use(session, mode)

    def _use(self, session, mode: str) -> None:
        self.session, self.mode = session, mode
        session.on_event = self._on_event
        if isinstance(session, ScriptWorker):
            session.prestart()          # its interpreter starts now, not in the first run()
            self._timer.start()
        else:
            self._timer.stop()

    @property
    def in_worker(self) -> bool:
        return isinstance(self.session, ScriptWorker)

    def _pump(self) -> None:
        self.session.pump()

    def _on_event(self, kind: str, data) -> None:
        if kind == "step":
            self.steps.emit([data])
        elif kind == "steps":
            self.steps.emit(data)
        elif kind == "finished":
            self.finished.emit(data)
        elif kind == "live-started":
            self.liveStarted.emit()
        elif kind == "live-pose":
            self.livePose.emit(data[0], float(data[1]))
        elif kind == "telemetry":
            self.telemetry.emit(data)

    def is_running(self) -> bool:
        return self.session.is_running()

    def start(self, parser, *, single_command=None, prelude=()) -> None:
        self.session.start(parser, single_command=single_command, prelude=prelude)
        if self.in_worker and not self._timer.isActive():
            self._timer.start()

    def stop(self) -> None:
        self.session.stop()

    def wait(self, timeout: float | None = None) -> bool:
        return self.session.wait(timeout)

    def close(self) -> None:
        self._timer.stop()
        self.session.close()


__all__ = ["DEFAULT_MODE", "MODES", "RunOutcome", "ScriptRunner"]
