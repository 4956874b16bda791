"""Mobile Robot Studio: core.

The package root wires one arrow that may not be an import: ``read_project(..., check=True)``
(``core.world``) runs the semantic checks of ``core.motion.validate``, and ``core.world`` may not
import ``core.motion`` (motion builds on world).  So the root hands the check to the reader
(``core.world.issues.semantic_check``); ``core.motion.validate`` (and shapely with it) is
imported only when a checked read first needs it.
"""
from core.world import issues as _issues


def _validate(project):
    from core.motion.validate import validate

    return validate(project)


_issues.semantic_check = _validate
