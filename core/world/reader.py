"""Reading and checking the XML of a project (``docs/spec/project-format.md``): every problem
found is collected as a :class:`ProjectIssue` with its entry and line.  The entries come from
``core.world.sources`` (bounded); the XML from ``core.world.safexml`` (no DTDs, no entities).
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path as FsPath
from typing import Iterable
from xml.etree.ElementTree import Element

from core.world import safexml
from core.world import issues as _issues
from core.world.issues import ProjectError, ProjectIssue
from core.world.model import (
    KINEMATICS,
    Block,
    Drive,
    Extras,
    Kinematics,
    Limits,
    Mapping,
    Material,
    Model,
    Path,
    Pose,
    Project,
    Resources,
    Robot,
    Shape,
    Texture,
    Wall,
    World,
)
from core.world.sources import (FORMAT_VERSION, MAX_MAGNITUDE, MAX_XML_BYTES, _UNPACK_ERRORS, _Source,
                                _safe_name, hidden_names)
from core.world.storage import hold_for_reading, interrupted_swap, reason as _reason, saving_beside
from core.world.text import quote
from canopen import clock


#: the number syntax of the format (``docs/spec/project-format.md``): XML Schema's xs:decimal /
#: xs:double lexical form in ASCII -- no hex, no ``_``, no other scripts' digits, no inf/nan words
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INTEGER = re.compile(r"[+-]?[0-9]+")
_XML_SPACE = " \t\r\n"
#: the smallest positive value of a length, speed, limit or scale (a micrometre, a micro-degree):
#: smaller ones (5e-324) do not survive the conversions (degrees -> radians is 0) and mean nothing
MIN_POSITIVE = 1e-6
#: counts per revolution of an encoder: a CiA 402 position is a 32-bit integer
MAX_COUNTS_PER_REV = 2**31 - 1


def _syntax_hint(text: str, parse) -> str:
    """What to write instead, when ``text`` is a number in a syntax the format does not take
    (hex, ``1_0``, full-width or Arabic-Indic digits, ``inf``)."""
    try:
        parse(text)
    except (ValueError, OverflowError):
        return ""
    return " in the format's syntax (ASCII decimal digits, an optional sign, point and exponent: 12, -0.5, 1e-3)"


class _Doc:
    """Reads one XML entry, collecting issues with line numbers."""

    def __init__(self, entry: str, issues: list[ProjectIssue]):
        self.entry = entry
        self.issues = issues

    def issue(self, el: Element | None, message: str) -> None:
        self.issues.append(ProjectIssue(self.entry, getattr(el, "line", None) or None, message))

    @staticmethod
    def label(el: Element) -> str:
        name = el.get("name")
        return f"{el.tag} {quote(name)}" if name else el.tag

    def single(self, root: Element, tag: str) -> Element | None:
        """The one ``<tag>`` child of ``root``; a second one is an error (it would be dropped on save)."""
        found = root.findall(tag)
        if len(found) > 1:
            self.issue(found[1], f"more than one <{tag}> element in <{root.tag}>")
        return found[0] if found else None

    def num(self, el: Element, attr: str, default: float | None = None, *, required: bool = False,
            positive: bool = False, limit: float = MAX_MAGNITUDE) -> float | None:
        raw = el.get(attr)
        if raw is None:
            if required:
                self.issue(el, f"{self.label(el)}: attribute {attr} is missing")
            return default
        text = raw.strip(_XML_SPACE)
        if not _DECIMAL.fullmatch(text):
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a number{_syntax_hint(text, float)}")
            return default
        value = float(text)
        if not math.isfinite(value):
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a finite number")
            return default
        if abs(value) > limit:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is out of range (at most {limit:g} in magnitude)")
            return default
        if positive and value <= 0:
            self.issue(el, f"{self.label(el)}: {attr} must be positive, is {raw}")
            return default
        if positive and value < MIN_POSITIVE:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is too small (a positive value is at least "
                           f"{MIN_POSITIVE:g})")
            return default
        return value

    def integer(self, el: Element, attr: str, default: int | None = None, *, required: bool = False,
                limit: int = 2**63) -> int | None:
        raw = el.get(attr)
        if raw is None:
            if required:
                self.issue(el, f"{self.label(el)}: attribute {attr} is missing")
            return default
        text = raw.strip(_XML_SPACE)
        if not _INTEGER.fullmatch(text):
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a whole number"
                           f"{_syntax_hint(text, lambda t: int(t, 0))}")
            return default
        value = int(text)
        if abs(value) > limit:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is out of range (at most {limit} in magnitude)")
            return default
        return value

    def version(self, root: Element) -> None:
        raw = root.get("version")
        if raw is None:
            return  # version 1 is assumed
        if not _INTEGER.fullmatch(raw.strip(_XML_SPACE)) or len(raw) > 20:
            self.issue(root, f"version={raw!r} is not a whole number")
            return
        v = int(raw.strip(_XML_SPACE))
        if v > FORMAT_VERSION:
            self.issue(root, f"format version {v} is newer than this program reads (version {FORMAT_VERSION}); "
                             "open it with a newer Mobile Robot Studio")
        elif v < 1:
            self.issue(root, f"version={raw!r} is not a valid format version")

    def points(self, el: Element, tag: str = "point") -> tuple[list[tuple[float, float]], list[Element]]:
        """The ``<point>`` children of ``el`` and its other (unknown) children."""
        pts: list[tuple[float, float]] = []
        others: list[Element] = []
        for child in el:
            if child.tag == tag:
                x = self.num(child, "x", required=True)
                y = self.num(child, "y", required=True)
                if x is not None and y is not None:
                    pts.append((x, y))
            else:
                others.append(child)
        return pts, others


def _extras(el: Element, known_attrs: Iterable[str], known_children: Iterable[str] = ()) -> Extras:
    ka, kc = set(known_attrs), set(known_children)
    return Extras(
        extra_attrs={k: v for k, v in el.attrib.items() if k not in ka},
        extra_children=[c for c in el if c.tag not in kc],
        line=getattr(el, "line", 0),
    )


def _apply(obj: Extras, extras: Extras) -> None:
    obj.extra_attrs = extras.extra_attrs
    obj.extra_children = extras.extra_children
    obj.line = extras.line


def _read_shape(doc: _Doc, el: Element, cls: type[Shape], default_height: float) -> Shape:
    pts, _ = doc.points(el)
    height = doc.num(el, "height", default_height, positive=True)
    shape = cls(name=el.get("name", ""), points=pts, height=height, material=el.get("material"))
    known_attrs = {"name", "height", "material"}
    if isinstance(shape, Block):
        known_attrs.add("known")
        raw = el.get("known", "true")
        if raw.strip() not in ("true", "false"):
            doc.issue(el, f"{doc.label(el)}: known={raw!r} must be true or false")
        shape.known = raw.strip() != "false"
    _apply(shape, _extras(el, known_attrs, {"point"}))
    return shape


def _read_world(doc: _Doc, root: Element) -> World:
    world = World()
    if root.tag != "world":
        doc.issue(root, f"root element is <{root.tag}>, expected <world>")
        return world
    doc.version(root)
    world.units = root.get("units", "m")
    if world.units != "m":
        doc.issue(root, f"units={world.units!r}: only metres (\"m\") are supported")
    _apply(world, _extras(root, {"version", "units"}, {"wall", "block"}))
    walls = [c for c in root if c.tag == "wall"]
    if not walls:
        doc.issue(root, "no <wall> element: the world needs a wall polygon")
    elif len(walls) > 1:
        doc.issue(walls[1], "more than one <wall> element")
    if walls:
        world.wall = _read_shape(doc, walls[0], Wall, 0.6)  # type: ignore[assignment]
    for c in root:
        if c.tag == "block":
            world.blocks.append(_read_shape(doc, c, Block, 0.4))  # type: ignore[arg-type]
    return world


def _read_pose(doc: _Doc, el: Element, known=("x", "y", "theta")) -> Pose:
    pose = Pose(
        doc.num(el, "x", 0.0, required=True) or 0.0,
        doc.num(el, "y", 0.0, required=True) or 0.0,
        math.radians(doc.num(el, "theta", 0.0) or 0.0),
    )
    _apply(pose, _extras(el, known))
    return pose


def _read_robot(doc: _Doc, root: Element) -> Robot:
    robot = Robot()
    if root.tag != "robot":
        doc.issue(root, f"root element is <{root.tag}>, expected <robot>")
        return robot
    doc.version(root)
    robot.name = root.get("name", "robot")
    robot.height = doc.num(root, "height", 0.3, positive=True) or 0.3
    robot.clearance = doc.num(root, "clearance", 0.0) or 0.0
    if robot.clearance < 0:
        doc.issue(root, f"robot: clearance must not be negative, is {root.get('clearance')}")
        robot.clearance = 0.0
    known = {"shape", "start", "goal", "kinematics", "drives", "limits", "model"}
    _apply(robot, _extras(root, {"version", "name", "height", "clearance"}, known))
    shape = doc.single(root, "shape")
    if shape is None:
        doc.issue(root, "robot: no <shape> element (the footprint polygon)")
    else:
        pts, others = doc.points(shape)
        robot.shape = pts
        robot.shape_extras = Extras(extra_attrs=dict(shape.attrib), extra_children=others,
                                    line=getattr(shape, "line", 0))
    for tag in ("start", "goal"):
        el = doc.single(root, tag)
        if el is None:
            doc.issue(root, f"robot: no <{tag}> element")
        else:
            setattr(robot, tag, _read_pose(doc, el))
    kin = doc.single(root, "kinematics")
    if kin is not None:
        ktype = kin.get("type", "omnidirectional")
        if ktype not in KINEMATICS:
            doc.issue(kin, f"kinematics: type={ktype!r} is not one of {', '.join(KINEMATICS)}")
            ktype = "omnidirectional"
        mt = doc.num(kin, "max-turn", None, positive=True)
        raw = kin.get("turn-in-place", "true").strip()
        if raw not in ("true", "false"):
            doc.issue(kin, f"kinematics: turn-in-place={raw!r} must be true or false")
        robot.kinematics = Kinematics(type=ktype, max_turn=math.radians(mt) if mt is not None else None,
                                      turn_in_place=raw != "false")
        _apply(robot.kinematics, _extras(kin, {"type", "max-turn", "turn-in-place"}))
    drives = doc.single(root, "drives")
    if drives is not None:
        robot.drives_extras = _extras(drives, (), {"drive"})
        nodes: dict[int, int] = {}
        for d in drives:
            if d.tag != "drive":
                continue
            node = doc.integer(d, "node", 1, required=True, limit=2**31)
            cpr = doc.integer(d, "counts-per-rev", 4096, limit=MAX_COUNTS_PER_REV)
            drive = Drive(
                node=1 if node is None else node,
                angle=math.radians(doc.num(d, "angle", 0.0) or 0.0),
                distance=doc.num(d, "distance", 0.2, positive=True) or 0.2,
                radius=doc.num(d, "radius", 0.05, positive=True) or 0.05,
                counts_per_rev=4096 if cpr is None else cpr,
                name=d.get("name", ""),
            )
            if not 1 <= drive.node <= 127:
                doc.issue(d, f"drive: node={drive.node} is not a CANopen node id (1 ... 127)")
            elif drive.node in nodes:
                doc.issue(d, f"drive: node={drive.node} is also the node of the drive on line {nodes[drive.node]}; "
                             "every drive needs its own node id")
            else:
                nodes[drive.node] = getattr(d, "line", 0)
            if drive.counts_per_rev <= 0:
                doc.issue(d, f"drive: counts-per-rev={drive.counts_per_rev} must be a positive whole number")
            _apply(drive, _extras(d, {"node", "angle", "distance", "radius", "counts-per-rev", "name"}))
            robot.drives.append(drive)
    lim = doc.single(root, "limits")
    if lim is not None:
        robot.limits = Limits(
            max_velocity=doc.num(lim, "max-velocity", 0.5, positive=True) or 0.5,
            max_acceleration=doc.num(lim, "max-acceleration", 0.5, positive=True) or 0.5,
            max_angular_velocity=math.radians(doc.num(lim, "max-angular-velocity", 90, positive=True) or 90),
            max_angular_acceleration=math.radians(doc.num(lim, "max-angular-acceleration", 180, positive=True) or 180),
        )
        _apply(robot.limits, _extras(lim, {"max-velocity", "max-acceleration", "max-angular-velocity",
                                           "max-angular-acceleration"}))
    model = doc.single(root, "model")
    if model is not None:
        robot.model = model.get("href") or model.get("name")
        if model.get("href") is not None and _safe_name(model.get("href", "")) is None:
            doc.issue(model, f"model: href={model.get('href')!r} points outside the project; refused")
        robot.model_extras = _extras(model, {"href"})
    return robot


def _read_resources(doc: _Doc, root: Element) -> Resources:
    res = Resources()
    if root.tag != "resources":
        doc.issue(root, f"root element is <{root.tag}>, expected <resources>")
        return res
    doc.version(root)
    _apply(res, _extras(root, {"version"}, {"material", "texture", "model", "mapping"}))
    for c in root:
        if c.tag == "material":
            m = Material(name=c.get("name", ""), color=c.get("color", "#a0a0a0"), texture=c.get("texture"))
            if not _is_color(m.color):
                doc.issue(c, f"material {quote(m.name)}: color={m.color!r} is not #rrggbb or #rrggbbaa")
            _apply(m, _extras(c, {"name", "color", "texture"}))
            res.materials.append(m)
        elif c.tag == "texture":
            t = Texture(name=c.get("name", ""), href=c.get("href", ""))
            if not t.href:
                doc.issue(c, f"texture {quote(t.name)}: attribute href is missing")
            elif _safe_name(t.href) is None:
                doc.issue(c, f"texture {quote(t.name)}: href={t.href!r} points outside the project; refused")
            _apply(t, _extras(c, {"name", "href"}))
            res.textures.append(t)
        elif c.tag == "model":
            m2 = Model(name=c.get("name", ""), href=c.get("href", ""), scale=doc.num(c, "scale", 1.0, positive=True) or 1.0)
            if not m2.href:
                doc.issue(c, f"model {quote(m2.name)}: attribute href is missing")
            elif _safe_name(m2.href) is None:
                doc.issue(c, f"model {quote(m2.name)}: href={m2.href!r} points outside the project; refused")
            _apply(m2, _extras(c, {"name", "href", "scale"}))
            res.models.append(m2)
        elif c.tag == "mapping":
            mp = Mapping(object=c.get("object", ""), material=c.get("material"), texture=c.get("texture"),
                         model=c.get("model"))
            if not mp.object:
                doc.issue(c, "mapping: attribute object is missing (wall, block, robot or floor)")
            _apply(mp, _extras(c, {"object", "material", "texture", "model"}))
            res.mappings.append(mp)
    return res


_COLOR = re.compile(r"#[0-9a-fA-F]{6}(?:[0-9a-fA-F]{2})?")


def _is_color(s: str) -> bool:
    """``#rrggbb`` or ``#rrggbbaa``, hex digits only (no sign, no ``0x``, no ``_``)."""
    return _COLOR.fullmatch(s) is not None


