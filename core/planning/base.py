"""The one small interface every planner sits behind (OMPL's shape: a problem, a validity
checker, a termination condition; the path simplifier RRPC is separate).

The studio's *Build RRT* window and ``mrs plan`` use only this module's names:

    problem = PlanningProblem.from_project(project, seed=7, step=0.5)
    result = plan(problem, "rrt", progress=callback, abort=threading.Event())
    if result.found:
        optimised = rrpc(problem, result.path, e_max=30)
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from core.world.model import Path, Pose, Project, Robot, World
from canopen import clock

STOP_FOUND = "found"
STOP_TIMEOUT = "timeout"
STOP_MAX_ITERATIONS = "max-iterations"
STOP_ABORTED = "aborted"
#: the inscribed disc cannot join start and goal (``core.planning.disc.prove_unsolvable``)
STOP_UNSOLVABLE = "unsolvable"
STOP_REASONS = (STOP_FOUND, STOP_TIMEOUT, STOP_MAX_ITERATIONS, STOP_ABORTED, STOP_UNSOLVABLE)

from core.planning_names import DEFAULT_PLANNER  # noqa: E402,F401  (the default planner, docs/benchmarks.md)
#: the default step as a share of the world's diagonal (OMPL's range is 0.2 of its extent)
STEP_SHARE = 0.2


@dataclass
class PlanningProblem:
    """What to plan: a world, a robot (footprint, kinematics), start, goal and the limits."""

    world: World
    robot: Robot
    start: Pose
    goal: Pose
    seed: int = 0
    #: metres: the RRT step (Delta q); None = ``STEP_SHARE`` of the diagonal of the wall's bounding
    #: box, as OMPL derives its range from the space's extent (``docs/benchmarks.md``)
    step: float | None = None
    goal_bias: float = 0.1  # probability of steering towards the goal (the thesis's bent random vector)
    goal_tolerance: float | None = None  # metres; None = the step
    max_iterations: int | None = None  # None: no limit (the time limit decides)
    timeout: float = 10.0  # seconds
    options: dict = field(default_factory=dict)  # planner-specific extras (e.g. gaussian sigma, rewire radius)
    #: metres every motion keeps from the blocks and the wall; None: the robot's ``clearance``
    clearance: float | None = None
    #: the ``core.motion.validator.MotionValidator`` to use; None: one is made from world and robot (and
    #: kept here, so that RRPC after planning reuses it)
    validator: object = field(default=None, repr=False, compare=False)

    def clearance_m(self) -> float:
        """The clearance in metres (the robot's when the problem gives none)."""
        return float(getattr(self.robot, "clearance", 0.0) if self.clearance is None else self.clearance)

    def step_m(self) -> float:
        """The step in metres (the default derived from the world's extent)."""
        if self.step is not None:
            return float(self.step)
        pts = self.world.wall.points
        if pts:
            xs, ys = [p[0] for p in pts], [p[1] for p in pts]
            diag = float(np.hypot(max(xs) - min(xs), max(ys) - min(ys)))
        else:
            x0, y0, x1, y1 = self.world.bounds()
            diag = float(np.hypot(x1 - x0, y1 - y0))
        return max(1e-3, STEP_SHARE * diag)

    @classmethod
    def from_project(cls, project: Project, **kwargs) -> "PlanningProblem":
        # the planner plans on what it knows: blocks marked known="false" are left out
        return cls(world=project.world.known_world(), robot=project.robot, start=project.robot.start, goal=project.robot.goal,
                   **kwargs)


@dataclass
class Progress:
    """What a planner reports while it grows its tree (at a bounded rate)."""

    iterations: int
    tree_size: int
    elapsed: float
    #: the edges added since the previous report, shape (K, 2, 2): [[x0, y0], [x1, y1]] per edge
    new_edges: np.ndarray
    #: which tree the new edges belong to (0 = from start, 1 = from goal for bidirectional planners)
    tree: int = 0


ProgressCallback = Callable[[Progress], None]


@dataclass
class PlanResult:
    found: bool
    stop_reason: str  # one of STOP_REASONS
    path: Path | None
    iterations: int
    tree_size: int
    plan_time: float
    planner: str
    seed: int
    #: every tree edge, shape (E, 2, 2), for drawing the final tree
    edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))
    #: why planning could not start (e.g. "the start configuration is not free"), else ""
    message: str = ""


class Planner(Protocol):
    name: str

    def solve(self, problem: PlanningProblem, *, progress: ProgressCallback | None = None,
              abort: threading.Event | None = None, report_interval: float = 0.05) -> PlanResult: ...


def make_rng(seed: int) -> np.random.Generator:
    """The random stream of a seed: any integer (numpy takes only non-negative ones; a negative
    seed gets a stream of its own, distinct from every non-negative seed's)."""
    seed = int(seed)
    if seed >= 0:
        return np.random.default_rng(seed)
    return np.random.default_rng(np.random.SeedSequence(-seed, spawn_key=(1,)))


class Stop:
    """``is_set()`` once an abort flag is set or a deadline (a ``clock.perf_counter()`` value) has
    passed: what the stages after the search (RRPC, shortening) poll."""

    def __init__(self, abort: threading.Event | None = None, deadline: float | None = None):
        self.abort = abort
        self.deadline = deadline
        #: True once the deadline (not the abort flag) was seen passed: the work was cut short
        self.cut = False

    def is_set(self) -> bool:
        if self.abort is not None and self.abort.is_set():
            return True
        if self.deadline is not None and clock.perf_counter() >= self.deadline:
            self.cut = True
            return True
        return False
