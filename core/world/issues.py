"""What goes wrong with a project: :class:`ProjectIssue` (``ENTRY:LINE: message``) and
:class:`ProjectError` (every issue found).  Owns nothing else, so that every layer that reports
a project problem (the reader, the writer, storage, ``core.motion.validate``, the CLI) can
import it without importing the rest of the project files.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from core.world.text import clean


@dataclass(frozen=True)
class ProjectIssue:
    entry: str
    line: int | None
    message: str

    def __str__(self) -> str:
        # entry names and messages hold untrusted text: one printable line, always
        entry, message = clean(self.entry, 200), clean(self.message)
        if self.line:
            return f"{entry}:{self.line}: {message}"
        return f"{entry}: {message}"


class ProjectError(Exception):
    """A project could not be read (or written); ``issues`` lists every problem found."""

    def __init__(self, issues: Iterable[ProjectIssue] | str, entry: str = "project"):
        if isinstance(issues, str):
            issues = [ProjectIssue(entry, None, issues)]
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))



#: the semantic check that ``read_project(..., check=True)`` runs after the format checks: a
#: function ``Project -> list[ProjectIssue]``.  ``core.world`` may not import ``core.motion``
#: (the arrows go motion -> world), so the package root ``core`` (``core/__init__.py``) sets it
#: to ``core.motion.validate.validate``, loaded when it is first called.
semantic_check = None
