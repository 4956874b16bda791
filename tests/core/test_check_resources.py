"""``mrs check`` reports texture and model files that resources.xml names but the project lacks."""
from __future__ import annotations

import zipfile
from pathlib import Path

from core.cli import main

ROOT = Path(__file__).resolve().parents[2]
ROOM = ROOT / "projects" / "room.mrp"

MISSING = """<?xml version='1.0' encoding='utf-8'?>
<resources version="1">
  <material name="floor" color="#d8d8d0" />
  <texture name="tiles" href="textures/tiles.png" />
  <model name="body" href="models/robot.obj" scale="1" />
  <mapping object="floor" texture="tiles" />
  <mapping object="robot" model="body" />
</resources>
"""


def _room_with(tmp_path: Path, resources: str, extra: dict[str, bytes] | None = None) -> Path:
    target = tmp_path / "room.mrp"
    with zipfile.ZipFile(ROOM) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = resources.encode() if info.filename == "resources.xml" else src.read(info)
            dst.writestr(info.filename, data)
        for name, data in (extra or {}).items():
            dst.writestr(name, data)
    return target


def test_missing_texture_and_model_files_fail_the_check_with_their_lines(tmp_path, capsys):
    project = _room_with(tmp_path, MISSING)
    assert main(["check", str(project)]) == 2
    err = capsys.readouterr().err
    assert "resources.xml:4:" in err and "textures/tiles.png" in err and "not in the project" in err
    assert "resources.xml:5:" in err and "models/robot.obj" in err


def test_present_files_pass(tmp_path, capsys):
    obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    project = _room_with(tmp_path, MISSING, {"textures/tiles.png": b"\x89PNG-not-read-here",
                                             "models/robot.obj": obj})
    assert main(["check", str(project)]) == 0, capsys.readouterr().err
    assert "ok" in capsys.readouterr().out
