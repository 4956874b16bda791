from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from core.session.engine import MobileRobotEngine
from core.world.model import Path as RobotPath, Pose
from core.world.project import ProjectError, read_project

ROOM = Path(__file__).resolve().parents[2] / "projects" / "room.mrp"


def test_engine_tells_listeners_and_tracks_unsaved_changes(tmp_path):
    target = tmp_path / "room.mrp"
    shutil.copy(ROOM, target)
    engine = MobileRobotEngine()
    events: list[str] = []
    engine.subscribe(events.append)
    engine.open(target)
    assert events[:1] == ["project"] and not engine.dirty
    engine.set_path(RobotPath([engine.robot.start, engine.robot.goal]))
    assert "path" in events and engine.dirty
    engine.save()
    assert not engine.dirty and events[-1] == "saved"
    assert len(read_project(target).path) == 2


def test_a_failed_open_keeps_the_open_project(tmp_path):
    engine = MobileRobotEngine()
    engine.open(ROOM)
    bad = tmp_path / "bad.mrp"
    bad.write_text("no zip")
    with pytest.raises(ProjectError):
        engine.open(bad)
    assert engine.project.name == "Room" and engine.location == str(ROOM)


def test_unsubscribe_stops_events():
    engine = MobileRobotEngine()
    events: list[str] = []
    stop = engine.subscribe(events.append)
    stop()
    engine.set_path(RobotPath([Pose(1, 1, 0), Pose(2, 2, 0)]))
    assert events == []


def test_mark_dirty_after_an_in_place_change():
    engine = MobileRobotEngine()
    events: list[str] = []
    engine.subscribe(events.append)
    engine.project.files["scripts/x.cos"] = b"Sync\n"
    engine.mark_dirty()
    assert engine.dirty and events == ["dirty"]
