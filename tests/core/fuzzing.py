"""A seeded mutation fuzzer of project files, shared by the suite (a few hundred cases) and
``bench/fuzz_project.py`` (as many as you like).

Case ``k`` is fully determined by ``k``: a seed project (the samples in ``projects/`` and a
minimal one) is mutated the way a hostile user would -- XML text edits (numbers out of range,
duplicated or deleted elements, deep nests, control characters and escape codes in names,
flipped bytes) and archive edits (flipped bytes in headers and deflate data, the UTF-8 name flag,
the "version needed" field, empty, duplicate, absolute and ``..`` member names) -- and written
as a ``.mrp`` archive or an unpacked folder.

Every case is small by construction (seed projects of a few KiB, at most a few thousand
inserted elements, nests of at most a few hundred levels), so its time and memory are bounded
by the reader's own limits, not by a clock.

:func:`check_case` asserts the contract: the reader raises a ``ProjectError`` whose every issue
prints as one clean ``ENTRY[:LINE]: message`` line, or it returns a project that round-trips
(archive and folder) to the same entries; ``mrs check`` and ``mrs info --json`` exit 0 or 2
without a traceback and ``info --json`` prints strict JSON.
"""
from __future__ import annotations

import contextlib
import io
import json
import random
import re
import struct
import zipfile
from pathlib import Path

from core.world.project import ProjectError, project_entries, read_project, save_project

ROOT = Path(__file__).resolve().parents[2]

MINIMAL = {
    "project.xml": b'<project format="mrp" version="1" name="T">\n  <world href="world.xml"/>\n'
                   b'  <robot href="robot.xml"/>\n</project>\n',
    "world.xml": b'<world version="1" units="m">\n  <wall name="room" height="0.6">\n'
                 b'    <point x="0" y="0"/><point x="10" y="0"/><point x="10" y="8"/><point x="0" y="8"/>\n'
                 b'  </wall>\n  <block name="shelf" height="0.4">\n'
                 b'    <point x="2" y="0"/><point x="2.5" y="0"/><point x="2.5" y="5"/><point x="2" y="5"/>\n'
                 b'  </block>\n</world>\n',
    "robot.xml": b'<robot version="1" name="omni3">\n  <shape>\n'
                 b'    <point x="-0.3" y="-0.2"/><point x="0.3" y="-0.2"/><point x="0.3" y="0.2"/>'
                 b'<point x="-0.3" y="0.2"/>\n  </shape>\n  <start x="1" y="1" theta="0"/>\n'
                 b'  <goal x="9" y="7" theta="90"/>\n  <kinematics type="omnidirectional"/>\n'
                 b'  <drives><drive node="1" angle="0" distance="0.2" radius="0.05" counts-per-rev="4096"/></drives>\n'
                 b'</robot>\n',
    "path.xml": b'<path version="1">\n  <configuration x="1" y="1" theta="0"/>\n'
                b'  <configuration x="1" y="7" theta="45"/>\n  <configuration x="9" y="7" theta="90"/>\n</path>\n',
}
MINIMAL["project.xml"] = MINIMAL["project.xml"].replace(b"</project>", b'  <path href="path.xml"/>\n</project>')


def seeds() -> list[dict[str, bytes]]:
    out = [dict(MINIMAL)]
    for p in sorted((ROOT / "projects").glob("*.mrp")):
        with zipfile.ZipFile(p) as zf:
            out.append({i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()})
    return out


HOSTILE_NUMBERS = ["1e14", "1e198", "-1e200", "1e400", "nan", "inf", "-0", "0", "-1", "1e-320", "0x10",
                   "1_000", "99999999999999999999999", "12345678901234567890123456789012345678901234567890",
                   " 3 ", "", "1e5", "100001", "-12345", "#-12345",
                   # issue 24: what Python reads but the format's ASCII decimal syntax does not, and
                   # values that used to pass check and not survive a save
                   "5e-324", "1e-300", "0x01", "\uff11", "1_0", "\u0661\u0660", "9223372036854775808", "+.5", "5.",
                   "1E3", "Infinity", "\u00a01"]
HOSTILE_TEXT = ["a\nrobot.xml:99: forged", "\x1b[31mred\x1b[0m", "\u202eevil", "\x00", "../../../etc/passwd",
                "/etc/shadow", "#-12345", "#0x1234", "#12_345", "C:\\x", "\r", "\ud800".encode("utf-8", "surrogatepass").decode("utf-8", "replace")]
