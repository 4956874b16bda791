"""SIGKILL during a folder save leaves the old project or the new one, never a mix, and the
next open reads it without changing anything, and the next save's recovery leaves no temporary
behind (issues 14, 24).  A handful of crash points here, spread over
the whole save; ``bench/kill_folder_save.py`` runs every crash point and 100 random-time kills."""
from __future__ import annotations

import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import killsave  # noqa: E402

TRIALS = 6


def test_sigkill_at_crash_points_of_a_folder_save_leaves_old_or_new(tmp_path):
    probe = tmp_path / "probe" / "proj"
    probe.parent.mkdir()
    killsave.prepare(probe)
    total = killsave.steps(probe)
    assert total > 10  # the save is instrumented: files, syncs and renames are counted
    rng = random.Random(14)
    # the first calls (the new folder made, its marker not yet written: issue 24's bench found a
    # temporary left there), the last, the two renames' neighbourhood, and random ones in between
    points = sorted({1, 2, 3, 4, 5, 6, 7, total, total - 3, total // 2, *rng.sample(range(2, total), TRIALS - 4)})
    seen = set()
    for n in points:
        folder = tmp_path / f"t{n}" / "proj"
        folder.parent.mkdir()
        old, new = killsave.prepare(folder)
        killsave.kill_at_step(folder, n)
        seen.add(killsave.read_back(folder, old, new))
    assert seen == {"old", "new"}, seen  # both outcomes happen: the kill points straddle the swap
