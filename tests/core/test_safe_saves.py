"""Saves and writes that never hurt the user's files; bounded work on every file (issue 24).

Each case of the issue, as a test on generated input: planted lock files, folders and files that
are not a project's, special files as inputs and outputs, symbolic links, a read-only command
next to look-alike temporaries, saves the reader would refuse, attribute floods, non-UTF-8 names,
name clashes, the number syntax, readers during a concurrent folder save, the CLI's messages and
``--json`` objects.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import socket
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from core.cli import main as mrs
from core.world.model import Drive, Limits, new_project
from core.world.project import (ProjectError, atomic_write, project_entries, read_project, save_lock,
                                save_project)
from core.world.safexml import MAX_ATTRIBUTES, MAX_DOC_ATTRIBUTES, XmlError, parse
from core.world.storage import MARKER, PathRefused, check_output, read_input

sys.path.insert(0, str(Path(__file__).resolve().parent))

import killsave  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = mrs(argv)
    return code, out.getvalue(), err.getvalue()


def tree(where: Path) -> dict[str, bytes | str]:
    """Everything under ``where``: file contents, link targets, the kinds of special files."""
    out: dict[str, bytes | str] = {}
    for dirpath, dirs, files in os.walk(where):
        for n in dirs + files:
            p = Path(dirpath) / n
            st = os.lstat(p)
            rel = str(p.relative_to(where))
            if stat.S_ISLNK(st.st_mode):
                out[rel] = "-> " + os.readlink(p)
            elif stat.S_ISREG(st.st_mode):
                out[rel] = p.read_bytes()
            elif stat.S_ISDIR(st.st_mode):
                out[rel] = "dir"
            else:
                out[rel] = f"special {stat.S_IFMT(st.st_mode)}"
    return out


def make_socket(path: Path) -> None:
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(path))
    s.close()


SPECIALS = {
    "fifo": lambda p: os.mkfifo(p),
    "socket": make_socket,
    "folder": lambda p: p.mkdir(),
}


# ------------------------------------------------------------------ 1. never touch what is not ours

@pytest.mark.parametrize("folder", [False, True], ids=["archive", "folder"])
def test_a_planted_lock_symlink_is_refused_and_its_target_untouched(tmp_path, folder):
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"the user's thesis\n")
    target = tmp_path / ("p" if folder else "p.mrp")
    os.symlink(victim, tmp_path / f".{target.name}.lock")
    with pytest.raises(ProjectError, match="is in the way .a symbolic link"):
        save_project(new_project(), target, folder=folder)
    assert victim.read_bytes() == b"the user's thesis\n"
    assert not target.exists()


def test_a_planted_hard_link_or_foreign_lock_file_is_refused(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_bytes(b"12345")  # looks like a pid, but has a second link
    target = tmp_path / "p.mrp"
    os.link(victim, tmp_path / ".p.mrp.lock")
    with pytest.raises(ProjectError, match="not a lock file of ours"):
        save_project(new_project(), target)
    assert victim.read_bytes() == b"12345"
    os.unlink(tmp_path / ".p.mrp.lock")
    (tmp_path / ".p.mrp.lock").write_bytes(b"notes of the user, not a pid")
    with pytest.raises(ProjectError, match="not a lock file of ours"):
        save_project(new_project(), target)
    assert (tmp_path / ".p.mrp.lock").read_bytes() == b"notes of the user, not a pid"


def test_a_stale_lock_file_of_ours_is_taken_over(tmp_path):
    target = tmp_path / "p.mrp"
    (tmp_path / ".p.mrp.lock").write_bytes(b"999999")
    save_project(new_project(), target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.mrp"]


@pytest.mark.parametrize("seed", range(4))
def test_a_folder_save_into_a_folder_that_is_not_a_project_is_refused(tmp_path, seed):
    r = random.Random(seed)
    folder = tmp_path / "docs"
    folder.mkdir()
    for k in range(r.randint(1, 4)):
        (folder / f"file{k}{r.choice(['.txt', '.xml', '', '.cos'])}").write_bytes(os.urandom(r.randint(0, 50)))
    if r.random() < 0.5:
        (folder / "photos").mkdir()
        (folder / "photos" / "a.jpg").write_bytes(b"jpeg")
    before = tree(folder)
    with pytest.raises(ProjectError, match="not a project folder"):
        save_project(new_project(), folder, folder=True)
    assert tree(folder) == before
    save_project(new_project(), folder, folder=True, overwrite=True)  # told to: it is replaced
    assert read_project(folder).name == "Untitled"


def test_a_folder_save_into_an_empty_folder_or_a_project_folder_goes_ahead(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / ".git").mkdir()  # hidden entries are not the project's and are kept
    save_project(new_project(), empty, folder=True)
    project = read_project(empty)
    project.files["notes.txt"] = b"x"
    save_project(project, empty, folder=True)
    del project.files["notes.txt"]  # a project folder's files are the project's: a file it dropped goes
    save_project(project, empty, folder=True)
    assert not (empty / "notes.txt").exists() and (empty / ".git").is_dir()


def test_an_archive_save_over_a_file_that_is_not_a_project_is_refused(tmp_path):
    target = tmp_path / "notes.mrp"
    target.write_bytes(b"not a zip at all")
    with pytest.raises(ProjectError, match="not a project archive"):
        save_project(new_project(), target)
    assert target.read_bytes() == b"not a zip at all"
    other = tmp_path / "other.mrp"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("readme.txt", "a zip, but no project")
    with pytest.raises(ProjectError, match="not a project archive"):
        save_project(new_project(), other)
    save_project(new_project(), target, overwrite=True)
    assert read_project(target).name == "Untitled"


def test_a_read_only_command_removes_nothing_not_even_old_look_alike_temporaries(tmp_path):
    target = tmp_path / "room.mrp"
    save_project(read_project(ROOT / "projects" / "room.mrp"), target)
    backup = tmp_path / ".room.mrp.mybackup.tmp"
    (backup / "sub").mkdir(parents=True)
    (backup / "sub" / "precious").write_bytes(b"keep")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    ours = tmp_path / f".room.mrp.{int(dead.stdout)}.mrs-abcdefgh.tmp"
    ours.write_bytes(b"half a zip of a killed save")
    old = time.time() - 7200
    for p in (backup, backup / "sub", backup / "sub" / "precious", ours):
        os.utime(p, (old, old))
    before = tree(tmp_path)
    for argv in (["info", str(target)], ["info", "--json", str(target)], ["check", str(target)]):
        assert run(argv)[0] == 0
    assert tree(tmp_path) == before
    save_project(read_project(target), target)  # a save removes ours, and only ours
    assert not ours.exists() and (backup / "sub" / "precious").read_bytes() == b"keep"


@pytest.mark.parametrize("folder", [False, True], ids=["archive", "folder"])
def test_saving_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path, folder):
    real = tmp_path / "real" / ("p" if folder else "p.mrp")
    real.parent.mkdir()
    save_project(new_project(), real, folder=folder)
    link = tmp_path / ("link" if folder else "link.mrp")
    os.symlink(real, link)
    project = read_project(link)
    project.name = "edited through the link"
    save_project(project, link, folder=folder)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert read_project(real).name == "edited through the link"
    assert project.source == str(link)


@pytest.mark.parametrize("kind", sorted(SPECIALS))
def test_an_output_path_refuses_special_files_and_folders(tmp_path, kind):
    target = tmp_path / "out.xml"
    SPECIALS[kind](target)
    mode = os.lstat(target).st_mode
    with pytest.raises(PathRefused, match="refused"):
        atomic_write(target, b"data")
    with pytest.raises(ProjectError, match="refused"):
        save_project(new_project(), target, folder=False)
    assert os.lstat(target).st_mode == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.xml"]  # no temporary left


def test_an_output_path_refuses_a_device(tmp_path):
    before = os.stat("/dev/null")
    with pytest.raises(PathRefused, match="a device"):
        atomic_write("/dev/null", b"data")
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino
    link = tmp_path / "null-link"
    os.symlink("/dev/null", link)
    with pytest.raises(PathRefused, match="a device"):  # a link is followed to what it names
        atomic_write(link, b"data")
    assert link.is_symlink()


def test_an_output_symlink_is_followed_not_replaced(tmp_path):
    real = tmp_path / "real.xml"
    real.write_bytes(b"old")
    link = tmp_path / "link.xml"
    os.symlink(real, link)
    atomic_write(link, b"new")
    assert link.is_symlink() and real.read_bytes() == b"new"
    dangling = tmp_path / "dangling.xml"
    os.symlink(tmp_path / "made.xml", dangling)
    atomic_write(dangling, b"made")  # a dangling link: its target is made
    assert dangling.is_symlink() and (tmp_path / "made.xml").read_bytes() == b"made"
    with pytest.raises(PathRefused, match="does not exist"):
        check_output(tmp_path / "no" / "such" / "x.xml")
    with pytest.raises(PathRefused, match="empty"):
        check_output("")


@pytest.mark.parametrize("kind", ["fifo", "socket", "folder", "device"])
@pytest.mark.parametrize("command", ["plan", "export-script", "bench", "script-log"])
def test_every_cli_output_option_refuses_special_files(tmp_path, kind, command):
    if kind == "device":
        target = Path("/dev/null")
    else:
        target = tmp_path / "out.file"
        SPECIALS[kind](target)
    before = os.stat(target)
    script = tmp_path / "s.cos"
    script.write_text("# nothing to do\n")
    argv = {"plan": ["plan", str(ROOT / "projects" / "room.mrp"), "--max-iterations", "5", "--out", str(target)],
            "export-script": ["export-script", str(ROOT / "projects" / "room.mrp"), "--out", str(target)],
            "bench": ["bench", str(ROOT / "projects" / "room.mrp"), "--seeds", "1", "--csv", str(target)],
            "script-log": ["script", "run", str(script), "--simulate-drives", "1", "--log", str(target)]}[command]
    code, out, err = run(argv)
    assert code == 2, err
    assert "refused" in err and str(target) in err, err
    after = os.stat(target)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)


# ------------------------------------------------------------------ 2. never block on special files

@pytest.mark.parametrize("kind", ["fifo", "socket", "folder", "device"])
def test_read_input_refuses_special_files_without_blocking(tmp_path, kind):
    if kind == "device":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "in.file"
        SPECIALS[kind](path)
    with pytest.raises(PathRefused, match="refused"):
        read_input(path, 1024, "script")


def test_read_input_bounds_the_size(tmp_path):
    path = tmp_path / "big.cos"
    path.write_bytes(b"x" * 1025)
    with pytest.raises(PathRefused, match="larger than 1024 bytes"):
        read_input(path, 1024, "script")
    path.write_bytes(b"x" * 1024)
    assert read_input(path, 1024, "script") == b"x" * 1024


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
@pytest.mark.parametrize("argv", [["script", "check", "{p}"], ["script", "run", "{p}"],
                                  ["export-script", str(ROOT / "projects" / "room.mrp"), "--path", "{p}",
                                   "--out", "{out}"]], ids=["script-check", "script-run", "export-path"])
def test_cli_inputs_refuse_special_files_without_blocking(tmp_path, kind, argv):
    if kind == "device":
        p = "/dev/zero"
    else:
        p = str(tmp_path / "in.file")
        SPECIALS[kind](Path(p))
    argv = [a.format(p=p, out=tmp_path / "out.cos") for a in argv]
    code, out, err = run(argv)
    assert code == 2 and "refused" in err and "Traceback" not in err, err
    assert not (tmp_path / "out.cos").exists()


# ------------------------------------------------------------------ 3. whatever opens, saves and reopens

@pytest.mark.parametrize("name", ["./scripts/drives.cos", "scripts//drives.cos", "scripts/./drives.cos"])
@pytest.mark.parametrize("folder", [False, True], ids=["archive", "folder"])
def test_the_studio_saving_a_script_under_a_dotted_name_replaces_the_entry(tmp_path, name, folder):
    target = tmp_path / ("p" if folder else "p.mrp")
    project = new_project()
    project.files["scripts/drives.cos"] = b"# old\n"
    project.scripts.append("scripts/drives.cos")
    save_project(project, target, folder=folder)
    project = read_project(target)
    project.files[name] = b"# edited in the Command editor\n"  # what *Save into project* does
    if name not in project.scripts:
        project.scripts.append(name)
    save_project(project, target, folder=folder)
    again = read_project(target)
    assert again.files == {"scripts/drives.cos": b"# edited in the Command editor\n"}
    assert again.scripts == ["scripts/drives.cos"]


@pytest.mark.parametrize("name", ["../outside.cos", "/etc/x.cos", "a\\b.cos", "nul\x00.cos"])
def test_a_file_name_the_reader_would_refuse_is_refused_at_save(tmp_path, name):
    project = new_project()
    project.files[name] = b"x"
    with pytest.raises(ProjectError, match="cannot save: the project would not open again"):
        save_project(project, tmp_path / "p.mrp")
    assert not (tmp_path / "p.mrp").exists()


def test_tiny_limits_are_refused_on_read_with_the_line(tmp_path):
    for attr in ("max-velocity", "max-acceleration", "max-angular-velocity", "max-angular-acceleration"):
        project = new_project()
        project.robot.limits = Limits()
        target = tmp_path / f"{attr}.mrp"
        save_project(project, target)
        with zipfile.ZipFile(target) as zf:
            entries = {i.filename: zf.read(i) for i in zf.infolist()}
        robot = entries["robot.xml"].decode()
        start = robot.index(f'{attr}="') + len(attr) + 2
        robot = robot[:start] + "5e-324" + robot[robot.index('"', start):]
        entries["robot.xml"] = robot.encode()
        with zipfile.ZipFile(target, "w") as zf:
            for n, d in entries.items():
                zf.writestr(n, d)
        with pytest.raises(ProjectError) as e:
            read_project(target)
        line = robot[:start].count("\n") + 1
        assert [str(i) for i in e.value.issues] == [
            f"robot.xml:{line}: limits: {attr}='5e-324' is too small (a positive value is at least 1e-06)"]


@pytest.mark.parametrize("field,value,message", [
    ("radius", 1e-300, "radius='1e-300' is too small"),
    ("radius", 5e-324, "radius='5e-324' is too small"),
    ("counts_per_rev", 2**63, "counts-per-rev='9223372036854775808' is out of range"),
    ("distance", 5e-324, "distance='5e-324' is too small"),
])
def test_drive_values_that_break_the_motion_maths_are_refused_naming_the_entry(tmp_path, field, value, message):
    project = new_project()
    drive = Drive(node=1)
    setattr(drive, field, value)
    project.robot.drives = [drive]
    target = tmp_path / "p.mrp"
    # the save reads the entries back first: a value the reader refuses is not written
    with pytest.raises(ProjectError, match=message):
        save_project(project, target)
    assert not target.exists()
    entries = project_entries(new_project())
    entries["robot.xml"] = entries["robot.xml"].replace(
        b"</robot>", f'<drives><drive node="1" radius="{0.05 if field != "radius" else value!r}" '
                     f'distance="{0.2 if field != "distance" else value!r}" '
                     f'counts-per-rev="{4096 if field != "counts_per_rev" else value}"/></drives></robot>'.encode())
    with zipfile.ZipFile(target, "w") as zf:
        for n, d in entries.items():
            zf.writestr(n, d)
    for argv in (["check", str(target)], ["drive", str(target), "--max-time", "1"],
                 ["export-script", str(target), "--out", str(tmp_path / "x.cos")]):
        code, out, err = run(argv)
        assert code == 2 and "robot.xml:" in err and message in err and "Traceback" not in err, (argv, err)


def test_a_description_that_escaping_grows_past_the_xml_limit_is_refused_at_save(tmp_path):
    from core.world.sources import MAX_XML_BYTES

    project = new_project()
    project.description = ">" * (MAX_XML_BYTES // 4 + 1)  # each '>' is written as '&gt;'
    target = tmp_path / "p.mrp"
    with pytest.raises(ProjectError, match="project.xml: XML entry is larger than 32 MiB"):
        save_project(project, target)
    assert not target.exists()
    project.description = ">" * 1000
    save_project(project, target)
    assert read_project(target).description == ">" * 1000


@pytest.mark.parametrize("text", ["\x01", "a\x00b", "\ud800", "\x1b[2J"])
def test_a_description_xml_cannot_hold_is_refused_at_save(tmp_path, text):
    project = new_project()
    project.description = text
    with pytest.raises(ProjectError, match="cannot save"):
        save_project(project, tmp_path / "p.mrp")
    assert not (tmp_path / "p.mrp").exists()


def test_a_non_utf8_file_name_in_a_folder_is_refused_on_read_and_at_save(tmp_path):
    folder = tmp_path / "p"
    save_project(new_project(), folder, folder=True)
    bad = os.fsdecode(b"scripts-\xff.cos")
    (folder / bad).write_bytes(b"x")
    with pytest.raises(ProjectError) as e:
        read_project(folder)
    assert [str(i) for i in e.value.issues] == [
        "scripts-\\udcff.cos: the file name is not UTF-8 text (a project's names are UTF-8); rename it"]
    project = new_project()
    project.files[bad] = b"x"
    with pytest.raises(ProjectError, match="not UTF-8"):
        save_project(project, tmp_path / "p.mrp")  # a ProjectError, not a UnicodeEncodeError


def test_a_file_and_a_folder_of_one_name_are_refused_on_read_and_at_save(tmp_path):
    entries = project_entries(new_project())
    entries["textures"] = b"a file"
    entries["textures/t.png"] = b"png"
    target = tmp_path / "p.mrp"
    with zipfile.ZipFile(target, "w") as zf:
        for n, d in entries.items():
            zf.writestr(n, d)
    with pytest.raises(ProjectError) as e:
        read_project(target)
    assert [str(i) for i in e.value.issues] == [
        "textures: is a file and also the folder of 'textures/t.png'; refused (a project folder could not hold both)"]
    project = new_project()
    project.files.update({"textures": b"a file", "textures/t.png": b"png"})
    with pytest.raises(ProjectError, match="is a file and also the folder"):
        save_project(project, tmp_path / "q", folder=True)
    assert not (tmp_path / "q").exists()


def test_a_hidden_name_is_refused_in_a_folder_save_only(tmp_path):
    project = new_project()
    project.files["scripts/.draft.cos"] = b"x"
    with pytest.raises(ProjectError, match="a name starting with '.'"):
        save_project(project, tmp_path / "p", folder=True)
    save_project(project, tmp_path / "p.mrp")
    assert read_project(tmp_path / "p.mrp").files == {"scripts/.draft.cos": b"x"}


# ------------------------------------------------------------------ 4. bounded work

def test_attributes_are_bounded_per_element_and_per_document():
    many = " ".join(f'a{k}="1"' for k in range(MAX_ATTRIBUTES + 1))
    with pytest.raises(XmlError, match=f"has {MAX_ATTRIBUTES + 1} attributes"):
        parse(f"<r>\n<e {many}/></r>".encode())
    ok = " ".join(f'a{k}="1"' for k in range(MAX_ATTRIBUTES))
    assert len(parse(f"<r><e {ok}/></r>".encode())[0].attrib) == MAX_ATTRIBUTES
    per = 100
    n = MAX_DOC_ATTRIBUTES // per + 1
    attrs = " ".join(f'a{k}="1"' for k in range(per))
    with pytest.raises(XmlError, match=f"more than {MAX_DOC_ATTRIBUTES} attributes in one document"):
        parse(("<r>" + f"<e {attrs}/>" * n + "</r>").encode())


def test_a_huge_start_tag_is_refused_before_expat_builds_it():
    from core.world.safexml import MAX_TOKEN_BYTES

    value = "v" * (MAX_TOKEN_BYTES + 200_000)
    with pytest.raises(XmlError, match="a tag or comment longer than"):
        parse(f'<r><e a="{value}"/></r>'.encode())
    text = "t" * (2 * MAX_TOKEN_BYTES)  # text is not a token: it is read in pieces
    assert parse(f"<r>{text}</r>".encode()).text == text


def test_the_studio_saving_an_attribute_flood_is_refused_with_a_message(tmp_path):
    project = new_project()
    project.world.wall.extra_attrs = {f"x-{k}": "1" for k in range(MAX_ATTRIBUTES + 10)}
    with pytest.raises(ProjectError, match="attributes, more than"):
        save_project(project, tmp_path / "p.mrp")
    assert not (tmp_path / "p.mrp").exists()


# ------------------------------------------------------------------ 5. readers during a folder save

def test_readers_during_a_concurrent_folder_save_see_the_old_or_the_new_project(tmp_path):
    folder = tmp_path / "proj"
    old, new = killsave.prepare(folder)
    saver = killsave.run_child(folder, "loop")
    try:
        assert saver.stdout.readline().strip() == "ready"
        seen = {"old": 0, "new": 0}
        for _ in range(300):  # bounded by a count, not a clock
            got = project_entries(read_project(folder, check=False))
            assert got in (old, new), f"a mix: {sorted(k for k in got if got[k] != old.get(k))}"
            seen["old" if got == old else "new"] += 1
        assert saver.poll() is None, saver.stderr.read()  # the saver ran all along
    finally:
        saver.kill()
        saver.communicate(timeout=60)
    assert seen["old"] + seen["new"] == 300


def test_a_read_between_the_renames_of_a_killed_save_reads_the_new_project(tmp_path):
    folder = tmp_path / "proj"
    old, new = killsave.prepare(folder)
    n = next(k for k in range(1, killsave.steps(tmp_path / "probe") + 1) if _killed_between_renames(tmp_path, k))
    assert n > 0


def _killed_between_renames(tmp_path: Path, n: int) -> bool:
    """Kill a save at counted call ``n``; True when that left NAME missing (between the renames),
    after checking that a read gives the new project then and changes nothing."""
    folder = tmp_path / f"k{n}" / "proj"
    folder.parent.mkdir()
    old, new = killsave.prepare(folder)
    killsave.kill_at_step(folder, n)
    if folder.exists():
        return False
    listing = sorted(p.name for p in folder.parent.iterdir())
    assert project_entries(read_project(folder, check=False)) == new
    assert sorted(p.name for p in folder.parent.iterdir()) == listing
    assert any((folder.parent / p / MARKER).exists() for p in listing)
    return True


# ------------------------------------------------------------------ 6. the CLI: messages, --json

BAD_INVOCATIONS = [
    ["check", ""],
    ["info", "--json", ""],
    ["info", "--json", "/no/such/project.mrp"],
    ["info", "--json", "/dev/zero"],
    ["plan", "{room}", "--json", "--timeout", "nan"],
    ["plan", "{room}", "--json", "--out", "/dev/null"],
    ["plan", "--json"],
    ["plan", "{room}", "--json", "--bogus"],
    ["drive", "{room}", "--json", "--seed", "-1"],
    ["drive", "{room}", "--json", "--timeout", "-3"],
    ["bench", "{room}", "--json", "--seeds", "0"],
    ["bench", "{room}", "--json", "--csv", "/dev/null"],
]


@pytest.mark.parametrize("argv", BAD_INVOCATIONS, ids=lambda a: " ".join(a)[:40])
def test_every_failure_is_a_message_and_json_one_object(argv):
    argv = [a.format(room=ROOT / "projects" / "room.mrp") for a in argv]
    code, out, err = run(argv)
    assert code == 2, (code, err)
    assert err.strip() and "Traceback" not in err
    if "--json" in argv:
        obj = json.loads(out)
        assert set(obj) == {"error", "exit_code"} and obj["exit_code"] == 2 and obj["error"]
        assert "usage:" not in obj["error"]


def test_mrs_check_of_an_empty_name_does_not_read_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    save_project(new_project(), tmp_path, folder=True, overwrite=True)  # the current folder is a project
    code, out, err = run(["check", ""])
    assert code == 2 and "no project named (an empty name)" in err and not out


@pytest.mark.parametrize("seed", [-1, -2**40, 2**32])
def test_mrs_drive_refuses_a_seed_out_of_range_naming_the_option(seed):
    code, out, err = run(["drive", str(ROOT / "projects" / "room.mrp"), "--seed", str(seed)])
    assert code == 2 and err.startswith("mrs drive: --seed must be") and "Traceback" not in err


@pytest.mark.parametrize("value", ["nan", "inf", "1e300", "0", "-1", "5e-324"])
def test_export_script_refuses_a_time_scale_out_of_range(tmp_path, value):
    out_file = tmp_path / "x.cos"
    code, out, err = run(["export-script", str(ROOT / "projects" / "room.mrp"), "--time-scale", value,
                          "--out", str(out_file)])
    assert code == 2 and "--time-scale must be" in err and not out_file.exists()


def test_cli_messages_clean_the_paths_they_echo(tmp_path):
    evil = tmp_path / "a\nrobot.xml:9: forged\x1b[2J.mrp"
    for argv in (["check", str(evil)], ["drive", str(evil)], ["plan", str(evil)],
                 ["export-script", str(evil), "--out", str(tmp_path / "x.cos")],
                 ["plan", str(ROOT / "projects" / "room.mrp"), "--out", str(tmp_path / "no\n\x1b" / "x.xml")]):
        code, out, err = run(argv)
        assert code == 2
        assert "\x1b" not in err and len(err.strip().splitlines()) == 1, (argv, err)


# ------------------------------------------------------------------ the number syntax

ACCEPTED = ["0", "-0", "12", "+3", "-0.5", ".5", "5.", "1e3", "1E-3", "+1.25e+2", " 7 ", "\t8\n"]
REFUSED = ["0x01", "\uff11", "1_0", "\u0661\u0660", "infinity", "nan", "1e", "--1", "1.2.3", "\u00a01", "", "e5",
           "1d5", "0b1", "١"]


@pytest.mark.parametrize("text", ACCEPTED)
def test_ascii_decimal_numbers_are_read(tmp_path, text):
    from core.world.reader import _DECIMAL, _XML_SPACE

    assert _DECIMAL.fullmatch(text.strip(_XML_SPACE))
    entries = project_entries(new_project())
    entries["robot.xml"] = entries["robot.xml"].replace(b'<start x="1"', f'<start x="{text}"'.encode())
    target = tmp_path / "p.mrp"
    with zipfile.ZipFile(target, "w") as zf:
        for n, d in entries.items():
            zf.writestr(n, d)
    assert math.isclose(read_project(target, check=False).robot.start.x, float(text))


@pytest.mark.parametrize("text", REFUSED)
@pytest.mark.parametrize("attr", ["x", "node"])
def test_other_number_syntaxes_are_refused_with_the_line(tmp_path, text, attr):
    entries = project_entries(new_project())
    if attr == "x":
        entries["robot.xml"] = entries["robot.xml"].replace(b'<start x="1"', f'<start x="{text}"'.encode())
    else:
        entries["robot.xml"] = entries["robot.xml"].replace(b"</robot>", f'<drives><drive node="{text}"/></drives>'
                                                                         f"</robot>".encode())
    line = entries["robot.xml"].decode()[:entries["robot.xml"].decode().index(f'"{text}"')].count("\n") + 1
    target = tmp_path / "p.mrp"
    with zipfile.ZipFile(target, "w") as zf:
        for n, d in entries.items():
            zf.writestr(n, d)
    with pytest.raises(ProjectError) as e:
        read_project(target, check=False)
    msgs = [str(i) for i in e.value.issues]
    assert len(msgs) == 1 and msgs[0].startswith(f"robot.xml:{line}: ") and "not a" in msgs[0], msgs


@pytest.mark.parametrize("seed", range(3))
def test_generated_numbers_python_reads_but_the_format_does_not_are_refused(tmp_path, seed):
    """Random strings: exactly those the format's syntax takes are read (and equal float())."""
    from core.world.reader import _DECIMAL

    r = random.Random(seed)
    alphabet = "0123456789+-.eE_x \uff10\uff15\u0661\u0966"
    entries = project_entries(new_project())
    for _ in range(40):
        text = "".join(r.choice(alphabet) for _ in range(r.randint(1, 6)))
        try:
            py = float(text)
        except ValueError:
            py = None
        e2 = dict(entries)
        e2["robot.xml"] = e2["robot.xml"].replace(b'<start x="1"', f'<start x="{text}"'.encode())
        target = tmp_path / "p.mrp"
        with zipfile.ZipFile(target, "w") as zf:
            for n, d in e2.items():
                zf.writestr(n, d)
        ok = bool(_DECIMAL.fullmatch(text.strip(" \t\r\n")))
        try:
            x = read_project(target, check=False).robot.start.x
        except ProjectError:
            x = None
        if ok and py is not None and abs(py) <= 1e5:
            assert x == py, text
        else:
            assert x is None, text


