"""SHORTEN after RRPC: valid, never longer, headings untouched, can be turned off, bounded."""
from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path as FsPath

import numpy as np
import pytest

from core.cli import main
from core.planning import PlanningProblem, optimise, path_length, plan, rrpc
from core.planning.base import Stop
from core.planning.shorten import shorten_path
from core.world.project import read_project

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
    out = shorten_path(P, __import__("core.motion.validator", fromlist=["MotionValidator"]).MotionValidator(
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


def test_unturn_removes_needless_rotation_and_keeps_positions():
    """A path that spins back and forth through an empty room: SHORTEN's unturn leaves the turning
    the start and goal need (none here); with ``turn=False`` the spins stay."""
    from core.planning.shorten import turning, unturn, unturn_spans
    from core.motion.validator import MotionValidator

    project = read_project(ROOT / "projects" / "room.mrp")
    project.world.blocks = []
    v = MotionValidator(project.world, project.robot)
    P = np.array([(1, 1, 0.0), (3, 3, 1.5), (5, 4, -1.0), (7, 5, 2.0), (9, 6, 0.0)], float)
    out = shorten_path(P, v, Stop())
    assert turning(out) == pytest.approx(0.0, abs=1e-9)
    assert v.check_path(out, start=tuple(P[0]), goal=tuple(P[-1])).ok
    assert path_length(out) <= path_length(P) + 1e-9
    for step in (unturn_spans(P, v, 24, Stop()), unturn(P, v, 40, Stop())):
        assert (step[:, :2] == P[:, :2]).all()  # positions never move
        assert turning(step) < 0.05 and v.path_valid(step)


def test_unturn_keeps_the_turn_a_door_needs():
    """The door family: the 0.9 m robot must turn at least ~57 degrees each way to pass the 0.55 m
    door, so the optimised path still turns (>= 100 degrees in all), is valid, and turns no more
    than the RRPC path."""
    from core.planning.shorten import turning

    for seed in (0, 1):
        project = make("door", seed)
        pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
        raw = plan(pr).path
        out = optimise(pr, raw, seed=seed)
        thesis = rrpc(pr, raw, seed=seed)
        r = project.robot
        assert pr.validator.check_path(out.path, start=r.start, goal=r.goal).ok
        t = turning(out.path.as_array())
        assert math.radians(100) <= t <= turning(thesis.path.as_array()) + 1e-9


def _forest_rrpc(seed):
    project = make("forest100", seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
    return project, pr, rrpc(pr, plan(pr).path, seed=seed).path.as_array()


@pytest.mark.parametrize("seed", [1, 2])
def test_visibility_search_shortens_a_forest_where_sliding_alone_did_not(seed):
    """forest100 seeds 1 and 2: slide + shortcut alone stop ~15 % above the inscribed-disc bound
    (the path wraps the wrong side of blocks); with the visibility search SHORTEN gets within 10 %
    of it, valid under the exact check and never longer than the RRPC path."""
    from lower_bound import disc_shortest_path

    project, pr, P = _forest_rrpc(seed)
    v = pr.validator
    old = shorten_path(P, v, Stop(), search=False)
    new = shorten_path(P, v, Stop())
    bound = disc_shortest_path(project)
    assert path_length(new) <= path_length(P) + 1e-9
    assert path_length(new) <= 0.95 * path_length(old)
    assert path_length(old) > 1.10 * bound >= path_length(new)
    r = project.robot
    assert v.check_path(new, start=r.start, goal=r.goal).ok


@pytest.mark.parametrize("family,seed", [("forest100", 0), ("forest25", 3), ("room", 1), ("bug-trap", 2),
                                         ("nonconvex", 5), ("door", 4)])
def test_visibility_search_is_valid_and_never_longer(family, seed):
    """The search alone, on the RRPC path as it is (and densified): every result passes the exact
    check and is no longer than its input; with no rounds, or stopped, it returns the input."""
    from core.planning.shorten import densify, visibility

    project = make(family, seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
    P = rrpc(pr, plan(pr).path, seed=seed).path.as_array()
    v = pr.validator
    r = project.robot
    for Q in (P, densify(P, 2 * v.radius, v)):
        out = visibility(Q, v, Stop())
        assert path_length(out) <= path_length(Q) + 1e-9
        assert v.check_path(out, start=r.start, goal=r.goal).ok
        assert (out[0] == Q[0]).all() and (out[-1] == Q[-1]).all()
        assert (visibility(Q, v, Stop(), rounds=0) == Q).all()
        stopped = threading.Event()
        stopped.set()
        assert (visibility(Q, v, Stop(stopped)) == Q).all()


def test_corners_lie_outside_blocks_at_the_offset():
    """One point per convex corner of a block, ``offset`` from that corner and from the block
    (along the bisector); a convex wall has no reflex corner, so none of its."""
    import copy

    import shapely

    from core.world import geometry as geo
    from core.planning.shorten import corners

    project = make("forest25", 7)
    for b in project.world.blocks[:6]:
        w = copy.deepcopy(project.world)
        w.blocks = [b]
        C = corners(w, 0.3)
        poly = geo.to_shapely(b.points)
        assert len(C) == len(poly.exterior.coords) - 1 == 4
        assert np.allclose(shapely.distance(poly, shapely.points(C)), 0.3)
        V = np.asarray(poly.exterior.coords)[:-1]
        assert np.allclose(np.min(np.hypot(*(C[:, None] - V[None]).transpose(2, 0, 1)), axis=1), 0.3)


@pytest.mark.parametrize("family,seed", [("clutter", 0), ("forest100", 1), ("office", 2), ("maze", 3),
                                         ("nonconvex", 4), ("door", 5), ("warehouse", 6)])
def test_disc_filter_only_decides_what_the_exact_check_decides(family, seed):
    """``DiscFilter``: ``clear`` motions pass the exact check, motions ``maybe_free`` rejects fail
    it -- on random motions (long and short, turning and in place) in generated worlds, and each
    decides a real share of them; ``free_motions`` gives exactly the exact check's answers."""
    from core.planning.shorten import disc_filter, free_motions
    from core.planning.space import problem_validator

    project = make(family, seed)
    v = problem_validator(PlanningProblem.from_project(project, seed=seed))
    f = disc_filter(v)
    rng = np.random.default_rng(100 + seed)
    W = np.asarray(project.world.wall.points, dtype=float)
    (x0, y0), (x1, y1) = W.min(0), W.max(0)
    n = 1500
    A = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(-3, 3, n)])
    B = A + np.column_stack([rng.normal(0, 1.5, n), rng.normal(0, 1.5, n), rng.normal(0, 1, n)])
    B[:200, :2] = A[:200, :2]  # turning in place
    exact = v.motions_free(A, B)
    clear, maybe = f.clear(A, B), f.maybe_free(A, B)
    assert not (clear & ~exact).any()
    assert not (~maybe & exact).any()
    assert clear.sum() > 0.3 * exact.sum() and (~maybe).sum() > 0.3 * (~exact).sum()
    assert (free_motions(v, A, B) == exact).all()
    assert (free_motions(v, A, B, Stop()) == exact).all()


@pytest.mark.parametrize("family,seed", [("clutter", 0), ("forest100", 1), ("office", 2), ("maze", 3),
                                         ("nonconvex", 4), ("spiral", 5), ("warehouse", 6), ("forest400", 7)])
def test_visibility_prefilter_agrees_with_covers_and_the_exact_check(family, seed):
    """The visibility search's prefilter (``_sees``: prepared ``contains_properly`` of the disc's
    free space) gives ``covers``'s answers (what it replaced: the same graph, so the same paths)
    on segments between valid poses and the obstacles' corners in generated worlds, and never
    rejects a motion the exact check passes; it rejects a real share."""
    import shapely

    from core.planning.disc import disc_free_space, inscribed_radius
    from core.planning.shorten import VIS_OFFSET, _sees, corners
    from core.planning.space import problem_validator

    project = make(family, seed)
    v = problem_validator(PlanningProblem.from_project(project, seed=seed))
    free = disc_free_space(project.world, inscribed_radius(getattr(v, "shape", v.robot.shape)))
    shapely.prepare(free)
    rng = np.random.default_rng(200 + seed)
    W = np.asarray(project.world.wall.points, dtype=float)
    (x0, y0), (x1, y1) = W.min(0), W.max(0)
    poses = np.column_stack([rng.uniform(x0, x1, 3000), rng.uniform(y0, y1, 3000), rng.uniform(-3, 3, 3000)])
    C = corners(project.world, VIS_OFFSET * v.radius)
    C = np.column_stack([C, rng.uniform(-3, 3, len(C))])
    nodes = np.vstack([poses, C])
    nodes = nodes[v.poses_valid(nodes)]
    n = 2000
    i, j = rng.integers(0, len(nodes), n), rng.integers(0, len(nodes), n)
    A, B = nodes[i], nodes[j].copy()
    B[:, 2] = A[:, 2]  # pure translations, as the search's motions between nodes of one heading
    sees = _sees(free, A[:, :2], B[:, :2])
    covers = shapely.covers(free, shapely.linestrings(np.stack([A[:, :2], B[:, :2]], axis=1)))
    assert (sees == covers).all()
    exact = v.motions_free(A, B)
    assert not (exact & ~sees).any()
    assert (~sees).sum() > 0.3 * n and sees.sum() >= exact.sum() > 0


@pytest.mark.parametrize("family,seed", [("blocks1500", 2), ("forest800", 3), ("clutter", 4), ("warehouse", 5)])
def test_visibility_prefilter_in_a_corridor_asks_every_block_beyond_it(family, seed):
    """The search's free space knows only the blocks near the path (a corridor): a segment that
    leaves the corridor is asked about every block (``DiscFilter.maybe_free``).  On random
    segments between valid poses of generated worlds -- long ones crossing the corridor included --
    the prefilter never rejects a motion the exact check passes, and rejects segments that leave
    the corridor through blocks it never saw (which the corridor alone passed)."""
    import shapely

    from core.planning.disc import disc_space, inscribed_radius
    from core.planning.shorten import _sees, disc_filter
    from core.planning.space import problem_validator

    project = make(family, seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
    v = problem_validator(pr)
    P = plan(pr).path.as_array()
    corridor = shapely.LineString(P[:, :2]).buffer(2.0, quad_segs=2)
    wall, grown = disc_space(project.world, inscribed_radius(getattr(v, "shape", v.robot.shape)))
    near = [g for g in grown if g.intersects(corridor)]
    free = wall.difference(shapely.union_all(near)) if near else wall
    shapely.prepare(free)
    shapely.prepare(corridor)
    rng = np.random.default_rng(300 + seed)
    W = np.asarray(project.world.wall.points, dtype=float)
    (x0, y0), (x1, y1) = W.min(0), W.max(0)
    # nodes near the path (as the search's) and anywhere
    k = rng.integers(0, len(P) - 1, 3000)
    t = rng.uniform(0, 1, (3000, 1))
    near_pts = P[k, :2] + t * (P[k + 1, :2] - P[k, :2]) + rng.normal(0, 0.7, (3000, 2))
    anywhere = np.column_stack([rng.uniform(x0, x1, 1000), rng.uniform(y0, y1, 1000)])
    nodes = np.vstack([near_pts, anywhere])
    nodes = np.column_stack([nodes, rng.uniform(-3, 3, len(nodes))])
    nodes = nodes[v.poses_valid(nodes)]
    n = 3000
    i, j = rng.integers(0, len(nodes), n), rng.integers(0, len(nodes), n)
    A, B = nodes[i], nodes[j].copy()
    B[:, 2] = A[:, 2]
    alone = _sees(free, A[:, :2], B[:, :2])
    sees = _sees(free, A[:, :2], B[:, :2], corridor, disc_filter(v))
    exact = v.motions_free(A, B)
    assert not (exact & ~sees).any()
    assert not (sees & ~alone).any()  # only ever rejects more
    if family in ("blocks1500", "forest800"):
        assert (alone & ~sees).sum() > 20  # segments through blocks beyond the corridor


def test_segment_pieces_cover_the_segment_end_to_end():
    """``_pieces``: every segment cut into equal pieces of at most the given length, in order,
    each ending exactly where the next starts, the first at A and the last at B."""
    import shapely

    from core.planning.shorten import _pieces

    rng = np.random.default_rng(11)
    A = rng.uniform(-50, 50, (200, 2))
    B = A + rng.normal(0, 10, (200, 2)) * rng.uniform(0, 1, (200, 1)) ** 3
    B[:10] = A[:10]  # points
    owner, lines = _pieces(A, B, 2.0)
    C = shapely.get_coordinates(lines).reshape(-1, 2, 2)
    assert (np.diff(owner) >= 0).all() and set(owner) == set(range(200))
    L = np.hypot(*(C[:, 1] - C[:, 0]).T)
    assert (L <= 2.0 + 1e-9).all()
    for k in range(200):
        c = C[owner == k]
        assert (c[0, 0] == A[k]).all() and (c[-1, 1] == B[k]).all()
        assert (c[1:, 0] == c[:-1, 1]).all()
        assert L[owner == k].sum() == pytest.approx(math.hypot(*(B[k] - A[k])), abs=1e-9)


def test_visibility_search_finds_the_shorter_way_through_1500_blocks():
    """blocks1500 seed 0: the lazy search used to spend its 100 rounds on long chords through
    blocks beyond its corridor (each failing the exact check) and returned the path unchanged
    (186 m median on 5 seeds); asking every block about those, it finds a way >= 5 % shorter,
    valid under the exact check."""
    from core.planning.shorten import visibility

    project = make("blocks1500", 0)
    pr = PlanningProblem.from_project(project, seed=0, timeout=600, max_iterations=100_000)
    P = rrpc(pr, plan(pr).path, seed=0).path.as_array()
    v = pr.validator
    before = shorten_path(P, v, Stop(), search=False)
    from core.planning.shorten import densify

    out = visibility(densify(before, 2 * v.radius, v), v, Stop())
    r = project.robot
    assert path_length(out) <= 0.95 * path_length(before)
    assert v.check_path(out, start=r.start, goal=r.goal).ok


def _plain_dijkstra(W, s, t):
    """The reference: textbook Dijkstra over a dense matrix (inf: no edge); the cost or inf."""
    n = len(W)
    dist = np.full(n, np.inf)
    dist[s] = 0.0
    done = np.zeros(n, dtype=bool)
    for _ in range(n):
        u = int(np.argmin(np.where(done, np.inf, dist)))
        if done[u] or not np.isfinite(dist[u]):
            break
        done[u] = True
        dist = np.minimum(dist, np.where(done, dist, dist[u] + W[u]))
    return dist[t]


def test_lazy_search_shortest_path_is_dijkstras():
    """The lazy search's shortest path (``_shortest``, scipy's Dijkstra on the finite edges) is
    as short as textbook Dijkstra's on random geometric graphs; None when t is cut off or when
    the path is longer than the limit (and found when the limit is just above it)."""
    from core.planning.shorten import _Graph, _shortest

    rng = np.random.default_rng(5)
    found = 0
    for trial in range(40):
        n = 60
        xy = rng.uniform(0, 10, (n, 2))
        D = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))
        W = np.where(rng.uniform(size=(n, n)) < 0.15, D * rng.uniform(1.0, 1.5, (n, n)), np.inf)
        W = np.minimum(W, W.T)
        np.fill_diagonal(W, np.inf)
        best = _plain_dijkstra(W, 0, n - 1)
        got = _shortest(W, 0, n - 1)
        if not np.isfinite(best):
            assert got is None
            continue
        found += 1
        cost = lambda p: sum(W[a, b] for a, b in zip(p[:-1], p[1:]))  # noqa: E731
        assert got[0] == 0 and got[-1] == n - 1 and cost(got) == pytest.approx(best)
        assert _shortest(W, 0, n - 1, limit=best * (1 - 1e-9)) is None
        assert cost(_shortest(W, 0, n - 1, limit=best * (1 + 1e-9))) == pytest.approx(best)
        # the lazy search removes the edges of its path that failed: as if they were never there
        g = _Graph(W)
        a, b = np.array(got[:-1]), np.array(got[1:])
        g.remove(b[::2], a[::2])  # either order
        W2 = W.copy()
        W2[a[::2], b[::2]] = W2[b[::2], a[::2]] = np.inf
        best2, got2 = _plain_dijkstra(W2, 0, n - 1), g.shortest(0, n - 1)
        assert (got2 is None) == (not np.isfinite(best2))
        if got2 is not None:
            assert cost(got2) == pytest.approx(best2) and best2 >= best
    assert found > 10
    W = np.full((3, 3), np.inf)
    assert _shortest(W, 0, 2) is None


@pytest.mark.parametrize("family,seed", [("forest100", 0), ("clutter", 1), ("nonconvex", 2), ("warehouse", 3)])
def test_disc_route_reduced_graph_is_valid_and_as_short_as_the_full_graph(family, seed, monkeypatch):
    """``disc_route`` tests only the edges tangent at both corners: its route passes the exact
    check and is as short as the route over every visible edge (the tangent test off)."""
    import core.planning.disc as disc
    from core.planning.space import problem_validator

    project = make(family, seed)
    v = problem_validator(PlanningProblem.from_project(project, seed=seed))
    r = project.robot
    s, g = (r.start.x, r.start.y, r.start.theta), (r.goal.x, r.goal.y, r.goal.theta)
    R = disc.disc_route(v, s, g)
    assert R is not None and v.path_valid(R)
    assert tuple(R[0]) == s and tuple(R[-1]) == g
    monkeypatch.setattr(disc, "TANGENT_ONLY", False)
    full = disc.disc_route(v, s, g)
    assert path_length(R) == pytest.approx(path_length(full), rel=1e-9)


def _unturn_spans_one_at_a_time(P, validator, reach):
    """The reference: from each i, the farthest span i..j (within ``reach``) tried one at a time."""
    from core.planning.shorten import free_motions, turning
    from core.world.angles import wrap

    P = P.copy()
    n, i = len(P), 0
    while i < n - 2:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P[i:min(n, i + reach + 1), :2], axis=0).T))])
        best = None
        for j in range(min(n - 1, i + reach), i + 1, -1):
            seg = P[i:j + 1]
            if turning(seg) <= abs(wrap(P[j, 2] - P[i, 2])) + 1e-9:
                continue
            L = cum[j - i]
            f = cum[: j - i + 1] / L if L > 1e-12 else np.linspace(0.0, 1.0, j - i + 1)
            Q = seg.copy()
            Q[:, 2] = wrap(P[i, 2] + f * wrap(P[j, 2] - P[i, 2]))
            Q[-1, 2] = P[j, 2]
            if free_motions(validator, Q[:-1], Q[1:]).all():
                best = (j, Q)
                break
        if best is None:
            i += 1
            continue
        j, Q = best
        P[i + 1:j, 2] = Q[1:-1, 2]
        i = j
    return P


@pytest.mark.parametrize("family,seed", [("forest100", 1), ("thin-walls", 2), ("maze", 0)])
def test_unturn_spans_in_groups_is_the_one_at_a_time_answer(family, seed):
    """``unturn_spans`` checks the candidate spans in growing groups per batch: the same headings
    as trying them one at a time, farthest first, on densified RRPC paths with random headings."""
    from core.planning.shorten import densify, unturn_spans

    project = make(family, seed)
    pr = PlanningProblem.from_project(project, seed=seed, timeout=600, max_iterations=100_000)
    P = rrpc(pr, plan(pr).path, seed=seed).path.as_array()
    v = pr.validator
    P = densify(P, 2 * v.radius, v)
    rng = np.random.default_rng(seed)
    jitter = P.copy()
    jitter[1:-1, 2] += rng.normal(0, 0.3, len(P) - 2)
    jitter = jitter[v.poses_valid(jitter)]
    changed = 0
    for Q in (P, jitter):
        ref = _unturn_spans_one_at_a_time(Q, v, 24)
        assert np.array_equal(unturn_spans(Q, v, 24, Stop()), ref)
        changed += not np.array_equal(ref, Q)
    assert changed  # the jittered headings at least get spans
