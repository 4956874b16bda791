"""``mrs drive PROJECT --json --seed N [--timeout S]``: one JSON object, exit 0 reached, 1 not
reached (no path), 2 bad input naming the file or the option."""
from __future__ import annotations

import json
import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import pytest  # noqa: E402

from core.world import geometry as geo  # noqa: E402
from core.cli import main as mrs  # noqa: E402
from core.world.model import Drive, Limits, Pose, Project, Robot, Wall, World  # noqa: E402
from core.world.project import save_project  # noqa: E402

FIELDS = {"reached", "stop_reason", "replans", "replan_times_s", "distance_m", "trajectory", "message",
          "events", "drives_stopped", "sim_time_s"}


def small_project(tmp_path, drives=True) -> pathlib.Path:
    ds = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), start=Pose(1, 1.5, 0), goal=Pose(4, 1.5, math.pi / 2),
                  drives=ds if drives else [], limits=Limits())
    p = Project(name="s", world=World(wall=Wall(points=geo.rectangle(5, 3, (2.5, 1.5)))), robot=robot)
    target = tmp_path / ("small.mrp" if drives else "nodrives.mrp")
    save_project(p, target)
    return target


def drive(capsys, *args) -> tuple[int, str, str]:
    code = mrs(["drive", *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_reached_exits_0_with_the_json_fields(tmp_path, capsys):
    code, out, err = drive(capsys, small_project(tmp_path), "--json", "--seed", 3, "--timeout", 600)
    assert code == 0, err
    data = json.loads(out)
    assert FIELDS <= set(data)
    assert data["reached"] is True and data["stop_reason"] == "reached"
    assert data["replans"] == 0 and data["replan_times_s"] == []
    traj = data["trajectory"]
    assert traj[0] == [1.0, 1.5, 0.0]
    assert math.hypot(traj[-1][0] - 4, traj[-1][1] - 1.5) <= 0.01 and abs(traj[-1][2] - 90) <= 1
    for a, b in zip(traj, traj[1:]):
        assert math.hypot(b[0] - a[0], b[1] - a[1]) <= 0.05 and abs(b[2] - a[2]) <= 5
    assert data["distance_m"] == pytest.approx(sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(traj, traj[1:])),
                                               abs=1e-3)


def test_no_path_exits_1_with_a_clear_message(capsys):
    code, out, err = drive(capsys, ROOT / "projects" / "corridor-closed.mrp", "--json", "--seed", 2)
    assert code == 1
    data = json.loads(out)
    assert data["reached"] is False and data["stop_reason"] == "no-path"
    assert data["message"].startswith("no path:") and data["drives_stopped"] is True
    assert data["replans"] == len(data["replan_times_s"]) >= 1
    assert "no path" in err


def test_bad_input_exits_2_naming_the_file_or_option(tmp_path, capsys):
    code, out, err = drive(capsys, tmp_path / "missing.mrp", "--json")
    assert code == 2 and out == "" and "missing.mrp" in err
    code, out, err = drive(capsys, small_project(tmp_path), "--timeout", "-1")
    assert code == 2 and "--timeout" in err
    code, out, err = drive(capsys, small_project(tmp_path, drives=False), "--json")
    assert code == 2 and "robot.xml" in err and "drives" in err and out == ""
    code, out, err = drive(capsys, small_project(tmp_path), "--margin", "nan")
    assert code == 2 and "--margin" in err
