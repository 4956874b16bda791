"""RRPC -- Random Removing Path Configuration (thesis, chapter 3.2), exactly as described:

    FIRST_PASS(P, E_max):
        err <- 0
        while err < E_max:
            q_rand <- RAND_CONF(P)                # a random inner configuration of the path
            if REMOVE_TEST(q_rand, P): P.remove_conf(q_rand)
            else: err <- err + 1
    SECOND_PASS(P, E_max):
        for i = 1 .. P.length - 1: insert the midpoint of q_i and q_{i+1}
        FIRST_PASS(P, E_max)

REMOVE_TEST keeps the path valid: the motion that replaces the two around the removed
configuration must be free (exact continuous check) and, for a differential robot, both turns it
changes must stay within max-turn (the final turn to the goal's theta stays exempt).

Extensions (off by default): ``schedule=REFINED`` (finer SECOND_PASSes) and, for turn-limited
robots, ``TURN_AWARE`` = MERGE_PASS (replace a few neighbours with fewer points placed within the
turn limit) plus restarts, then FEWEST (``core.planning.shorten.fewest_turns``: the fewest
configurations any subsequence of the path -- or of the raw path -- needs, by dynamic programming
over rotate-translate shortcuts with exact checks), never worse than the thesis's run (see
``merge_pass``, ``rrpc``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.world.model import DIFFERENTIAL, Path
from core.planning.base import PlanningProblem, Stop, make_rng
from core.planning.shorten import MIN_SEGMENT, fewest_turns
from core.planning.space import problem_validator
from core.planning.paths import TURN_EPS, path_array, path_length, to_path
from core.world.angles import wrap
from canopen import clock


@dataclass
class RrpcResult:
    path: Path
    raw_count: int
    count: int
    raw_length: float
    length: float
    time: float
    #: the thesis stage's figures when a later stage (``optimise``'s SHORTEN) changed the path
    rrpc_count: int | None = None
    rrpc_length: float | None = None
    #: the deadline ended some stage early (the path is valid but another run may differ)
    cut_by_deadline: bool = False

    @property
    def reduction(self) -> float:
        """Share of configurations removed (0..1)."""
        return 1.0 - self.count / self.raw_count if self.raw_count else 0.0


class _Remover:
    def __init__(self, problem: PlanningProblem, validator):
        self.validator = validator
        self.diff = problem.robot.kinematics.type == DIFFERENTIAL
        mt = problem.robot.kinematics.turn_limit
        self.max_turn = math.pi if mt is None else mt
        self.tests = 0
        #: no new segment shorter than this (metres; the merge runs set ``MIN_SEGMENT``, the thesis's run 0)
        self.min_seg = 0.0
        self.abort = None  # a threading.Event: stop early (the path so far is valid)

    def can_remove(self, P: list, i: int) -> bool:
        """REMOVE_TEST: may configuration i (0 < i < len-1) go?"""
        self.tests += 1
        a, b = P[i - 1], P[i + 1]
        if not self.diff:
            return self.validator.motion_free(a, b)
        # differential: arrival heading at a, the new segment a->b, then the next turn at b
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= max(1e-12, self.min_seg):
            return False
        h = math.atan2(b[1] - a[1], b[0] - a[0])
        h_in = P[0][2] if i - 1 == 0 else math.atan2(a[1] - P[i - 2][1], a[0] - P[i - 2][0])
        t1 = wrap(h - h_in)
        if abs(t1) > self.max_turn + TURN_EPS:
            return False
        A = [(a[0], a[1], h_in), (a[0], a[1], h)]
        B = [(a[0], a[1], h_in + t1), (b[0], b[1], h)]
        if i + 1 == len(P) - 1:
            t2 = wrap(b[2] - h)  # the final turn: exempt from the limit, but it must be free
        else:
            c = P[i + 2]
            t2 = wrap(math.atan2(c[1] - b[1], c[0] - b[0]) - h)
            if abs(t2) > self.max_turn + TURN_EPS:
                return False
        A.append((b[0], b[1], h))
        B.append((b[0], b[1], h + t2))
        return self.validator.all_free(np.asarray(A), np.asarray(B))

    def _heading_in(self, P: list, i: int) -> float:
        """The heading the robot has on arriving at P[i] (the start's theta at the start)."""
        j = i - 1
        while j >= 0 and math.hypot(P[i][0] - P[j][0], P[i][1] - P[j][1]) <= 1e-12:
            j -= 1
        if j < 0:
            return P[0][2]
        return math.atan2(P[i][1] - P[j][1], P[i][0] - P[j][0])

    def window_ok(self, P: list, i0: int, i1: int, inner: list) -> bool:
        """Would the path stay valid with P[i0+1 .. i1-1] replaced by ``inner`` (points (x, y))?
        Differential robots only: every changed turn within max-turn (the final turn to the goal's
        theta exempt) and every changed motion free (exact check)."""
        self.tests += 1
        pts = [(P[i0][0], P[i0][1])] + [(q[0], q[1]) for q in inner] + [(P[i1][0], P[i1][1])]
        heading = self._heading_in(P, i0)
        A, B = [], []
        for k in range(len(pts) - 1):
            (x0, y0), (x1, y1) = pts[k], pts[k + 1]
            if math.hypot(x1 - x0, y1 - y0) <= max(1e-12, self.min_seg):
                return False
            h = math.atan2(y1 - y0, x1 - x0)
            t = wrap(h - heading)
            if abs(t) > self.max_turn + TURN_EPS:
                return False
            A.append((x0, y0, heading))
            B.append((x0, y0, heading + t))
            A.append((x0, y0, h))
            B.append((x1, y1, h))
            heading = h
        bx, by = pts[-1]
        if i1 == len(P) - 1:
            t = wrap(P[i1][2] - heading)  # the final turn: exempt from the limit, but it must be free
        else:
            c = P[i1 + 1]
            if math.hypot(c[0] - bx, c[1] - by) <= 1e-12:
                return False
            t = wrap(math.atan2(c[1] - by, c[0] - bx) - heading)
            if abs(t) > self.max_turn + TURN_EPS:
                return False
        A.append((bx, by, heading))
        B.append((bx, by, heading + t))
        return self.validator.all_free(np.asarray(A), np.asarray(B))

    def heading_out(self, P: list, i1: int):
        """The heading leaving P[i1] towards P[i1+1] (None at the goal: its final turn is exempt)."""
        if i1 == len(P) - 1:
            return None
        c, b = P[i1 + 1], P[i1]
        return math.atan2(c[1] - b[1], c[0] - b[0])

    def best_merge(self, P: list, i: int, k: int, n_angles: int = 9):
        """The shortest single point q that can replace the ``k`` configurations P[i .. i+k-1]:
        the incoming heading h1 (a -> q) and the outgoing one h2 (q -> b) are sampled within the
        turn limit at a, at q and at b; q is where the ray from a at h1 meets the ray into b at h2.
        All candidates are checked in one exact vectorised call; None if none is free."""
        a, b = P[i - 1], P[i + k]
        h0 = self._heading_in(P, i - 1)
        ho = self.heading_out(P, i + k)
        m = self.max_turn
        offs = np.linspace(-m, m, n_angles)
        h1 = h0 + offs
        c2 = np.arctan2(b[1] - a[1], b[0] - a[0]) if ho is None else ho
        h2 = c2 + (offs if ho is not None else np.linspace(-math.pi, math.pi, 2 * n_angles, endpoint=False))
        H1, H2 = np.meshgrid(h1, h2, indexing="ij")
        H1, H2 = H1.ravel(), H2.ravel()
        t12 = np.asarray(wrap(H2 - H1))
        ok = np.abs(t12) <= m
        u1 = np.stack([np.cos(H1), np.sin(H1)], 1)
        u2 = np.stack([np.cos(H2), np.sin(H2)], 1)
        d = np.array([b[0] - a[0], b[1] - a[1]])
        den = u1[:, 0] * u2[:, 1] - u1[:, 1] * u2[:, 0]
        good = ok & (np.abs(den) > 1e-9)
        den = np.where(good, den, 1.0)
        s = (d[0] * u2[:, 1] - d[1] * u2[:, 0]) / den
        t = (u1[:, 0] * d[1] - u1[:, 1] * d[0]) / den
        lo = max(1e-6, self.min_seg)
        good &= (s > lo) & (t > lo)
        if not good.any():
            return None
        idx = np.flatnonzero(good)
        idx = idx[np.argsort((s + t)[idx], kind="stable")]
        H1, H2, s, t12 = H1[idx], H2[idx], s[idx], t12[idx]
        q = np.array([a[0], a[1]]) + s[:, None] * u1[idx]
        n = len(idx)
        t0 = np.asarray(wrap(H1 - h0))
        tb = np.asarray(wrap((P[i + k][2] if ho is None else ho) - H2))
        ax, ay = np.full(n, a[0]), np.full(n, a[1])
        bx, by = np.full(n, b[0]), np.full(n, b[1])
        A = np.stack([np.stack([ax, ay, np.full(n, h0)], 1), np.stack([ax, ay, H1], 1),
                      np.stack([q[:, 0], q[:, 1], H1], 1), np.stack([q[:, 0], q[:, 1], H2], 1),
                      np.stack([bx, by, H2], 1)], 1)
        B = np.stack([np.stack([ax, ay, h0 + t0], 1), np.stack([q[:, 0], q[:, 1], H1], 1),
                      np.stack([q[:, 0], q[:, 1], H1 + t12], 1), np.stack([bx, by, H2], 1),
                      np.stack([bx, by, H2 + tb], 1)], 1)
        free = self.validator.motions_free(A.reshape(-1, 3), B.reshape(-1, 3)).reshape(n, 5).all(axis=1)
        for j in np.flatnonzero(free):
            c = (float(q[j, 0]), float(q[j, 1]))
            if self.window_ok(P, i - 1, i + k, [c]):  # the exact check of the whole change, once more
                return c
        return None

    def shorten(self, P: list) -> list:
        """One sweep over the inner configurations: move each to the shortest free point that keeps
        the turns at it and at both neighbours within max-turn (``best_merge`` with one
        configuration), where that makes the path strictly shorter.  Straighter segments and turns
        at the limit let later removals and merges succeed."""
        for i in range(1, len(P) - 1):
            if self.abort is not None and self.abort.is_set():
                break
            c = self.best_merge(P, i, 1)
            if c is None:
                continue
            a, q, b = P[i - 1], P[i], P[i + 1]
            old = math.hypot(q[0] - a[0], q[1] - a[1]) + math.hypot(b[0] - q[0], b[1] - q[1])
            new = math.hypot(c[0] - a[0], c[1] - a[1]) + math.hypot(b[0] - c[0], b[1] - c[1])
            if new < old - 1e-9:
                P[i] = (c[0], c[1], math.atan2(c[1] - a[1], c[0] - a[0]))
        return P

    def best_merge2(self, P: list, i: int, k: int, n_angles: int = 5, fracs=(0.25, 0.5)):
        """The shortest pair of points (q1, q2) that can replace the ``k`` (>= 3) configurations
        P[i .. i+k-1]: headings h1 (a -> q1), h2 (q1 -> q2), h3 (q2 -> b) sampled within the turn
        limit, |a q1| a fraction of |a b|, q2 where the ray from q1 at h2 meets the ray into b at
        h3.  One exact vectorised check for all candidates; None if none is free."""
        a, b = P[i - 1], P[i + k]
        h0 = self._heading_in(P, i - 1)
        ho = self.heading_out(P, i + k)
        m = self.max_turn
        offs = np.linspace(-m, m, n_angles)
        dist = math.hypot(b[0] - a[0], b[1] - a[1])
        h1 = h0 + offs
        c3 = np.arctan2(b[1] - a[1], b[0] - a[0]) if ho is None else ho
        h3 = c3 + (offs if ho is not None else np.linspace(-math.pi, math.pi, 2 * n_angles, endpoint=False))
        G1, G3, F, O2 = np.meshgrid(h1, h3, np.asarray(fracs) * dist, offs, indexing="ij")
        H1, H3, S1 = G1.ravel(), G3.ravel(), F.ravel()
        H2 = H1 + O2.ravel()
        t23 = np.asarray(wrap(H3 - H2))
        good = np.abs(t23) <= m
        q1 = np.stack([a[0] + S1 * np.cos(H1), a[1] + S1 * np.sin(H1)], 1)
        u2 = np.stack([np.cos(H2), np.sin(H2)], 1)
        u3 = np.stack([np.cos(H3), np.sin(H3)], 1)
        d = np.array([b[0], b[1]]) - q1
        den = u2[:, 0] * u3[:, 1] - u2[:, 1] * u3[:, 0]
        good &= np.abs(den) > 1e-9
        den = np.where(good, den, 1.0)
        s = (d[:, 0] * u3[:, 1] - d[:, 1] * u3[:, 0]) / den
        t = (u2[:, 0] * d[:, 1] - u2[:, 1] * d[:, 0]) / den
        lo = max(1e-6, self.min_seg)
        good &= (s > lo) & (t > lo) & (S1 > lo)
        if not good.any():
            return None
        idx = np.flatnonzero(good)
        idx = idx[np.argsort((S1 + s + t)[idx], kind="stable")]
        H1, H2, H3, q1, s = H1[idx], H2[idx], H3[idx], q1[idx], s[idx]
        q2 = q1 + s[:, None] * u2[idx]
        n = len(idx)
        full = lambda v: np.full(n, v)  # noqa: E731
        t0 = np.asarray(wrap(H1 - h0))
        t12 = np.asarray(wrap(H2 - H1))
        t23 = np.asarray(wrap(H3 - H2))
        tb = np.asarray(wrap((P[i + k][2] if ho is None else ho) - H3))
        pa = (full(a[0]), full(a[1]))
        pb = (full(b[0]), full(b[1]))
        p1 = (q1[:, 0], q1[:, 1])
        p2 = (q2[:, 0], q2[:, 1])
        st = lambda p, h: np.stack([p[0], p[1], h], 1)  # noqa: E731
        A = np.stack([st(pa, full(h0)), st(pa, H1), st(p1, H1), st(p1, H2), st(p2, H2), st(p2, H3),
                      st(pb, H3)], 1)
        B = np.stack([st(pa, h0 + t0), st(p1, H1), st(p1, H1 + t12), st(p2, H2), st(p2, H2 + t23),
                      st(pb, H3), st(pb, H3 + tb)], 1)
        free = self.validator.motions_free(A.reshape(-1, 3), B.reshape(-1, 3)).reshape(n, 7).all(axis=1)
        for j in np.flatnonzero(free):
            c = [(float(q1[j, 0]), float(q1[j, 1])), (float(q2[j, 0]), float(q2[j, 1]))]
            if self.window_ok(P, i - 1, i + k, c):
                return c
        return None

    def split(self, a, b, parts: int) -> list:
        """Inner points cutting a -> b into ``parts`` equal pieces, kept only where every piece passes
        the check itself (see ``second_pass``)."""
        pts = []
        for k in range(1, parts):
            t = k / parts
            q = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, 0.0]
            q[2] = math.atan2(b[1] - a[1], b[0] - a[0]) if self.diff else wrap(a[2] + wrap(b[2] - a[2]) * t)
            pts.append(tuple(q))
        if not self.diff:
            seq = [a] + pts + [b]
            if not self.validator.motions_free(np.array(seq[:-1]), np.array(seq[1:])).all():
                return []
        return pts

    def midpoint(self, a, b):
        m = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, 0.0]
        if self.diff:
            m[2] = math.atan2(b[1] - a[1], b[0] - a[0])
        else:
            m[2] = wrap(a[2] + wrap(b[2] - a[2]) / 2)
        return tuple(m)


