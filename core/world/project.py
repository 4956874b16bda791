"""Load and save projects: ``NAME.mrp`` (a ZIP of XML documents) or an unpacked folder.

The format is ``docs/spec/project-format.md``, version 1.  Reading is safe for untrusted
files: no DTDs or entities (``core.world.safexml``), no member outside the archive, a bound on the
unpacked size.  Every problem found is collected and reported as ``ENTRY:LINE: message``
(:class:`ProjectError` holds them all).  Saving is atomic: the new file is written beside the
old one and then moved over it.
"""
from __future__ import annotations

import io
import math
import os
import posixpath
import re
import shutil
import stat
import tempfile
import time
import zipfile
import zlib
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Callable, Iterable
from xml.etree.ElementTree import Element, SubElement

from core.world import safexml

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX (Windows): saves are not locked there
    fcntl = None
from core.world.text import clean, quote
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

FORMAT_VERSION = 1
MAX_ENTRY_BYTES = 64 * 1024 * 1024  # one entry, unpacked
MAX_TOTAL_BYTES = 256 * 1024 * 1024  # the whole archive, unpacked
MAX_ENTRIES = 10_000
MAX_XML_BYTES = 32 * 1024 * 1024
#: the largest magnitude of any number in a project (metres, degrees, m/s ...): a world is a
#: floor plan, a few km at most; 1e5 m leaves room and keeps areas, grids and JSON finite
MAX_MAGNITUDE = 1e5
#: what reading a damaged archive member can raise (zipfile lets each codec's errors through)
_UNPACK_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError, RuntimeError,
                  NotImplementedError, ValueError, OverflowError, IndexError, KeyError, LookupError)


@dataclass(frozen=True)
class ProjectIssue:
    entry: str
    line: int | None
    message: str

    def __str__(self) -> str:
        # entry names and messages hold untrusted text: one printable line, always
        entry, message = clean(self.entry, 200), clean(self.message)
        if self.line:
            return f"{entry}:{self.line}: {message}"
        return f"{entry}: {message}"


class ProjectError(Exception):
    """A project could not be read (or written); ``issues`` lists every problem found."""

    def __init__(self, issues: Iterable[ProjectIssue] | str, entry: str = "project"):
        if isinstance(issues, str):
            issues = [ProjectIssue(entry, None, issues)]
        self.issues = list(issues)
        super().__init__("\n".join(str(i) for i in self.issues))


# ============================================================================ reading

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
        try:
            value = float(raw.strip())
        except ValueError:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a number")
            return default
        if not math.isfinite(value):
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a finite number")
            return default
        if abs(value) > limit:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is out of range (at most {limit:g} in magnitude)")
            return default
        if positive and value <= 0:
            self.issue(el, f"{self.label(el)}: {attr} must be positive, is {raw}")
            return default
        return value

    def integer(self, el: Element, attr: str, default: int | None = None, *, required: bool = False) -> int | None:
        raw = el.get(attr)
        if raw is None:
            if required:
                self.issue(el, f"{self.label(el)}: attribute {attr} is missing")
            return default
        try:
            value = int(raw.strip(), 0)
        except ValueError:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is not a whole number")
            return default
        if abs(value) > 2**63:
            self.issue(el, f"{self.label(el)}: {attr}={raw!r} is out of range")
            return default
        return value

    def version(self, root: Element) -> None:
        raw = root.get("version")
        if raw is None:
            return  # version 1 is assumed
        try:
            v = int(raw)
        except ValueError:
            self.issue(root, f"version={raw!r} is not a whole number")
            return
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
        robot.kinematics = Kinematics(type=ktype, max_turn=math.radians(mt) if mt is not None else None)
        _apply(robot.kinematics, _extras(kin, {"type", "max-turn"}))
    drives = doc.single(root, "drives")
    if drives is not None:
        robot.drives_extras = _extras(drives, (), {"drive"})
        nodes: dict[int, int] = {}
        for d in drives:
            if d.tag != "drive":
                continue
            node = doc.integer(d, "node", 1, required=True)
            cpr = doc.integer(d, "counts-per-rev", 4096)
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


def _safe_name(name: str) -> str | None:
    """The normalised member name, or None when it would leave the archive."""
    if not name or name.startswith(("/", "\\")) or "\\" in name or (len(name) > 1 and name[1] == ":"):
        return None
    norm = posixpath.normpath(name)
    if norm.startswith("..") or norm.startswith("/") or norm == ".":
        return None
    if any(part == ".." for part in name.split("/")):
        return None
    return norm


