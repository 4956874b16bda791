"""SimulationControl: every button, speed and repeat, and the 3D view following the frames."""
import os

import pytest
from PySide6.QtCore import QCoreApplication, Qt

from app.simulation_control import SimulationControl
from core.world.model import Path, Pose
from core.drive.simulation import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def make_sim(kin="omnidirectional"):
    path = Path([Pose(1, 1, 0), Pose(3, 1, 0), Pose(3, 2, 1.0)])
    return Simulation(path, kin)


@pytest.fixture
def control(qtbot):
    c = SimulationControl()
    qtbot.addWidget(c)
    c.show()
    return c


def click(qtbot, button):
    assert button.isEnabled(), button.objectName()
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)


def test_no_simulation_disables_everything(control):
    control.set_simulation(None)
    assert control.simulation() is None and control.current_frame() == 0
    assert not any(b.isEnabled() for b in control.buttons)
    control.next()
    control.run()
    assert control.current_frame() == 0 and not control.is_running()
    assert control.text() == "no path"


def test_step_buttons(qtbot, control):
    sim = make_sim()
    frames = []
    control.frameChanged.connect(frames.append)
    control.set_simulation(sim)
    n = len(sim)
    assert n > 10 and frames == [0]
    click(qtbot, control.next_button)
    click(qtbot, control.next_button)
    assert control.current_frame() == 2
    click(qtbot, control.previous_button)
    assert control.current_frame() == 1
    click(qtbot, control.last_button)
    assert control.current_frame() == n - 1
    assert not control.next_button.isEnabled() and not control.last_button.isEnabled()
    click(qtbot, control.first_button)
    assert control.current_frame() == 0
    assert not control.previous_button.isEnabled()
    assert frames == [0, 1, 2, 1, n - 1, 0]
    control.set_frame(10_000)
    assert control.current_frame() == n - 1
    control.slider.setValue(5)
    assert control.current_frame() == 5
    assert control.text().startswith(f"5/{n - 1}")


def test_run_to_the_end_pause_stop(qtbot, control):
    sim = make_sim()
    control.set_simulation(sim)
    control.set_speed(1)
    assert control.speed() == 1 and control.speed_box.value() == 1
    click(qtbot, control.run_button)
    assert control.is_running()
    qtbot.waitUntil(lambda: not control.is_running(), timeout=30_000)
    assert control.current_frame() == len(sim) - 1  # stopped on the last frame
    # run again starts from the first frame; pause keeps the frame, stop goes back to 0.  The
    # ticks are the control's own (advance), driven here with no event loop in between, so no
    # timer tick of the real clock can move it on: the frame is the same on every machine
    control.set_speed(20)
    assert len(sim) > 5
    control.run_button.click()          # emits clicked at once; no events are processed
    assert control.is_running() and control.current_frame() == 0
    for _ in range(3):
        control.advance()
    assert control.current_frame() == 3
    control.pause_button.click()
    here = control.current_frame()
    assert not control.is_running() and here == 3
    QCoreApplication.processEvents()  # nothing pending moves a paused control on
    assert control.current_frame() == here and not control.is_running()
    click(qtbot, control.stop_button)
    assert control.current_frame() == 0 and not control.is_running()


def test_repeat_wraps_around(qtbot, control):
    sim = make_sim()
    control.set_simulation(sim)
    control.set_speed(1)
    control.set_repeat(True)
    assert control.repeat_box.isChecked()
    frames = []
    control.frameChanged.connect(frames.append)
    control.last()
    control.run()
    qtbot.waitUntil(lambda: frames.count(0) >= 2, timeout=30_000)
    assert control.is_running()
    control.stop()
    assert not control.is_running()


def test_set_simulation_stops_running(qtbot, control):
    control.set_simulation(make_sim())
    control.set_speed(50)
    control.run()
    assert control.is_running()
    control.set_simulation(make_sim("differential"))
    assert not control.is_running() and control.current_frame() == 0


@pytest.mark.gl
def test_buttons_move_the_robot_in_the_main_window(qtbot, tmp_path, monkeypatch):
    from PySide6.QtCore import QSettings

    from app.main_window import MainWindow
    from core.session.engine import MobileRobotEngine

    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    monkeypatch.setattr(MainWindow, "ask_discard", lambda self: "discard")  # never block on close
    e = MobileRobotEngine()
    e.open(os.path.join(ROOT, "projects", "differential.mrp"))
    e.set_path(None)        # the sample ships a path: the window starts without one, the test's comes next
    w = MainWindow(e, QSettings(str(tmp_path / "s.ini"), QSettings.Format.IniFormat), auto_rotate=False)
    qtbot.addWidget(w)
    w.show()
    r = e.robot
    e.set_path(Path([r.start, Pose(1.0, 2.5, 1.2), Pose(4.0, 2.5, 0.0), r.goal], kinematics="differential"))
    qtbot.waitUntil(lambda: w.sim_control.simulation() is not None, timeout=30_000)
    sc, view = w.sim_control, w.view
    sim = sc.simulation()
    assert sim.kinematics == "differential"

    def pose_ok():
        assert view.robot_pose().as_tuple() == pytest.approx(sim.pose(sc.current_frame()).as_tuple())

    for b in (sc.next_button, sc.next_button, sc.last_button, sc.previous_button, sc.first_button):
        click(qtbot, b)
        pose_ok()
    assert view.robot_pose().as_tuple() == pytest.approx(r.start.as_tuple())
    # run the last frames (each one a rendered 3D frame: the whole path would measure the renderer)
    sc.set_frame(len(sim) - 25)
    pose_ok()
    sc.set_speed(1)
    click(qtbot, sc.run_button)
    qtbot.waitUntil(lambda: not sc.is_running(), timeout=30_000)
    pose_ok()
    assert view.robot_pose().as_tuple() == pytest.approx(r.goal.as_tuple())
    assert f"{len(sim) - 1}/{len(sim) - 1}" in view.overlay.text() and "100.0 %" in view.overlay.text()
    click(qtbot, sc.stop_button)
    pose_ok()