def first_pass(P: list, e_max: int, rng: np.random.Generator, remover: _Remover) -> list:
    err = 0
    while err < e_max and len(P) > 2:
        if remover.abort is not None and remover.abort.is_set():
            break
        i = int(rng.integers(1, len(P) - 1))
        if remover.can_remove(P, i):
            del P[i]
        else:
            err += 1
    return P


def merge_pass(P: list, e_max: int, rng: np.random.Generator, remover: _Remover, max_span: int = 3,
               two_share: float = 0.3, shorten: bool = True) -> list:
    """MERGE_PASS, an extension for turn-limited (differential) robots: like FIRST_PASS a random
    try per step and ``e_max`` failures end it, but a try replaces a run of neighbouring inner
    configurations with fewer new ones: 2 .. ``max_span`` of them with ONE point
    (``_Remover.best_merge``), or, with probability ``two_share``, 3 .. ``max_span`` + 1 of them
    with TWO points (``_Remover.best_merge2``).  Where removing one configuration would need a turn
    above max-turn, a point off the path often carries the two turns together.  With ``shorten``
    it first moves every configuration once where that shortens the path (``_Remover.shorten``).
    Every accepted change keeps the path valid (exact check).  A no-op for other robots."""
    if not remover.diff:
        return P
    if shorten:
        P = remover.shorten(P)
    err = 0
    while err < e_max and len(P) > 3:
        if remover.abort is not None and remover.abort.is_set():
            break
        two = rng.random() < two_share and len(P) > 4
        if two:
            k = min(int(rng.integers(3, max_span + 2)), len(P) - 2)
            i = int(rng.integers(1, len(P) - k))
            new = remover.best_merge2(P, i, k)
        else:
            k = min(int(rng.integers(2, max_span + 1)), len(P) - 2)
            i = int(rng.integers(1, len(P) - k))
            c = remover.best_merge(P, i, k)
            new = None if c is None else [c]
        if new is None:
            err += 1
            continue
        prev, out = P[i - 1], []
        for q in new:
            out.append((q[0], q[1], math.atan2(q[1] - prev[1], q[0] - prev[0])))
            prev = out[-1]
        P[i:i + k] = out
    return P


