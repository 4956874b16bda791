"""The configuration spaces the planners grow their trees in: what a sample is, how far two
configurations are, how to step from one towards another and whether that step is free.

* :class:`OmniSpace` -- (x, y, theta); a motion changes all three together, linearly.
* :class:`DiffSpace` -- (x, y, heading); a step turns in place (at most max-turn) and then drives
  straight; a node's theta is the heading it arrived with.
"""
from __future__ import annotations

import math

import numpy as np

from core.motion.validator import MotionValidator
from core.world.model import DIFFERENTIAL
from core.planning.base import PlanningProblem
from core.world.angles import wrap
from core.planning.paths import TURN_EPS


_TAU = 2.0 * math.pi


class Sampler:
    """RAND_CONF with the thesis's modifications: uniform over the wall's bounding box, the goal
    with probability ``goal_bias``, and Gaussian samples around a region (option
    ``gaussian_probability`` / ``gaussian_sigma`` / ``gaussian_center``, default centre the goal)."""

    def __init__(self, problem: PlanningProblem, rng: np.random.Generator):
        self.rng = rng
        x0, y0, x1, y1 = problem.world.bounds() if not problem.world.wall.points else _box(problem.world.wall.points)
        self.lo = np.array([x0, y0, -math.pi])
        self.hi = np.array([x1, y1, math.pi])
        self.goal = np.array([problem.goal.x, problem.goal.y, problem.goal.theta])
        self.goal_bias = float(problem.goal_bias)
        o = problem.options
        self.gauss_p = float(o.get("gaussian_probability", 0.0))
        self.gauss_sigma = float(o.get("gaussian_sigma", 1.0))
        c = o.get("gaussian_center")
        self.gauss_center = np.array(c[:2], dtype=float) if c is not None else self.goal[:2].copy()

    def sample(self) -> np.ndarray:
        r = self.rng.random()
        if r < self.goal_bias:
            return self.goal.copy()
        q = self.lo + (self.hi - self.lo) * self.rng.random(3)
        if r < self.goal_bias + self.gauss_p:
            q[:2] = self.gauss_center + self.rng.normal(0.0, self.gauss_sigma, 2)
        return q


def _box(points):
    a = np.asarray(points, dtype=float)
    return a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max()


