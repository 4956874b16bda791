"""``MobileRobotEngine``: the open project, shared by every view (the thesis's figure 20).

The engine knows nothing of Qt.  Views subscribe to its events (napari style: the model emits,
the views listen) and the studio forwards them to the GUI thread.

Events (the first argument of every listener call):

- ``"project"``: a project was opened or created (the whole model changed)
- ``"world"``: the wall, blocks or robot shape / start / goal changed
- ``"path"``: the planned path changed
- ``"saved"``: the project was written to ``engine.location``
- ``"dirty"``: the unsaved-changes flag changed
"""
from __future__ import annotations

import os
import threading
from typing import Callable

from core.world.model import Path, Project, new_project
from core.world.project import read_project, save_project

Listener = Callable[[str], None]


class MobileRobotEngine:
    def __init__(self, project: Project | None = None):
        self._lock = threading.RLock()
        self._listeners: list[Listener] = []
        self.project: Project = project or new_project()
        self.location: str | None = self.project.source
        self._dirty = False

    # ------------------------------------------------------------------ events
    def subscribe(self, listener: Listener) -> Callable[[], None]:
        """Call ``listener(event)`` on every change; returns a function that unsubscribes."""
        with self._lock:
            self._listeners.append(listener)

        def unsubscribe() -> None:
            with self._lock:
                if listener in self._listeners:
                    self._listeners.remove(listener)

        return unsubscribe

    def emit(self, event: str) -> None:
        with self._lock:
            listeners = list(self._listeners)
        for listener in listeners:
            listener(event)

    # ------------------------------------------------------------------ state
    @property
    def dirty(self) -> bool:
        return self._dirty

    def _set_dirty(self, value: bool) -> None:
        if value != self._dirty:
            self._dirty = value
            self.emit("dirty")

    @property
    def world(self):
        return self.project.world

    @property
    def robot(self):
        return self.project.robot

    @property
    def path(self) -> Path | None:
        return self.project.path

    # ------------------------------------------------------------------ operations
    def new(self, name: str = "Untitled") -> None:
        self.project = new_project(name)
        self.location = None
        self._dirty = False
        self.emit("project")
        self.emit("dirty")

    def open(self, location: str | os.PathLike) -> Project:
        """Load a project; raises ``core.world.project.ProjectError`` and keeps the old one on failure."""
        project = read_project(location)
        self.project = project
        self.location = str(location)
        self._dirty = False
        self.emit("project")
        self.emit("dirty")
        return project

    def save(self, location: str | os.PathLike | None = None) -> str:
        target = str(location or self.location or "")
        if not target:
            raise ValueError("the project has no file yet: give a location")
        save_project(self.project, target)
        self.location = target
        self._set_dirty(False)
        self.emit("saved")
        return target

    def set_project(self, project: Project, *, dirty: bool = True) -> None:
        """Replace the whole project (e.g. after an edit in the World editor)."""
        self.project = project
        self.emit("project")
        self._set_dirty(dirty)

    def mark_dirty(self) -> None:
        """Call after changing the project in place in a way no other method covers (e.g. a
        script stored into ``project.files``): the studio will ask before discarding it."""
        self._set_dirty(True)

    def world_changed(self) -> None:
        """Call after editing ``engine.world`` or the robot in place."""
        self.emit("world")
        self._set_dirty(True)

    def set_path(self, path: Path | None) -> None:
        self.project.path = path
        self.emit("path")
        self._set_dirty(True)
