"""Project files from anyone (issue 14): each failure class found by fuzzing, pinned.

Every bad input ends as ``ENTRY[:LINE]: message`` lines (``ProjectError``), never a traceback,
never unbounded work; untrusted text in messages is escaped.
"""
from __future__ import annotations

import io
import json
import os
import re
import struct
import zipfile
from pathlib import Path

import pytest

from core.cli import main as mrs
from core.world.model import Pose
from core.world.project import (MAX_ENTRY_BYTES, MAX_MAGNITUDE, ProjectError, read_project,
                          save_project)
from core.world.safexml import MAX_DEPTH, MAX_ELEMENTS
from core.world.text import clean, quote

from test_project_io import PROJECT, ROBOT, WORLD, make

ISSUE = re.compile(r"[^\x00-\x1f\x7f]+?(?::\d+)?: [^\x00-\x1f\x7f]+")


def issues_of(location) -> list[str]:
    with pytest.raises(ProjectError) as e:
        read_project(location)
    out = [str(i) for i in e.value.issues]
    for s in out:
        assert ISSUE.fullmatch(s), s
    return out


def raw_zip(entries: list[tuple[str, bytes]], method=zipfile.ZIP_DEFLATED) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", method) as zf:
        for name, data in entries:
            zf.writestr(zipfile.ZipInfo(name, date_time=(2008, 1, 1, 0, 0, 0)), data, compress_type=method)
    return buf.getvalue()


DEFAULT = [("project.xml", PROJECT), ("world.xml", WORLD), ("robot.xml", ROBOT)]


def local_header(raw: bytes, name: bytes) -> int:
    return next(m.start() for m in re.finditer(rb"PK\x03\x04", raw)
                if raw[m.start() + 30:m.start() + 30 + struct.unpack_from("<H", raw, m.start() + 26)[0]] == name)


def central_header(raw: bytes, name: bytes) -> int:
    return next(m.start() for m in re.finditer(rb"PK\x01\x02", raw)
                if raw[m.start() + 46:m.start() + 46 + struct.unpack_from("<H", raw, m.start() + 28)[0]] == name)


# ---------------------------------------------------------------- damaged archives

def test_corrupt_deflate_data_is_a_message_naming_the_member(tmp_path):
    raw = bytearray(raw_zip(DEFAULT))
    h = local_header(bytes(raw), b"world.xml")
    data_at = h + 30 + len(b"world.xml")
    raw[data_at:data_at + 8] = b"\xff" * 8  # an invalid deflate block
    (tmp_path / "t.mrp").write_bytes(bytes(raw))
    found = issues_of(tmp_path / "t.mrp")
    assert any(s.startswith("world.xml: cannot unpack") for s in found), found


def test_a_corrupt_version_needed_field_is_a_message(tmp_path):
    raw = bytearray(raw_zip(DEFAULT))
    struct.pack_into("<H", raw, central_header(bytes(raw), b"robot.xml") + 6, 99)
    (tmp_path / "t.mrp").write_bytes(bytes(raw))
    assert issues_of(tmp_path / "t.mrp") == ["t.mrp: damaged archive: zip file version 9.9"]


def patch_name(raw: bytes, old: bytes, new: bytes) -> bytes:
    """The same-length name ``old`` replaced by ``new`` in both headers of its member."""
    assert len(old) == len(new)
    out = bytearray(raw)
    for at in (local_header(raw, old) + 30, central_header(raw, old) + 46):
        out[at:at + len(old)] = new
    return bytes(out)


def test_a_member_with_an_empty_name_is_refused(tmp_path):
    # zipfile cuts a name at its first NUL: a name of one NUL is an empty name
    raw = patch_name(raw_zip(DEFAULT + [("x", b"data")]), b"x", b"\x00")
    (tmp_path / "t.mrp").write_bytes(raw)
    found = issues_of(tmp_path / "t.mrp")
    assert found == ["t.mrp: the archive has a member with an empty name; refused"]


def test_a_member_name_flagged_utf8_that_is_not_utf8_is_refused(tmp_path):
    raw = bytearray(patch_name(raw_zip(DEFAULT + [("nX.txt", b"data")]), b"nX.txt", b"n\xff.txt"))
    c = central_header(bytes(raw), b"n\xff.txt")
    struct.pack_into("<H", raw, c + 8, 0x800)  # the UTF-8 flag on a name that is not UTF-8
    (tmp_path / "t.mrp").write_bytes(bytes(raw))
    found = issues_of(tmp_path / "t.mrp")
    assert found == ["t.mrp: damaged archive: a member name flagged UTF-8 is not UTF-8"]


