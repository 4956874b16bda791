"""Issue 23's defects: printed paths pass the exact check as printed, clearance kept by every
motion, proved unsolvable worlds, the deadline's cut reported, batched checks that stop on time."""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
import shapely

from core.cli import main
from core.motion.validator import MotionValidator
from core.planning import PlanningProblem, optimise, plan
from core.planning.base import Stop
from core.planning.disc import inscribed_radius, prove_unsolvable
from core.planning.shorten import MAX_DENSE, densify, free_motions, shorten_path
from core.world import geometry as geo
from core.world.project import read_project, save_project

ROOT = FsPath(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402

#: no time limit is ever reached (the planners stop on their iteration budget, seeds fixed)
NO_LIMIT = ["--timeout", "1e9", "--max-iterations", "200000"]


def _mrs_json(capsys, *argv):
    code = main(["plan", *argv, *NO_LIMIT, "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out), err


def _as_printed(rows) -> np.ndarray:
    return np.array([[x, y, math.radians(t)] for x, y, t in rows], dtype=float)


def _save(project, tmp_path, name):
    location = tmp_path / name
    save_project(project, location, folder=True)
    return str(location)


@pytest.mark.parametrize("family,seed,clearance", [
    ("forest100", 4, None), ("clutter", 1, None), ("office", 2, None), ("piano", 3, None),
    ("nonconvex", 6, "0.05"), ("comb", 5, "0.03"), ("office-differential", 1, "0.02")])
def test_printed_path_passes_the_exact_check_as_printed(family, seed, clearance, tmp_path, capsys):
    """Generated worlds (SHORTEN pulls the paths onto the corners): the rows exactly as printed,
    theta converted back from degrees, pass the exact check -- with ``--clearance``, for the robot
    grown by it, and every configuration keeps that distance from every block."""
    project = make(family, seed)
    location = _save(project, tmp_path, family)
    extra = ["--clearance", clearance] if clearance else []
    code, out, err = _mrs_json(capsys, location, "--seed", str(seed), *extra)
    assert code == 0 and out["found"] and out["verified"] is True, err
    assert out["cut_by_deadline"] is False
    P = _as_printed(out["path"])
    c = float(clearance or 0.0)
    assert out["clearance_m"] == c
    v = MotionValidator(project.world, project.robot, clearance=c)
    r = project.robot
    assert v.check_path(P, start=r.start, goal=r.goal).ok
    assert out["length_m"] == pytest.approx(float(np.hypot(*np.diff(P[:, :2], axis=0).T).sum()), rel=1e-12)
    if c:
        blocks = shapely.union_all([geo.to_shapely(b.points) for b in project.world.blocks])
        for q in P:
            fp = geo.to_shapely(geo.place(r.shape, *q))
            assert fp.distance(blocks) >= c - 1e-9


def test_clearance_from_the_project_robot_and_round_trip(tmp_path, capsys):
    project = make("office", 0)
    project.robot.clearance = 0.04
    location = _save(project, tmp_path, "office")
    back = read_project(location)
    assert back.robot.clearance == 0.04
    code, out, _ = _mrs_json(capsys, location)
    assert code == 0 and out["clearance_m"] == 0.04  # the project's robot's clearance
    assert MotionValidator(back.world, back.robot).path_valid(_as_printed(out["path"]))  # 0.04 from the robot
    code, out, _ = _mrs_json(capsys, location, "--clearance", "0")
    assert code == 0 and out["clearance_m"] == 0.0


def test_negative_clearance_is_refused(tmp_path, capsys):
    project = make("office", 0)
    location = _save(project, tmp_path, "office")
    assert main(["plan", location, "--clearance", "-0.1"]) == 2
    _, err = capsys.readouterr()
    assert "--clearance" in err and "Traceback" not in err
    robot_xml = FsPath(location) / "robot.xml"
    robot_xml.write_text(robot_xml.read_text().replace('name="robot"', 'name="robot" clearance="-1"', 1))
    assert main(["plan", location]) == 2
    _, err = capsys.readouterr()
    assert "robot.xml" in err and "clearance" in err and "Traceback" not in err


def test_clearance_grows_the_checked_footprint():
    """A motion passing a block at 5 cm is free without clearance and with 4 cm, not with 6 cm."""
    project = make("office", 0)
    project.world.blocks = project.world.blocks[:0]
    r = project.robot  # 0.8 x 0.5
    from core.world.model import Block
    project.world.blocks = [Block(name="b", points=geo.rectangle(1.0, 1.0, (3.0, 2.0 + 0.5 + 0.25 + 0.05)))]
    a, b = (1.5, 2.0, 0.0), (4.5, 2.0, 0.0)
    assert MotionValidator(project.world, r).motion_free(a, b)
    assert MotionValidator(project.world, r, clearance=0.04).motion_free(a, b)
    assert not MotionValidator(project.world, r, clearance=0.06).motion_free(a, b)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_robot_wider_than_every_door_is_proved_unsolvable(seed, tmp_path, capsys):
    """A 1.0 m wide robot in the office of 0.9 m doors: "no path (proved: ...)", exit 1, after
    the planner's first PROVE_AFTER iterations -- an iteration count, not the time limit."""
    from core.planning.tree import PROVE_AFTER

    project = make("office", seed)
    project.robot.shape = geo.rectangle(1.0, 1.0)
    project.robot.start.x, project.robot.start.y = _room_centre(project, project.robot.start)
    project.robot.goal.x, project.robot.goal.y = _room_centre(project, project.robot.goal)
    location = _save(project, tmp_path, "wide")
    code, out, err = _mrs_json(capsys, location)
    assert code == 1 and out["found"] is False and out["stop_reason"] == "unsolvable"
    assert out["message"].startswith("no path (proved: ") and out["iterations"] == PROVE_AFTER
    assert out["cut_by_deadline"] is False
    assert main(["plan", location, *NO_LIMIT]) == 1
    text, _ = capsys.readouterr()
    assert text.startswith("no path (proved: ")


def _room_centre(project, pose):
    """The free point nearest the pose on a 5 cm grid (the 1 m robot must fit at start and goal)."""
    v = MotionValidator(project.world, project.robot)
    for d in np.arange(0.0, 2.0, 0.05):
        for a in np.linspace(0, 2 * math.pi, 16, endpoint=False):
            q = (pose.x + d * math.cos(a), pose.y + d * math.sin(a), pose.theta)
            if v.is_valid(q):
                return q[0], q[1]
    raise AssertionError("no free place near the pose")


@pytest.mark.parametrize("family", ["office", "comb", "piano", "spiral", "warehouse"])
def test_no_proof_where_a_path_exists(family):
    for seed in range(3):
        p = make(family, seed)
        assert prove_unsolvable(p.world, p.robot.shape, p.robot.start, p.robot.goal) is None


def test_inscribed_radius_of_an_off_centre_footprint():
    assert inscribed_radius(geo.rectangle(0.6, 0.4)) == pytest.approx(0.2)
    assert inscribed_radius(geo.rectangle(0.6, 0.4, (0.25, 0.0))) == pytest.approx(0.05)


def test_the_deadline_cut_is_reported_and_same_budget_same_path(fake_clock):
    """Same seed and no deadline: the same path twice, not cut.  With a deadline that ends the
    optimisation (a fake clock: 1 ms per reading), the result says it was cut."""
    project = make("clutter", 2)
    pr = PlanningProblem.from_project(project, seed=2, timeout=1e9, max_iterations=100_000)
    raw = plan(pr).path
    a = optimise(pr, raw, seed=2)
    b = optimise(pr, raw, seed=2)
    assert not a.cut_by_deadline and not b.cut_by_deadline
    assert a.path.as_array().tolist() == b.path.as_array().tolist()
    from canopen import clock

    c = optimise(pr, raw, seed=2, deadline=clock.perf_counter() + 0.05)
    assert c.cut_by_deadline and pr.validator.path_valid(c.path)


def test_cli_reports_the_cut(tmp_path, capsys, fake_clock):
    project = make("clutter", 2)
    location = _save(project, tmp_path, "clutter")
    # on the fake clock the search takes about 38 readings and the optimisation 256: 0.15 s cuts it
    code = main(["plan", location, "--max-iterations", "100000", "--timeout", "0.15", "--json"])
    out = json.loads(capsys.readouterr()[0])
    assert code == 0 and out["found"] and out["cut_by_deadline"] is True and out["verified"] is True
    assert MotionValidator(project.world, project.robot).path_valid(_as_printed(out["path"]))


class _StopAfter:
    """Set after ``n`` looks."""

    def __init__(self, n):
        self.n = n

    def is_set(self):
        self.n -= 1
        return self.n < 0


def test_free_motions_in_batches_agree_and_stop_conservatively():
    project = make("clutter", 0)
    v = MotionValidator(project.world, project.robot)
    rng = np.random.default_rng(5)
    A = np.column_stack([rng.uniform(0, 20, 2000), rng.uniform(0, 20, 2000), rng.uniform(-3, 3, 2000)])
    B = A + np.column_stack([rng.normal(0, 1.0, 2000), rng.normal(0, 1.0, 2000), rng.normal(0, 0.5, 2000)])
    whole = v.motions_free(A, B)
    assert whole.any() and not whole.all()
    assert (free_motions(v, A, B, Stop()) == whole).all()
    part = free_motions(v, A, B, _StopAfter(2))
    assert (part <= whole).all() and part.sum() < whole.sum()  # unchecked ones count as not free


def test_densify_is_capped_for_a_tiny_robot_on_a_long_path():
    """A 2 x 1 cm robot across a 1 km hall: SHORTEN densifies to at most MAX_DENSE configurations
    (it used to make ~70 000 and run out of memory)."""
    from core.world.model import Kinematics, Pose, Project, Robot, Wall, World

    world = World(wall=Wall(name="w", points=geo.rectangle(1000, 1000, (500, 500))), blocks=[])
    robot = Robot(name="r", shape=geo.rectangle(0.02, 0.01), start=Pose(1, 1, 0), goal=Pose(999, 999, 1.0),
                  kinematics=Kinematics())
    project = Project(name="tiny", world=world, robot=robot)
    v = MotionValidator(project.world, robot)
    P = np.array([[1, 1, 0], [999, 999, 1.0]])
    spacing = math.dist(P[0, :2], P[1, :2]) / MAX_DENSE
    assert len(densify(P, spacing, v)) <= MAX_DENSE + 1
    out = shorten_path(P, v, Stop())
    assert len(out) <= MAX_DENSE + 1 and v.path_valid(out)


def test_the_proof_is_an_option_of_the_api():
    """``plan`` proves only when asked (``options={"prove": True}``, as ``mrs plan`` does): the
    studio's and the API's runs stop as before."""
    from core.world.model import Block

    p = make("office", 0)
    g = p.robot.goal
    p.world.blocks = p.world.blocks + [Block(name=f"cage{i}", points=pts) for i, pts in enumerate([
        geo.rectangle(2.0, 0.1, (g.x, g.y + 0.8)), geo.rectangle(2.0, 0.1, (g.x, g.y - 0.8)),
        geo.rectangle(0.1, 1.5, (g.x - 0.95, g.y)), geo.rectangle(0.1, 1.5, (g.x + 0.95, g.y))])]
    p.world.blocks = [b for b in p.world.blocks if not geo.to_shapely(b.points).intersects(
        geo.to_shapely(p.robot.footprint_at(g)))]
    proved = plan(PlanningProblem.from_project(p, seed=1, timeout=1e9, max_iterations=5000, options={"prove": True}))
    assert proved.stop_reason == "unsolvable" and proved.message.startswith("no path (proved: ")
    plain = plan(PlanningProblem.from_project(p, seed=1, timeout=1e9, max_iterations=2000))
    assert plain.stop_reason == "max-iterations" and plain.iterations == 2000 and plain.message == ""


# --------------------------------------------------------------------------- huge polygons

def _wavy(n, r, cx, cy, seed, bumps=5, amp=0.1, noise=3e-4):
    """A finely digitised wavy ring of ``n`` vertices (radius r, ``bumps`` long waves, sub-mm noise)."""
    rng = np.random.default_rng(seed)
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    rad = r * (1 + amp * np.sin(bumps * a + rng.uniform(0, 6))) + noise * rng.standard_normal(n)
    return [(float(cx + q * math.cos(t)), float(cy + q * math.sin(t))) for q, t in zip(rad, a)]


@pytest.mark.parametrize("seed", range(4))
def test_huge_polygons_are_simplified_on_the_safe_side(seed):
    """A 20 000-vertex wall and a 12 000-vertex block (generated, seeded): the checker works on a
    few hundred pieces, and its pose rule is conservative against shapely on the original polygons
    (never free where they collide) and agrees with it wherever the footprint is clear of every
    boundary by more than the tolerance."""
    from core.motion.checker import ShapelyPoseReference
    from core.motion.pieces import SIMPLIFY_ABOVE, simplified, simplify_tolerance
    from core.world.model import Block, Kinematics, Pose, Robot, Wall, World

    wall = _wavy(20_000, 10.0, 12, 12, seed)
    blob = _wavy(12_000, 2.0, 12 + seed * 0.3, 12, seed + 100, bumps=7, amp=0.3)
    assert len(wall) > SIMPLIFY_ABOVE and len(blob) > SIMPLIFY_ABOVE
    world = World(wall=Wall(name="w", points=wall), blocks=[Block(name="blob", points=blob)])
    robot = Robot(name="r", shape=geo.rectangle(0.6, 0.4), kinematics=Kinematics())
    tol = simplify_tolerance(robot.shape)
    assert 0 < tol <= 0.002
    grown, shrunk = simplified(blob, tol, grow=True), simplified(wall, tol, grow=False)
    assert grown is not None and shrunk is not None
    assert grown.covers(geo.to_shapely(blob)) and geo.to_shapely(wall).covers(shrunk)
    assert shapely.hausdorff_distance(grown, geo.to_shapely(blob)) < 3 * tol
    v = MotionValidator(world, robot)
    assert v._motion.n_obstacles < 2000  # instead of ~15 000 triangles' pieces
    ref = ShapelyPoseReference(world, robot)
    boundaries = shapely.union(geo.to_shapely(wall).exterior, geo.to_shapely(blob).exterior)
    rng = np.random.default_rng(seed)
    Q = np.column_stack([rng.uniform(1, 23, 1500), rng.uniform(1, 23, 1500), rng.uniform(-math.pi, math.pi, 1500)])
    free = v.poses_valid(Q)
    clear_far = 0
    for q, f in zip(Q, free):
        truth = ref.is_free(Pose(*q))
        assert truth or not f, q  # conservative: never free where the original collides
        if geo.to_shapely(robot.footprint_at(Pose(*q))).distance(boundaries) > 2 * tol:
            clear_far += 1
            assert f == truth, q
    assert clear_far > 1000


def test_small_polygons_are_not_simplified():
    from core.motion.pieces import simplified

    star = [(math.cos(a) * (1 + 0.5 * (i % 2)), math.sin(a) * (1 + 0.5 * (i % 2)))
            for i, a in enumerate(np.linspace(0, 2 * math.pi, 2000, endpoint=False))]
    assert simplified(star, 0.002, grow=True) is None


def test_mrs_plan_prepares_the_world_once(tmp_path, capsys, monkeypatch):
    """Reading the project checks the start and the goal on a prepared world; the plan reuses it
    (a 2 000-vertex star took its set-up twice)."""
    from core.motion import checker

    made = []
    real = checker.MotionChecker.__init__

    def counting(self, *a, **kw):
        made.append(1)
        real(self, *a, **kw)

    monkeypatch.setattr(checker.MotionChecker, "__init__", counting)
    location = _save(make("forest100", 1), tmp_path, "forest")
    made.clear()  # (making the family checks its start and goal)
    code, out, err = _mrs_json(capsys, location, "--seed", "1")
    assert code == 0 and out["found"] and out["verified"] is True, err
    assert len(made) == 1


@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="the supervisor needs fork")
def test_the_supervisor_ends_a_command_whose_interpreter_is_held(tmp_path):
    """Run as the mrs command, the work goes on in a child of the process the caller waits for:
    when the child holds the interpreter (here a C call through ``ctypes.PyDLL``, which keeps the
    GIL: the guard thread cannot run), the supervisor still prints one JSON object and exits 1
    at --timeout.  The 30 s call never returns before that (no clock bound: it is killed)."""
    import subprocess

    script = tmp_path / "stuck.py"
    script.write_text(
        "import ctypes, sys\n"
        "import core.cli.plan as P\n"
        "def stuck(args, guard, started, hard):\n"
        "    ctypes.PyDLL(None).sleep(30)\n"
        "    print('AWAKE')\n"
        "    return 0\n"
        "P._work = stuck\n"
        "sys.argv = ['mrs', 'plan', 'no-such-project', '--json', '--timeout', '1']\n"
        "from core.cli import main\n"
        "sys.exit(main())\n")
    r = subprocess.run([sys.executable, str(script)], cwd=ROOT, capture_output=True, text=True, timeout=600,
                       env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 1, r.stderr
    out = json.loads(r.stdout)  # exactly one object
    assert out["found"] is False and out["cut_by_deadline"] is True and "AWAKE" not in r.stdout