class _Source:
    """The entries of an archive or a folder, read lazily with size limits."""

    def __init__(self, location: FsPath):
        self.location = location
        self.label = location.name or str(location)
        self.entries: dict[str, Callable[[], bytes]] = {}
        self.sizes: dict[str, int] = {}
        self.verb = "cannot unpack"  # "cannot read" for a folder
        self._files: list = []  # what close() closes (an archive's file and ZipFile)

    def close(self) -> None:
        for f in self._files:
            try:
                f.close()
            except OSError:
                pass
        self._files.clear()

    @classmethod
    def open(cls, location: FsPath, issues: list[ProjectIssue]) -> "_Source | None":
        src = cls(location)
        if src._open(issues) is None:
            src.close()
            return None
        return src

    def _open(self, issues: list[ProjectIssue]) -> "_Source | None":
        src, location = self, self.location
        try:
            st = os.stat(location)  # never blocks, not even on a FIFO
        except FileNotFoundError:
            issues.append(ProjectIssue(src.label, None, "no such file or folder"))
            return None
        except (OSError, ValueError) as e:
            issues.append(ProjectIssue(src.label, None, f"cannot read: {_reason(e)}"))
            return None
        if stat.S_ISDIR(st.st_mode):
            src.verb = "cannot read"
            return src if src._open_folder(issues) else None
        if not stat.S_ISREG(st.st_mode):
            issues.append(ProjectIssue(src.label, None, "not a regular file or folder (a device, FIFO or socket); "
                                       "refused"))
            return None
        try:
            # opened without blocking and checked again: it may have become a FIFO since stat()
            f = _open_regular(location)
            if f is None:
                issues.append(ProjectIssue(src.label, None, "not a regular file; refused"))
                return None
            src._files.append(f)
            zf = zipfile.ZipFile(f)
            src._files.insert(0, zf)
            infos = zf.infolist()
        except zipfile.BadZipFile:
            issues.append(ProjectIssue(src.label, None, "not a project file: a .mrp must be a ZIP archive"))
            return None
        except OSError as e:
            issues.append(ProjectIssue(src.label, None, f"cannot read: {_reason(e)}"))
            return None
        except UnicodeDecodeError:
            issues.append(ProjectIssue(src.label, None, "damaged archive: a member name flagged UTF-8 is not UTF-8"))
            return None
        except _UNPACK_ERRORS as e:
            issues.append(ProjectIssue(src.label, None, f"damaged archive: {_reason(e)}"))
            return None
        if len(infos) > MAX_ENTRIES:
            issues.append(ProjectIssue(src.label, None, f"the archive has more than {MAX_ENTRIES} entries"))
            return None
        total = 0
        ok = True
        for info in infos:
            raw = info.filename
            if not raw:
                issues.append(ProjectIssue(src.label, None, "the archive has a member with an empty name; refused"))
                ok = False
                continue
            if raw.endswith("/"):
                continue  # a folder entry
            name = _safe_name(raw)
            if name is None:
                issues.append(ProjectIssue(raw, None, "archive member would unpack outside the project "
                                           "(absolute name or '..'); refused"))
                ok = False
                continue
            if name in src.entries:
                also = f" (also as {raw!r})" if raw != name else ""
                issues.append(ProjectIssue(raw, None, f"the archive holds {name!r} twice{also}; refused"))
                ok = False
                continue
            if not src._add(name, info.file_size, "entry unpacks to", issues,
                            lambda info=info, name=name: _read_member(zf, info, name)):
                ok = False
                continue
            total += info.file_size
        if total > MAX_TOTAL_BYTES:
            issues.append(ProjectIssue(src.label, None, f"the archive unpacks to more than {MAX_TOTAL_BYTES // 2**20} MiB; refused"))
            return None
        return src if ok or src.entries else None

    def _add(self, name: str, size: int, what: str, issues: list[ProjectIssue],
             reader: Callable[[], bytes]) -> bool:
        """Admit one entry of ``size`` bytes (the size rule of archives and folders alike)."""
        if size > MAX_ENTRY_BYTES:
            issues.append(_too_big(name, f"{what} {size // 2**20} MiB"))
            return False
        self.sizes[name] = size
        self.entries[name] = reader
        return True

    def _open_folder(self, issues: list[ProjectIssue]) -> bool:
        """Walk the folder (no symbolic link followed, hidden entries skipped), refusing what is too
        big or cannot be read; an unreadable sub-folder is an error, not a silent gap."""
        total = 0
        todo = [""]
        ok = True
        while todo:
            rel_dir = todo.pop()
            here = self.location / rel_dir if rel_dir else self.location
            try:
                with os.scandir(here) as it:
                    listing = sorted(it, key=lambda e: e.name)
            except OSError as e:
                issues.append(ProjectIssue(rel_dir or self.label, None, f"cannot read the folder: {_reason(e)}"))
                ok = False
                continue
            for e in listing:
                rel = f"{rel_dir}/{e.name}" if rel_dir else e.name
                if e.name.startswith("."):
                    continue  # .git and friends, our own temporaries
                try:
                    if e.is_symlink():
                        issues.append(ProjectIssue(rel, None, "symbolic links are not followed"))
                        continue
                    if e.is_dir(follow_symlinks=False):
                        todo.append(rel)
                        continue
                    st = e.stat(follow_symlinks=False)
                except OSError as err:
                    issues.append(ProjectIssue(rel, None, f"cannot read: {_reason(err)}"))
                    ok = False
                    continue
                if not stat.S_ISREG(st.st_mode):
                    issues.append(ProjectIssue(rel, None, "not a regular file (a device, FIFO or socket); refused"))
                    ok = False
                    continue
                if not self._add(rel, st.st_size, "file is", issues,
                                 lambda p=FsPath(e.path), rel=rel: _read_file(p, rel)):
                    ok = False
                    continue
                total += st.st_size
                if len(self.entries) > MAX_ENTRIES:
                    issues.append(ProjectIssue(self.label, None, f"more than {MAX_ENTRIES} files"))
                    return False
                if total > MAX_TOTAL_BYTES:
                    issues.append(ProjectIssue(self.label, None, "the project folder is larger than "
                                               f"{MAX_TOTAL_BYTES // 2**20} MiB"))
                    return False
        return ok or bool(self.entries)


