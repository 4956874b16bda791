"""SHORTEN after RRPC: valid, never longer, headings untouched, can be turned off, bounded."""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.cli import main
from core.planning import PlanningProblem, optimise, path_length, plan, rrpc
from core.planning.base import Stop
from core.planning.shorten import shorten_path
from core.project import read_project

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402


@pytest.mark.parametrize("family,seed", [("room", 0), ("bug-trap", 1), ("forest25", 2), ("maze", 3), ("nonconvex", 4)])
def test_shortened_paths_are_valid_not_longer_and_keep_headings(family, seed):
    project = make(family, seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
    raw = plan(pr).path
    thesis = rrpc(pr, raw, seed=seed)
    out = optimise(pr, raw, seed=seed)
    assert out.rrpc_count == thesis.count and out.rrpc_length == pytest.approx(thesis.length)
    assert out.length <= thesis.length + 1e-9
    v = pr.validator
    r = project.robot
    assert v.check_path(out.path, start=r.start, goal=r.goal).ok
    # no rotation added: the total turning is at most the RRPC path's
    def turning(path):
        t = path.as_array()[:, 2]
        return float(np.abs((np.diff(t) + math.pi) % (2 * math.pi) - math.pi).sum())

    assert turning(out.path) <= turning(thesis.path) + 1e-9


def test_shorten_pulls_a_detour_taut():
    """A zigzag through an empty room becomes (nearly) the straight line."""
    project = read_project(ROOT / "projects" / "room.mrp")
    project.world.blocks = []
    pr = PlanningProblem.from_project(project)
    P = np.array([(1, 1, 0), (3, 6, 0), (5, 1, 0), (7, 6, 0), (9, 1, 0)], float)
    out = shorten_path(P, __import__("core.validity", fromlist=["MotionValidator"]).MotionValidator(
        project.world, project.robot), Stop())
    assert path_length(out) == pytest.approx(8.0, abs=1e-6) and len(out) == 2


def test_shorten_can_be_turned_off_and_stops_at_the_deadline():
    project = make("forest25", 0)
    pr = PlanningProblem.from_project(project, seed=0, timeout=600, max_iterations=100_000)
    raw = plan(pr).path
    off = optimise(pr, raw, seed=0, shorten=False)
    assert off.count == off.rrpc_count and off.length == off.rrpc_length
    late = optimise(pr, raw, seed=0, deadline=time.perf_counter() - 1)
    assert late.count == len(raw)  # neither stage changed anything: the deadline had passed


def test_mrs_plan_no_shorten(capsys):
    import json

    room = str(ROOT / "projects" / "room.mrp")
    assert main(["plan", room, "--seed", "3", "--json"]) == 0
    on = json.loads(capsys.readouterr().out)
    assert main(["plan", room, "--seed", "3", "--json", "--no-shorten"]) == 0
    off = json.loads(capsys.readouterr().out)
    assert on["length_m"] <= off["length_m"] + 1e-9
