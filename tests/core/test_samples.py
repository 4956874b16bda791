"""The sample projects ship with a planned path, made reproducibly by projects/make_samples.py."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from core.motion.validator import MotionValidator
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ("room", "maze", "narrow", "differential")


def _make_samples():
    spec = importlib.util.spec_from_file_location("make_samples", ROOT / "projects" / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", SAMPLES)
def test_every_sample_ships_a_valid_planned_path(name):
    p = read_project(ROOT / "projects" / f"{name}.mrp")
    assert p.path is not None and len(p.path.configurations) >= 2, f"{name}.mrp has no planned path"
    r = p.robot
    check = MotionValidator(p.world.known_world(), r).check_path(p.path, start=r.start, goal=r.goal)
    assert check.ok, check.problems
    assert p.path.seed == _make_samples().SEED


def test_make_samples_writes_the_samples_in_the_repository_byte_for_byte(tmp_path):
    """Seed and iteration limit, no time limit: the same files on every machine, so the samples
    in the repository are what the script makes."""
    _make_samples().main(tmp_path)
    for name in SAMPLES:
        assert (tmp_path / f"{name}.mrp").read_bytes() == (ROOT / "projects" / f"{name}.mrp").read_bytes(), name
