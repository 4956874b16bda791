"""Writing a project as XML entries (``project_entries``): numbers as short as they can be
without losing a bit, unknown attributes and elements written back as they were read.  Where the
entries go (atomically, under the save lock) is ``core.world.storage``.
"""
from __future__ import annotations

import math
from xml.etree.ElementTree import Element, SubElement

from core.world import safexml
from core.world.sources import safe_name
from core.world.model import Block, Extras, Path, Pose, Project, Resources, Robot, Wall, World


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
    if not robot.kinematics.turn_in_place:
        kin.set("turn-in-place", "false")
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


def _canonical(name: str) -> str:
    """The name the reader would give the entry ``name`` (``./scripts/a.cos`` -> ``scripts/a.cos``),
    so that a name the studio was given never makes a second entry; a name the reader would
    refuse stays as it is (and the save's read-back refuses it with its message)."""
    norm = safe_name(name)
    return name if norm is None else norm


def _unique(names) -> list[str]:
    out: list[str] = []
    for n in names:
        if n not in out:
            out.append(n)
    return out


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
    for s in _unique(_canonical(s) for s in project.scripts):
        SubElement(manifest, "script", {"href": s})
    _put_extras(manifest, project)

    out: dict[str, bytes] = {"project.xml": safexml.to_bytes(manifest)}
    out[hrefs["world"]] = safexml.to_bytes(world_xml(project.world))
    out[hrefs["robot"]] = safexml.to_bytes(robot_xml(project.robot))
    if "resources" in hrefs:
        out[hrefs["resources"]] = safexml.to_bytes(resources_xml(project.resources))
    if project.path is not None:
        out[hrefs["path"]] = safexml.to_bytes(path_xml(project.path))
    files: dict[str, bytes] = {}
    for name, data in project.files.items():
        canon = _canonical(name)
        if canon not in files or canon != name:  # "./scripts/a.cos" is an edit of "scripts/a.cos"
            files[canon] = data
    for name, data in files.items():
        out.setdefault(name, data)
    project.hrefs = hrefs
    return out



def path_to_xml(path: Path) -> bytes:
    return safexml.to_bytes(path_xml(path))