def _too_big(name: str, what: str) -> ProjectIssue:
    """The one rule for an entry's size, in archives and folders alike."""
    return ProjectIssue(name, None, f"{what}, more than the limit of {MAX_ENTRY_BYTES // 2**20} MiB; refused")


def _read_bounded(f, limit: int, chunk: int = 1 << 20) -> bytes:
    """At most ``limit`` bytes, in chunks: memory follows the data, not a size field."""
    parts, n = [], 0
    while n < limit:
        b = f.read(min(chunk, limit - n))
        if not b:
            break
        parts.append(b)
        n += len(b)
    return b"".join(parts)


def _reason(e: BaseException) -> str:
    return clean(getattr(e, "strerror", None) or e or type(e).__name__)


def _open_regular(path: FsPath, *, follow: bool = True):
    """``path`` opened for reading if it is a regular file (else None), without ever blocking
    (a FIFO opened without O_NONBLOCK waits for a writer forever)."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | (0 if follow else getattr(os, "O_NOFOLLOW", 0))
    fd = os.open(path, flags)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        return None
    return os.fdopen(fd, "rb")


def _read_file(path: FsPath, rel: str) -> bytes:
    """Read a folder's file, never more than the limit even when it grew since the walk."""
    f = _open_regular(path, follow=False)
    if f is None:
        raise ProjectError([ProjectIssue(rel, None, "not a regular file; refused")])
    with f:
        data = _read_bounded(f, MAX_ENTRY_BYTES + 1)
    if len(data) > MAX_ENTRY_BYTES:
        raise ProjectError([_too_big(rel, "file has grown")])
    return data


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str) -> bytes:
    """Read a member, never more than the limit even when its header lies about the size."""
    with zf.open(info) as f:
        data = _read_bounded(f, MAX_ENTRY_BYTES + 1)
    if len(data) > MAX_ENTRY_BYTES:
        raise ProjectError([_too_big(name, "entry unpacks to more than its header says")])
    return data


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