class OmniSpace:
    differential = False

    def __init__(self, problem: PlanningProblem, validator: MotionValidator):
        self.validator = validator
        # theta weighs like the arc the farthest footprint vertex travels
        self.w = float(problem.options.get("angle_weight", validator.radius))
        self.bend = float(problem.options.get("bend", 0.0))
        self.translate_fallback = bool(problem.options.get("translate_fallback", True))
        self.translate_first = bool(problem.options.get("translate_first", True))
        self.rotate_probability = float(problem.options.get("rotate_probability", 1.0))
        self.rotate_first = float(problem.options.get("rotate_first", 0.0))
        self.rotate_in_place = bool(problem.options.get("rotate_in_place", False))
        #: with this probability, when every candidate step is blocked, a turn in place to the
        #: heading of travel and the drive at that heading (set by ``rrt_connect``, option "align")
        self.align = 0.0
        self.rng: np.random.Generator | None = None  # set by a planner that wants rotate_probability
        self.goal = np.array([problem.goal.x, problem.goal.y, problem.goal.theta])

    def distances(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Squared weighted distances from every node (N, 3) to q."""
        d = nodes - q
        # the turn the shorter way round, |wrap(d)| = min(|d| mod 2 pi, 2 pi - that): the same
        # magnitude without wrap's sign and half-open range (the nearest-vertex search's cost)
        dt = np.abs(d[:, 2]) % _TAU
        dt = np.minimum(dt, _TAU - dt)
        return d[:, 0] ** 2 + d[:, 1] ** 2 + (self.w * dt) ** 2

    def distance(self, a: np.ndarray, b: np.ndarray) -> float:
        dt = wrap(float(b[2]) - float(a[2]))
        return math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (self.w * dt) ** 2)

    def delta(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """b - a in the weighted space (theta the shorter way round, scaled by w)."""
        return np.array([b[0] - a[0], b[1] - a[1], self.w * wrap(float(b[2]) - float(a[2]))])

    def steer(self, a: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
        """NEW_CONF: ``step`` from a towards target (the random vector, bent towards the goal by
        ``bend``)."""
        if self.bend == 0.0:  # in floats (every planner's inner loop)
            ax, ay, at = float(a[0]), float(a[1]), float(a[2])
            w = self.w
            dx, dy, dt = float(target[0]) - ax, float(target[1]) - ay, w * wrap(float(target[2]) - at)
            n = math.sqrt(dx * dx + dy * dy + dt * dt)
            if n > step:
                f = step / n
                dx, dy, dt = dx * f, dy * f, dt * f
            return np.array([ax + dx, ay + dy, wrap(at + dt / w)])
        d = self.delta(a, target)
        n = math.sqrt(d @ d)
        if self.bend > 0.0:
            e = self.delta(a, self.goal)
            ne = math.sqrt(e @ e)
            if n > 0 and ne > 0:
                s = d / n + self.bend * e / ne
                ns = math.sqrt(s @ s)
                if ns > 0:
                    d, n = s / ns * min(n, step), min(n, step)
        if n <= step:
            return self._add(a, d)
        return self._add(a, d * (step / n))

    def steer_translation(self, a: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
        """NEW_CONF restricted to a translation (theta of a kept): the thesis's NEW_CONF may apply
        a transformation condition; this one lets the tree slide through passages that only a
        constant heading fits."""
        t = (target[0], target[1], a[2])
        return self.steer(a, t, step) if self.bend == 0.0 else self._steer_plain(a, np.array(t), step)

    def _steer_plain(self, a, target, step):
        d = self.delta(a, target)
        n = math.sqrt(d @ d)
        return self._add(a, d if n <= step else d * (step / n))

    def candidates(self, a: np.ndarray, target: np.ndarray, step: float, min_step: float):
        """The new configurations tried in turn (the variable step): the full step towards the
        target, the same step as a pure translation, then both again at half the step ..."""
        s = step
        # a translation only where it both differs from the full step and moves at all
        rotates = (abs(wrap(float(target[2]) - float(a[2]))) > 1e-9
                   and math.hypot(target[0] - a[0], target[1] - a[1]) > 1e-12)
        # translation first; the step towards the sample's theta as well only with probability
        # ``rotate_probability`` (one check per iteration most of the time)
        also_rotate = self.rng is None or self.rng.random() < self.rotate_probability
        rotate_first = self.rotate_first > 0.0 and self.rng is not None and self.rng.random() < self.rotate_first
        while s >= min_step - 1e-12:
            if rotate_first and rotates:
                yield self.steer(a, target, s)
                yield self.steer_translation(a, target, s)
            elif self.translate_first and rotates:
                yield self.steer_translation(a, target, s)
                if also_rotate:
                    yield self.steer(a, target, s)
                if self.rotate_in_place:
                    yield self.steer(a, np.array([a[0], a[1], target[2]]), s)
            else:
                yield self.steer(a, target, s)
                if self.translate_fallback and rotates:
                    yield self.steer_translation(a, target, s)
            s *= 0.5

    def aligned(self, a, target):
        """a turned in place to the heading of the travel towards target (or its opposite,
        whichever is nearer): the footprint's x axis along the way it goes, which is what a
        long robot needs in a door."""
        h = math.atan2(target[1] - a[1], target[0] - a[0])
        if abs(wrap(h - float(a[2]))) > math.pi / 2:
            h = wrap(h + math.pi)
        return np.array([a[0], a[1], h])

    def _add(self, a, d):
        return np.array([a[0] + d[0], a[1] + d[1], wrap(a[2] + d[2] / self.w)])

    def motion_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        return self.validator.motion_free(a, b)

    def motions_free(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        return self.validator.motions_free(A, B)

    def goal_connect(self, q: np.ndarray, goal: np.ndarray) -> bool:
        return self.validator.motion_free(q, goal)


class DiffSpace:
    """Forward motion and rotation: a node (x, y, h) holds the heading it arrived with."""

    differential = True

    def __init__(self, problem: PlanningProblem, validator: MotionValidator):
        self.validator = validator
        mt = problem.robot.kinematics.turn_limit
        self.max_turn = math.pi if mt is None else float(mt)
        # metres of distance one radian of turn beyond max-turn costs in the nearest-vertex search;
        # a robot that turns in place is still steered by its max-turn there (vertices facing the
        # sample first), though any turn is allowed (option "soft_turn", radians)
        self.turn_penalty = float(problem.options.get("turn_penalty", 1.0))
        nominal = problem.robot.kinematics.max_turn
        self.soft_turn = float(problem.options.get("soft_turn", self.max_turn if nominal is None else min(self.max_turn, nominal)))
        # metres one radian of any turn costs (prefers vertices already facing the sample)
        self.turn_weight = float(problem.options.get("turn_weight", 0.0))
        self.goal = np.array([problem.goal.x, problem.goal.y, problem.goal.theta])

    def distances(self, nodes: np.ndarray, q: np.ndarray) -> np.ndarray:
        dx = q[0] - nodes[:, 0]
        dy = q[1] - nodes[:, 1]
        d = np.sqrt(dx * dx + dy * dy)
        turn = np.abs(wrap(np.arctan2(dy, dx) - nodes[:, 2]))
        return (d + self.turn_weight * turn + self.turn_penalty * np.maximum(0.0, turn - self.soft_turn)) ** 2

    def distance(self, a, b) -> float:
        return math.hypot(b[0] - a[0], b[1] - a[1])

    def steer(self, a: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
        dx, dy = target[0] - a[0], target[1] - a[1]
        n = math.hypot(dx, dy)
        if n <= 1e-12:
            return a.copy()
        turn = wrap(math.atan2(dy, dx) - a[2])
        turn = max(-self.max_turn, min(self.max_turn, turn))
        h = wrap(a[2] + turn)
        s = min(step, n)
        return np.array([a[0] + s * math.cos(h), a[1] + s * math.sin(h), h])

    def candidates(self, a: np.ndarray, target: np.ndarray, step: float, min_step: float):
        s = step
        while s >= min_step - 1e-12:
            yield self.steer(a, target, s)
            s *= 0.5

    def _motions(self, a: np.ndarray, b: np.ndarray, final_theta: float | None = None):
        """The rotation at a and the straight drive to b (b's position) as motion arrays, and
        whether the turn respects max-turn."""
        dx, dy = b[0] - a[0], b[1] - a[1]
        A, B = [], []
        h = a[2]
        ok = True
        if math.hypot(dx, dy) > 1e-12:
            h = math.atan2(dy, dx)
            turn = wrap(h - a[2])
            ok = abs(turn) <= self.max_turn + TURN_EPS
            A.append((a[0], a[1], a[2]))
            B.append((a[0], a[1], a[2] + turn))
            A.append((a[0], a[1], h))
            B.append((b[0], b[1], h))
        if final_theta is not None:
            A.append((b[0], b[1], h))
            B.append((b[0], b[1], h + wrap(final_theta - h)))
        if not A:
            A.append(tuple(a))
            B.append(tuple(a))
        return np.asarray(A), np.asarray(B), ok

    def motion_free(self, a: np.ndarray, b: np.ndarray) -> bool:
        A, B, ok = self._motions(a, b)
        return ok and self.validator.all_free(A, B)

    def goal_connect(self, q: np.ndarray, goal: np.ndarray) -> bool:
        """Drive from q to the goal's position (turn within max-turn), then the exempt final turn."""
        A, B, ok = self._motions(q, goal, final_theta=goal[2])
        return ok and self.validator.all_free(A, B)


def make_space(problem: PlanningProblem, validator: MotionValidator | None = None):
    validator = validator or make_validator(problem)
    if problem.robot.kinematics.type == DIFFERENTIAL:
        return DiffSpace(problem, validator)
    return OmniSpace(problem, validator)


def make_validator(problem: PlanningProblem, deadline: float | None = None) -> MotionValidator:
    """The problem's ``MotionValidator`` (option ``rotation_tolerance``, metres); ``deadline``
    bounds its preparation (``core.motion.checker.SetupTimeout``)."""
    tol = problem.options.get("rotation_tolerance")
    kw = {} if tol is None else {"rotation_tolerance": float(tol)}
    return MotionValidator(problem.world, problem.robot, deadline=deadline, clearance=problem.clearance_m(), **kw)


make_checker = make_validator  # the older name


def problem_validator(problem: PlanningProblem, deadline: float | None = None) -> MotionValidator:
    """The problem's validator, made once (and remade if its world or robot was replaced)."""
    v = problem.validator
    if (v is None or v.world is not problem.world or v.robot is not problem.robot
            or getattr(v, "clearance", 0.0) != problem.clearance_m()):
        v = problem.validator = make_validator(problem, deadline)
    return v
