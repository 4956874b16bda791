"""Exported scripts wait for the drives (target reached within the position window), not the
clock: every sample's script passes against drives that reach the whole and half the demanded
velocity, and a drive that never arrives fails with a clear time-out, not a wrong position."""
from __future__ import annotations

import pathlib
import re

import pytest

from core.cli import main
from core.world.project import read_project

ROOT = pathlib.Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "projects").glob("*.mrp"))
TIME_SCALE = "20"     # the same geometric motion 20 times faster: a run takes seconds


def _export(project: pathlib.Path, out: pathlib.Path, *extra) -> list[int]:
    assert main(["export-script", str(project), "--out", str(out), "--time-scale", TIME_SCALE, *extra]) == 0
    return [d.node for d in read_project(project).robot.drives]


@pytest.mark.parametrize("speed", ["1.0", "0.5"])
@pytest.mark.parametrize("project", SAMPLES, ids=lambda p: p.stem)
def test_every_sample_script_passes_against_slower_drives(project, speed, tmp_path, capsys):
    out = tmp_path / f"{project.stem}.cos"
    nodes = _export(project, out)
    text = out.read_text()
    assert "Sleep" not in text                                  # no clock as the synchronisation
    motions = text.count("# motion ")
    assert text.count("DriveWaitTarget") == motions * len(nodes)
    assert len(re.findall(r"SdoRead  \d+ 0x6064 0 i32 expect -?\d+ within \d+$", text, re.M)) == motions * len(nodes)
    code = main(["script", "run", str(out), "--simulate-drives", ",".join(map(str, nodes)),
                 "--drive-speed", speed, "-q"])
    assert code == 0, capsys.readouterr().err


def test_a_drive_that_does_not_arrive_is_a_time_out_and_the_drives_stop(tmp_path, capsys):
    """Drives at a tenth of the speed with no time-out margin: the wait for target reached ends
    with a message naming the drive, and the drives the script set moving are quick-stopped."""
    out = tmp_path / "room.cos"
    nodes = _export(ROOT / "projects" / "room.mrp", out)
    text = out.read_text()
    # the first wait made short: 1 ms (the drives cannot be there yet)
    first = text.index("DriveWaitTarget 1 ")
    end = text.index("//", first)
    out.write_text(text[:first] + "DriveWaitTarget 1 1         " + text[end:])
    assert main(["script", "run", str(out), "--simulate-drives", ",".join(map(str, nodes)),
                 "--drive-speed", "0.1", "-q"]) == 1
    err = capsys.readouterr().err
    assert "drive 1: no target reached within 1 ms" in err
    assert "quick stop sent to drive" in err


def test_within_checks_the_window(tmp_path, capsys):
    f = tmp_path / "w.cos"
    f.write_text("Open virtual:robot\nDriveEnable 1\nDriveMove 1 1000 velocity 20000 acceleration 100000\n"
                 "SdoRead 1 0x6064 0 i32 expect 1005 within 5\nSdoRead 1 0x6064 0 i32 expect 1005 within 4\n")
    assert main(["script", "run", str(f), "--simulate-drives", "1", "-q"]) == 1
    err = capsys.readouterr().err
    assert "w.cos:5: expect failed: node 1 0x6064:0 is 1000, expected 1005 within 4" in err
    f.write_text("Open virtual:robot\nSdoRead 1 0x6064 0 i32 within 4\n")
    assert main(["script", "run", str(f), "--simulate-drives", "1", "-q"]) == 1
    assert "within WINDOW needs expect VALUE" in capsys.readouterr().err


def test_bus_and_drive_speed_options_are_checked(tmp_path, capsys):
    f = tmp_path / "x.cos"
    f.write_text("Open virtual:robot\nClose\n")
    assert main(["script", "run", str(f), "--bus", "nosuchbus:0"]) == 2
    assert "--bus: unknown CAN interface 'nosuchbus'" in capsys.readouterr().err
    assert main(["script", "run", str(f), "--bus", "virtual:x", "--simulate-drives", "1"]) == 2
    assert "give one" in capsys.readouterr().err
    assert main(["script", "run", str(f), "--drive-speed", "0.5"]) == 2
    assert main(["script", "run", str(f), "--simulate-drives", "1", "--drive-speed", "0"]) == 2
    assert "--drive-speed needs" in capsys.readouterr().err


def test_bus_redirects_every_open(tmp_path, capsys):
    """A script written for virtual:robot runs on the bus --bus names (here another virtual
    channel on which a simulated drive answers)."""
    from canopen.devices import SimulatedDrive

    f = tmp_path / "id.cos"
    f.write_text("Open virtual:robot\nSdoRead 7 0x1000 0 u32 expect 0x00020192\nClose\nOpen socketcan:can9\n"
                 "SdoRead 7 0x1000 0 u32 expect 0x00020192\n")
    channel = f"bus-option-{id(f)}"
    with SimulatedDrive(7, "virtual", channel):
        assert main(["script", "run", str(f), "--bus", f"virtual:{channel}"]) == 0
    out = capsys.readouterr().out
    assert out.count(f"opened virtual:{channel} (instead of virtual:robot)") == 1
    assert f"opened virtual:{channel} (instead of socketcan:can9)" in out