def test_save_lock_still_keeps_two_savers_apart(tmp_path):
    target = tmp_path / "p.mrp"
    save_project(new_project(), target)
    with save_lock(target):
        assert (tmp_path / ".p.mrp.lock").read_text() == str(os.getpid())
    assert not (tmp_path / ".p.mrp.lock").exists()


def test_a_folder_planted_at_the_swap_names_is_never_replaced(tmp_path, monkeypatch):
    """rename() replaces an empty folder at its destination without a word: a folder another
    process planted at the old-folder name (or at the project's name) during a save is kept, the
    save refused and the project left as it was."""
    import core.world.storage as storage

    target = tmp_path / "p"
    save_project(new_project(), target, folder=True)
    before = sorted(p.name for p in target.iterdir())
    real_mkdtemp = storage.tempfile.mkdtemp
    planted = []

    def mkdtemp_and_plant(*a, **kw):
        new = real_mkdtemp(*a, **kw)
        old = Path(new).with_name(Path(new).name.replace(".mrs-new-", ".mrs-old-", 1))
        old.mkdir()
        planted.append(old)
        return new

    monkeypatch.setattr(storage.tempfile, "mkdtemp", mkdtemp_and_plant)
    with pytest.raises(ProjectError) as e:
        save_project(new_project(), target, folder=True)
    assert "appeared beside the project" in str(e.value)
    assert planted and planted[0].is_dir()
    assert sorted(p.name for p in target.iterdir()) == before
    read_project(target)
