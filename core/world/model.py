"""The plain model of a project: world, robot, resources, path.

No Qt and no file format here (that is ``core.world.project``).  Every object keeps the XML
attributes and child elements it does not know (``extra_attrs`` / ``extra_children``) so that a
project written by a later version survives a load and save unchanged.

Angles are radians in the model; the project files hold degrees.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Iterator
from xml.etree.ElementTree import Element

from core.world import geometry as geo
from core.world.geometry import Point, Points

OMNIDIRECTIONAL = "omnidirectional"
DIFFERENTIAL = "differential"
KINEMATICS = (OMNIDIRECTIONAL, DIFFERENTIAL)


@dataclass
class Extras:
    """What a reader did not understand and must write back unchanged."""

    extra_attrs: dict[str, str] = field(default_factory=dict, kw_only=True)
    extra_children: list[Element] = field(default_factory=list, kw_only=True)
    #: the line of the element this was read from (0 when not read from a file), for messages
    line: int = field(default=0, kw_only=True, compare=False, repr=False)


@dataclass
class Pose(Extras):
    """A configuration of the robot: position in metres, heading ``theta`` in radians."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)

    def distance(self, other: "Pose") -> float:
        return math.hypot(other.x - self.x, other.y - self.y)

    @classmethod
    def deg(cls, x: float, y: float, theta_deg: float) -> "Pose":
        return cls(x, y, math.radians(theta_deg))


@dataclass
class Shape(Extras):
    """A named polygon with a height (the wall or a block)."""

    name: str = ""
    points: Points = field(default_factory=list)
    height: float = 0.4
    material: str | None = None

    def polygon(self):
        return geo.to_shapely(self.points)

    @property
    def area(self) -> float:
        return geo.area(self.points)


@dataclass
class Wall(Shape):
    """The bounded simulation area: the robot must stay inside it."""

    height: float = 0.6


@dataclass
class Block(Shape):
    """An obstacle: the robot must not touch it.

    ``known`` False (``known="false"`` in ``world.xml``) hides the block from the planner: it
    is in the real world the simulation moves in, and the robot finds it with its sensor
    (``core.drive.loop``)."""

    known: bool = True


