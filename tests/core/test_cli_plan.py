"""``mrs plan``: options, JSON, --out, exit codes, time limit."""
from __future__ import annotations

import json
import math
import os
import pty
import subprocess
import sys
from pathlib import Path as FsPath

import pytest

from core.world import geometry as geo
from core.cli import main
from core.world.model import Block
from core.planning import DEFAULT_PLANNER, path_is_valid
from core.world.project import path_from_xml, read_project, save_project

ROOT = FsPath(__file__).resolve().parents[2]
ROOM = str(ROOT / "projects" / "room.mrp")
DIFF = str(ROOT / "projects" / "differential.mrp")
#: a time limit no test reaches: whether a path is found must not depend on the machine's speed
#: (the planners stop on --max-iterations, the seeds are fixed); a given --timeout comes later
#: on the command line and wins
NO_LIMIT = ["--timeout", "1e9"]


def run_json(capsys, *argv):
    code = main(["plan", *argv[:1], *NO_LIMIT, *argv[1:], "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


@pytest.fixture
def unsolvable(tmp_path):
    p = read_project(ROOM)
    gx, gy = p.robot.goal.x, p.robot.goal.y
    p.world.blocks = [Block(name="cage1", points=geo.rectangle(1.4, 0.1, (gx, gy + 0.6))),
                      Block(name="cage2", points=geo.rectangle(1.4, 0.1, (gx, gy - 0.6))),
                      Block(name="cage3", points=geo.rectangle(0.1, 1.4, (gx - 0.6, gy))),
                      Block(name="cage4", points=geo.rectangle(0.1, 1.4, (gx + 0.6, gy)))]
    location = tmp_path / "caged"
    save_project(p, location, folder=True)
    return str(location)


@pytest.fixture
def unprovable(tmp_path):
    """Unsolvable, but not provably so by the inscribed disc: the robot's reference point sits
    near one end of its footprint (the disc is 0.1 m across), and the goal's cage has a 0.2 m slot
    that the disc passes and the 0.4 m wide robot does not."""
    p = read_project(ROOM)
    p.robot.shape = geo.rectangle(0.6, 0.4, (0.25, 0.0))
    gx, gy = p.robot.goal.x, p.robot.goal.y
    p.world.blocks = [Block(name="cage1", points=geo.rectangle(1.6, 0.1, (gx, gy + 0.7))),
                      Block(name="cage2", points=geo.rectangle(1.6, 0.1, (gx, gy - 0.7))),
                      Block(name="cage3", points=geo.rectangle(0.1, 1.5, (gx - 0.75, gy))),
                      Block(name="cage4a", points=geo.rectangle(0.1, 0.6, (gx + 0.75, gy + 0.4))),
                      Block(name="cage4b", points=geo.rectangle(0.1, 0.6, (gx + 0.75, gy - 0.4)))]
    location = tmp_path / "slot"
    save_project(p, location, folder=True)
    return str(location)


def test_json_contract(capsys):
    code, out, err = run_json(capsys, ROOM, "--seed", "7", "--step", "1.0")
    assert code == 0 and err == ""
    assert set(out) == {"found", "stop_reason", "planner", "seed", "iterations", "tree_size", "plan_time_s",
                        "optimize_time_s", "raw_configurations", "configurations", "length_m", "path",
                        "clearance_m", "cut_by_deadline", "verified"}
    assert out["cut_by_deadline"] is False and out["verified"] is True and out["clearance_m"] == 0.0
    assert out["found"] is True and out["stop_reason"] == "found" and out["planner"] == DEFAULT_PLANNER and out["seed"] == 7
    # (the search may end by the disc's route, already taut: then the optimisation keeps its count)
    assert out["configurations"] == len(out["path"]) <= out["raw_configurations"]
    assert out["path"][0] == [1.0, 1.0, 0.0] and out["path"][-1] == [9.0, 7.0, 90.0]  # degrees
    length = sum(math.dist(a[:2], b[:2]) for a, b in zip(out["path"], out["path"][1:]))
    assert out["length_m"] == pytest.approx(length, rel=1e-12)  # every digit printed
    assert out["plan_time_s"] > 0 and out["optimize_time_s"] > 0


def test_same_seed_same_path(capsys):
    _, a, _ = run_json(capsys, ROOM, "--seed", "3", "--planner", "rrt-connect", "--step", "2")
    _, b, _ = run_json(capsys, ROOM, "--seed", "3", "--planner", "rrt-connect", "--step", "2")
    assert a["path"] == b["path"] and a["iterations"] == b["iterations"]


def test_no_optimisation(capsys):
    code, out, _ = run_json(capsys, ROOM, "--optimize", "none", "--planner", "rrt-star", "--step", "1.5")
    assert code == 0 and out["configurations"] == out["raw_configurations"] and out["optimize_time_s"] == 0


def test_out_writes_path_xml(tmp_path, capsys):
    target = tmp_path / "path.xml"
    code = main(["plan", DIFF, *NO_LIMIT, "--planner", "rrt-connect", "--out", str(target), "--rrpc-errors", "20"])
    out, _ = capsys.readouterr()
    assert code == 0 and "found a path" in out
    path = path_from_xml(target.read_bytes())
    assert path.planner == "rrt-connect" and path.kinematics == "differential" and path.seed == 0
    p = read_project(DIFF)
    assert path_is_valid(p.world, p.robot, path)
    assert [c.as_tuple() for c in path.configurations][0] == p.robot.start.as_tuple()


def test_not_found_exit_1_within_the_time_limit(unprovable, capsys, fake_clock):
    """On a fake clock (every reading 1 ms): the whole command, planning included, keeps to --timeout."""
    t0 = fake_clock.now
    code, out, _ = run_json(capsys, unprovable, "--timeout", "0.8", "--max-iterations", "100000000")
    assert code == 1 and out["found"] is False and out["stop_reason"] == "timeout" and out["path"] is None
    assert 0.7 < out["plan_time_s"] < 0.8
    assert fake_clock.now - t0 <= 0.8


def test_timeout_of_the_whole_command(unprovable):
    """The mrs command itself stops on its time limit (how long it takes is measured in bench/)."""
    r = subprocess.run([sys.executable, "-m", "core.cli", "plan", unprovable, "--timeout", "1.5", "--max-iterations",
                        "1000000000", "--json"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1 and json.loads(r.stdout)["stop_reason"] == "timeout"


def test_max_iterations_exit_1(unsolvable, capsys):
    code, out, _ = run_json(capsys, unsolvable, "--max-iterations", "40")
    assert code == 1 and out["stop_reason"] == "max-iterations" and out["iterations"] == 40


@pytest.mark.parametrize("args,message", [
    (["--step", "0"], "--step"), (["--goal-bias", "1.5"], "--goal-bias"), (["--timeout", "-1"], "--timeout"),
    (["--max-iterations", "0"], "--max-iterations"), (["--rrpc-errors", "0"], "--rrpc-errors"),
    (["--out", "/nonexistent/dir/path.xml"], "does not exist")])
def test_bad_options_exit_2(args, message, capsys):
    assert main(["plan", ROOM, *args]) == 2
    _, err = capsys.readouterr()
    assert message in err and "Traceback" not in err


def test_bad_project_exit_2_with_entry_and_line(tmp_path, capsys):
    p = read_project(ROOM)
    location = tmp_path / "broken"
    save_project(p, location, folder=True)
    world = location / "world.xml"
    world.write_text(world.read_text().replace('<point x="2"', '<point x="oops"', 1))
    assert main(["plan", str(location)]) == 2
    _, err = capsys.readouterr()
    assert "world.xml:" in err and "Traceback" not in err


def test_unknown_planner_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["plan", ROOM, "--planner", "dijkstra"])
    assert e.value.code == 2


def test_subprocess_stdout_is_clean_json_and_no_progress_without_a_terminal():
    r = subprocess.run([sys.executable, "-m", "core.cli", "plan", ROOM, *NO_LIMIT, "--json", "--seed", "1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["found"] is True
    assert r.stderr == ""  # progress only on a terminal


def test_progress_on_a_terminal(unprovable):
    master, slave = pty.openpty()
    try:
        r = subprocess.run([sys.executable, "-m", "core.cli", "plan", unprovable, *NO_LIMIT, "--max-iterations",
                            "3000", "--json"], cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, text=True,
                           timeout=600)
        os.close(slave)
        slave = None
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        if slave is not None:
            os.close(slave)
        os.close(master)
    err = b"".join(chunks).decode()
    out = json.loads(r.stdout)  # stdout stays clean JSON
    # (seen once under load: an {"error": ...} object here -- say what it was if it comes again)
    assert r.returncode == 1 and out.get("found") is False, (r.returncode, out, err[-2000:])
    assert "planning:" in err and "iterations" in err and "tree" in err


def test_in_process_calls_do_not_count_the_callers_age_against_the_timeout(capsys, monkeypatch, fake_clock):
    """Called from other Python code (pytest, a tool) in an old process, the time limit starts
    with the call: it used to be eaten up by the age of a `python -m pytest` process.  Run as the
    mrs command, the process's start-up counts.  (A fake clock: readings 1 µs apart.)"""
    import core.cli.plan as plan_cli
    import core.planning as planning

    fake_clock.tick = 1e-6
    budgets = []
    real_plan = planning.plan

    def spy(problem, *args, **kwargs):
        budgets.append(problem.timeout)
        return real_plan(problem, *args, **kwargs)

    monkeypatch.setattr(planning, "plan", spy)  # mrs plan imports the planner when it runs
    monkeypatch.setattr(plan_cli, "_process_age", lambda: 3600.0)
    code, out, _ = main(["plan", ROOM, "--seed", "7", "--timeout", "5", "--json"]), *capsys.readouterr()
    assert code == 0 and json.loads(out)["stop_reason"] == "found"
    assert 4.7 < budgets[-1] <= 5.0  # the reserve for RRPC and output, not the process's age
    # as the mrs command (argv from the command line): a process 2 s old has 3 s left
    monkeypatch.setattr(plan_cli, "_process_age", lambda: 2.0)
    monkeypatch.setattr(plan_cli, "HARD_EXIT", False)  # no guard thread, no os._exit in pytest's process
    monkeypatch.setattr(sys, "argv", ["mrs", "plan", ROOM, "--seed", "7", "--timeout", "5", "--json"])
    code = main()
    capsys.readouterr()
    assert code == 0 and 2.7 < budgets[-1] <= 3.0


def test_the_guard_prints_the_best_path_at_the_deadline(monkeypatch, capsys):
    """Run as the mrs command, a guard thread ends the command at --timeout whatever it is doing:
    it prints what was offered last (the search's path while the optimisation runs) with
    "cut_by_deadline": true, and exits with its code (os._exit, here caught)."""
    import argparse

    import core.cli.plan as plan_cli

    codes = []
    monkeypatch.setattr(plan_cli.os, "_exit", codes.append)
    args = argparse.Namespace(json=True, out=None, optimize="rrpc")
    guard = plan_cli._Guard(args, None)
    guard.offer({"found": True, "path": [[1.0, 1.0, 0.0]], "cut_by_deadline": False}, None, 0)
    guard._fire()
    out = json.loads(capsys.readouterr()[0])
    assert codes == [0] and out["found"] is True and out["cut_by_deadline"] is True
    assert guard.finish() is False  # the main thread then leaves the output to the guard
    guard = plan_cli._Guard(args, None)
    guard.offer({"found": False}, None, 1)
    assert guard.finish() is True
    guard._fire()  # too late: the main thread printed
    assert codes == [0] and capsys.readouterr()[0] == ""
