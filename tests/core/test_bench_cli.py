"""``mrs bench``: seeds x planners in a process pool; outcomes independent of the pool's size."""
from __future__ import annotations

import csv
import json
from pathlib import Path

from core.session.benchmark import BenchSettings, run_benchmark, without_timing
from core.cli import main
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
ROOM = str(ROOT / "projects" / "room.mrp")


def test_json_runs_every_seed_of_every_planner(capsys, tmp_path):
    out_csv = tmp_path / "runs.csv"
    assert main(["bench", ROOM, "--planners", "rrt,rrt-connect", "--seeds", "3", "--json", "--workers", "2",
                 "--max-iterations", "5000", "--csv", str(out_csv)]) == 0
    data = json.loads(capsys.readouterr().out)
    runs = data["runs"]
    assert [(r["planner"], r["seed"]) for r in runs] == [(p, s) for p in ("rrt", "rrt-connect") for s in (1, 2, 3)]
    for r in runs:
        if r["found"]:
            assert r["rrpc_configurations"] <= r["path_configurations"]
            assert 0 <= r["reduction_percent"] < 100
            assert r["rrpc_length_m"] <= r["path_length_m"] + 1e-9
    s = data["summary"]["rrt"]
    assert s["runs"] == 3 and s["success_rate"] == sum(r["found"] for r in runs[:3]) / 3
    with open(out_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 6 and rows[0]["planner"] == "rrt" and rows[0]["seed"] == "1"


def test_the_outcome_does_not_depend_on_the_pool():
    project = read_project(ROOM)
    settings = BenchSettings(max_iterations=3000)
    one = run_benchmark(project, ["rrt"], 3, settings, workers=1)
    two = run_benchmark(project, ["rrt"], 3, settings, workers=2)
    assert without_timing(one) == without_timing(two)


def test_bad_input_is_a_message(capsys):
    assert main(["bench", ROOM, "--planners", "rrt,nonsense", "--seeds", "1"]) == 2
    assert "unknown planner 'nonsense'" in capsys.readouterr().err
    assert main(["bench", ROOM, "--seeds", "0"]) == 2
    assert main(["bench", str(ROOT / "projects" / "missing.mrp")]) == 2
