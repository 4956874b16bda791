"""Angles: the one rule for wrapping a heading into [-pi, pi) and for the signed difference of two.

Every module that compares, interpolates or steps headings (geometry, the motion checks, the
planners, SHORTEN, the drives and the drive loop) takes them from here.

* :func:`wrap` -- ``a`` wrapped into the half-open range [-pi, pi): ``pi`` becomes ``-pi``.
* :func:`diff` -- ``b - a`` wrapped: the signed shorter turn from ``a`` to ``b`` (positive =
  counter-clockwise); exactly half a turn is ``-pi``.

Both take a float (the result is a float, a ``numpy.float64`` for a ``numpy.float64``) or
anything array-like (the result is a numpy array of the same shape).  The range is kept even
where floating-point rounding of ``%`` would give ``+pi`` (a value a hair below ``-pi``).

numpy is imported only when an array is given, so that reading a project does without it.
"""
from __future__ import annotations

import math

PI = math.pi
TAU = 2.0 * math.pi


def wrap(a):
    """``a`` (radians; float or array-like) wrapped into [-pi, pi)."""
    if isinstance(a, (float, int)):
        r = (a + PI) % TAU - PI
        return r if r < PI else r - TAU
    import numpy as np

    r = (np.asarray(a, dtype=float) + PI) % TAU - PI
    if np.ndim(r) == 0:
        return r if r < PI else r - TAU
    return np.where(r < PI, r, r - TAU)


def diff(a, b):
    """``b - a`` wrapped into [-pi, pi): the signed shorter turn from ``a`` to ``b``."""
    if isinstance(a, (float, int)) and isinstance(b, (float, int)):
        return wrap(b - a)
    import numpy as np

    return wrap(np.asarray(b, dtype=float) - np.asarray(a, dtype=float))