def second_pass(P: list, e_max: int, rng: np.random.Generator, remover: _Remover, parts: int = 2) -> list:
    if parts > 2:  # an extension: cut every segment into ``parts`` pieces (the thesis: 2, the midpoint)
        Q = [P[0]]
        for i in range(len(P) - 1):
            Q.extend(remover.split(P[i], P[i + 1], parts))
            Q.append(P[i + 1])
        return first_pass(Q, e_max, rng, remover)
    mids = [remover.midpoint(P[i], P[i + 1]) for i in range(len(P) - 1)]
    keep = [True] * len(mids)
    if remover.diff and remover.min_seg > 0:  # no halves shorter than the merge runs allow
        keep = [math.hypot(P[i + 1][0] - P[i][0], P[i + 1][1] - P[i][1]) >= 2 * remover.min_seg
                for i in range(len(mids))]
    if not remover.diff and mids:
        # the halves of a free motion are free, but the rotation bound is conservative and cut
        # differently for each half: keep only midpoints whose halves pass the check themselves
        A = np.array([q for i in range(len(mids)) for q in (P[i], mids[i])])
        B = np.array([q for i in range(len(mids)) for q in (mids[i], P[i + 1])])
        ok = remover.validator.motions_free(A, B).reshape(-1, 2).all(axis=1)
        keep = ok.tolist()
    Q = [P[0]]
    for i in range(len(P) - 1):
        if keep[i]:
            Q.append(mids[i])
        Q.append(P[i + 1])
    return first_pass(Q, e_max, rng, remover)