def _read_path(doc: _Doc, root: Element) -> Path:
    path = Path()
    if root.tag != "path":
        doc.issue(root, f"root element is <{root.tag}>, expected <path>")
        return path
    doc.version(root)
    path.robot = root.get("robot")
    path.kinematics = root.get("kinematics")
    path.planner = root.get("planner")
    path.seed = doc.integer(root, "seed", None)
    _apply(path, _extras(root, {"version", "robot", "kinematics", "planner", "seed"}, {"configuration"}))
    for c in root:
        if c.tag == "configuration":
            path.configurations.append(_read_pose(doc, c))
    return path



def _parse_entry(src: _Source, name: str, issues: list[ProjectIssue]) -> Element | None:
    try:
        data = src.entries[name]()
    except ProjectError as e:
        issues.extend(e.issues)
        return None
    except _UNPACK_ERRORS as e:
        issues.append(ProjectIssue(name, None, f"{src.verb}: {_reason(e)}"))
        return None
    if len(data) > MAX_XML_BYTES:
        issues.append(ProjectIssue(name, None, f"XML entry is larger than {MAX_XML_BYTES // 2**20} MiB; refused"))
        return None
    try:
        return safexml.parse(data)
    except safexml.XmlError as e:
        issues.append(ProjectIssue(name, e.line, e.message))
        return None


