"""The sample scripts under projects/scripts compile and do what their comments say."""
from __future__ import annotations

import itertools
import os
import pathlib

import pytest

from canopen import CanOpenServer
from canopen.devices import OPERATION_ENABLED, SimulatedDrive, SimulatedRobot
from canopen.script import CommandParser

SCRIPTS = pathlib.Path(__file__).resolve().parents[2] / "projects" / "scripts"
_n = itertools.count()


@pytest.fixture
def chan():
    return f"samples-{os.getpid()}-{next(_n)}"


def run(name, chan):
    server = CanOpenServer()
    try:
        p = CommandParser(server, redirect_open=("virtual", chan))
        p.set_source((SCRIPTS / name).read_text())
        assert p.compile() == []
        return p.execute()
    finally:
        server.close()


@pytest.mark.parametrize("path", sorted(SCRIPTS.glob("*.cos")), ids=lambda p: p.name)
def test_every_sample_compiles(path):
    p = CommandParser(None)
    p.set_source(path.read_text())
    assert p.compile() == []
    assert p.commands


def test_turn_in_place(chan):
    with SimulatedRobot((1, 2, 3), channel=chan) as robot:
        result = run("turn-in-place.cos", chan)
        assert result.completed
        positions = [d.position for d in robot]
        assert all(p > 0 for p in positions)                       # every wheel turned forward
        assert max(positions) - min(positions) <= 0.05 * max(positions)   # by about the same amount
        assert all(d.state == OPERATION_ENABLED for d in robot)


def test_read_identity(chan):
    with SimulatedDrive(1, channel=chan) as drive:
        result = run("read-identity.cos", chan)
        assert result.completed
        values = [v for _, v in result.values()]
        assert [line for line, _ in result.values()] == [3, 4, 5, 6, 7, 8, 9]
        assert values[0] == 0x00020192
        assert values[3] == drive.od.get(0x1018, 4).value


def test_lss_set_node_id(chan):
    with SimulatedDrive(255, channel=chan) as drive:      # an unconfigured LSS slave
        result = run("lss-set-node-id.cos", chan)
        assert result.completed
        assert drive.node_id == 5 and drive.stored_config["node_id"] == 5