#: an extension: SECOND_PASS three times, cutting every segment into 8, then 4, then 2 pieces
#: (coarse to fine); shorter paths for a few milliseconds more (see docs/benchmarks.md)
REFINED = (8, 4, 2)

#: an extension for turn-limited robots (``rrpc(..., **TURN_AWARE)``): the thesis's run, then three
#: more runs that each add three rounds of MERGE_PASS + SECOND_PASS, then FEWEST (segments cut in
#: three) on the winner and on the raw path, then on the better with sideways candidates, and the
#: same from the thesis's run; the fewest configurations win (``bench/bench_rrpc.py``)
TURN_AWARE = {"merge_rounds": 3, "restarts": 3, "fewest": 3}
#: FEWEST's last call: candidates also moved sideways by these shares of the footprint's radius,
#: shortcuts over at most ``FEWEST_REACH`` segments (``bench/bench_rrpc.py`` chose them)
FEWEST_OFFSETS = (0.125, 0.375, 0.75)
FEWEST_REACH = 4
#: a faster turn-aware extension: the thesis's run, then FEWEST as in ``TURN_AWARE`` without the
#: merge runs (as few configurations on the planner's default raw paths, a few more on long
#: zig-zagging ones; 2-15x faster, ``bench/bench_rrpc.py``)
FEWEST_ONLY = {"fewest": 3}
#: the turn-aware extension as the last session left it (no FEWEST), for comparison
MERGE_ONLY = {"merge_rounds": 3, "restarts": 3}


