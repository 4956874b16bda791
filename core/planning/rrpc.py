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
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..model import DIFFERENTIAL, Path
from .base import PlanningProblem
from .space import make_checker
from .validity import TURN_EPS, path_array, path_length, to_path


@dataclass
class RrpcResult:
    path: Path
    raw_count: int
    count: int
    raw_length: float
    length: float
    time: float

    @property
    def reduction(self) -> float:
        """Share of configurations removed (0..1)."""
        return 1.0 - self.count / self.raw_count if self.raw_count else 0.0


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Remover:
    def __init__(self, problem: PlanningProblem, checker):
        self.checker = checker
        self.diff = problem.robot.kinematics.type == DIFFERENTIAL
        mt = problem.robot.kinematics.max_turn
        self.max_turn = math.pi if mt is None else mt
        self.tests = 0
        self.abort = None  # a threading.Event: stop early (the path so far is valid)

    def can_remove(self, P: list, i: int) -> bool:
        """REMOVE_TEST: may configuration i (0 < i < len-1) go?"""
        self.tests += 1
        a, b = P[i - 1], P[i + 1]
        if not self.diff:
            return self.checker.motion_free(a, b)
        # differential: arrival heading at a, the new segment a->b, then the next turn at b
        if math.hypot(b[0] - a[0], b[1] - a[1]) <= 1e-12:
            return False
        h = math.atan2(b[1] - a[1], b[0] - a[0])
        h_in = P[0][2] if i - 1 == 0 else math.atan2(a[1] - P[i - 2][1], a[0] - P[i - 2][0])
        t1 = _wrap(h - h_in)
        if abs(t1) > self.max_turn + TURN_EPS:
            return False
        A = [(a[0], a[1], h_in), (a[0], a[1], h)]
        B = [(a[0], a[1], h_in + t1), (b[0], b[1], h)]
        if i + 1 == len(P) - 1:
            t2 = _wrap(b[2] - h)  # the final turn: exempt from the limit, but it must be free
        else:
            c = P[i + 2]
            t2 = _wrap(math.atan2(c[1] - b[1], c[0] - b[0]) - h)
            if abs(t2) > self.max_turn + TURN_EPS:
                return False
        A.append((b[0], b[1], h))
        B.append((b[0], b[1], h + t2))
        return bool(self.checker.motions_free(np.asarray(A), np.asarray(B)).all())

    def split(self, a, b, parts: int) -> list:
        """Inner points cutting a -> b into ``parts`` equal pieces, kept only where every piece passes
        the check itself (see ``second_pass``)."""
        pts = []
        for k in range(1, parts):
            t = k / parts
            q = [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, 0.0]
            q[2] = math.atan2(b[1] - a[1], b[0] - a[0]) if self.diff else _wrap(a[2] + _wrap(b[2] - a[2]) * t)
            pts.append(tuple(q))
        if not self.diff:
            seq = [a] + pts + [b]
            if not self.checker.motions_free(np.array(seq[:-1]), np.array(seq[1:])).all():
                return []
        return pts

    def midpoint(self, a, b):
        m = [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, 0.0]
        if self.diff:
            m[2] = math.atan2(b[1] - a[1], b[0] - a[0])
        else:
            m[2] = _wrap(a[2] + _wrap(b[2] - a[2]) / 2)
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


def second_pass(P: list, e_max: int, rng: np.random.Generator, remover: _Remover, parts: int = 2) -> list:
    if parts > 2:  # an extension: cut every segment into ``parts`` pieces (the thesis: 2, the midpoint)
        Q = [P[0]]
        for i in range(len(P) - 1):
            Q.extend(remover.split(P[i], P[i + 1], parts))
            Q.append(P[i + 1])
        return first_pass(Q, e_max, rng, remover)
    mids = [remover.midpoint(P[i], P[i + 1]) for i in range(len(P) - 1)]
    keep = [True] * len(mids)
    if not remover.diff and mids:
        # the halves of a free motion are free, but the rotation bound is conservative and cut
        # differently for each half: keep only midpoints whose halves pass the check themselves
        A = np.array([q for i in range(len(mids)) for q in (P[i], mids[i])])
        B = np.array([q for i in range(len(mids)) for q in (mids[i], P[i + 1])])
        ok = remover.checker.motions_free(A, B).reshape(-1, 2).all(axis=1)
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


def rrpc(problem: PlanningProblem, path, e_max: int = 50, seed: int | None = None, *, checker=None,
         second_passes: int = 1, parts: int = 2, schedule: tuple[int, ...] | None = None,
         abort=None) -> RrpcResult:
    """Shorten ``path`` with RRPC (FIRST_PASS, then SECOND_PASS) keeping it valid.

    ``e_max`` is the number of failed removals that ends a pass; ``seed`` (default the
    problem's) makes it reproducible.  Extensions (the defaults are the thesis's):
    ``second_passes`` > 1 repeats SECOND_PASS; ``parts`` > 2 inserts ``parts - 1`` evenly spaced
    configurations per segment instead of the midpoint; ``schedule`` gives the ``parts`` of each
    SECOND_PASS explicitly (e.g. ``REFINED``), overriding both.  ``abort`` (a ``threading.Event``)
    ends the passes early; every intermediate path is valid, so the result still is.
    """
    t0 = time.perf_counter()
    raw = path_array(path)
    rng = np.random.default_rng(problem.seed if seed is None else seed)
    checker = checker or make_checker(problem)
    remover = _Remover(problem, checker)
    remover.abort = abort
    P = [tuple(map(float, q)) for q in raw]
    if remover.diff:  # an inner configuration's theta is the heading it arrives with
        for i in range(1, len(P) - 1):
            a, b = P[i - 1], P[i]
            if math.hypot(b[0] - a[0], b[1] - a[1]) > 1e-12:
                P[i] = (b[0], b[1], math.atan2(b[1] - a[1], b[0] - a[0]))
    P = first_pass(P, e_max, rng, remover)
    for k in (schedule if schedule is not None else (parts,) * max(0, int(second_passes))):
        if abort is not None and abort.is_set():
            break
        P = second_pass(P, e_max, rng, remover, int(k))
    arr = np.asarray(P, dtype=float)
    src = path if isinstance(path, Path) else None
    out = to_path(arr, problem.robot, src.planner if src else None, src.seed if src else None)
    return RrpcResult(path=out, raw_count=len(raw), count=len(arr), raw_length=path_length(raw),
                      length=path_length(arr), time=time.perf_counter() - t0)
