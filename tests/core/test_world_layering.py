"""``core.world`` is the bottom room of ``core``: it imports nothing of the other ``core``
packages (issue 21), so ``core.motion.validate`` -> ``core.world`` is the only arrow between them,
and the project modules are each one concern with a docstring saying so."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
WORLD = sorted((ROOT / "core" / "world").glob("*.py"))


def imported_modules(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _only_clock(path: Path) -> bool:
    """``from canopen import clock`` and nothing else of canopen."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module == "canopen" and [a.name for a in node.names] != ["clock"]:
            return False
    return True


def test_core_world_imports_no_other_core_package():
    # the two exceptions: the clock seam and the input-file rule, which live in canopen (standard
    # library only) for core and canopen alike
    bad = {p.name: sorted(m for m in imported_modules(p) if m.startswith(("core.", "app", "canopen"))
                          and not m.startswith("core.world") and m not in ("canopen.clock", "canopen.files")
                          and not (m == "canopen" and _only_clock(p)))
           for p in WORLD}
    assert {k: v for k, v in bad.items() if v} == {}


def test_every_world_module_says_what_it_owns():
    for p in WORLD:
        doc = ast.get_docstring(ast.parse(p.read_text()))
        assert doc and len(doc) > 40, p.name


def test_a_checked_read_still_runs_the_semantic_checks_in_a_fresh_process(tmp_path):
    """``read_project(check=True)`` reaches ``core.motion.validate`` through the hook the package
    root sets, also when nothing else imported ``core.motion``."""
    code = ("import sys\nfrom core.world.project import read_project, ProjectError\n"
            "from core.world.model import Pose\nfrom core.world.project import save_project\n"
            f"p = read_project({str(ROOT / 'projects' / 'room.mrp')!r})\n"
            "p.robot.start = Pose(-50, -50, 0)\n"
            f"save_project(p, {str(tmp_path / 'bad.mrp')!r})\n"
            "try:\n    read_project(" + repr(str(tmp_path / "bad.mrp")) + ")\nexcept ProjectError as e:\n"
            "    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert "start (x=-50 y=-50 theta=0): the robot is not inside the wall" in out.stdout, out.stderr
