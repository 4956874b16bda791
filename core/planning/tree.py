"""A growing tree of configurations (numpy arrays with doubling capacity), its nearest-vertex
search, and the bookkeeping shared by the planners: stop conditions and progress reports."""
from __future__ import annotations

import math
import threading

import numpy as np

from core.planning.base import (STOP_ABORTED, STOP_MAX_ITERATIONS, STOP_TIMEOUT, STOP_UNSOLVABLE, Progress,
                                ProgressCallback)
from canopen import clock

#: iterations without a path after which a planner asks whether the problem is provably
#: unsolvable (the proof costs a few offsets and a union of the world's polygons: easy problems,
#: found sooner, never pay it)
PROVE_AFTER = 300


class Tree:
    """Configurations (N, 3), parent indices (-1 for the root) and path costs."""

    def __init__(self, root: np.ndarray, space, capacity: int = 1024):
        self.space = space
        self.nodes = np.empty((capacity, 3))
        self.parent = np.empty(capacity, dtype=np.int64)
        self.cost = np.empty(capacity)
        self.nodes[0] = root
        self.parent[0] = -1
        self.cost[0] = 0.0
        self.n = 1

    def __len__(self) -> int:
        return self.n

    def add(self, q: np.ndarray, parent: int, cost: float = 0.0) -> int:
        if self.n == len(self.nodes):
            cap = 2 * len(self.nodes)
            for name in ("nodes", "parent", "cost"):
                old = getattr(self, name)
                new = np.empty((cap,) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        i = self.n
        self.nodes[i] = q
        self.parent[i] = parent
        self.cost[i] = cost
        self.n += 1
        return i

    # Nearest-vertex search.  Small trees: vectorised brute force.  Larger ones: the nodes sorted
    # by x, rebuilt in batches (every BATCH new nodes), searched outwards from the query's x in
    # growing windows until the x gap alone exceeds the best distance (every metric here is at
    # least the x distance), plus brute force over the nodes added since the last rebuild.
    BRUTE = 2048
    BATCH = 1024

    def _sorted(self):
        if self._sorted_n < self.n - self.BATCH or self._order is None:
            self._order = np.argsort(self.nodes[: self.n, 0], kind="stable")
            self._xs = self.nodes[self._order, 0]
            self._sorted_n = self.n
        return self._order, self._xs, self._sorted_n

    _order = None
    _xs = None
    _sorted_n = 0

    def nearest(self, q: np.ndarray) -> int:
        """NEAREST_VERTEX: the index of the node closest to q."""
        if self.n <= self.BRUTE:
            return int(np.argmin(self.space.distances(self.nodes[: self.n], q)))
        order, xs, m = self._sorted()
        best_i, best = -1, math.inf
        if m < self.n:  # the tail added since the last rebuild
            d2 = self.space.distances(self.nodes[m: self.n], q)
            j = int(np.argmin(d2))
            best_i, best = m + j, float(d2[j])
        qx = float(q[0])
        k = int(np.searchsorted(xs, qx))
        w = 64
        while True:
            lo, hi = max(0, k - w), min(m, k + w)
            idx = order[lo:hi]
            d2 = self.space.distances(self.nodes[idx], q)
            j = int(np.argmin(d2))
            if d2[j] < best:
                best_i, best = int(idx[j]), float(d2[j])
            gap_l = qx - xs[lo - 1] if lo > 0 else math.inf
            gap_r = xs[hi] - qx if hi < m else math.inf
            gap = min(gap_l, gap_r)
            if gap == math.inf or gap * gap >= best:
                return best_i
            w *= 4

    def near(self, q: np.ndarray, radius: float) -> np.ndarray:
        """Indices of the nodes within ``radius`` of q."""
        if self.n <= self.BRUTE:
            d2 = self.space.distances(self.nodes[: self.n], q)
            return np.nonzero(d2 <= radius * radius)[0]
        order, xs, m = self._sorted()
        lo, hi = np.searchsorted(xs, [q[0] - radius, q[0] + radius], side="left")
        idx = np.concatenate([order[lo:hi], np.arange(m, self.n)])
        d2 = self.space.distances(self.nodes[idx], q)
        return np.sort(idx[d2 <= radius * radius])

    def branch(self, i: int) -> np.ndarray:
        """The configurations from the root to node i."""
        out = []
        while i >= 0:
            out.append(self.nodes[i])
            i = int(self.parent[i])
        return np.array(out[::-1])

    def edges(self, start: int = 1, stop: int | None = None) -> np.ndarray:
        """Edges (K, 2, 2) from each node's parent to the node, for nodes [start, stop)."""
        stop = self.n if stop is None else stop
        if stop <= start:
            return np.zeros((0, 2, 2))
        idx = np.arange(max(1, start), stop)
        p = self.parent[idx]
        return np.stack([self.nodes[p, :2], self.nodes[idx, :2]], axis=1)


class Run:
    """Stop conditions (abort flag, max iterations, time limit) and bounded-rate progress."""

    def __init__(self, problem, progress: ProgressCallback | None, abort: threading.Event | None,
                 report_interval: float):
        self.t0 = clock.perf_counter()
        self.deadline = self.t0 + float(problem.timeout) if problem.timeout and problem.timeout > 0 else math.inf
        self.max_iterations = int(problem.max_iterations) if problem.max_iterations else 2 ** 62
        self.progress = progress
        self.abort = abort
        self.interval = max(0.0, float(report_interval))
        self.next_report = self.t0 + self.interval
        self.iterations = 0
        self.reported: dict[int, int] = {}  # tree id -> nodes already reported
        #: after this many iterations without a path, ``prover()`` (a reason or None) is asked
        #: once whether the problem is unsolvable (``setup`` sets it; option ``prove_after``)
        self.prove_at = int(problem.options.get("prove_after", PROVE_AFTER))
        self.prover = None
        self.proof: str | None = None

    @property
    def message(self) -> str:
        """What the result says beyond its stop reason (the proof of unsolvability, if any)."""
        return f"no path (proved: {self.proof})" if self.proof else ""

    def elapsed(self) -> float:
        return clock.perf_counter() - self.t0

    def stop_reason(self) -> str | None:
        """Checked once per iteration (cheap)."""
        if self.abort is not None and self.abort.is_set():
            return STOP_ABORTED
        if self.proof is not None:
            return STOP_UNSOLVABLE
        if self.prover is not None and self.iterations >= self.prove_at:
            prover, self.prover = self.prover, None
            self.proof = prover()
            if self.proof is not None:
                return STOP_UNSOLVABLE
        if self.iterations >= self.max_iterations:
            return STOP_MAX_ITERATIONS
        now = clock.perf_counter()
        if now >= self.deadline:
            return STOP_TIMEOUT
        if self.progress is not None and now >= self.next_report:
            self.next_report = now + self.interval
            self._report_all()
        return None

    def watch(self, *trees: Tree) -> None:
        self.trees = trees
        for k in range(len(trees)):
            self.reported[k] = 1

    def _report_all(self, final: bool = False) -> None:
        size = sum(len(t) for t in self.trees)
        for k, t in enumerate(self.trees):
            start = self.reported.get(k, 1)
            edges = t.edges(start)
            self.reported[k] = len(t)
            if len(edges) or (k == 0 and final):
                self.progress(Progress(iterations=self.iterations, tree_size=size, elapsed=self.elapsed(),
                                       new_edges=edges, tree=k))

    def finish(self) -> None:
        """A last report with whatever was not reported yet."""
        if self.progress is not None:
            self._report_all(final=True)
