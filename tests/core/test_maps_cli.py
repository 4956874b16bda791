"""``mrs import`` and ``mrs export-map`` (issue 27): JSON on every exit, exit codes, options, outputs."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from core.cli import main
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
MAPS = ROOT / "tests" / "data" / "maps"
TB3 = str(MAPS / "turtlebot3_world" / "map.yaml")
DXF = str(MAPS / "dxf" / "wipeout_door.dxf")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_import_a_ros_map_writes_a_project_that_checks_and_plans(tmp_path, capsys):
    out = tmp_path / "tb3.mrp"
    code, stdout, _ = run(capsys, "import", TB3, "--out", str(out), "--json")
    assert code == 0
    info = json.loads(stdout)
    for key in ("blocks", "vertices", "simplification_error_m", "area_kept", "area_kept_m2", "start", "goal"):
        assert key in info
    p = read_project(out)
    assert len(p.world.blocks) == info["blocks"] and p.world.vertex_count() == info["vertices"]
    assert info["problems"] == []
    assert run(capsys, "check", str(out))[0] == 0
    code, stdout, _ = run(capsys, "plan", str(out), "--max-iterations", "20000", "--timeout", "1e9", "--json")
    assert code == 0 and json.loads(stdout)["found"]


def test_start_goal_robot_and_options(tmp_path, capsys):
    out = tmp_path / "a.mrp"
    code, stdout, _ = run(capsys, "import", TB3, "--out", str(out), "--start=-1.5,-0.5,90", "--goal", "1.5,0.5,0",  # a leading minus needs the = form
                          "--robot", str(ROOT / "projects" / "differential.mrp"), "--unknown", "free",
                          "--simplify", "0", "--keep-specks", "--height", "0.8", "--json")
    assert code == 0, stdout
    info = json.loads(stdout)
    p = read_project(out, check=False)
    assert info["start"] == [-1.5, -0.5, 90.0] and p.robot.goal.x == 1.5
    assert p.robot.kinematics.is_differential  # the robot came from differential.mrp
    assert all(b.height == 0.8 for b in p.world.blocks)
    assert info["unknown"] == "free" and info["simplification_error_m"] == 0.0


def test_import_a_dxf_plan(tmp_path, capsys):
    out = tmp_path / "plan.mrp"
    code, stdout, _ = run(capsys, "import", DXF, "--out", str(out), "--layer", "A.Wall_Internal", "--layer", "0",
                          "--thickness", "0.15", "--json")
    assert code == 0, stdout
    info = json.loads(stdout)
    assert info["kind"] == "dxf" and info["units"] == "in" and info["layers_used"] == ["0", "A.Wall_Internal"]
    assert read_project(out, check=False).world.blocks


@pytest.mark.parametrize("argv,needle", [
    (["--start", "1,2"], "--start"),
    (["--goal", "a,b,c"], "--goal"),
    (["--simplify", "-1"], "--simplify"),
    (["--thickness", "0"], "--thickness"),
    (["--occupied-thresh", "2"], "--occupied-thresh"),
    (["--units", "furlong"], "--units"),
])
def test_bad_options_exit_2_with_json(tmp_path, capsys, argv, needle):
    src = DXF if "--units" in argv else TB3
    code, stdout, err = run(capsys, "import", src, "--out", str(tmp_path / "x.mrp"), *argv, "--json")
    assert code == 2
    assert needle in json.loads(stdout)["error"] and needle in err
    assert not (tmp_path / "x.mrp").exists()


def test_bad_maps_exit_2_naming_the_file(tmp_path, capsys):
    y = tmp_path / "m.yaml"
    y.write_text("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    code, stdout, err = run(capsys, "import", str(y), "--out", str(tmp_path / "x.mrp"), "--json")
    assert code == 2 and "gone.pgm" in json.loads(stdout)["error"]
    code, stdout, err = run(capsys, "import", str(tmp_path / "nothing.yaml"), "--out", str(tmp_path / "x.mrp"))
    assert code == 2 and "nothing.yaml" in err and "Traceback" not in err


def test_outputs_not_ours_are_refused(tmp_path, capsys):
    victim = tmp_path / "victim.mrp"
    victim.write_bytes(b"precious")
    code, stdout, _ = run(capsys, "import", TB3, "--out", str(victim), "--json")
    assert code == 2 and "--force" in json.loads(stdout)["error"]
    assert victim.read_bytes() == b"precious"
    code, stdout, _ = run(capsys, "import", TB3, "--out", "/dev/null.mrp" if False else str(tmp_path / "x.txt"), "--json")
    assert code == 2 and ".mrp" in json.loads(stdout)["error"]
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "f.mrp")
        code, stdout, _ = run(capsys, "import", TB3, "--out", str(tmp_path / "f.mrp"), "--force", "--json")
        assert code == 2 and "FIFO" in json.loads(stdout)["error"]
    code, _, _ = run(capsys, "import", TB3, "--out", str(victim), "--force", "--json")
    assert code == 0 and read_project(victim, check=False).world.blocks


def test_export_map_and_back(tmp_path, capsys):
    out = tmp_path / "room.yaml"
    code, stdout, _ = run(capsys, "export-map", str(ROOT / "projects" / "room.mrp"), "--out", str(out),
                          "--resolution", "0.05", "--json")
    assert code == 0
    info = json.loads(stdout)
    assert (tmp_path / "room.pgm").exists() and info["resolution_m"] == 0.05
    code, stdout, _ = run(capsys, "import", str(out), "--out", str(tmp_path / "back.mrp"), "--json")
    assert code == 0 and json.loads(stdout)["blocks"] > 0
    for bad in ("0", "-1", "nan"):
        code, stdout, _ = run(capsys, "export-map", str(ROOT / "projects" / "room.mrp"), "--out", str(out),
                              "--resolution", bad, "--force", "--json")
        assert code == 2 and "--resolution" in json.loads(stdout)["error"]
    code, stdout, _ = run(capsys, "export-map", str(tmp_path / "none.mrp"), "--out", str(out), "--resolution", "0.1", "--json")
    assert code == 2 and "error" in json.loads(stdout)


def test_the_mrs_command_prints_no_traceback_on_a_fifo(tmp_path):
    if not hasattr(os, "mkfifo"):
        pytest.skip("FIFOs need POSIX")
    os.mkfifo(tmp_path / "m.yaml")
    r = subprocess.run([sys.executable, "-m", "core.cli", "import", str(tmp_path / "m.yaml"), "--out",
                        str(tmp_path / "x.mrp"), "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "FIFO" in json.loads(r.stdout)["error"]
