"""A/B: SHORTEN's visibility search at git revision OLD against this tree's, in one process,
interleaved (old first on even seeds), from the same RRT path; prints optimise times and whether
the final paths are identical.

Run: ``PYTHONPATH=$PWD .venv/bin/python bench/ab_visibility.py FAMILY[,FAMILY...] SEEDS [OLD=076d2e5]``
(``076d2e5``: before branch planspeed2)."""
import subprocess, sys, tempfile, time, importlib.util
from pathlib import Path
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT)); sys.path.insert(0, str(ROOT / "bench"))
import numpy as np
import core.planning.shorten as S
from core.planning import DEFAULT_PLANNER, PlanningProblem, optimise, plan
from families import make
OLD_REV = sys.argv[3] if len(sys.argv) > 3 else "076d2e5"
_old = Path(tempfile.mkdtemp()) / "shorten_old.py"
_old.write_bytes(subprocess.run(["git", "-C", str(ROOT), "show", f"{OLD_REV}:core/planning/shorten.py"],
                                check=True, capture_output=True).stdout)
spec = importlib.util.spec_from_file_location("shorten_old", _old)
O = importlib.util.module_from_spec(spec); spec.loader.exec_module(O)
O.free_motions = S.free_motions  # the same filters cache (only visibility differs)
NEW, OLD = S.visibility, O.visibility
fams = sys.argv[1].split(","); seeds = range(int(sys.argv[2]))
res = {}
for fam in fams:
    for seed in seeds:
        project = make(fam, seed)
        pr = PlanningProblem.from_project(project, seed=seed, timeout=20)
        r = plan(pr, DEFAULT_PLANNER)
        if not r.found: print(fam, seed, "not found"); continue
        out = {}
        for which in (("old", "new") if seed % 2 == 0 else ("new", "old")):
            S.visibility = OLD if which == "old" else NEW
            t0 = time.perf_counter(); o = optimise(pr, r.path, seed=seed); dt = time.perf_counter() - t0
            out[which] = (dt, o.length, o.path.as_array())
        S.visibility = NEW
        same = out["old"][2].shape == out["new"][2].shape and np.array_equal(out["old"][2], out["new"][2])
        print(f"{fam} s{seed}: old {out['old'][0]:.2f}s new {out['new'][0]:.2f}s ratio {out['new'][0]/out['old'][0]:.2f} "
              f"len old {out['old'][1]:.5f} new {out['new'][1]:.5f} same_path {same}", flush=True)
        res.setdefault(fam, []).append(out["new"][0] / out["old"][0])
for fam, q in res.items():
    print(fam, "median new/old optimise time", f"{np.median(q):.2f}", "over", len(q), "seeds")
