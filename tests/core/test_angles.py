"""The angle rule (core.world.angles): wrap into [-pi, pi) and the signed difference."""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st

from core.world import angles, geometry

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)


def test_edges_of_the_half_open_range():
    assert angles.wrap(math.pi) == -math.pi
    assert angles.wrap(-math.pi) == -math.pi
    assert angles.wrap(3 * math.pi) == -math.pi
    assert angles.wrap(0.0) == 0.0
    assert angles.wrap(math.pi / 2) == math.pi / 2
    assert angles.wrap(-math.pi / 2) == -math.pi / 2
    assert angles.wrap(3 * math.pi / 2) == -math.pi / 2
    assert angles.wrap(7) == 7 - 2 * math.pi  # an int is taken
    # rounding of % gives +pi for a value a hair below -pi: the rule still keeps [-pi, pi)
    below = math.nextafter(-math.pi, -math.inf)
    assert (below + math.pi) % (2 * math.pi) - math.pi == math.pi  # the trap this module avoids
    assert -math.pi <= angles.wrap(below) < math.pi
    assert -math.pi <= angles.wrap(-1e-17 - math.pi) < math.pi


def test_difference_sign_and_half_turn():
    assert angles.diff(0.0, 0.5) == 0.5  # counter-clockwise is positive
    assert angles.diff(0.5, 0.0) == -0.5
    # across the cut at +-pi: the short way round
    assert math.isclose(angles.diff(math.pi - 0.1, -math.pi + 0.1), 0.2)
    assert math.isclose(angles.diff(-math.pi + 0.1, math.pi - 0.1), -0.2)
    assert angles.diff(0.0, math.pi) == -math.pi  # exactly half a turn: -pi
    assert angles.diff(1.0, 1.0) == 0.0


@settings(max_examples=300, deadline=None)
@given(finite)
def test_wrap_range_and_same_direction(a):
    w = angles.wrap(a)
    assert isinstance(w, float)
    assert -math.pi <= w < math.pi
    # the same direction (to the rounding of a few turns of 2*pi at this magnitude)
    tol = 1e-15 * max(1.0, abs(a)) * 8
    assert abs(math.sin(w) - math.sin(a)) <= tol and abs(math.cos(w) - math.cos(a)) <= tol
    assert angles.wrap(w) == w  # idempotent


@settings(max_examples=300, deadline=None)
@given(finite, finite)
def test_difference_is_the_shorter_turn(a, b):
    d = angles.diff(a, b)
    assert -math.pi <= d < math.pi
    assert d == angles.wrap(b - a)
    # turning a by d reaches b's direction
    tol = 1e-15 * max(1.0, abs(a), abs(b)) * 16
    assert abs(math.sin(a + d) - math.sin(b)) <= tol and abs(math.cos(a + d) - math.cos(b)) <= tol


def test_arrays_elementwise_like_scalars():
    rng = np.random.default_rng(21)
    a = np.concatenate([rng.uniform(-50, 50, 500), [math.pi, -math.pi, np.nextafter(-math.pi, -np.inf), 0.0]])
    b = rng.uniform(-50, 50, a.shape)
    w = angles.wrap(a)
    assert isinstance(w, np.ndarray) and w.shape == a.shape
    assert np.all((w >= -math.pi) & (w < math.pi))
    assert w.tolist() == [angles.wrap(float(x)) for x in a]
    d = angles.diff(a, b)
    assert d.tolist() == [angles.diff(float(x), float(y)) for x, y in zip(a, b)]
    # a list and a 2-d array keep their shape
    assert angles.wrap([[math.pi, 0.0], [4.0, -4.0]]).shape == (2, 2)
    # a numpy scalar stays a scalar
    s = angles.wrap(np.float64(math.pi))
    assert np.ndim(s) == 0 and s == -math.pi


def test_geometry_names_are_the_same_rule():
    assert geometry.wrap_angle is angles.wrap
    assert geometry.angle_diff is angles.diff