def read_project(location: str | os.PathLike, *, check: bool = True) -> Project:
    """Read a project from a ``.mrp`` archive or an unpacked folder.

    Raises :class:`ProjectError` with every problem found: format errors and, when ``check``
    is true, the semantic checks of :func:`core.motion.validate.validate` too.
    """
    location = FsPath(location)
    issues: list[ProjectIssue] = []
    recover(location)
    src = _Source.open(location, issues)
    if src is None:
        raise ProjectError(issues)
    try:
        return _read_source(src, location, issues, check)
    finally:
        src.close()


def _read_source(src: "_Source", location: FsPath, issues: list[ProjectIssue], check: bool) -> Project:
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
    if check:
        from core.motion.validate import validate

        problems = validate(project)
        if problems:
            raise ProjectError(problems)
    return project


load_project = read_project


# ============================================================================ writing

def _fmt(v: float) -> str:
    """Numbers as short as they can be without losing a bit."""
    if v == 0:
        return "0"
    r = repr(float(v))
    if r.endswith(".0"):
        r = r[:-2]
    return r


def _deg(rad: float) -> str:
    d = math.degrees(rad)
    r = round(d, 9)
    # 90 degrees comes back from radians as 90.00000000000001: write 90, but never round
    # away a real digit (the value must survive the round trip to the last bit)
    if abs(r - d) <= 4 * math.ulp(d) and math.radians(r) == rad:
        d = r
    return _fmt(d)


def _put_extras(el: Element, obj: Extras) -> Element:
    for k, v in obj.extra_attrs.items():
        if k not in el.attrib:
            el.set(k, v)
    for c in obj.extra_children:
        el.append(_clone(c))
    return el


def _clone(el: Element) -> Element:
    new = Element(el.tag, dict(el.attrib))
    new.text, new.tail = el.text, el.tail
    for c in el:
        new.append(_clone(c))
    return new


def _pose_el(parent: Element, tag: str, pose: Pose) -> Element:
    el = SubElement(parent, tag, {"x": _fmt(pose.x), "y": _fmt(pose.y), "theta": _deg(pose.theta)})
    return _put_extras(el, pose)


def _points_el(el: Element, points) -> None:
    for x, y in points:
        SubElement(el, "point", {"x": _fmt(x), "y": _fmt(y)})


def world_xml(world: World) -> Element:
    root = Element("world", {"version": "1", "units": world.units})
    for shape in [world.wall, *world.blocks]:
        tag = "wall" if isinstance(shape, Wall) else "block"
        attrs = {"name": shape.name, "height": _fmt(shape.height)}
        if shape.material:
            attrs["material"] = shape.material
        if isinstance(shape, Block) and not shape.known:
            attrs["known"] = "false"
        el = SubElement(root, tag, attrs)
        _points_el(el, shape.points)
        _put_extras(el, shape)
    return _put_extras(root, world)


def robot_xml(robot: Robot) -> Element:
    root = Element("robot", {"version": "1", "name": robot.name})
    if not math.isclose(robot.height, 0.3):
        root.set("height", _fmt(robot.height))
    if robot.clearance > 0:
        root.set("clearance", _fmt(robot.clearance))
    shape = SubElement(root, "shape", dict(robot.shape_extras.extra_attrs))
    _points_el(shape, robot.shape)
    for c in robot.shape_extras.extra_children:
        shape.append(_clone(c))
    _pose_el(root, "start", robot.start)
    _pose_el(root, "goal", robot.goal)
    kin = SubElement(root, "kinematics", {"type": robot.kinematics.type})
    if robot.kinematics.max_turn is not None:
        kin.set("max-turn", _deg(robot.kinematics.max_turn))
    _put_extras(kin, robot.kinematics)
    if robot.drives or robot.drives_extras.extra_attrs or robot.drives_extras.extra_children:
        drives = SubElement(root, "drives")
        for d in robot.drives:
            attrs = {"node": str(d.node), "angle": _deg(d.angle), "distance": _fmt(d.distance),
                     "radius": _fmt(d.radius), "counts-per-rev": str(d.counts_per_rev)}
            if d.name:
                attrs = {"name": d.name, **attrs}
            _put_extras(SubElement(drives, "drive", attrs), d)
        _put_extras(drives, robot.drives_extras)
    if robot.limits is not None:
        lim = robot.limits
        el = SubElement(root, "limits", {
            "max-velocity": _fmt(lim.max_velocity), "max-acceleration": _fmt(lim.max_acceleration),
            "max-angular-velocity": _deg(lim.max_angular_velocity),
            "max-angular-acceleration": _deg(lim.max_angular_acceleration)})
        _put_extras(el, lim)
    if robot.model:
        el = SubElement(root, "model", {"href": robot.model})
        _put_extras(el, robot.model_extras)
    return _put_extras(root, robot)


