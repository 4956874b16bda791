"""The robot moving in 3D while a generated drive script runs on the simulated robot or on a bus:
live poses from the drives' positions, the planned path beside the live track, the deviation, and
the final error in the report."""
from __future__ import annotations

import math
import sys
from pathlib import Path as FsPath

import pytest
from PySide6.QtCore import QSettings

ROOT = FsPath(__file__).resolve().parents[2]
if sys.path[:1] != [str(ROOT)]:  # tests/canopen must not shadow our canopen package
    sys.path.insert(0, str(ROOT))
if "canopen" in sys.modules and getattr(sys.modules["canopen"], "__file__", None) is None:
    del sys.modules["canopen"]

from core.session.engine import MobileRobotEngine  # noqa: E402
from core.world.model import Path, Pose  # noqa: E402
from core.drive.playback import distance_to_path  # noqa: E402

T = 60_000
GOAL = Pose(3.0, 1.4, 0.4)


@pytest.fixture
def studio(qtbot, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QMessageBox

    from app import messages
    from app.main_window import MainWindow

    monkeypatch.setattr(messages, "question", lambda *a, **k: QMessageBox.StandardButton.Discard)
    e = MobileRobotEngine()
    e.open(ROOT / "projects" / "room.mrp")
    r = e.robot
    e.set_path(Path([r.start, Pose(2.0, 1.2, 0.2), GOAL]))
    w = MainWindow(e, QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat), auto_rotate=False)
    w.ask_discard = lambda: "discard"
    qtbot.addWidget(w)
    w.show()
    ed = w.open_tool("command_editor")
    qtbot.addWidget(ed)
    yield w, ed, e
    ed.shutdown()


@pytest.fixture
def bus_drives(studio):
    """The robot's drives as remote nodes on a virtual CAN channel of their own, reached over
    python-can-remote on loopback (the run's worker process opens the bus: a virtual channel of
    this process is not seen there): the studio sees a bus (the Command editor's "Bus" target),
    not its internal simulated robot."""
    from canopen.devices import SimulatedRobot
    from canopen.devices.__main__ import _RemoteFront

    _, ed, engine = studio
    channel = f"live-bus-{id(ed)}"
    robot = SimulatedRobot([d.node for d in engine.robot.drives], interface="virtual", channel=channel).start()
    front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
    ed.set_target("bus", interface="remote", channel=front.url)
    yield robot
    ed.shutdown()
    front.close()
    robot.stop()


@pytest.mark.gl
@pytest.mark.parametrize("target", ["simulated", "bus"])
def test_the_3d_robot_follows_the_drives_during_the_run(qtbot, studio, target, request):
    w, ed, engine = studio
    bus_robot = request.getfixturevalue("bus_drives") if target == "bus" else None
    assert ed.generate_from_path(time_scale=3, margin_ms=500)
    live, started, finished = [], [], []
    ed.liveStarted.connect(lambda: started.append(len(live)))
    ed.livePose.connect(lambda p, d: live.append((p, d, ed.is_running(), w.view.robot_pose())))
    ed.runFinished.connect(finished.append)
    assert ed.run(target)
    if bus_robot is not None:  # the studio talks to the drives over the bus only
        assert ed.simulated_robot is None
    # poses arrive WHILE the script runs (not only at its end) and the 3D robot is at them
    qtbot.waitUntil(lambda: sum(1 for x in live if x[2]) >= 5 or bool(finished), timeout=T)
    assert sum(1 for x in live if x[2]) >= 5, "no live poses during the run"
    qtbot.waitUntil(lambda: bool(finished), timeout=T)
    assert finished[0].status == "completed", finished[0].message
    assert started == [0]
    moving = [x for x in live if x[2]]
    xs = [p.x for p, *_ in moving]
    # forward along the path.  How far a sample strays from the plan while moving depends on
    # timing (how often the sampler runs, when the TPDOs arrive on a bus), so it is
    # not bounded here: what is pinned is that the deviation is computed and reported, and
    # where the robot ends once the drives have stopped
    assert xs[-1] > xs[0] + 0.5
    view = w.view
    # the view moved the robot to the last live pose, and drew the live track beside the plan
    last = live[-1][0]
    assert view.robot_pose().as_tuple() == pytest.approx(last.as_tuple())
    track = view.live_track()
    assert len(track) == view.live_updates == len(live)
    assert view.live_item is not None and view.path_item is not None
    assert len(view.live_item.pos) == len(track)
    for p, dev, *_ in live:
        assert dev == pytest.approx(distance_to_path(engine.path, p.x, p.y))
    assert ed.live_deviation_max == pytest.approx(max(dev for _, dev, *_ in live))
    assert "cm off the plan" in view.overlay.text()
    assert math.hypot(last.x - GOAL.x, last.y - GOAL.y) < 0.02
    # the report: the final error and the live deviation
    assert ed.final_error is not None and ed.final_error < 0.02
    assert any("live:" in line and "off the planned path" in line for line in ed.log_lines)
    if bus_robot is not None:
        # the poses came from the positions the server received: the last one is where the
        # drives themselves stand
        assert ed.live_counts == [bus_robot[d.node].position for d in engine.robot.drives]


def test_distance_to_path():
    path = Path([Pose(0, 0, 0), Pose(2, 0, 0), Pose(2, 2, 0)])
    assert distance_to_path(path, 1.0, 0.5) == pytest.approx(0.5)
    assert distance_to_path(path, 3.0, 1.0) == pytest.approx(1.0)
    assert distance_to_path(path, -1.0, 0.0) == pytest.approx(1.0)
    assert math.isnan(distance_to_path(None, 0, 0))
