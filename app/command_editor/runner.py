"""The Command editor's Qt face of a :class:`core.session.script_session.ScriptSession`: its
events as Qt signals on the GUI thread (queued from the run's worker thread)."""
from __future__ import annotations

from PySide6.QtCore import QObject, Signal

from core.session.script_session import RunOutcome, ScriptSession


class ScriptRunner(QObject):
    """``session`` runs the scripts; ``step(ScriptEvent)`` and ``finished(RunOutcome)`` arrive
    on the GUI thread (queued: the runner lives there), ``liveStarted()`` and
    ``livePose(pose, deviation)`` from :meth:`ScriptSession.poll_live` on the GUI thread."""

    step = Signal(object)
    finished = Signal(object)
    liveStarted = Signal()
    livePose = Signal(object, float)

    def __init__(self, parent: QObject | None = None, session: ScriptSession | None = None):
        super().__init__(parent)
        # the simulated drives stay in threads of this process: in a child process
        # (``session.drives_in_child = True``) the GUI used half the CPU but its event loop was not
        # less late (bench/bench_command_editor.py, docs/command-editor.md)
        self.session = session or ScriptSession(channel_prefix="command-editor")
        self.session.on_event = self._on_event

    def _on_event(self, kind: str, data) -> None:
        if kind == "step":
            self.step.emit(data)
        elif kind == "finished":
            self.finished.emit(data)
        elif kind == "live-started":
            self.liveStarted.emit()
        elif kind == "live-pose":
            self.livePose.emit(data[0], float(data[1]))

    def is_running(self) -> bool:
        return self.session.is_running()

    def start(self, parser, *, single_command=None, prelude=()) -> None:
        self.session.start(parser, single_command=single_command, prelude=prelude)

    def stop(self) -> None:
        self.session.stop()

    def wait(self, timeout: float | None = None) -> bool:
        return self.session.wait(timeout)


__all__ = ["RunOutcome", "ScriptRunner"]