def resources_xml(res: Resources) -> Element:
    root = Element("resources", {"version": "1"})
    for m in res.materials:
        attrs = {"name": m.name, "color": m.color}
        if m.texture:
            attrs["texture"] = m.texture
        _put_extras(SubElement(root, "material", attrs), m)
    for t in res.textures:
        _put_extras(SubElement(root, "texture", {"name": t.name, "href": t.href}), t)
    for md in res.models:
        attrs = {"name": md.name, "href": md.href}
        if md.scale != 1.0:
            attrs["scale"] = _fmt(md.scale)
        _put_extras(SubElement(root, "model", attrs), md)
    for mp in res.mappings:
        attrs = {"object": mp.object}
        for k in ("material", "texture", "model"):
            if getattr(mp, k):
                attrs[k] = getattr(mp, k)
        _put_extras(SubElement(root, "mapping", attrs), mp)
    return _put_extras(root, res)


def path_xml(path: Path) -> Element:
    root = Element("path", {"version": "1"})
    for k in ("robot", "kinematics", "planner"):
        if getattr(path, k):
            root.set(k, getattr(path, k))
    if path.seed is not None:
        root.set("seed", str(path.seed))
    for c in path.configurations:
        _pose_el(root, "configuration", c)
    return _put_extras(root, path)


def project_entries(project: Project) -> dict[str, bytes]:
    """Every entry of the project as bytes, ready to be zipped or written to a folder."""
    hrefs = dict(project.hrefs)
    hrefs.setdefault("world", "world.xml")
    hrefs.setdefault("robot", "robot.xml")
    has_resources = bool(project.resources.materials or project.resources.textures or project.resources.models
                         or project.resources.mappings or project.resources.extra_children
                         or project.resources.extra_attrs or "resources" in project.hrefs)
    if has_resources:
        hrefs.setdefault("resources", "resources.xml")
    else:
        hrefs.pop("resources", None)
    if project.path is not None:
        hrefs.setdefault("path", "path.xml")
    else:
        hrefs.pop("path", None)

    manifest = Element("project", {"format": "mrp", "version": "1", "name": project.name})
    if project.description is not None:
        SubElement(manifest, "description").text = project.description
    for tag in ("world", "robot", "resources", "path"):
        if tag in hrefs:
            el = SubElement(manifest, tag, {"href": hrefs[tag]})
            ref_extras = project.doc_extras.get("ref:" + tag)
            if ref_extras:
                _put_extras(el, ref_extras)
    for s in project.scripts:
        SubElement(manifest, "script", {"href": s})
    _put_extras(manifest, project)

    out: dict[str, bytes] = {"project.xml": safexml.to_bytes(manifest)}
    out[hrefs["world"]] = safexml.to_bytes(world_xml(project.world))
    out[hrefs["robot"]] = safexml.to_bytes(robot_xml(project.robot))
    if "resources" in hrefs:
        out[hrefs["resources"]] = safexml.to_bytes(resources_xml(project.resources))
    if project.path is not None:
        out[hrefs["path"]] = safexml.to_bytes(path_xml(project.path))
    for name, data in project.files.items():
        out.setdefault(name, data)
    project.hrefs = hrefs
    return out


def save_project(project: Project, location: str | os.PathLike, *, folder: bool | None = None) -> None:
    """Write ``project`` atomically to a ``.mrp`` archive or (``folder=True``, or an existing
    folder, or a name without ``.mrp``) an unpacked folder: a crash at any moment leaves the old
    project or the new one, whole (a folder is written beside the old one and swapped in with
    renames; :func:`recover` finishes or undoes an interrupted swap on the next open or save).
    Two processes saving one project at the same time are kept apart by an advisory lock
    (:func:`save_lock`): the second gets a ``ProjectError`` saying so, and nothing is written."""
    location = FsPath(location)
    if folder is None:
        folder = location.is_dir() or location.suffix.lower() != ".mrp"
    try:
        entries = project_entries(project)
    except RecursionError:
        raise ProjectError("cannot save: elements nested too deep", entry=str(location)) from None
    try:
        location.parent.mkdir(parents=True, exist_ok=True)
        with save_lock(location):
            if folder:
                _write_folder(location, entries)
            else:
                _write_zip(location, entries)
    except OSError as e:
        raise ProjectError(f"cannot save: {_reason(e)}", entry=str(location)) from None
    project.source = str(location)


