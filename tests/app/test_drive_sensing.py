"""Simulation → Drive with sensing: the loop runs off the GUI thread, the picture and the log
follow it, pause holds the simulated clock, abort stops the drives."""
from __future__ import annotations

import os

import pytest
from PySide6.QtCore import Qt

from app.drive_sensing import DriveSensingWindow
from core.session.engine import MobileRobotEngine

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FASTEST = 4   # index of "as fast as possible" in the speed box


def window(qtbot, sample: str) -> DriveSensingWindow:
    engine = MobileRobotEngine()
    engine.open(os.path.join(ROOT, "projects", f"{sample}.mrp"))
    w = DriveSensingWindow(engine)
    qtbot.addWidget(w)
    w.show()
    return w


def click(qtbot, button):
    assert button.isEnabled()
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)


def test_the_unknown_block_is_drawn_apart_from_the_known_map(qtbot):
    w = window(qtbot, "corridor-detour")
    assert len(w.unknown_items) == 1 and "not on the map" in w.unknown_items[0].toolTip()
    assert w.start_button.isEnabled() and not w.abort_button.isEnabled()


def test_a_run_to_no_path_shows_the_seen_map_the_plans_and_the_log(qtbot):
    w = window(qtbot, "corridor-closed")
    w.speed_box.setCurrentIndex(FASTEST)
    with qtbot.waitSignal(w.finished, timeout=120_000) as blocker:
        click(qtbot, w.start_button)
        assert w.is_running() and not w.start_button.isEnabled()
    result = blocker.args[0]
    assert result is not None and result.stop_reason == "no-path" and result.drives_stopped
    text = w.log.toPlainText()
    for word in ("obstacle", "stop", "no path", "drives stopped"):
        assert word in text
    assert len(w.seen_items) == len(result.seen_polygons) >= 1
    assert w.trajectory_item.getData()[0] is not None and len(w.trajectory_item.getData()[0]) > 10
    assert w.state_label.text() == "no-path" and w.start_button.isEnabled()


def test_pause_then_abort_stops_the_drives(qtbot):
    w = window(qtbot, "corridor-detour")
    w.speed_box.setCurrentIndex(0)            # real time: the run is long, so it is still running
    click(qtbot, w.start_button)
    qtbot.waitUntil(lambda: w._shown_seq >= 3, timeout=60_000)
    click(qtbot, w.pause_button)
    qtbot.waitUntil(lambda: w.worker.paused, timeout=60_000)
    assert w.pause_button.text() == "Resume" and w.state_label.text() == "paused"
    with qtbot.waitSignal(w.finished, timeout=120_000) as blocker:
        click(qtbot, w.abort_button)
    result = blocker.args[0]
    assert result.stop_reason == "aborted" and result.drives_stopped
    assert "aborted" in w.log.toPlainText()
    assert result.sim_time_s < 30                # aborted long before the 58 s drive ends


def test_closing_the_window_aborts_a_run(qtbot):
    w = window(qtbot, "corridor-detour")
    w.speed_box.setCurrentIndex(0)
    click(qtbot, w.start_button)
    qtbot.waitUntil(lambda: w._shown_seq >= 1, timeout=60_000)
    worker = w.worker
    w.close()
    qtbot.waitUntil(lambda: not worker.is_alive(), timeout=60_000)
    assert worker.result.stop_reason == "aborted" and worker.result.drives_stopped


def test_the_picture_gets_the_streamed_trajectory_thinned_and_the_hits_as_sent(qtbot):
    """The child streams the driven trajectory as points >= TRAJECTORY_STEP apart (a pose per
    control period would be thousands of points to draw every frame), each of them a pose the
    robot drove through; the hits drawn are the last snapshot's."""
    import numpy as np

    from core.drive.worker import TRAJECTORY_STEP

    w = window(qtbot, "corridor-detour")
    w.speed_box.setCurrentIndex(FASTEST)
    seen = []
    original = w._poll

    def poll():
        original()
        worker = w.worker
        if worker is not None:
            snap, _ = worker.take()
            if snap.pose is not None and snap.seq == w._shown_seq:
                seen.append((snap.trajectory.copy(), snap.hits.copy(), w.hits_item.data.copy()))

    w.timer.timeout.disconnect()
    w.timer.timeout.connect(poll)
    with qtbot.waitSignal(w.finished, timeout=120_000) as blocker:
        click(qtbot, w.start_button)
    result = blocker.args[0]
    assert result is not None and result.stop_reason == "reached"
    assert seen, "no frame was drawn during the run"
    traj, hits, drawn = seen[-1]
    assert len(traj) >= 10
    steps = np.hypot(*np.diff(traj, axis=0).T)
    assert steps.min() >= TRAJECTORY_STEP - 1e-12
    driven = np.array([(p.x, p.y) for p in result.trajectory])
    # every streamed point is one of the driven poses (the trajectory's 1 cm rows are finer
    # than the stream only in where they are sampled: within one row's length)
    nearest = np.min(np.hypot(driven[:, None, 0] - traj[None, :, 0], driven[:, None, 1] - traj[None, :, 1]), axis=0)
    assert nearest.max() <= 0.011
    assert len(traj) < len(driven) * 2
    assert np.array_equal(drawn, hits)
    # the dots item draws them: its bounds are the hits' bounds
    if len(hits):
        r = w.hits_item.boundingRect()
        assert r.left() <= hits[:, 0].min() and r.right() >= hits[:, 0].max()


def test_the_screenshot_goes_through_the_one_picture_rule(qtbot, tmp_path):
    """``--screenshot`` writes by app.image_file.save_image: a link's target is written (the link
    stays), a device, FIFO or folder is refused with a message, and a refused path is refused
    before the run starts (exit 2), never written into."""
    from app.drive_sensing import main, save_screenshot

    w = window(qtbot, "corridor-detour")
    real = tmp_path / "real.png"
    real.write_bytes(b"old")
    link = tmp_path / "shot.png"
    link.symlink_to(real)
    assert save_screenshot(w, link) is None
    assert link.is_symlink() and real.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)
    for path, what in ((fifo, "a FIFO"), ("/dev/null", "a device"), (tmp_path, "a folder")):
        problem = save_screenshot(w, path)  # a FIFO opened by QImage.save would block here
        assert problem is not None and str(path) in problem and what in problem
    sample = os.path.join(ROOT, "projects", "corridor-detour.mrp")
    for path, what in (("/dev/null", "a device"), (str(tmp_path / "missing" / "s.png"), "does not exist")):
        import contextlib
        import io

        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            assert main([sample, "--screenshot", path]) == 2
        assert "--screenshot" in err.getvalue() and what in err.getvalue()
    assert sorted(os.listdir(tmp_path)) == ["pipe.png", "real.png", "shot.png"]
