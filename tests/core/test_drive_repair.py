"""The drive loop's repair (``core.drive.replan`` / ``core.drive.guide``): a blocked path is re-planned
from the pose where the robot stands, reusing the visibility graph of the earlier maps
(``RouteMemory``), with the same answer as a search from scratch; cells that appear beside the path,
within its planning margin but outside the keep map's, change nothing.  Generated worlds
(``bench/drive_families.py``) with fixed seeds; bounded by iterations, never by the clock."""
from __future__ import annotations

import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:
    sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "bench"))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import shapely  # noqa: E402

import drive_families  # noqa: E402
from core.drive.loop import DriveConfig, run_drive  # noqa: E402
from core.drive.guide import RouteMemory  # noqa: E402
from core.drive.replan import Maps, Replanner  # noqa: E402
from core.drive.seen_map import SeenMap  # noqa: E402
from core.world import geometry as geo  # noqa: E402
from core.world.model import Path, Pose  # noqa: E402

CFG = DriveConfig(max_time=120.0, max_replans=20, max_iterations=3000)


def setup(project, cfg=CFG, seed=1, memory=False):
    known = project.world.known_world()
    sd = cfg.sensor.noise_sd
    seen = SeenMap(known, cell=cfg.cell, tolerance=SeenMap.tolerance_for(sd),
                   inflation=SeenMap.inflation_for(sd, cfg.margin))
    maps = Maps(known, seen, project.robot, cfg)
    rp = Replanner(maps, project.robot, cfg, seed, abort=None)
    if memory:
        rp.memory = RouteMemory()
    return seen, maps, rp


def along(path: Path, fraction: float) -> Pose:
    """The pose at ``fraction`` of the path's length (position interpolated, the segment's end heading)."""
    c = path.configurations
    lengths = [a.distance(b) for a, b in zip(c, c[1:])]
    left = fraction * sum(lengths)
    for a, b, L in zip(c, c[1:], lengths):
        if left <= L and L > 0:
            f = left / L
            return Pose(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), b.theta if f > 0.5 else a.theta)
        left -= L
    return c[-1]


def square_points(x, y, half=0.15, n=12):
    t = np.linspace(-half, half, n)
    return np.array([(x + u, y + v) for u in t for v in (-half, half)] + [(x + u, y + v) for v in t for u in (-half, half)])


CASES = [("pillars", s) for s in (1, 2, 3)] + [("maze", s) for s in (1, 2)] + [("detour", 1), ("u-trap-diff", 2)]


@pytest.mark.parametrize("family,seed", CASES, ids=[f"{f}-{s}" for f, s in CASES])
def test_a_blocked_path_is_repaired_from_the_current_pose_reusing_the_graph(family, seed):
    project = drive_families.make(family, seed)
    seen, maps, rp = setup(project, seed=seed, memory=True)
    first = rp.plan(project.robot.start, 0, None)
    assert first.path is not None and first.kind == "route"
    path = first.path
    for k, (at, ahead) in enumerate([(0.3, 0.6), (0.3, 0.7)]):
        # the robot has driven 30 % of the way; something appears across the path further on
        here = along(path, at)
        block = along(path, ahead)
        seen.add_points(square_points(block.x, block.y))
        _, plan_v = maps.get("plan")
        assert not plan_v.path_valid(path), "the new cells must block the old path"
        out = rp.plan(here, k + 1, None)
        assert out.path is not None and out.kind == "route"
        c = out.path.configurations
        assert c[0].as_tuple() == pytest.approx(here.as_tuple())             # from where the robot stands
        assert c[-1].as_tuple() == pytest.approx(project.robot.goal.as_tuple())
        assert plan_v.path_valid(out.path)                                   # exactly free on the new map
        obstacle = shapely.Polygon(geo.rectangle(0.3, 0.3, (block.x, block.y)))
        assert all(not obstacle.intersects(geo.to_shapely(project.robot.footprint_at(p))) for p in c)
        # ... the answer of a search from scratch on the same map (what the loop does)
        _, _, fresh = setup(project, seed=seed)
        fresh.maps = maps
        again = fresh.plan(here, k + 1, None)
        assert again.path is not None
        assert out.path.length() == pytest.approx(again.path.length(), abs=1e-6)
        path = out.path
    assert rp.memory.reused > 0 and rp.memory.version == 2                # the earlier graph was reused