#: a folder read that met a concurrent save is read again, this many times at most
READ_RETRIES = 50


def read_project(location: str | os.PathLike, *, check: bool = True) -> Project:
    """Read a project from a ``.mrp`` archive or an unpacked folder.

    Raises :class:`ProjectError` with every problem found: format errors and, when ``check``
    is true, the semantic checks of :func:`core.motion.validate.validate` too.

    Reading changes nothing on disk (recovery is the next save's job).  A folder that another
    process saves meanwhile is read as the old or the new project, never a mix: the folder is
    held open while it is read, and read again when NAME no longer names it at the end (a
    save swapped it); between a killed save's two renames the complete new folder is read.
    """
    if not os.fspath(location):
        raise ProjectError("no project named (an empty name); refused", entry="project")
    location = FsPath(location)
    for attempt in range(READ_RETRIES):
        issues: list[ProjectIssue] = []
        where = location
        if not os.path.lexists(location):
            where = interrupted_swap(location) or location
        held = hold_for_reading(where)
        try:
            if held is not None and not _still_names(where, held) and attempt < READ_RETRIES - 1:
                continue  # swapped while we waited for the lock: the new one, again
            src = _Source.open(where, issues)
            project, failure = None, None
            if src is not None:
                try:
                    project = _read_source(src, location, issues)
                except ProjectError as e:
                    failure = e
                finally:
                    src.close()
            # done unless a save swapped the folder meanwhile: it is no longer NAME, or it could
            # not even be held while a save of NAME is running beside it
            consistent = _still_names(where, held) if held is not None else not saving_beside(location)
            if consistent or attempt == READ_RETRIES - 1:
                if src is None:
                    raise ProjectError(issues)
                if failure is not None:
                    raise failure
                break
        finally:
            if held is not None:
                os.close(held)
        clock.sleep(0.002 * (attempt + 1))  # a save swapped the folder while we read it: again
    assert project is not None
    if check:
        if _issues.semantic_check is None:  # pragma: no cover - core/__init__.py sets it
            raise RuntimeError("core.world.issues.semantic_check is not set (core/__init__.py sets it)")
        problems = _issues.semantic_check(project)
        if problems:
            raise ProjectError(problems)
    return project


