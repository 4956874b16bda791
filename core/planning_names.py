"""The planners' names and the default one, without importing the planners (``mrs`` builds its
options from these before it needs numpy or shapely; ``core.planning`` checks they match)."""

#: every planner ``core.planning.plan`` accepts, in the order the CLI and the studio list them
PLANNER_NAMES = ("rrt", "rrt-connect", "rrt-star")
#: the default planner of the API, ``mrs plan`` and the studio (``docs/benchmarks.md``)
DEFAULT_PLANNER = "rrt-connect"