def test_two_names_for_one_member_are_refused(tmp_path):
    (tmp_path / "t.mrp").write_bytes(raw_zip(DEFAULT + [("./world.xml", WORLD)]))
    assert issues_of(tmp_path / "t.mrp") == ["./world.xml: the archive holds 'world.xml' twice (also as './world.xml'); refused"]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns about writing a name twice
        (tmp_path / "u.mrp").write_bytes(raw_zip(DEFAULT + [("robot.xml", ROBOT)]))
    assert issues_of(tmp_path / "u.mrp") == ["robot.xml: the archive holds 'robot.xml' twice; refused"]


# ---------------------------------------------------------------- not files, endless files

def test_a_device_is_refused_without_reading_it(capsys):
    assert mrs(["check", "/dev/zero"]) == 2
    err = capsys.readouterr().err
    assert err == "zero: not a regular file or folder (a device, FIFO or socket); refused\n"


def test_a_fifo_is_refused_without_blocking(tmp_path, capsys):
    fifo = tmp_path / "p.mrp"
    os.mkfifo(fifo)  # nobody writes to it: opening it for reading would block forever
    assert mrs(["check", str(fifo)]) == 2
    assert "not a regular file or folder" in capsys.readouterr().err
    folder = tmp_path / "proj"
    folder.mkdir()
    for name, data in DEFAULT:
        (folder / name).write_bytes(data)
    os.mkfifo(folder / "pipe")
    assert any(s.startswith("pipe: not a regular file") for s in issues_of(folder))


# ---------------------------------------------------------------- bounded work

def test_a_small_archive_of_millions_of_tiny_elements_is_refused_at_the_element_bound(tmp_path):
    flood = b"<world>" + b"<a/>" * (7 * 2**20) + b"</world>"  # 28 MiB of XML, a 30 KiB archive
    target = make(tmp_path, world_xml=flood)
    assert target.stat().st_size < 100_000
    found = issues_of(target)
    assert any(s.startswith("world.xml:1: more than") and str(MAX_ELEMENTS) in s for s in found), found


def test_deep_nests_are_refused_on_reading_and_do_not_crash_saving(tmp_path):
    deep = b"<x>" * 5000 + b"</x>" * 5000
    target = make(tmp_path, robot_xml=ROBOT.replace(b"</robot>", deep + b"</robot>"))
    found = issues_of(target)
    assert any("nested more than" in s and str(MAX_DEPTH) in s for s in found), found
    # a project built in memory with a deep unknown element: a clear error, not a RecursionError
    project = read_project(make(tmp_path, "ok.mrp"))
    from xml.etree.ElementTree import Element, SubElement

    top = el = Element("x")
    for _ in range(100_000):
        el = SubElement(el, "x")
    project.world.extra_children.append(top)
    with pytest.raises(ProjectError, match="nested too deep"):
        save_project(project, tmp_path / "out.mrp")
    assert not (tmp_path / "out.mrp").exists()


# ---------------------------------------------------------------- numbers and shapes

@pytest.mark.parametrize("value", ["1e14", "1e198", "1e200", "-1e200", str(MAX_MAGNITUDE * 1.01)])
def test_coordinates_outside_the_world_range_are_refused(tmp_path, value, capsys):
    world = WORLD.replace(b'x="10" y="8"', f'x="{value}" y="8"'.encode())
    target = make(tmp_path, world_xml=world)
    found = issues_of(target)
    assert any(s.startswith("world.xml:3: point: x=") and "out of range" in s for s in found), found
    assert mrs(["info", "--json", str(target)]) == 2


def test_coordinates_inside_the_range_are_read(tmp_path, capsys):
    big = f"{MAX_MAGNITUDE:g}"
    world = WORLD.replace(b'x="10" y="8"', f'x="{big}" y="8"'.encode()).replace(b'x="10" y="0"', f'x="{big}" y="0"'.encode())
    project = read_project(make(tmp_path, world_xml=world))
    assert project.world.wall.points[1] == (MAX_MAGNITUDE, 0.0)
    assert mrs(["info", "--json", str(tmp_path / "t.mrp")]) == 0
    json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("points", ["", '<point x="0" y="0"/><point x="1" y="1"/>'])