def test_the_memory_forgets_edges_the_new_cells_cut():
    """An edge seen on the empty map that the new cells cross is not taken from the memory: the
    route after the change goes round the new block (same as from scratch)."""
    project = drive_families.make("pillars", 4)
    seen, maps, rp = setup(project, seed=4, memory=True)
    rp.plan(project.robot.start, 0, None)
    rng = np.random.default_rng(4)
    for k in range(3):                        # three changes, each re-planned from a new pose
        world, plan_v = maps.get("plan")
        x, y = rng.uniform(3.0, 9.0), rng.uniform(2.0, 6.0)
        seen.add_points(square_points(x, y, half=0.3))
        start = Pose(1.0, float(rng.uniform(1.5, 6.5)), 0.0)
        out = rp.plan(start, k + 1, None)
        _, _, fresh = setup(project, seed=4)
        fresh.maps = maps
        ref = fresh.plan(start, k + 1, None)
        assert (out.path is None) == (ref.path is None)
        if out.path is not None:
            _, plan_v = maps.get("plan")
            assert plan_v.path_valid(out.path)
            assert out.path.length() == pytest.approx(ref.path.length(), abs=1e-6)


def test_cells_beside_the_path_within_its_margin_keep_the_path():
    """Hysteresis: cells that appear beside the path, inside its planning margin (5 cm + 3 sd) but
    outside the keep map's (3 cm + 3 sd), do not stop or re-plan the run; cells on the path do."""
    project = drive_families.make("thin-wall", 1)
    project.world.blocks = []                                 # an empty 10 x 6 m room
    project.robot.start = Pose(1.0, 3.03, 0.0)
    project.robot.goal = Pose(9.0, 3.03, 0.0)
    # the footprint's side is at y = 3.23; the 5 cm cell [3.30, 3.35] is 7 cm from it: within the
    # plan map's 8 cm, outside the keep map's 6 cm
    beside = np.array([(x, 3.31) for x in np.arange(3.0, 6.0, 0.05)])
    done = {}

    def inject(t, seen):
        if t >= 0.5 and "beside" not in done:
            done["beside"] = t
            seen.add_points(beside)

    r = run_drive(project, seed=1, config=CFG, inject=inject)
    assert "beside" in done
    assert r.reached and r.replans == 0
    assert not [e for e in r.events if e.kind == "obstacle"]
    # the same cells would have blocked a new plan's margin: the hysteresis is what kept the path
    seen, maps, rp = setup(project)
    seen.add_points(beside)
    _, plan_v = maps.get("plan")
    assert not plan_v.path_valid(Path([project.robot.start, project.robot.goal]))


def test_cells_on_the_path_stop_the_robot_and_the_repair_starts_where_it_stands():
    project = drive_families.make("thin-wall", 1)
    project.world.blocks = []
    project.robot.start = Pose(1.0, 3.0, 0.0)
    project.robot.goal = Pose(9.0, 3.0, 0.0)
    done = {}

    def inject(t, seen):
        if t >= 1.0 and "x" not in done:
            done["x"] = t
            seen.add_points(square_points(6.0, 3.0, half=0.4))

    r = run_drive(project, seed=2, config=CFG, inject=inject)
    assert r.reached and r.replans >= 1
    replan = next(e for e in r.events if e.kind == "replan")
    assert replan.data["planner"] == "route"
    repaired = r.paths[1].configurations[0]
    assert repaired.x > 1.3                                    # from where it stopped, not from the start
    assert math.hypot(repaired.x - r.paths[0].configurations[0].x, repaired.y - 3.0) > 0.3
    assert r.replan_cpu_s and len(r.replan_cpu_s) == r.replans and r.replan_kinds[0] == "route"
