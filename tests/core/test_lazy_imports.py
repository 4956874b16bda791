"""Reading a project and ``mrs info`` do without numpy and shapely (issue 13: ``mrs`` starts fast);
the pure-Python area, bounds and convexity that allow it agree with shapely and numpy."""
from __future__ import annotations

import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from core.world import geometry as geo

ROOT = Path(__file__).resolve().parents[2]
HEAVY = ("numpy", "shapely")


def _heavy_after(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; which of numpy/shapely it imported, and what it printed."""
    probe = code + "\nimport json, sys\nprint(json.dumps({'heavy': [m for m in %r if m in sys.modules]}))" % (HEAVY,)
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_model_and_the_reader_leaves_numpy_and_shapely_out():
    assert _heavy_after("import core.world.model, core.world.project, core.world.geometry")["heavy"] == []


@pytest.mark.parametrize("sample", ["room.mrp", "differential.mrp", "maze.mrp"])
def test_reading_a_project_without_checks_needs_neither(sample):
    code = (f"from core.world.project import read_project\np = read_project({str(ROOT / 'projects' / sample)!r}, check=False)\n"
            "assert p.world.blocks and p.world.bounds() and p.robot.footprint_at(p.robot.start)")
    assert _heavy_after(code)["heavy"] == []


def test_mrs_info_needs_neither_and_mrs_check_imports_them_for_its_geometry_checks():
    info = ("import contextlib, io, json\nfrom core.cli import main\nbuf = io.StringIO()\n"
            f"with contextlib.redirect_stdout(buf):\n    assert main(['info', '--json', {str(ROOT / 'projects' / 'room.mrp')!r}]) == 0\n"
            "assert json.loads(buf.getvalue())['wall']['area_m2'] == 80")
    assert _heavy_after(info)["heavy"] == []
    check = ("import contextlib, io\nfrom core.cli import main\n"
             f"with contextlib.redirect_stdout(io.StringIO()):\n    assert main(['check', {str(ROOT / 'projects' / 'room.mrp')!r}]) == 0")
    assert sorted(_heavy_after(check)["heavy"]) == ["numpy", "shapely"]


def _random_polygons(seed: int, count: int):
    rng = random.Random(seed)
    for _ in range(count):
        n = rng.randint(3, 12)
        cx, cy = rng.uniform(-1e4, 1e4), rng.uniform(-1e4, 1e4)
        if rng.random() < 0.5:  # star-shaped around the centre (simple)
            angles = sorted(rng.uniform(0, 2 * np.pi) for _ in range(n))
            pts = [(cx + rng.uniform(0.1, 5) * np.cos(a), cy + rng.uniform(0.1, 5) * np.sin(a)) for a in angles]
        else:  # anything, crossing itself too
            pts = [(cx + rng.uniform(-5, 5), cy + rng.uniform(-5, 5)) for _ in range(n)]
        yield [(float(x), float(y)) for x, y in pts]


def test_area_bounds_and_convexity_agree_with_shapely_and_numpy():
    for pts in _random_polygons(13, 400):
        poly = Polygon(pts)
        assert geo.area(pts) == pytest.approx(poly.area, rel=1e-9, abs=1e-6)
        a = np.asarray(pts)
        shoelace = 0.5 * (np.dot(a[:, 0], np.roll(a[:, 1], -1)) - np.dot(a[:, 1], np.roll(a[:, 0], -1)))
        assert geo.signed_area(pts) == pytest.approx(shoelace, rel=1e-9, abs=1e-5)
        assert geo.bounds(pts) == tuple(float(v) for v in shapely.bounds(poly))
        if poly.is_valid:
            assert geo.is_convex(pts) == poly.equals(poly.convex_hull)
    assert geo.area([(0, 0), (1, 1)]) == 0.0
    assert geo.is_convex([(0, 0), (1, 0), (1, 1), (0, 1)]) and not geo.is_convex(
        [(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)])