def test_mrs_info_describes_shapes_that_check_refuses(tmp_path, capsys, points):
    world = (b'<world version="1"><wall name="w">' + points.encode() + b'</wall><block name="b">'
             + points.encode() + b"</block></world>")
    target = make(tmp_path, world_xml=world)
    assert mrs(["check", str(target)]) == 2
    capsys.readouterr()
    assert mrs(["info", str(target)]) == 0
    assert "no area (not a polygon)" in capsys.readouterr().out
    assert mrs(["info", "--json", str(target)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["wall"]["area_m2"] is None and info["blocks"][0]["area_m2"] is None


# ---------------------------------------------------------------- accepted but wrong

@pytest.mark.parametrize("tag", ["start", "goal", "shape", "kinematics"])
def test_a_second_singleton_in_robot_xml_is_an_error(tmp_path, tag):
    start = ROBOT.index(b"<" + tag.encode())
    end = ROBOT.index(b">", ROBOT.index(b"</" + tag.encode()) if tag == "shape" else start) + 1
    robot = ROBOT[:end] + b"\n  " + ROBOT[start:end] + ROBOT[end:]
    found = issues_of(make(tmp_path, robot_xml=robot))
    assert any(f"more than one <{tag}> element in <robot>" in s for s in found), found


@pytest.mark.parametrize("tag", ["world", "robot"])
def test_a_second_world_or_robot_in_project_xml_is_an_error(tmp_path, tag):
    project = PROJECT.replace(b"</project>", f'  <{tag} href="other.xml"/>\n</project>'.encode())
    found = issues_of(make(tmp_path, project_xml=project))
    assert f"project.xml:4: more than one <{tag}> element in <project>" in found


def test_a_folder_file_over_the_size_limit_is_refused_without_reading_it(tmp_path):
    folder = tmp_path / "proj"
    folder.mkdir()
    for name, data in DEFAULT:
        (folder / name).write_bytes(data)
    with open(folder / "big.bin", "wb") as f:
        f.truncate(80 * 2**20)  # sparse: 80 MiB that take no room
    found = issues_of(folder)
    assert found == [f"big.bin: file is 80 MiB, more than the limit of {MAX_ENTRY_BYTES // 2**20} MiB; refused"]


RESOURCES = b"""<resources version="1">
  <material name="m" color="COLOR"/>
  <texture name="t" href="THREF"/>
  <model name="k" href="MHREF"/>
</resources>
"""


def with_resources(tmp_path, color=b"#a0a0a0", thref=b"tex.png", mhref=b"robot.obj"):
    res = RESOURCES.replace(b"COLOR", color).replace(b"THREF", thref).replace(b"MHREF", mhref)
    project = PROJECT.replace(b"</project>", b'  <resources href="resources.xml"/>\n</project>')
    return make(tmp_path, project_xml=project, resources_xml=res)


def test_good_resources_are_read(tmp_path):
    project = read_project(with_resources(tmp_path))
    assert project.resources.textures[0].href == "tex.png"


@pytest.mark.parametrize("href", [b"../../../etc/passwd", b"/etc/shadow"])
def test_texture_and_model_hrefs_outside_the_project_are_refused(tmp_path, href):
    found = issues_of(with_resources(tmp_path, thref=href, mhref=href))
    assert any(s.startswith('resources.xml:3: texture "t": href=') and "outside the project" in s for s in found)
    assert any(s.startswith('resources.xml:4: model "k": href=') and "outside the project" in s for s in found)


@pytest.mark.parametrize("color", [b"#-12345", b"#0x1234", b"#12_345", b"#ggggggg", b"a0a0a0"])
def test_colours_must_be_hex_digits(tmp_path, color):
    found = issues_of(with_resources(tmp_path, color=color))
    assert any(s.startswith('resources.xml:2: material "m": color=') for s in found), found


def drives_robot(drives: bytes) -> bytes:
    return ROBOT.replace(b"</robot>", b"  <drives>" + drives + b"</drives>\n</robot>")


def test_drives_sharing_a_node_id_are_refused(tmp_path):
    found = issues_of(make(tmp_path, robot_xml=drives_robot(b'<drive node="3"/>\n<drive node="3"/>')))
    assert found == ["robot.xml:9: drive: node=3 is also the node of the drive on line 8; every drive needs its own node id"]


@pytest.mark.parametrize("cpr", [b"-4096", b"0"])
def test_counts_per_rev_must_be_positive(tmp_path, cpr):
    found = issues_of(make(tmp_path, robot_xml=drives_robot(b'<drive node="1" counts-per-rev="' + cpr + b'"/>')))
    assert any("counts-per-rev=" in s and "positive" in s for s in found), found


def test_node_zero_is_not_silently_node_one(tmp_path):
    found = issues_of(make(tmp_path, robot_xml=drives_robot(b'<drive node="0"/>')))
    assert any("node=0 is not a CANopen node id" in s for s in found), found


def test_an_unreadable_sub_folder_is_reported(tmp_path, monkeypatch):
    folder = tmp_path / "proj"
    (folder / "scripts").mkdir(parents=True)
    for name, data in DEFAULT:
        (folder / name).write_bytes(data)
    (folder / "scripts" / "a.cos").write_text("x")
    real = os.scandir

    def scandir(path):  # the suite runs as root, which chmod 000 does not stop
        if Path(path).name == "scripts":
            raise PermissionError(13, "Permission denied")
        return real(path)

    import core.world.project as cp

    monkeypatch.setattr(cp.os, "scandir", scandir)
    assert issues_of(folder) == ["scripts: cannot read the folder: Permission denied"]


# ---------------------------------------------------------------- escaping

def test_a_name_with_a_newline_cannot_forge_a_message_line(tmp_path):
    world = WORLD.replace(b'name="shelf"', b'name="a&#10;robot.xml:99: forged"')
    world = world.replace(b'<point x="2.5" y="5"/><point x="2" y="5"/>', b"")  # a two-point block
    found = issues_of(make(tmp_path, world_xml=world))
    assert len(found) == 1 and "\n" not in found[0]
    assert found == ['world.xml:5: block "a\\nrobot.xml:99: forged": polygon needs at least 3 points, has 2']


def test_a_member_name_with_terminal_escapes_is_printed_escaped(tmp_path, capsys):
    (tmp_path / "t.mrp").write_bytes(raw_zip(DEFAULT + [("\x1b[2J/../../x", b"")]))
    assert mrs(["check", str(tmp_path / "t.mrp")]) == 2
    err = capsys.readouterr().err
    assert "\x1b" not in err and "\\x1b[2J/../../x: archive member would unpack outside" in err


def test_the_escaping_helper():
    assert clean("a\nb\x1b[0m\u202e\tc") == "a\\nb\\x1b[0m\\u202e\\tc"
    assert clean("zürich ok") == "zürich ok"
    assert quote('say "hi"\\') == '"say \\"hi\\"\\\\"'


# ---------------------------------------------------------------- folder saves

def test_a_folder_save_removes_entries_it_no_longer_writes_and_keeps_hidden_ones(tmp_path):
    project = read_project(make(tmp_path))
    project.files["scripts/old.cos"] = b"x"
    folder = tmp_path / "proj"
    save_project(project, folder, folder=True)
    (folder / ".git").mkdir()
    (folder / ".git" / "HEAD").write_text("ref")
    again = read_project(folder)
    del again.files["scripts/old.cos"]
    save_project(again, folder, folder=True)
    assert not (folder / "scripts" / "old.cos").exists()
    assert "scripts/old.cos" not in read_project(folder).files
    assert (folder / ".git" / "HEAD").read_text() == "ref"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj", "t.mrp"]  # no temporary left


def test_stale_temporaries_of_a_dead_process_are_removed_on_the_next_save_only(tmp_path):
    import subprocess
    import sys

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    target = make(tmp_path)
    (tmp_path / f".t.mrp.{pid}.mrs-abc12345.tmp").write_bytes(b"half a zip")
    (tmp_path / f".t.mrp.{os.getpid()}.mrs-live1234.tmp").write_bytes(b"ours, in progress")
    (tmp_path / ".other.mrp.1.mrs-abcdefgh.tmp").write_bytes(b"not ours")
    (tmp_path / f".t.mrp.{pid}.abc123.tmp").write_bytes(b"not our pattern: the user's")
    (tmp_path / ".t.mrp.mybackup.tmp").mkdir()  # issue 24: a read used to remove this tree
    before = sorted(p.name for p in tmp_path.iterdir())
    project = read_project(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # a read removes nothing
    save_project(project, target)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [".other.mrp.1.mrs-abcdefgh.tmp", f".t.mrp.{os.getpid()}.mrs-live1234.tmp", f".t.mrp.{pid}.abc123.tmp",
         ".t.mrp.mybackup.tmp", "t.mrp"])


def test_an_interrupted_folder_swap_is_read_as_the_new_project_and_finished_by_the_next_save(tmp_path):
    import subprocess
    import sys

    from core.world.storage import MARKER

    pid = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                             text=True).stdout)
    project = read_project(make(tmp_path))
    old_p, new_p = tmp_path / f".proj.{pid}.mrs-old-abcdefgh.tmp", tmp_path / f".proj.{pid}.mrs-new-abcdefgh.tmp"
    save_project(project, old_p, folder=True)
    (old_p / ".git").mkdir()
    project.robot.start = Pose(1.5, 1, 0)
    save_project(project, new_p, folder=True)
    (new_p / MARKER).write_text("a save in progress")
    # killed between the two renames: no proj, the old and the complete new folder beside it
    again = read_project(tmp_path / "proj")
    assert again.robot.start.x == 1.5
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([old_p.name, new_p.name, "t.mrp"])  # untouched
    save_project(again, tmp_path / "proj")
    assert (tmp_path / "proj" / ".git").is_dir()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj", "t.mrp"]
    assert not (tmp_path / "proj" / MARKER).exists()
