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

Sliding and shortcutting never change a heading: a moved configuration keeps its theta, so no
rotation is added.  Then *unturn* (``turn=True``, the default) removes needless rotation: every
inner configuration's theta moves towards the value between its neighbours' (interpolated by
distance along the path), where that lowers the total turning and both motions stay free -- a
tree that turned in place to pass a door and drove on turned keeps the turn only where it is
needed.  Every accepted change passes the exact continuous check, so the path stays valid.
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


def _sweep(P: np.ndarray, validator, sweeps: int, stop, propose) -> np.ndarray:
    """Odd and even inner configurations in turn, until nothing moves: ``propose(P, idx)`` gives
    candidates Q (F, k, 3) for configurations ``idx`` (the largest change first) and which are
    allowed (F, k); each configuration takes the first allowed candidate whose motions from its
    predecessor and to its successor are free (one batched exact check per half)."""
    P = P.copy()
    n = len(P)
    if n < 3:
        return P
    for _ in range(sweeps):
        moved = 0.0
        for parity in (1, 2):
            if stop.is_set():
                return P
            idx = np.arange(parity, n - 1, 2)
            if len(idx) == 0:
                continue
            Q, allowed = propose(P, idx)
            cols = np.flatnonzero(allowed.any(axis=0))
            if len(cols) == 0:
                continue
            idx, Q, allowed = idx[cols], Q[:, cols], allowed[:, cols]
            f, k = Q.shape[:2]
            A = np.concatenate([np.repeat(P[idx - 1][None], f, 0), Q]).reshape(-1, 3)
            B = np.concatenate([Q, np.repeat(P[idx + 1][None], f, 0)]).reshape(-1, 3)
            free = validator.motions_free(A, B).reshape(2, f, k).all(axis=0) & allowed
            first = np.argmax(free, axis=0)
            ok = free[first, np.arange(k)]
            new = Q[first[ok], np.arange(k)[ok]]
            d = new - P[idx[ok]]
            moved += float(np.abs(d[:, :2]).sum() + np.abs(_wrap(d[:, 2])).sum())
            P[idx[ok]] = new
        if moved < 1e-6:
            break
    return P


def slide(P: np.ndarray, validator, sweeps: int, stop) -> np.ndarray:
    F = np.asarray(FRACTIONS)

    def propose(P, idx):
        step = (P[idx - 1, :2] + P[idx + 1, :2]) / 2 - P[idx, :2]
        Q = np.repeat(P[idx][None], len(F), 0)  # (F, k, 3)
        Q[:, :, :2] = P[idx, :2][None] + F[:, None, None] * step[None]
        return Q, np.ones(Q.shape[:2], dtype=bool)

    return _sweep(P, validator, sweeps, stop, propose)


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


def turning(P: np.ndarray) -> float:
    """Total rotation of a path (radians, each motion the shorter way round)."""
    P = np.asarray(P, dtype=float)
    return float(np.abs(_wrap(np.diff(P[:, 2]))).sum()) if len(P) > 1 else 0.0


def unturn(P: np.ndarray, validator, sweeps: int, stop) -> np.ndarray:
    """Headings of the inner configurations moved towards the interpolation of their neighbours'
    (fractions 1, 1/2, 1/4, 1/8 of the way, the largest whose two motions are free and which
    lowers the turning at that configuration); positions never move."""
    F = np.asarray(FRACTIONS)

    def propose(P, idx):
        prev, cur, nxt = P[idx - 1], P[idx], P[idx + 1]
        dp = np.hypot(*(cur[:, :2] - prev[:, :2]).T)
        dn = np.hypot(*(nxt[:, :2] - cur[:, :2]).T)
        tot = dp + dn
        f = np.where(tot > 1e-12, dp / np.where(tot > 1e-12, tot, 1.0), 0.5)
        target = prev[:, 2] + f * _wrap(nxt[:, 2] - prev[:, 2])
        now = np.abs(_wrap(cur[:, 2] - prev[:, 2])) + np.abs(_wrap(nxt[:, 2] - cur[:, 2]))
        theta = _wrap(cur[:, 2][None] + F[:, None] * _wrap(target - cur[:, 2])[None])  # (F, k)
        after = np.abs(_wrap(theta - prev[:, 2][None])) + np.abs(_wrap(nxt[:, 2][None] - theta))
        Q = np.repeat(cur[None], len(F), 0)
        Q[:, :, 2] = theta
        return Q, after < now[None] - 1e-9

    return _sweep(P, validator, sweeps, stop, propose)


def unturn_spans(P: np.ndarray, validator, reach: int, stop) -> np.ndarray:
    """From each configuration i, the farthest later j (within ``reach``) such that the headings
    of i..j interpolated by distance along the path (positions kept) turn less than now and every
    motion between them is free: those headings replace theirs (one batch per i)."""
    P = P.copy()
    n = len(P)
    i = 0
    while i < n - 2:
        if stop.is_set():
            break
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P[i:min(n, i + reach + 1), :2], axis=0).T))])
        best = None
        for j in range(min(n - 1, i + reach), i + 1, -1):
            seg = P[i:j + 1]
            if turning(seg) <= abs(_wrap(P[j, 2] - P[i, 2])) + 1e-9:
                continue  # already as little turning as i..j allows
            L = cum[j - i]
            f = cum[: j - i + 1] / L if L > 1e-12 else np.linspace(0.0, 1.0, j - i + 1)
            Q = seg.copy()
            Q[:, 2] = _wrap(P[i, 2] + f * _wrap(P[j, 2] - P[i, 2]))
            Q[-1, 2] = P[j, 2]
            if validator.motions_free(Q[:-1], Q[1:]).all():
                best = (j, Q)
                break
        if best is None:
            i += 1
            continue
        j, Q = best
        P[i + 1:j, 2] = Q[1:-1, 2]
        i = j
    return P


def shorten_path(P, validator, stop, *, rounds: int = 6, sweeps: int = 40, reach: int = 24,
                 spacing: float | None = None, turn: bool = True) -> np.ndarray:
    """The shortened copy of the (N, 3) omnidirectional path ``P`` (never longer; with ``turn``
    never turning more)."""
    P = np.asarray(P, dtype=float)
    if len(P) < 2:
        return P
    spacing = spacing or max(2.0 * validator.radius, 1e-3)
    best = P
    if turn:  # first, while the path still has room to turn in: sliding then pulls it taut
        T = unturn(unturn_spans(densify(P, spacing, validator), validator, reach, stop), validator, sweeps, stop)
        if turning(T) < turning(P) - 1e-9:
            best = T
    for _ in range(rounds):
        if stop.is_set():
            break
        Q = shortcut(slide(densify(best, spacing, validator), validator, sweeps, stop), validator, reach, stop)
        if path_length(Q) >= path_length(best) - 1e-9:
            if path_length(Q) <= path_length(best) and len(Q) < len(best):
                best = Q
            break
        best = Q
    if turn and not stop.is_set():
        T = unturn(best, validator, sweeps, stop)
        if turning(T) < turning(best):
            best = T
    return best