@dataclass
class World(Extras):
    wall: Wall = field(default_factory=Wall)
    blocks: list[Block] = field(default_factory=list)
    units: str = "m"

    def block(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(name)

    def shapes(self) -> Iterator[Shape]:
        yield self.wall
        yield from self.blocks

    def bounds(self) -> tuple[float, float, float, float]:
        pts = list(self.wall.points)
        for b in self.blocks:
            pts.extend(b.points)
        return geo.bounds(pts)

    def vertex_count(self) -> int:
        return len(self.wall.points) + sum(len(b.points) for b in self.blocks)

    def known_world(self) -> "World":
        """The world as the planner knows it: the wall and the known blocks (shared, not copied)."""
        if all(b.known for b in self.blocks):
            return self
        return World(wall=self.wall, blocks=[b for b in self.blocks if b.known], units=self.units)


@dataclass
class Kinematics(Extras):
    """``omnidirectional`` or ``differential`` (forward motion and turns in place).

    A differential drive turns on the spot by any angle (``turn_in_place``, the default):
    ``max_turn`` then limits nothing a planner must keep.  ``turn_in_place=False`` is the
    thesis's variant: every turn but the final one at the goal is at most ``max_turn``."""

    type: str = OMNIDIRECTIONAL
    max_turn: float | None = None  # radians; None = unlimited
    turn_in_place: bool = True  # differential only: turns unlimited (False: the thesis's max-turn)

    @property
    def is_differential(self) -> bool:
        return self.type == DIFFERENTIAL

    @property
    def turn_limit(self) -> float | None:
        """The largest turn a (non-final) motion may make, radians; None: unlimited.  The one
        place that decides whether ``max_turn`` applies (only with ``turn_in_place`` off)."""
        return None if self.turn_in_place else self.max_turn


@dataclass
class Drive(Extras):
    """One driven wheel of the base, addressed on the bus by ``node`` (a CANopen node id).

    ``angle`` (radians) is where the wheel sits around the robot centre, ``distance`` its
    distance from the centre, ``radius`` the wheel radius (metres); ``counts_per_rev`` the
    encoder counts per wheel revolution used for position set-points.
    """

    node: int = 1
    angle: float = 0.0
    distance: float = 0.2
    radius: float = 0.05
    counts_per_rev: int = 4096
    name: str = ""


@dataclass
class Limits(Extras):
    """Motion limits used to time-parametrise a path."""

    max_velocity: float = 0.5  # m/s
    max_acceleration: float = 0.5  # m/s^2
    max_angular_velocity: float = math.radians(90)  # rad/s
    max_angular_acceleration: float = math.radians(180)  # rad/s^2


@dataclass
class Robot(Extras):
    name: str = "robot"
    shape: Points = field(default_factory=lambda: geo.rectangle(0.6, 0.4))
    start: Pose = field(default_factory=Pose)
    goal: Pose = field(default_factory=Pose)
    kinematics: Kinematics = field(default_factory=Kinematics)
    drives: list[Drive] = field(default_factory=list)
    limits: Limits | None = None
    model: str | None = None  # href of a mesh (OBJ/STL) inside the project
    height: float = 0.3
    #: metres every planned motion keeps from the blocks and the wall (0: touching-free only)
    clearance: float = 0.0
    shape_extras: Extras = field(default_factory=Extras)
    drives_extras: Extras = field(default_factory=Extras)
    model_extras: Extras = field(default_factory=Extras)

    def footprint_at(self, pose: Pose) -> Points:
        return geo.place(self.shape, pose.x, pose.y, pose.theta)

    @property
    def radius(self) -> float:
        """Distance from the reference point to the farthest footprint vertex."""
        return max(math.hypot(x, y) for x, y in self.shape)


@dataclass
class Material(Extras):
    name: str = ""
    color: str = "#a0a0a0"  # "#rrggbb" or "#rrggbbaa"
    texture: str | None = None  # name of a Texture


@dataclass
class Texture(Extras):
    name: str = ""
    href: str = ""


@dataclass
class Model(Extras):
    name: str = ""
    href: str = ""
    scale: float = 1.0


@dataclass
class Mapping(Extras):
    """Maps a kind of object (``wall``, ``block``, ``robot``, ``floor``) to a material/texture/model."""

    object: str = ""
    material: str | None = None
    texture: str | None = None
    model: str | None = None


@dataclass
class Resources(Extras):
    materials: list[Material] = field(default_factory=list)
    textures: list[Texture] = field(default_factory=list)
    models: list[Model] = field(default_factory=list)
    mappings: list[Mapping] = field(default_factory=list)

    def material(self, name: str | None) -> Material | None:
        return next((m for m in self.materials if m.name == name), None)

    def texture(self, name: str | None) -> Texture | None:
        return next((t for t in self.textures if t.name == name), None)

    def model(self, name: str | None) -> Model | None:
        return next((m for m in self.models if m.name == name), None)

    def mapping(self, obj: str) -> Mapping | None:
        return next((m for m in self.mappings if m.object == obj), None)

    def material_for(self, obj: str, own: str | None = None) -> Material | None:
        """The material of an object: its own ``material`` attribute, else the mapping's."""
        if own and self.material(own):
            return self.material(own)
        mp = self.mapping(obj)
        return self.material(mp.material) if mp else None


@dataclass
class Path(Extras):
    """A sequence of robot configurations from start to goal."""

    configurations: list[Pose] = field(default_factory=list)
    robot: str | None = None
    kinematics: str | None = None
    planner: str | None = None
    seed: int | None = None

    def __len__(self) -> int:
        return len(self.configurations)

    def length(self) -> float:
        c = self.configurations
        return sum(c[i].distance(c[i + 1]) for i in range(len(c) - 1))

    def as_array(self):
        import numpy as np

        return np.array([p.as_tuple() for p in self.configurations], dtype=float).reshape(-1, 3)


@dataclass
class Project(Extras):
    """Everything one ``.mrp`` file holds."""

    name: str = "Untitled"
    description: str | None = None
    world: World = field(default_factory=World)
    robot: Robot = field(default_factory=Robot)
    resources: Resources = field(default_factory=Resources)
    path: Path | None = None
    scripts: list[str] = field(default_factory=list)  # hrefs, e.g. "scripts/drives.cos"
    files: dict[str, bytes] = field(default_factory=dict)  # every other entry, kept as bytes
    source: str | None = None  # where it was loaded from
    hrefs: dict[str, str] = field(default_factory=dict)  # world/robot/resources/path entry names
    # the root attributes and children of the sub-documents, kept for round trip
    doc_extras: dict[str, Extras] = field(default_factory=dict)

    def copy(self) -> "Project":
        return copy.deepcopy(self)

    def script_text(self, href: str) -> str:
        return self.files[href].decode("utf-8")


def new_project(name: str = "Untitled") -> Project:
    """A small valid project: a 10 x 8 m room, one block, an omnidirectional robot."""
    world = World(
        wall=Wall(name="wall", points=geo.rectangle(10, 8, (5, 4)), height=0.6),
        blocks=[Block(name="block1", points=geo.rectangle(0.5, 5, (5, 5.5)), height=0.4)],
    )
    robot = Robot(name="robot", start=Pose(1, 1, 0), goal=Pose(9, 7, math.pi / 2))
    return Project(name=name, world=world, robot=robot)
