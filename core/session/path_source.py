"""Which path a script is made from: a path file, the project's own, or one planned now.

``mrs export-script`` / ``mrs script`` (``core.cli.script``) and the robot link's path jobs
(``core.robot.client.path_job``) both need it; it lives here, below both, so that
``core.robot`` never imports the CLI (the arrows go cli -> robot/session -> world).
"""
from __future__ import annotations

from core.world.text import clean

__all__ = ["path_to_export"]


def _at(name: str, message: object) -> str:
    """``FILE: message`` with both parts made one printable line (``core.world.text.clean``)."""
    return f"{clean(name)}: {clean(message)}"


def path_to_export(project, *, path_file: str | None = None, seed: int = 1, project_name: str = ""):
    """``(path, None)`` or ``(None, message)``: the path in ``path_file`` (a regular file of at
    most the reader's XML limit), else the project's path, else one planned now with ``seed``
    (the default planner, then optimised).  ``project_name`` names the project in messages."""
    from core.world.project import ProjectError, path_from_xml

    if path_file:
        from core.world.project import MAX_XML_BYTES
        from core.world.storage import PathRefused, read_input

        try:  # a regular file of at most the reader's XML limit: never /dev/zero or a FIFO
            return path_from_xml(read_input(path_file, MAX_XML_BYTES, "path file"), clean(path_file)), None
        except PathRefused as e:
            return None, _at(path_file, f"--path: {e}")
        except OSError as e:
            return None, _at(path_file, f"cannot read: {e.strerror or e}")
        except ProjectError as e:
            return None, "\n".join(clean(i) for i in e.issues)
    if project.path is not None and len(project.path.configurations) >= 2:
        return project.path, None
    from core.planning import DEFAULT_PLANNER, PlanningProblem, optimise, plan

    problem = PlanningProblem.from_project(project, seed=seed)
    try:
        result = plan(problem, DEFAULT_PLANNER)
    except Exception as e:  # a planner bug must not become a traceback here
        return None, _at(project_name, f"the project has no path and planning failed: {e}")
    if not result.found:
        return None, _at(project_name, f"the project has no path and planning found none ({result.stop_reason})")
    path = result.path
    try:
        path = optimise(problem, path, seed=seed).path
    except Exception:  # a bug in the optimisation: the planner's valid path is still a path
        pass
    return path, None
