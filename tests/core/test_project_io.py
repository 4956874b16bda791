"""Reading and writing .mrp projects: every bad input gives a clear ``ENTRY:LINE: message``."""
from __future__ import annotations

import io
import math
import shutil
import zipfile
from pathlib import Path

import pytest

from core.cli import main as mrs
from core.world.model import Pose
from core.world.project import MAX_ENTRY_BYTES, ProjectError, read_project, save_project

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "projects").glob("*.mrp"))
WORLDS = sorted((ROOT / "bench" / "worlds").glob("*.mrp"))  # the benchmark worlds, stored in the repo

PROJECT = b'<project format="mrp" version="1" name="T">\n  <world href="world.xml"/>\n  <robot href="robot.xml"/>\n</project>\n'
WORLD = b"""<world version="1" units="m">
  <wall name="room" height="0.6">
    <point x="0" y="0"/><point x="10" y="0"/><point x="10" y="8"/><point x="0" y="8"/>
  </wall>
  <block name="shelf" height="0.4">
    <point x="2" y="0"/><point x="2.5" y="0"/><point x="2.5" y="5"/><point x="2" y="5"/>
  </block>
</world>
"""
ROBOT = b"""<robot version="1" name="omni3">
  <shape>
    <point x="-0.3" y="-0.2"/><point x="0.3" y="-0.2"/><point x="0.3" y="0.2"/><point x="-0.3" y="0.2"/>
  </shape>
  <start x="1" y="1" theta="0"/>
  <goal x="9" y="7" theta="90"/>
  <kinematics type="omnidirectional"/>
</robot>
"""


def make(tmp_path: Path, name: str = "t.mrp", **entries: bytes | None) -> Path:
    """A project archive with the default entries, some replaced (value) or dropped (None)."""
    files = {"project.xml": PROJECT, "world.xml": WORLD, "robot.xml": ROBOT}
    for k, v in entries.items():
        files[k.replace("__", "/").replace("_xml", ".xml")] = v
    target = tmp_path / name
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in files.items():
            if v is not None:
                zf.writestr(k, v)
    return target


def problems(location: Path) -> list[str]:
    with pytest.raises(ProjectError) as e:
        read_project(location)
    return [str(i) for i in e.value.issues]


def run_check(location: Path, capsys) -> tuple[int, str]:
    code = mrs(["check", str(location)])
    return code, capsys.readouterr().err


# ---------------------------------------------------------------- the good ones

def test_the_samples_and_benchmark_worlds_are_stored_in_the_repo():
    assert {p.name for p in WORLDS} == {"room.mrp", "maze.mrp", "narrow.mrp"}
    assert {"room.mrp", "maze.mrp", "narrow.mrp", "differential.mrp"} <= {p.name for p in SAMPLES}