class SaveLocked(ProjectError):
    """Another process is saving the same project right now."""


def _lock_path(target: FsPath) -> FsPath:
    target = FsPath(os.path.realpath(target))
    return target.with_name(f".{target.name}.lock")


@contextmanager
def save_lock(location: str | os.PathLike):
    """Hold the advisory lock of the project at ``location`` (``fcntl.flock`` on
    ``.NAME.lock`` beside it, which holds the holder's pid and is removed afterwards) for the
    duration of the block; raises :class:`SaveLocked` at once when another process holds it.
    The kernel releases the lock of a process that dies; the file it leaves is removed by the
    next :func:`recover`.  Without ``fcntl`` (not POSIX) there is no lock."""
    if fcntl is None:  # pragma: no cover - not POSIX
        yield
        return
    path = _lock_path(FsPath(location))
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            except OSError:
                holder = ""
            os.close(fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise SaveLocked(f"cannot save: another process{who} is saving this project right now; "
                             "nothing was written, save again when it is done",
                             entry=str(location)) from None
        except BaseException:
            os.close(fd)
            raise
        try:  # the file may have been removed (and made anew) between our open and our lock
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
        yield
    finally:
        try:
            os.unlink(path)  # still ours: nobody else can hold it now
        except OSError:
            pass
        os.close(fd)


def _remove_stale_lock(target: FsPath) -> None:
    """Remove the lock file a killed saver left (nobody holds its lock)."""
    if fcntl is None:  # pragma: no cover
        return
    path = target.with_name(f".{target.name}.lock")
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if os.stat(path).st_ino == os.fstat(fd).st_ino:
            os.unlink(path)
    except OSError:
        pass  # held (a save is running, maybe our own) or gone
    finally:
        os.close(fd)


# ------------------------------------------------------------------ temporaries and recovery
# Every temporary we make beside a target NAME is called ".NAME.PID.KIND.tmp" (PID: the saving
# process; KIND: "XXXXXXXX" for a file, "new-XXXXXXXX" / "old-XXXXXXXX" for the two folders of a
# folder swap).  A temporary whose process is gone is stale: the next open or save of NAME
# removes it, after finishing an interrupted folder swap.

def _temp_prefix(target: FsPath) -> str:
    return f".{target.name}.{os.getpid()}."


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # somebody else's live process
    return True


def _stale_temporaries(target: FsPath) -> list[tuple[FsPath, str]]:
    """Our temporaries beside ``target`` whose saving process is gone, with their KIND."""
    prefix = "." + target.name + "."
    out = []
    try:
        names = os.listdir(target.parent)
    except OSError:
        return []
    for n in names:
        if not (n.startswith(prefix) and n.endswith(".tmp")):
            continue
        pid_s, _, kind = n[len(prefix):-len(".tmp")].partition(".")
        if pid_s.isdigit() and kind:
            if _pid_alive(int(pid_s)):
                continue
        else:  # the unnamed temporaries of older versions: stale when an hour old
            try:
                if time.time() - os.lstat(target.parent / n).st_mtime < 3600:
                    continue
            except OSError:
                continue
            kind = ""
        out.append((target.parent / n, kind))
    return out


def _remove(path: FsPath) -> None:
    try:
        if stat.S_ISDIR(os.lstat(path).st_mode):
            shutil.rmtree(path, ignore_errors=True)
        else:
            os.unlink(path)
    except FileNotFoundError:
        pass


def recover(location: str | os.PathLike) -> None:
    """Finish or undo a folder save that was interrupted, then remove stale temporaries of ours.

    A folder save renames NAME to ``.NAME.PID.old-X.tmp`` only once the complete new folder
    ``.NAME.PID.new-X.tmp`` exists, so: NAME missing with both present -> the new one becomes
    NAME; an ``old`` folder beside NAME -> its hidden entries (``.git`` ...) move into NAME and
    it goes.  Everything else of ours that is stale is removed.  Errors are ignored (a read-only
    place is still readable)."""
    try:
        target = FsPath(os.path.realpath(location))
        if not target.name:
            return
        _remove_stale_lock(target)
        stale = _stale_temporaries(target)
        if not stale:
            return
        by_name = {p.name: (p, kind) for p, kind in stale}
        for p, kind in stale:
            if not kind.startswith("old-"):
                continue
            new = p.with_name(p.name.replace(".old-", ".new-", 1))
            if not os.path.lexists(target):
                if new.name in by_name and new.is_dir():
                    os.rename(new, target)
                else:
                    os.rename(p, target)  # nothing newer: the old one comes back
                    continue
                _fsync_dir(target.parent)
            if target.is_dir():
                _carry_hidden(p, target)
            _remove(p)
        for p, _kind in stale:
            if os.path.lexists(p):
                _remove(p)
    except OSError:
        pass


def _carry_hidden(old: FsPath, new: FsPath) -> None:
    """Move what the reader skips (hidden entries such as ``.git``) from ``old`` into ``new``."""
    todo = [""]
    while todo:
        rel = todo.pop()
        try:
            listing = list(os.scandir(old / rel if rel else old))
        except OSError:
            continue
        for e in listing:
            r = f"{rel}/{e.name}" if rel else e.name
            if e.name.startswith("."):
                dest = new / r
                if not os.path.lexists(dest) and dest.parent.is_dir():
                    os.rename(e.path, dest)
            elif e.is_dir(follow_symlinks=False) and (new / r).is_dir():
                todo.append(r)


def _fsync_dir(path: FsPath) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_zip(location: FsPath, entries: dict[str, bytes]) -> None:
    location.parent.mkdir(parents=True, exist_ok=True)
    recover(location)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(location), suffix=".tmp", dir=location.parent)
    try:
        _set_mode(fd, location)
        with os.fdopen(fd, "wb") as f:
            buf = io.BytesIO()
            with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
                for name, data in entries.items():
                    info = zipfile.ZipInfo(name, date_time=(2008, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    zf.writestr(info, data)
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, location)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _write_folder(location: FsPath, entries: dict[str, bytes]) -> None:
    """All or nothing: the whole new folder is written and synced beside the old one, then the
    two are swapped with two renames; a crash between them is finished by :func:`recover`."""
    location = FsPath(os.path.realpath(location))
    location.parent.mkdir(parents=True, exist_ok=True)
    recover(location)
    exists = os.path.lexists(location)
    if exists and not location.is_dir():
        raise NotADirectoryError(20, f"{location.name} exists and is not a folder")
    umask = os.umask(0)
    os.umask(umask)
    new = FsPath(tempfile.mkdtemp(prefix=_temp_prefix(location) + "new-", suffix=".tmp", dir=location.parent))
    old = new.with_name(new.name.replace(".new-", ".old-", 1))
    swapped = False
    try:
        os.chmod(new, (os.stat(location).st_mode & 0o7777) if exists else (0o777 & ~umask))
        dirs = {new}
        for name, data in entries.items():
            target = new / name
            if not target.parent.is_dir():
                target.parent.mkdir(parents=True, exist_ok=True)
                for p in target.parents:
                    if p == new:
                        break
                    dirs.add(p)
            try:
                mode = os.stat(location / name).st_mode & 0o7777
            except OSError:
                mode = 0o666 & ~umask
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        for d in dirs:
            _fsync_dir(d)
        if exists:
            os.rename(location, old)
            _fsync_dir(location.parent)
        os.rename(new, location)
        swapped = True
        _fsync_dir(location.parent)
        if exists:
            _carry_hidden(old, location)
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        if not swapped:
            if exists and not os.path.lexists(location) and os.path.isdir(old):
                os.rename(old, location)
            shutil.rmtree(new, ignore_errors=True)
        raise


def _set_mode(fd: int, target: FsPath) -> None:
    """Give the temporary file the mode the target has (or a new file would get): mkstemp's 0600
    would otherwise make every saved project private to its owner."""
    try:
        mode = os.stat(target).st_mode & 0o7777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    if hasattr(os, "fchmod"):
        os.fchmod(fd, mode)


def atomic_write(target: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``target`` so that a crash leaves either the old or the new file."""
    target = FsPath(target)
    recover(target)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(target), suffix=".tmp", dir=target.parent)
    try:
        _set_mode(fd, target)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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


def path_to_xml(path: Path) -> bytes:
    return safexml.to_bytes(path_xml(path))

