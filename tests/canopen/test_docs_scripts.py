"""Every code block of docs/scripts.md runs as written, and so do the README's script lines
(``mrs export-script`` and ``mrs script run``), against simulated drives: ``cos`` blocks are
scripts, ``sh`` blocks command lines, the ``python`` block is executed; ``text`` blocks are
what the commands print."""
from __future__ import annotations

import pathlib
import re
import shlex
import subprocess
import sys

import pytest

from canopen import CanOpenServer
from canopen.devices import SimulatedRobot
from canopen.script import CommandParser
from core.cli import main

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "scripts.md"
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks(path, kind=None):
    out = [(m.group(1), m.group(2)) for m in FENCE.finditer(path.read_text())]
    return [b for k, b in out if kind is None or k == kind]


def test_every_block_has_a_kind():
    kinds = [k for k, _ in ((m.group(1), m.group(2)) for m in FENCE.finditer(DOC.read_text()))]
    assert kinds and all(k in ("cos", "sh", "python", "text") for k in kinds), kinds
    assert kinds.count("cos") >= 2 and kinds.count("sh") >= 3 and kinds.count("python") == 1


@pytest.mark.parametrize("n", range(len(blocks(DOC, "cos"))))
def test_every_script_block_runs(n, channel):
    text = blocks(DOC, "cos")[n]
    server = CanOpenServer(sdo_timeout=30.0)
    try:
        with SimulatedRobot((1, 2, 3), "virtual", channel):
            p = CommandParser(server, redirect_open=("virtual", channel))
            p.set_source(text)
            assert p.compile() == []
            run = p.execute()
            assert run.completed and all(r.ok for r in run.results)
    finally:
        server.close()


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A directory with the doc's ``drives.cos`` (its DriveEnable block) and ``projects/``."""
    (tmp_path / "drives.cos").write_text(next(b for b in blocks(DOC, "cos") if "DriveEnable" in b))
    (tmp_path / "projects").symlink_to(ROOT / "projects")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _mrs_lines(text):
    for line in text.splitlines():
        line = line.split(" #", 1)[0].strip()
        if line:
            yield shlex.split(line)


def test_every_command_line_block_runs(workdir, capsys):
    ran = 0
    for block in blocks(DOC, "sh"):
        for words in _mrs_lines(block):
            if words[0] == "mrs":
                bus = words[words.index("--bus") + 1] if "--bus" in words else None   # drives must answer there
                robot = SimulatedRobot((1, 2, 3), *bus.split(":", 1)).start() if bus else None
                try:
                    assert main(words[1:]) == 0, (words, capsys.readouterr().err)
                finally:
                    if robot is not None:
                        robot.stop()
            else:
                assert words[:3] == ["python", "-m", "canopen.devices"]
                r = subprocess.run([sys.executable, *words[1:]], cwd=ROOT, capture_output=True, text=True, timeout=300)
                assert r.returncode == 0, r.stderr
                assert r.stdout.splitlines()[0].startswith("simulated drives 1, 2, 3 ")
            ran += 1
    assert ran >= 6
    assert (workdir / "trace.asc").stat().st_size > 0


def test_the_python_block_runs(workdir, capsys):
    code = blocks(DOC, "python")[0]
    with SimulatedRobot((1, 2, 3), "virtual", "robot"):
        exec(compile(code, str(DOC), "exec"), {"__name__": "doc"})
    assert "drive 1: moved to 2000" in capsys.readouterr().out


def test_the_readme_script_chain_runs_as_written(workdir, capsys):
    """``mrs export-script projects/room.mrp --out room.cos`` then ``mrs script run room.cos
    --simulate-drives 1,2,3 --log trace.asc``: at the real speed (about 50 s of motion)."""
    readme = (ROOT / "README.md").read_text()
    lines = [words for b in blocks(ROOT / "README.md", "sh") for words in _mrs_lines(b)
             if words[:2] in (["mrs", "export-script"], ["mrs", "script"])]
    assert [w[:2] for w in lines] == [["mrs", "export-script"], ["mrs", "script"]], lines
    assert "mrs script run room.cos --simulate-drives 1,2,3 --log trace.asc" in readme
    for words in lines:
        assert main(words[1:]) == 0, capsys.readouterr().err
    assert "steps ok" in capsys.readouterr().out and (workdir / "trace.asc").stat().st_size > 0
