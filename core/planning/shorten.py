"""SHORTEN: an optional stage after RRPC that pulls an omnidirectional path taut (not in the
thesis; ``optimise(..., shorten=False)`` / ``mrs plan --no-shorten`` turn it off).

Rounds of, until nothing changes, the deadline passes or ``rounds`` are done:

1. *densify*: segments longer than ``spacing`` get evenly spaced inner configurations (kept only
   where every piece passes the exact check), so that there are vertices to wrap corners with;
2. *slide*: every inner configuration moves towards the midpoint of its neighbours, the largest
   of the fractions 1, 1/2, 1/4, 1/8 whose two motions are free -- odd and even vertices in
   turn, each half in one batched exact check.  Repeated, a path slides onto the obstacles'
   corners like a string pulled tight;
3. *shortcut*: from each kept configuration, the farthest later one (within ``reach``) that a
   free motion joins replaces everything between them (one batch per configuration).

Headings are never changed: a moved configuration keeps its theta, so no rotation is added.
Every accepted change passes the exact continuous check, so the path stays valid.
"""
from __future__ import annotations

import math

import numpy as np

from .validity import path_length

FRACTIONS = (1.0, 0.5, 0.25, 0.125)


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def densify(P: np.ndarray, spacing: float, validator) -> np.ndarray:
    out = [P[0]]
    for a, b in zip(P[:-1], P[1:]):
        n = int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / spacing))
        if n > 1:
            t = np.arange(1, n)[:, None] / n
            d = np.array([b[0] - a[0], b[1] - a[1], _wrap(b[2] - a[2])])
            inner = a + t * d
            inner[:, 2] = _wrap(inner[:, 2])
            seq = np.vstack([a, inner, b])
            if validator.motions_free(seq[:-1], seq[1:]).all():
                out.extend(inner)
        out.append(b)
    return np.asarray(out)


def slide(P: np.ndarray, validator, sweeps: int, stop) -> np.ndarray:
    P = P.copy()
    n = len(P)
    if n < 3:
        return P
    F = np.asarray(FRACTIONS)
    for _ in range(sweeps):
        moved = 0.0
        for parity in (1, 2):
            if stop.is_set():
                return P
            idx = np.arange(parity, n - 1, 2)
            if len(idx) == 0:
                continue
            mid = (P[idx - 1, :2] + P[idx + 1, :2]) / 2
            step = mid - P[idx, :2]
            k = len(idx)
            Q = np.repeat(P[idx][None], len(F), 0)  # (F, k, 3)
            Q[:, :, :2] = P[idx, :2][None] + F[:, None, None] * step[None]
            A = np.concatenate([np.repeat(P[idx - 1][None], len(F), 0), Q]).reshape(-1, 3)
            B = np.concatenate([Q, np.repeat(P[idx + 1][None], len(F), 0)]).reshape(-1, 3)
            free = validator.motions_free(A, B).reshape(2, len(F), k).all(axis=0)  # (F, k)
            best = np.argmax(free, axis=0)
            ok = free[best, np.arange(k)]
            sel = idx[ok]
            P[sel, :2] = Q[best[ok], np.arange(k)[ok], :2]
            moved += float(np.abs(F[best[ok]][:, None] * step[ok]).sum())
        if moved < 1e-6:
            break
    return P


def shortcut(P: np.ndarray, validator, reach: int, stop) -> np.ndarray:
    keep = [0]
    i = 0
    n = len(P)
    while i < n - 1:
        if stop.is_set():
            keep.extend(range(i + 1, n))
            break
        js = np.arange(i + 2, min(n, i + reach + 1))
        j = i + 1
        if len(js):
            free = validator.motions_free(np.repeat(P[i][None], len(js), 0), P[js])
            if free.any():
                j = int(js[np.flatnonzero(free)[-1]])
        keep.append(j)
        i = j
    return P[keep]


def shorten_path(P, validator, stop, *, rounds: int = 6, sweeps: int = 40, reach: int = 24,
                 spacing: float | None = None) -> np.ndarray:
    """The shortened copy of the (N, 3) omnidirectional path ``P`` (never longer)."""
    P = np.asarray(P, dtype=float)
    if len(P) < 2:
        return P
    spacing = spacing or max(2.0 * validator.radius, 1e-3)
    best = P
    for _ in range(rounds):
        if stop.is_set():
            break
        Q = shortcut(slide(densify(best, spacing, validator), validator, sweeps, stop), validator, reach, stop)
        if path_length(Q) >= path_length(best) - 1e-9:
            if path_length(Q) <= path_length(best) and len(Q) < len(best):
                best = Q
            break
        best = Q
    return best