def _still_names(where: FsPath, fd: int) -> bool:
    try:
        a, b = os.stat(where), os.fstat(fd)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_source(src: "_Source", location: FsPath, issues: list[ProjectIssue]) -> Project:
    """The project the entries of ``src`` hold (format checks only), or ProjectError."""
    project = Project(source=str(location))
    manifest_name = "project.xml"
    if manifest_name not in src.entries:
        issues.append(ProjectIssue(manifest_name, None, "missing: every project needs a project.xml manifest"))
        raise ProjectError(issues)
    root = _parse_entry(src, manifest_name, issues)
    if root is None:
        raise ProjectError(issues)
    doc = _Doc(manifest_name, issues)
    if root.tag != "project":
        doc.issue(root, f"root element is <{root.tag}>, expected <project>")
        raise ProjectError(issues)
    if root.get("format", "mrp") != "mrp":
        doc.issue(root, f"format={root.get('format')!r} is not a Mobile Robot project (expected \"mrp\")")
    doc.version(root)
    project.name = root.get("name", location.stem)
    desc = doc.single(root, "description")
    project.description = desc.text if desc is not None else None
    known_children = {"description", "world", "robot", "resources", "path", "script"}
    _apply(project, _extras(root, {"format", "version", "name"}, known_children))

    hrefs: dict[str, str] = {}
    for tag in ("world", "robot", "resources", "path"):
        el = doc.single(root, tag)
        if el is None:
            continue
        href = el.get("href")
        if not href:
            doc.issue(el, f"<{tag}>: attribute href is missing")
            continue
        safe = _safe_name(href)
        if safe is None:
            doc.issue(el, f"<{tag}>: href={href!r} points outside the project; refused")
            continue
        hrefs[tag] = safe
        project.doc_extras["ref:" + tag] = _extras(el, {"href"})
    for tag, default in (("world", "world.xml"), ("robot", "robot.xml")):
        hrefs.setdefault(tag, default)
    project.hrefs = hrefs
    for el in root.findall("script"):
        href = el.get("href")
        if href and _safe_name(href):
            project.scripts.append(_safe_name(href))  # type: ignore[arg-type]
            if _safe_name(href) not in src.entries:
                doc.issue(el, f"script {href!r} is named but not in the project")
        else:
            doc.issue(el, f"<script>: href={href!r} is missing or points outside the project")

    readers = {"world": _read_world, "robot": _read_robot, "resources": _read_resources, "path": _read_path}
    for tag, reader in readers.items():
        name = hrefs.get(tag)
        if name is None:
            continue
        if name not in src.entries:
            if tag in ("world", "robot"):
                issues.append(ProjectIssue(name, None, f"missing: the project has no {name} (its {tag})"))
            else:
                issues.append(ProjectIssue(name, None, f"missing: project.xml names {name} as its {tag}"))
            continue
        el = _parse_entry(src, name, issues)
        if el is None:
            continue
        d = _Doc(name, issues)
        value = reader(d, el)
        setattr(project, tag, value)

    xml_names = set(hrefs.values()) | {manifest_name}
    for name in src.entries:
        if name in xml_names:
            continue
        try:
            project.files[name] = src.entries[name]()
        except ProjectError as e:
            issues.extend(e.issues)
        except _UNPACK_ERRORS as e:
            issues.append(ProjectIssue(name, None, f"{src.verb}: {_reason(e)}"))

    if issues:
        raise ProjectError(issues)
    return project


def entries_problems(entries: dict[str, bytes], label: str, *, folder: bool = False) -> list[ProjectIssue]:
    """What the reader would refuse in ``entries`` (what a save is about to write): the one set
    of rules for reading and saving, so that whatever saves also opens again."""
    issues: list[ProjectIssue] = []
    src = _Source.from_entries(entries, label, issues)
    if folder:
        issues.extend(hidden_names(src.entries))
    try:
        _read_source(src, FsPath(label), issues)
    except ProjectError as e:
        return e.issues
    return issues


load_project = read_project


def path_from_xml(data: bytes, entry: str = "path.xml") -> Path:
    """Read a standalone ``path.xml`` (e.g. one exported by ``mrs plan --out``)."""
    issues: list[ProjectIssue] = []
    try:
        root = safexml.parse(data)
    except safexml.XmlError as e:
        raise ProjectError([ProjectIssue(entry, e.line, e.message)]) from None
    path = _read_path(_Doc(entry, issues), root)
    if issues:
        raise ProjectError(issues)
    return path