def _one_run(P: list, e_max: int, rng, remover: _Remover, ks, merge_rounds: int) -> list:
    remover.min_seg = MIN_SEGMENT if merge_rounds > 0 else 0.0  # the thesis's run as the thesis has it
    P = first_pass(P, e_max, rng, remover)
    if merge_rounds <= 0:
        for k in ks:
            if remover.abort is not None and remover.abort.is_set():
                break
            P = second_pass(P, e_max, rng, remover, int(k))
        return P
    for r in range(merge_rounds):
        if remover.abort is not None and remover.abort.is_set():
            return P
        P = merge_pass(P, e_max, rng, remover)
        P = second_pass(P, e_max, rng, remover, int(ks[r % len(ks)]) if ks else 2)
    P = merge_pass(P, e_max, rng, remover)
    return first_pass(P, e_max, rng, remover)


def _fewer(F, P) -> bool:
    """Is path F better than P for a differential drive: fewer configurations, a segment shorter
    than ``MIN_SEGMENT`` (which a drive cannot execute) counting as one and a half more; then shorter?"""
    def key(Q):
        a = np.asarray(Q, dtype=float)
        seg = np.hypot(*np.diff(a[:, :2], axis=0).T)
        return len(a) + 1.5 * int((seg < MIN_SEGMENT).sum()), path_length(a)

    (cf, lf), (cp, lp) = key(F), key(P)
    return cf < cp or (cf == cp and lf < lp - 1e-12)


