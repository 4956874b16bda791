"""The seeded mutation fuzzer over the project reader (``fuzzing.py``): 300 cases per run.

Each case is bounded by construction (small seeds, bounded insertions) and its Python
allocations are traced: the peak must stay under a fixed bound, which does not depend on the
machine's load.  ``bench/fuzz_project.py`` runs the same fuzzer for longer.
"""
from __future__ import annotations

import sys
import tracemalloc
import warnings
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzzing import check_case  # noqa: E402

CASES = 300
CHUNK = 50
PEAK_BYTES = 64 * 2**20


@pytest.mark.parametrize("first", range(0, CASES, CHUNK), ids=lambda f: f"cases{f}-{f + CHUNK - 1}")
def test_mutated_projects_are_refused_cleanly_or_round_trip(first, tmp_path):
    outcomes = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile warns about the duplicate names written on purpose
        for case in range(first, first + CHUNK):
            where = tmp_path / str(case)
            where.mkdir()
            tracemalloc.start()
            try:
                outcomes.append(check_case(case, where))
                _, peak = tracemalloc.get_traced_memory()
            finally:
                tracemalloc.stop()
            assert peak < PEAK_BYTES, f"case {case}: {peak / 2**20:.0f} MiB allocated"
    # the corpus is not degenerate: both outcomes occur in every chunk
    assert "refused" in outcomes and "valid" in outcomes, outcomes
