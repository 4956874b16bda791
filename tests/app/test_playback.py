"""Real-time playback in the SimulationControl, driven by a FAKE clock: no wall-clock in any
assertion; the control's own timer may tick as it likes, the time only moves when the test
moves the clock."""
from __future__ import annotations

import math

import pytest

from app.simulation_control import FRAMES, RATES, REAL_TIME, SimulationControl
from core.drive.drives import plan_drives
from core.world.model import Drive, Limits, Path, Pose, Robot
from core.drive.simulation import Simulation


class FakeClock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, dt: float) -> None:
        self.now += dt


def _robot() -> Robot:
    r = Robot(limits=Limits(max_velocity=0.5, max_acceleration=0.5))
    r.drives = [Drive(node=i + 1, angle=math.radians(90 + 120 * i), distance=0.2, radius=0.05) for i in range(3)]
    return r


PATH = Path([Pose(1, 1, 0), Pose(4, 1, 0), Pose(4, 3, math.pi / 2), Pose(7, 3, math.pi / 2)])


@pytest.fixture
def clock():
    return FakeClock()


@pytest.fixture
def control(qtbot, clock):
    c = SimulationControl(clock=clock)
    qtbot.addWidget(c)
    c.show()
    c.set_simulation(Simulation(PATH), _robot())
    return c


def test_real_time_is_the_default_and_lasts_what_the_drives_take(control):
    assert control.mode() == REAL_TIME and control.rate() == 1.0
    assert control.total() == pytest.approx(plan_drives(_robot(), PATH).duration)
    assert "0.0 / " in control.text() and f"{control.total():.1f} s" in control.text()


@pytest.mark.parametrize("rate", RATES)
def test_the_robot_is_where_the_clock_says_at_every_rate(control, clock, rate):
    control.set_rate(rate)
    poses = []
    control.poseChanged.connect(poses.append)
    control.run()
    assert control.is_running()
    tl = control.timeline()
    for step in (0.3, 1.1, 2.0, 0.7):
        clock.advance(step)
        control.advance()
        expected_t = min(tl.duration, (clock.now - 1000.0) * rate)
        assert control.elapsed() == pytest.approx(expected_t)
        assert poses[-1].as_tuple() == pytest.approx(tl.pose_at(expected_t).as_tuple())
        assert control.current_frame() == tl.frame_at(expected_t)
        assert f"{expected_t:.1f} / {tl.duration:.1f} s" in control.text()
        if expected_t >= tl.duration:
            break


def test_late_ticks_drop_frames_not_time(control, clock):
    control.run()
    clock.advance(2.0)   # one tick after 2 s: drawing took that long
    control.advance()
    tl = control.timeline()
    assert control.elapsed() == pytest.approx(2.0)
    assert control.current_frame() == tl.frame_at(2.0) > 1
    assert control.dropped_frames == control.current_frame() - 1
    assert control.ticks == 1


def test_changing_the_rate_while_playing_keeps_the_position(control, clock):
    control.run()
    clock.advance(1.0)
    control.advance()
    assert control.elapsed() == pytest.approx(1.0)
    control.set_rate(4.0)
    clock.advance(0.5)
    control.advance()
    assert control.elapsed() == pytest.approx(1.0 + 4 * 0.5)
    control.set_rate(0.25)
    clock.advance(2.0)
    control.advance()
    assert control.elapsed() == pytest.approx(3.0 + 0.25 * 2.0)


def test_pause_holds_and_run_continues(control, clock):
    control.run()
    clock.advance(1.5)
    control.advance()
    control.pause()
    clock.advance(100.0)   # paused: the clock moves, the robot does not
    control.advance()
    assert control.elapsed() == pytest.approx(1.5)
    control.run()
    clock.advance(0.5)
    control.advance()
    assert control.elapsed() == pytest.approx(2.0)


def test_the_end_stops_or_repeats(control, clock):
    n = control.frame_count()
    control.run()
    clock.advance(control.total() + 3)
    control.advance()
    assert not control.is_running()
    assert control.current_frame() == n - 1 and control.elapsed() == pytest.approx(control.total())
    assert control.pose().as_tuple() == pytest.approx(PATH.configurations[-1].as_tuple())
    control.set_repeat(True)
    control.run()  # from the start again
    assert control.elapsed() == 0.0
    clock.advance(control.total() + 1.25)
    control.advance()
    assert control.is_running() and control.elapsed() == pytest.approx(1.25)
    control.stop()
    assert control.current_frame() == 0 and control.elapsed() == 0.0 and not control.is_running()


def test_stepping_frames_sets_the_time(control):
    tl = control.timeline()
    control.set_frame(7)
    assert control.elapsed() == pytest.approx(tl.time_of_frame(7))
    assert control.pose().as_tuple() == pytest.approx(control.simulation().pose(7).as_tuple())


def test_frame_by_frame_is_still_there(qtbot, control, clock):
    control.set_speed(1)
    assert control.mode() == FRAMES and not control.rate_box.isEnabled() and control.speed_box.isEnabled()
    frames = []
    control.frameChanged.connect(frames.append)
    control.run()
    qtbot.waitUntil(lambda: not control.is_running(), timeout=30_000)
    assert frames == list(range(1, control.frame_count()))   # every frame, none dropped
    assert "%" in control.text()
    control.mode_box.setCurrentIndex(control.mode_box.findData(REAL_TIME))
    assert control.mode() == REAL_TIME and control.rate_box.isEnabled()


def test_the_main_window_shows_the_continuous_pose(qtbot, tmp_path, clock):
    from PySide6.QtCore import QSettings

    from app.main_window import MainWindow
    from core.session.engine import MobileRobotEngine

    e = MobileRobotEngine()
    e.open("projects/room.mrp")
    w = MainWindow(e, QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat), auto_rotate=False)
    w.ask_discard = lambda: "discard"
    qtbot.addWidget(w)
    r = e.robot
    e.set_path(Path([r.start, Pose(1.0, 6.5, 0.0), Pose(4.0, 6.5, 0.0)]))
    qtbot.waitUntil(lambda: w.sim_control.simulation() is not None, timeout=10_000)
    sc = w.sim_control
    sc.set_clock(clock)
    sc.run()
    clock.advance(2.345)
    sc.advance()
    sc.pause()
    expected = sc.timeline().pose_at(2.345)
    assert w.view.robot_pose().as_tuple() == pytest.approx(expected.as_tuple())
    # between two frames: the view shows the pose of the time, not the last frame's
    frame_pose = sc.simulation().pose(sc.current_frame())
    assert math.hypot(expected.x - frame_pose.x, expected.y - frame_pose.y) > 1e-6