def _fewest_chain(best: list, first: list, raw: list, validator, max_turn: float, stop, pieces: int) -> list:
    """FEWEST after the runs: from the best run's path and (when it differs) the thesis's run's,
    each: FEWEST on it, on the raw path, then with sideways candidates on the better; the best
    of all wins (``_fewer``), so it is never worse than any start, nor than FEWEST_ONLY's chain."""
    offsets = tuple(f * validator.radius for f in FEWEST_OFFSETS)
    cache: dict[int, object] = {}

    def better(P, F):
        if F is not None and _fewer(F, P) and validator.path_valid(F):
            return [tuple(map(float, q)) for q in F]
        return P

    def chain(P):
        for src in (P, raw):
            if id(src) not in cache:
                cache[id(src)] = fewest_turns(src, validator, max_turn, stop, pieces=pieces)
            P = better(P, cache[id(src)])
        return better(P, fewest_turns(P, validator, max_turn, stop, pieces=pieces, offsets=offsets,
                                      reach=FEWEST_REACH))

    out = chain(best)
    if first is not None and first is not best and not stop.is_set():
        out = better(out, np.asarray(chain(first)))
    return out


def rrpc(problem: PlanningProblem, path, e_max: int = 50, seed: int | None = None, *, validator=None,
         second_passes: int = 1, parts: int = 2, schedule: tuple[int, ...] | None = None,
         merge_rounds: int = 0, restarts: int = 1, fewest: int = 0, abort=None, deadline: float | None = None,
         checker=None) -> RrpcResult:
    """Shorten ``path`` with RRPC (FIRST_PASS, then SECOND_PASS) keeping it valid.

    ``e_max`` is the number of failed removals that ends a pass; ``seed`` (default the
    problem's) makes it reproducible.  Extensions (the defaults are the thesis's):
    ``second_passes`` > 1 repeats SECOND_PASS; ``parts`` > 2 inserts ``parts - 1`` evenly spaced
    configurations per segment instead of the midpoint; ``schedule`` gives the ``parts`` of each
    SECOND_PASS explicitly (e.g. ``REFINED``), overriding both.  ``merge_rounds`` > 0 (turn-limited
    robots): after FIRST_PASS, that many rounds of MERGE_PASS + SECOND_PASS, then MERGE_PASS and
    FIRST_PASS once more.  ``restarts`` > 1: first the run as configured without merges (for
    ``merge_rounds`` > 0: the thesis's run), then ``restarts`` runs as configured, all from the
    raw path with one random stream; the result with the fewest configurations (then the shortest)
    wins, so it is never worse than the first.  ``fewest`` > 1 (turn-limited robots): then FEWEST
    (``core.planning.shorten.fewest_turns``, segments cut into ``fewest`` parts) on the winner, on
    the raw path, then on the better with candidates moved sideways (``FEWEST_OFFSETS``), and the
    same from the first run's path (``_fewest_chain``); again the fewest configurations (then the
    shortest) win.  ``abort`` (a ``threading.Event``) and
    ``deadline`` (a ``clock.perf_counter()`` value) end the passes early; every intermediate path
    is valid, so the result still is.  ``validator`` (a ``MotionValidator``; ``checker`` is its
    older name) is reused when given.
    """
    t0 = clock.perf_counter()
    raw = path_array(path)
    rng = make_rng(problem.seed if seed is None else seed)
    validator = validator or checker or problem_validator(problem)
    remover = _Remover(problem, validator)
    remover.abort = abort = Stop(abort, deadline)
    P0 = [tuple(map(float, q)) for q in raw]
    if remover.diff:  # an inner configuration's theta is the heading it arrives with
        for i in range(1, len(P0) - 1):
            a, b = P0[i - 1], P0[i]
            if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-12:
                P0[i] = (b[0], b[1], math.atan2(b[1] - a[1], b[0] - a[0]))
    ks = tuple(schedule) if schedule is not None else (parts,) * max(0, int(second_passes))
    merges = int(merge_rounds) if remover.diff else 0
    runs = [0] * (int(restarts) > 1 and merges > 0) + [merges] * max(1, int(restarts))
    best = first = None
    for m in runs:
        if best is not None and abort.is_set():
            break
        P = _one_run(list(P0), e_max, rng, remover, ks, m)
        first = P if first is None else first
        if best is None or (_fewer(P, best) if remover.diff and merges else
                            len(P) < len(best) or (len(P) == len(best) and path_length(P) < path_length(best))):
            best = P
    P = best
    if remover.diff and int(fewest) > 1 and not abort.is_set():
        P = _fewest_chain(best, first, P0, validator, remover.max_turn, abort, int(fewest))
    if remover.diff:  # the arrival headings of the configurations that stayed
        for i in range(1, len(P) - 1):
            a, b = P[i - 1], P[i]
            if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-12:
                P[i] = (b[0], b[1], math.atan2(b[1] - a[1], b[0] - a[0]))
    arr = np.asarray(P, dtype=float)
    src = path if isinstance(path, Path) else None
    out = to_path(arr, problem.robot, src.planner if src else None, src.seed if src else None)
    return RrpcResult(path=out, raw_count=len(raw), count=len(arr), raw_length=path_length(raw),
                      length=path_length(arr), time=clock.perf_counter() - t0, cut_by_deadline=abort.cut)