TAGS = [b"start", b"goal", b"shape", b"kinematics", b"world", b"robot", b"resources", b"path", b"drives",
        b"drive", b"limits", b"model", b"wall", b"block", b"point", b"configuration", b"description",
        b"material", b"texture", b"mapping", b"script"]


def _esc(s: str) -> bytes:
    out = s.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;")
    out = "".join(f"&#{ord(c)};" if c in "\n\r\t" else c for c in out if c >= " " or c in "\n\r\t")
    return out.encode("utf-8")


# ------------------------------------------------------------------ XML mutations

def _m_number(r: random.Random, data: bytes) -> bytes:
    spots = [m for m in re.finditer(rb'="(-?[0-9.][^"]*)"', data)]
    if not spots:
        return data
    m = r.choice(spots)
    return data[:m.start(1)] + r.choice(HOSTILE_NUMBERS).encode() + data[m.end(1):]


def _m_attr_text(r: random.Random, data: bytes) -> bytes:
    spots = [m for m in re.finditer(rb'(name|href|color|object|material|texture|model|type)="([^"]*)"', data)]
    if not spots:
        return data
    m = r.choice(spots)
    return data[:m.start(2)] + _esc(r.choice(HOSTILE_TEXT)) + data[m.end(2):]


def _element_spans(data: bytes) -> list[tuple[int, int]]:
    spans = []
    for tag in TAGS:
        for m in re.finditer(rb"<" + tag + rb"\b[^>]*?/>", data):
            spans.append((m.start(), m.end()))
        for m in re.finditer(rb"<" + tag + rb"\b[^>]*?(?<!/)>.*?</" + tag + rb">", data, re.S):
            spans.append((m.start(), m.end()))
    return spans


def _m_duplicate(r: random.Random, data: bytes) -> bytes:
    spans = _element_spans(data)
    if not spans:
        return data
    a, b = r.choice(spans)
    return data[:b] + data[a:b] + data[b:]


def _m_delete(r: random.Random, data: bytes) -> bytes:
    spans = _element_spans(data)
    if not spans:
        return data
    a, b = r.choice(spans)
    return data[:a] + data[b:]


def _insert_inside_root(data: bytes, blob: bytes) -> bytes:
    i = data.rfind(b"</")
    return data + blob if i < 0 else data[:i] + blob + data[i:]


def _m_deep(r: random.Random, data: bytes) -> bytes:
    k = r.choice([10, 60, 70, 300])
    return _insert_inside_root(data, b"<x>" * k + b"</x>" * k)


def _m_many(r: random.Random, data: bytes) -> bytes:
    tag = r.choice([b"x", b"point", b"configuration", b"block"])
    return _insert_inside_root(data, b"<" + tag + b' x="1" y="2"/>' * r.randint(1, 3000))