@pytest.mark.parametrize("location", SAMPLES + WORLDS, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_sample_and_shared_world_checks_clean(location, capsys):
    code, err = run_check(location, capsys)
    assert code == 0, err
    assert err == ""


def test_the_minimal_project_reads_with_degrees_turned_into_radians(tmp_path):
    p = read_project(make(tmp_path))
    assert p.name == "T"
    assert p.world.wall.name == "room" and len(p.world.wall.points) == 4
    assert p.world.blocks[0].name == "shelf" and p.world.blocks[0].height == 0.4
    assert p.robot.goal.x == 9 and math.isclose(p.robot.goal.theta, math.pi / 2)


def test_an_unpacked_folder_reads_like_the_archive(tmp_path):
    folder = tmp_path / "proj"
    folder.mkdir()
    for name, data in (("project.xml", PROJECT), ("world.xml", WORLD), ("robot.xml", ROBOT)):
        (folder / name).write_bytes(data)
    assert read_project(folder).world == read_project(make(tmp_path)).world


# ---------------------------------------------------------------- each bad input, pinned

def test_not_a_zip(tmp_path, capsys):
    bad = tmp_path / "bad.mrp"
    bad.write_text("hello")
    code, err = run_check(bad, capsys)
    assert code == 2
    assert err.strip() == "bad.mrp: not a project file: a .mrp must be a ZIP archive"


def test_malformed_xml_names_entry_and_line(tmp_path, capsys):
    code, err = run_check(make(tmp_path, world_xml=WORLD.replace(b"</block>", b"</blok>")), capsys)
    assert code == 2
    assert err.startswith("world.xml:7: malformed XML: mismatched tag")
    assert "Traceback" not in err


def test_missing_robot_xml(tmp_path):
    assert problems(make(tmp_path, robot_xml=None)) == ["robot.xml: missing: the project has no robot.xml (its robot)"]


def test_non_numeric_coordinate(tmp_path):
    msgs = problems(make(tmp_path, world_xml=WORLD.replace(b'x="2.5" y="5"', b'x="two" y="5"')))
    assert msgs == ["world.xml:6: point: x='two' is not a number"]


def test_two_point_polygon(tmp_path):
    world = WORLD.replace(b'<point x="2.5" y="0"/><point x="2.5" y="5"/>', b"")
    assert problems(make(tmp_path, world_xml=world)) == [
        'world.xml:5: block "shelf": polygon needs at least 3 points, has 2']


def test_self_intersecting_wall(tmp_path):
    world = WORLD.replace(b'<point x="10" y="8"/><point x="0" y="8"/>', b'<point x="0" y="8"/><point x="10" y="8"/>')
    msgs = problems(make(tmp_path, world_xml=world))
    assert msgs[0].startswith('world.xml:2: wall "room": polygon intersects itself (at x=5 y=4)')


def test_newer_version_is_refused_clearly(tmp_path):
    msgs = problems(make(tmp_path, world_xml=WORLD.replace(b'version="1"', b'version="99"')))
    assert msgs == ["world.xml:1: format version 99 is newer than this program reads (version 1); "
                    "open it with a newer Mobile Robot Studio"]


@pytest.mark.parametrize("payload", [
    b'<!DOCTYPE world [<!ENTITY big "xxxxxxxx">]><world version="1"><wall/></world>',
    b'<!DOCTYPE world SYSTEM "file:///etc/passwd"><world/>',
    b'<world version="1">&undefined;</world>',
])
def test_entities_and_dtds_are_refused(tmp_path, payload):
    msgs = problems(make(tmp_path, world_xml=payload))
    assert len(msgs) == 1 and msgs[0].startswith("world.xml:1: ")
    assert "not allowed" in msgs[0] or "undefined entity" in msgs[0]


@pytest.mark.parametrize("member", ["../x", "/x", "a/../../x", "..\\x"])
def test_members_outside_the_archive_are_refused(tmp_path, member):
    target = make(tmp_path)
    with zipfile.ZipFile(target, "a") as zf:
        zf.writestr(member, b"evil")
    msgs = problems(target)
    assert msgs == [f"{member}: archive member would unpack outside the project (absolute name or '..'); refused"]


def test_an_entry_that_unpacks_to_hundreds_of_mib_is_refused_without_unpacking(tmp_path):
    target = make(tmp_path)
    with zipfile.ZipFile(target, "a", zipfile.ZIP_DEFLATED) as zf:
        with zf.open("textures/bomb.png", "w", force_zip64=True) as f:
            chunk = b"\0" * (1 << 20)
            for _ in range(300):
                f.write(chunk)
    assert target.stat().st_size < 2 * 2**20  # a small file on disk ...
    msgs = problems(target)
    assert msgs == [f"textures/bomb.png: entry unpacks to 300 MiB, more than the limit of {MAX_ENTRY_BYTES // 2**20} MiB; refused"]


def test_a_zip_header_that_lies_about_the_size_is_still_bounded(tmp_path):
    # an entry whose header claims 10 bytes but inflates to more than the limit
    data = b"\0" * (MAX_ENTRY_BYTES + 10)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("project.xml", PROJECT)
        zf.writestr("world.xml", WORLD)
        zf.writestr("robot.xml", ROBOT)
        zf.writestr("models/big.obj", data)
    raw = bytearray(buf.getvalue())
    # patch the uncompressed size in the central directory record of the last entry
    cd = raw.rfind(b"PK\x01\x02")
    raw[cd + 24:cd + 28] = (10).to_bytes(4, "little")
    target = tmp_path / "liar.mrp"
    target.write_bytes(bytes(raw))
    msgs = problems(target)
    assert len(msgs) == 1 and msgs[0].startswith("models/big.obj: ")


def test_start_in_collision(tmp_path):
    robot = ROBOT.replace(b'<start x="1" y="1"', b'<start x="2.2" y="1"')
    assert problems(make(tmp_path, robot_xml=robot)) == [
        'robot.xml:5: start (x=2.2 y=1 theta=0): the robot collides with block "shelf"']


def test_goal_outside_the_wall(tmp_path):
    robot = ROBOT.replace(b'<goal x="9" y="7"', b'<goal x="12" y="7"')
    assert problems(make(tmp_path, robot_xml=robot)) == [
        "robot.xml:6: goal (x=12 y=7 theta=90): the robot is not inside the wall"]


def test_touching_the_wall_from_inside_is_free_touching_a_block_is_not(tmp_path):
    touching_wall = ROBOT.replace(b'<start x="1" y="1"', b'<start x="0.3" y="0.2"')
    read_project(make(tmp_path, robot_xml=touching_wall))  # no error
    touching_block = ROBOT.replace(b'<start x="1" y="1"', b'<start x="1.7" y="1"')
    assert "collides" in problems(make(tmp_path, robot_xml=touching_block))[0]


def test_all_problems_are_collected_not_just_the_first(tmp_path):
    world = WORLD.replace(b'x="2.5" y="5"', b'x="?" y="5"').replace(b'height="0.6"', b'height="-1"')
    robot = ROBOT.replace(b'type="omnidirectional"', b'type="hovercraft"')
    msgs = problems(make(tmp_path, world_xml=world, robot_xml=robot))
    assert msgs == [
        "world.xml:2: wall \"room\": height must be positive, is -1",
        "world.xml:6: point: x='?' is not a number",
        "robot.xml:7: kinematics: type='hovercraft' is not one of omnidirectional, differential",
    ]


def test_mrs_check_never_prints_a_traceback_on_a_missing_file(tmp_path, capsys):
    code, err = run_check(tmp_path / "nope.mrp", capsys)
    assert code == 2 and err.strip() == "nope.mrp: no such file or folder"


# ---------------------------------------------------------------- saving

def test_save_is_atomic_and_a_failed_save_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "room.mrp"
    shutil.copy(SAMPLES[0], target)
    before = target.read_bytes()
    project = read_project(target)
    project.robot.start = Pose(1.5, 1, 0)

    import core.world.project as cp

    def crash(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(cp.os, "replace", crash)
    with pytest.raises(ProjectError, match="No space left on device"):
        save_project(project, target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["room.mrp"]  # no temporary file left behind


def test_save_to_a_folder_and_back(tmp_path):
    project = read_project(SAMPLES[0])
    save_project(project, tmp_path / "unpacked", folder=True)
    assert (tmp_path / "unpacked" / "world.xml").exists()
    again = read_project(tmp_path / "unpacked")
    assert again.world == project.world and again.robot == project.robot
    assert again.files == project.files


def test_unknown_elements_and_attributes_survive_load_and_save(tmp_path):
    world = WORLD.replace(b'<block name="shelf" height="0.4">',
                          b'<block name="shelf" height="0.4" friction="0.7"><tag kind="x">keep me</tag>')
    world = world.replace(b"</world>", b'<lights><light x="1" y="2"/></lights></world>')
    robot = ROBOT.replace(b"<kinematics", b'<sensor type="lidar" range="8"/><kinematics')
    manifest = PROJECT.replace(b"</project>", b'<author>Brno</author></project>')
    src = make(tmp_path, project_xml=manifest, world_xml=world, robot_xml=robot, **{"notes__readme.txt": b"hi"})
    p = read_project(src)
    save_project(p, tmp_path / "out.mrp")
    with zipfile.ZipFile(tmp_path / "out.mrp") as zf:
        w = zf.read("world.xml").decode()
        r = zf.read("robot.xml").decode()
        m = zf.read("project.xml").decode()
        assert zf.read("notes/readme.txt") == b"hi"
    assert 'friction="0.7"' in w and '<tag kind="x">keep me</tag>' in w and '<light x="1" y="2"' in w
    assert '<sensor type="lidar" range="8"' in r
    assert "<author>Brno</author>" in m
    # and a second round trip changes nothing more
    q = read_project(tmp_path / "out.mrp")
    save_project(q, tmp_path / "out2.mrp")
    with zipfile.ZipFile(tmp_path / "out.mrp") as a, zipfile.ZipFile(tmp_path / "out2.mrp") as b:
        assert {n: a.read(n) for n in a.namelist()} == {n: b.read(n) for n in b.namelist()}


def test_mrs_info_json_describes_the_project(capsys):
    import json

    assert mrs(["info", str(ROOT / "projects" / "room.mrp"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == "Room"
    assert info["wall"]["area_m2"] == 80
    assert [b["name"] for b in info["blocks"]] == ["block1", "block2", "block3", "block4"]
    assert info["robot"]["kinematics"] == "omnidirectional" and info["robot"]["drives"] == [1, 2, 3]
    assert info["goal"] == {"x": 9, "y": 7, "theta": 90}
    assert info["resources"]["mappings"]["block"] == "block"


def test_a_saved_file_gets_the_usual_permissions_not_mkstemps_private_ones(tmp_path):
    import os
    import stat

    project = read_project(SAMPLES[0])
    umask = os.umask(0o022)
    try:
        save_project(project, tmp_path / "new.mrp")
        assert stat.S_IMODE((tmp_path / "new.mrp").stat().st_mode) == 0o644
        (tmp_path / "shared.mrp").write_bytes(b"")
        os.chmod(tmp_path / "shared.mrp", 0o664)
        save_project(project, tmp_path / "shared.mrp")  # an existing file keeps its mode
        assert stat.S_IMODE((tmp_path / "shared.mrp").stat().st_mode) == 0o664
    finally:
        os.umask(umask)


# ---------------------------------------------------------------- the stored path

PATH_XML = b"""<path version="1" robot="omni3" kinematics="omnidirectional">
  <configuration x="1" y="1" theta="0"/>
  <configuration x="1" y="6" theta="0"/>
  <configuration x="9" y="7" theta="90"/>
</path>
"""


def with_path(tmp_path, path_xml: bytes) -> Path:
    manifest = PROJECT.replace(b"</project>", b'  <path href="path.xml"/>\n</project>')
    return make(tmp_path, project_xml=manifest, path_xml=path_xml)


def test_mrs_check_accepts_a_valid_stored_path(tmp_path, capsys):
    code = mrs(["check", str(with_path(tmp_path, PATH_XML))])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert "a valid 3-configuration path" in out


def test_mrs_check_names_the_motion_of_a_stored_path_that_collides(tmp_path, capsys):
    through_shelf = PATH_XML.replace(b'<configuration x="1" y="6" theta="0"/>', b'<configuration x="3" y="1" theta="0"/>')
    code, err = run_check(with_path(tmp_path, through_shelf), capsys)
    assert code == 2
    assert err.strip() == "path.xml:3: the motion from configuration #0 to #1 collides or leaves the wall"


def test_mrs_check_wants_the_path_from_the_start_to_the_goal(tmp_path, capsys):
    moved = PATH_XML.replace(b'<configuration x="1" y="1" theta="0"/>', b'<configuration x="1.5" y="1" theta="0"/>')
    moved = moved.replace(b'x="9" y="7" theta="90"', b'x="9" y="7" theta="0"')
    code, err = run_check(with_path(tmp_path, moved), capsys)
    assert code == 2
    assert err.splitlines() == [
        "path.xml:2: the path does not start at the robot's start (x=1 y=1 theta=0)",
        "path.xml:4: the path does not end at the robot's goal (x=9 y=7 theta=90)",
    ]
