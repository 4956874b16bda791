"""Tools -> Benchmark gives what ``mrs bench`` gives (times aside), off the GUI thread."""
from __future__ import annotations

import csv
import json
from pathlib import Path as FsPath

from core.session.benchmark import without_timing
from core.cli import main
from studio_helpers import main_window, sample_engine, settings_file

ROOT = FsPath(__file__).resolve().parents[2]
T = 120_000


def test_the_dialog_equals_mrs_bench(qtbot, tmp_path, capsys):
    engine = sample_engine(tmp_path)
    w = main_window(qtbot, engine, settings_file(tmp_path))
    w.act_benchmark.trigger()
    dlg = w.windows["benchmark"]
    qtbot.addWidget(dlg)
    dlg.set_planners(["rrt", "rrt-connect"])
    dlg.seeds_spin.setValue(3)
    dlg.iter_spin.setValue(4000)
    dlg.workers_spin.setValue(2)
    with qtbot.waitSignal(dlg.finished, timeout=T):
        assert dlg.run()
        assert dlg.is_running() and not dlg.run_button.isEnabled()   # the GUI thread is free meanwhile
    assert main(["bench", engine.location, "--planners", "rrt,rrt-connect", "--seeds", "3",
                 "--max-iterations", "4000", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    assert without_timing(dlg.rows) == without_timing(cli["runs"])
    table = dlg.table_text()
    assert [r[0] for r in table] == ["rrt", "rrt-connect"]
    for row, (name, s) in zip(table, cli["summary"].items()):
        assert row[1].startswith(f"{s['found']}/{s['runs']}")
        assert row[4] == format(s["configurations"]["median"], ".0f")
    # the box plot has one box per planner with every successful run
    assert {k: len(v) for k, v in dlg.box_values("reduction_percent").items()} == {
        p: cli["summary"][p]["found"] for p in ("rrt", "rrt-connect")}
    dlg.export_csv(tmp_path / "b.csv")
    dlg.export_json(tmp_path / "b.json")
    with open(tmp_path / "b.csv", newline="") as f:
        assert len(list(csv.DictReader(f))) == 6
    assert without_timing(json.loads((tmp_path / "b.json").read_text())["runs"]) == without_timing(cli["runs"])


def test_cancel_stops_early(qtbot, tmp_path):
    engine = sample_engine(tmp_path)
    w = main_window(qtbot, engine, settings_file(tmp_path))
    dlg = w.open_tool("benchmark")
    qtbot.addWidget(dlg)
    dlg.set_planners(["rrt"])
    dlg.seeds_spin.setValue(400)
    dlg.workers_spin.setValue(1)
    with qtbot.waitSignal(dlg.finished, timeout=T):
        assert dlg.run()
        dlg.cancel()
    assert len(dlg.rows) < 400 and "cancelled" in dlg.status.text()
    assert dlg.run_button.isEnabled()


def _title_and_ticks(axis):
    """(the title's right edge, the tick labels' left edge) in the left axis's coordinates."""
    title = axis.label.mapRectToParent(axis.label.boundingRect())
    ticks_left = axis.width() - max(0, axis.style["tickLength"]) - axis.style["tickTextOffset"][0] - axis.textWidth
    return title.right(), ticks_left


def test_the_plot_title_never_overlaps_the_tick_labels(qtbot, tmp_path):
    """Issue 21: the box plot's y-axis title stood on its tick labels.  For every metric and
    values of many magnitudes (generated, seeded), once drawn, the title ends at least 4 px left
    of the widest tick label (it touched them before: 0.6 px apart with a 22 px title)."""
    import random

    from app.benchmark_dialog import METRICS

    engine = sample_engine(tmp_path)
    w = main_window(qtbot, engine, settings_file(tmp_path))
    dlg = w.open_tool("benchmark")
    qtbot.addWidget(dlg)
    dlg.resize(1366, 700)
    rng = random.Random(21)
    axis = dlg.plot.getAxis("left")
    for scale in (1e-4, 0.05, 1.0, 80.0, 12_345.0, 3e6):
        dlg.rows = [{"planner": p, **{f: scale * rng.uniform(0.5, 1.5) for f in METRICS.values()}}
                    for p in ("rrt", "rrt-connect") for _ in range(6)]
        for i in range(dlg.metric_combo.count()):
            dlg.metric_combo.setCurrentIndex(i)
            dlg.metric_combo.currentIndexChanged.emit(i)   # new rows: drawn again even for the same metric
            dlg.grab()                  # draws the ticks: the axis widens to its widest label
            qtbot.waitUntil(lambda: axis.width() >= axis.minimumWidth(), timeout=T)
            dlg.grab()
            right, left = _title_and_ticks(axis)
            assert axis.labelText == dlg.metric_combo.currentText()
            assert right + 4 <= left, f"{axis.labelText} at {scale:g}: title to {right:.1f} px, ticks from {left:.1f} px"