def _m_bytes(r: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(r.randint(1, 8)):
        if not b:
            break
        i = r.randrange(len(b))
        op = r.randrange(3)
        if op == 0:
            b[i] = r.randrange(256)
        elif op == 1:
            del b[i]
        else:
            b.insert(i, r.choice(b"<>\"&/=#\x00\xff\n"))
    return bytes(b)


def _m_truncate(r: random.Random, data: bytes) -> bytes:
    return data[: r.randrange(len(data) + 1)]


def _m_doctype(r: random.Random, data: bytes) -> bytes:
    blob = r.choice([b'<!DOCTYPE x [<!ENTITY a "aaaa">]>', b'<?xml version="1.0" encoding="x-bogus"?>',
                     b'<?xml version="1.0" encoding="utf-16"?>', b"\xef\xbb\xbf"])
    return blob + data.split(b"?>", 1)[-1]


XML_MUTATIONS = [_m_number] * 4 + [_m_attr_text] * 3 + [_m_duplicate] * 3 + [_m_delete] * 2 + [
    _m_deep, _m_many, _m_bytes, _m_bytes, _m_truncate, _m_doctype]


# ------------------------------------------------------------------ archive mutations

def _zip(entries: list[tuple[str, bytes]], method=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as zf:
        for name, data in entries:
            zf.writestr(zipfile.ZipInfo(name or "x", date_time=(2008, 1, 1, 0, 0, 0)), data,
                        compress_type=method)
    out = buf.getvalue()
    if any(not n for n, _ in entries):  # ZipInfo refuses an empty name: patch it in afterwards
        out = _patch_names(out, b"x", b"")
    return out


def _patch_names(raw: bytes, old: bytes, new: bytes) -> bytes:
    """Rename every header whose name is ``old`` (keeping the archive's offsets consistent is not
    needed for the fuzzer: a broken archive is a fine test case too)."""
    out = bytearray()
    i = 0
    while i < len(raw):
        for magic, fixed, len_at in ((b"PK\x03\x04", 30, 26), (b"PK\x01\x02", 46, 28)):  # local, central
            if raw[i:i + 4] == magic and i + fixed <= len(raw):
                n = struct.unpack_from("<H", raw, i + len_at)[0]
                if raw[i + fixed:i + fixed + n] == old:
                    hdr = bytearray(raw[i:i + fixed])
                    struct.pack_into("<H", hdr, len_at, len(new))
                    out += hdr + new
                    i += fixed + n
                    break
        else:
            out.append(raw[i])
            i += 1
    return bytes(out)


def _headers(raw: bytes) -> list[int]:
    return [m.start() for m in re.finditer(rb"PK\x03\x04|PK\x01\x02", raw)]


def _z_flip(r: random.Random, raw: bytes) -> bytes:
    b = bytearray(raw)
    for _ in range(r.randint(1, 6)):
        i = r.randrange(len(b))
        b[i] ^= 1 << r.randrange(8)
    return bytes(b)


def _z_field(r: random.Random, raw: bytes) -> bytes:
    """Corrupt one header field: version needed, flags (UTF-8 bit, encryption), method, sizes."""
    b = bytearray(raw)
    hs = _headers(raw)
    if not hs:
        return raw
    h = r.choice(hs)
    central = b[h + 2:h + 4] == b"\x01\x02"
    field = r.choice(["version", "flags", "method", "size"])
    off = {"version": 6 if central else 4, "flags": 8 if central else 6, "method": 10 if central else 8,
           "size": 24 if central else 22}[field]
    value = {"version": r.choice([63, 99, 0xFFFF]), "flags": r.choice([0x800, 0x1, 0x41, 0xFFFF]),
             "method": r.choice([1, 9, 12, 14, 99]), "size": r.choice([0, 1, 0xFFFFFFFF])}[field]
    if field == "size":
        struct.pack_into("<I", b, h + off, value)
    else:
        struct.pack_into("<H", b, h + off, value)
    if field == "flags" and value & 0x800:  # flagged UTF-8: make a name not UTF-8
        n_off = 46 if central else 30
        if h + n_off < len(b):
            b[h + n_off] = 0xFF
    return bytes(b)


def _z_names(r: random.Random, entries: list[tuple[str, bytes]]) -> list[tuple[str, bytes]]:
    name, data = r.choice(entries)
    twin = r.choice(["./" + name, name, "a/../" + name, "", "../" + name, "/" + name, name + "/",
                     "\x1b[2J" + name, name.upper(), "a//" + name])
    return entries + [(twin, data)]


def mutate(case: int) -> tuple[str, dict[str, bytes] | bytes]:
    """Case ``case``: ``("zip", archive bytes)`` or ``("folder", {name: bytes})``."""
    r = random.Random(case)
    base = r.choice(seeds())
    entries = dict(base)
    xml_names = [n for n in entries if n.endswith(".xml")]
    for _ in range(r.choice([1, 1, 1, 2, 3])):
        n = r.choice(xml_names)
        entries[n] = r.choice(XML_MUTATIONS)(r, entries[n])
    if r.random() < 0.15:
        return "folder", entries
    items = list(entries.items())
    kind = r.random()
    if kind < 0.15:
        items = _z_names(r, items)
    raw = _zip(items, r.choice([zipfile.ZIP_DEFLATED, zipfile.ZIP_DEFLATED, zipfile.ZIP_STORED]))
    if kind > 0.75:
        raw = r.choice([_z_flip, _z_field])(r, raw)
    return "zip", raw


SPECIAL = ("fifo", "socket", "symlink", "not-utf8", "dangling", "hidden")


def _special(kind: str, folder: Path) -> None:
    """Put one special file into a project folder: the reader must refuse (or skip) it without
    blocking and without following it."""
    import os
    import socket

    if kind == "fifo":
        os.mkfifo(folder / "pipe.cos")
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        try:
            s.bind(str(folder / "s.sock"))
        except OSError:  # a path too long for AF_UNIX: a FIFO instead
            os.mkfifo(folder / "s.sock")
        finally:
            s.close()
    elif kind == "symlink":
        os.symlink("/etc/passwd", folder / "passwd.txt")
    elif kind == "not-utf8":
        (folder / os.fsdecode(b"n\xff\xfe.txt")).write_bytes(b"x")
    elif kind == "dangling":
        os.symlink(folder / "nowhere", folder / "world2.xml")
    elif kind == "hidden":
        (folder / ".hidden-notes").write_bytes(b"skipped, never read")


def write_case(case: int, where: Path) -> Path:
    kind, payload = mutate(case)
    if kind == "zip":
        target = where / f"case{case}.mrp"
        target.write_bytes(payload)  # type: ignore[arg-type]
        return target
    target = where / f"case{case}"
    for name, data in payload.items():  # type: ignore[union-attr]
        p = target / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    r = random.Random(case * 7919 + 1)
    if r.random() < 0.4:
        _special(r.choice(SPECIAL), target)
    return target


def _listing(where: Path) -> list[tuple[str, int, int]]:
    """Every name under ``where`` with its inode and modification time (no link followed)."""
    import os

    out = []
    for dirpath, dirs, files in os.walk(where):
        for n in dirs + files:
            st = os.lstat(os.path.join(dirpath, n))
            out.append((os.path.join(dirpath, n), st.st_ino, st.st_mtime_ns))
    return sorted(out)


def studio_edits(project, case: int) -> None:
    """What the studio does to a project between opening and saving it: a script saved into the
    project under a name typed by the user (``./scripts/...``), a new description."""
    r = random.Random(case * 31 + 5)
    name = r.choice(["./scripts/edit.cos", "scripts/edit.cos", "scripts//edit.cos", "./edit.cos"])
    project.files[name] = b"# edited\nOpen virtual:robot\n"
    if name not in project.scripts:
        project.scripts.append(name)
    project.description = r.choice(["", "a < b & c > d \"quoted\" 'single'", "line one\nline two\ttab",
                                    "\u00e9\u4e2d\U0001f600 ]]> --> <!--", "  spaces  ", None])


LINE = re.compile(r"[^\x00-\x1f\x7f]+: [^\x00-\x1f\x7f]+")
ISSUE = re.compile(r"(?P<entry>[^\x00-\x1f\x7f]+?)(?::(?P<line>\d+))?: (?P<message>[^\x00-\x1f\x7f]+)")


def _clean_line(s: str) -> bool:
    return "\n" not in s and "\r" not in s and not any(ord(c) < 32 or 0x7f <= ord(c) < 0xa0 or c == "\u202e"
                                                      for c in s)


def check_case(case: int, where: Path) -> str:
    """Run one case through the reader and the CLI; assert the contract; the outcome's name."""
    from core.cli import main as mrs

    location = write_case(case, where)
    before = _listing(where)
    try:
        project = read_project(location)
    except ProjectError as e:
        assert e.issues, f"case {case}: a ProjectError without issues"
        for issue in e.issues:
            s = str(issue)
            assert _clean_line(s), f"case {case}: message is not one clean line: {s!r}"
            assert ISSUE.fullmatch(s), f"case {case}: not ENTRY[:LINE]: message: {s!r}"
        outcome = "refused"
    else:
        assert _listing(where) == before, f"case {case}: reading changed the files"
        entries = project_entries(project)
        for kind, target in (("archive", where / f"rt{case}.mrp"), ("folder", where / f"rt{case}")):
            save_project(project, target, folder=kind == "folder")
            again = read_project(target)
            assert project_entries(again) == entries, f"case {case}: the {kind} does not round-trip"
        # the studio's own edits: read -> edit -> save -> read -> save -> read gives equal models
        studio_edits(project, case)
        for kind, target in (("archive", where / f"ed{case}.mrp"), ("folder", where / f"ed{case}")):
            save_project(project, target, folder=kind == "folder")
            first = read_project(target)
            save_project(first, target, folder=kind == "folder")
            second = read_project(target)
            assert project_entries(first) == project_entries(second), f"case {case}: edited {kind} changes on resave"
            assert first.description == project.description, f"case {case}: the description changed ({kind})"
            assert [s for s in first.scripts if "edit" in s] == ["scripts/edit.cos" if "scripts" in
                                                                 project.scripts[-1] else "edit.cos"]
        outcome = "valid"
    after = _listing(where)
    for argv in (["check", str(location)], ["info", "--json", str(location)]):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = mrs(argv)
        assert code in (0, 2), f"case {case}: mrs {argv[0]} exit {code}: {err.getvalue()[-500:]}"
        for line in err.getvalue().splitlines():
            assert _clean_line(line) and ISSUE.fullmatch(line), f"case {case}: mrs {argv[0]} printed {line!r}"
        if argv[0] == "info":  # one JSON object on every exit
            obj = json.loads(out.getvalue(), parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
            assert isinstance(obj, dict) and (code == 0) == ("error" not in obj), f"case {case}: {obj!r:.300}"
    assert _listing(where) == after, f"case {case}: mrs check / info changed the files"
    return outcome
