"""The pose rule's cost, side by side in one run: ``ConfigurationChecker`` (the exact checker
the planners use) against shapely's predicates (``ShapelyPoseReference``, what the studio asked
before), on worlds of 20, 300 and 1 500 blocks (half squares, half stars): preparing it, and one
``inside_wall`` + ``colliding_blocks`` query.  Interleaved, medians of 5, printed as ratios.  And
what the World editor asks after an edit (``app.world_editor.pose_rule.LocalPoseChecker``): the
validator of the blocks near one pose (``core.motion.validator.near_validator``, boxes kept) made
and asked, against preparing the whole world's checker.

Run: ``.venv/bin/python bench/bench_pose_rule.py``.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import time, random, statistics
from core.world import geometry as geo
from core.world.model import World, Wall, Block, Robot, Pose
from core.motion.collision import ConfigurationChecker
from core.motion.checker import ShapelyPoseReference, clear_prepared
from core.motion.validator import block_boxes, near_validator
for n in (20, 300, 1500):
    rng = random.Random(n)
    blocks = [Block(name=f"b{i}", points=(geo.rectangle(0.3, 0.3, (rng.uniform(0, 100), rng.uniform(0, 100))) if i % 2 else
              geo.star(5, 0.4, 0.2, (rng.uniform(0, 100), rng.uniform(0, 100))))) for i in range(n)]
    w = World(wall=Wall(points=geo.rectangle(100, 100, (50, 50))), blocks=blocks)
    r = Robot()
    poses = [Pose(rng.uniform(0, 100), rng.uniform(0, 100), rng.uniform(-3, 3)) for _ in range(200)]
    build = {"exact": [], "shapely": []}; ask = {"exact": [], "shapely": []}; local = []
    for rep in range(5):
        for name, cls in (("shapely", ShapelyPoseReference), ("exact", ConfigurationChecker)):
            t = time.perf_counter(); c = cls(w, r); build[name].append(time.perf_counter() - t)
            t = time.perf_counter()
            for p in poses:
                c.inside_wall(p); c.colliding_blocks(p)
            ask[name].append((time.perf_counter() - t) / len(poses))
        boxes = block_boxes(w)
        clear_prepared()  # every local world made anew, as after an edit near the pose
        t = time.perf_counter()
        for p in poses[:50]:
            v, index = near_validator(w, r, [p], boxes=boxes)
            v.pose_contacts(p.as_tuple())
        local.append((time.perf_counter() - t) / 50)
    mb = {k: statistics.median(v) for k, v in build.items()}; ma = {k: statistics.median(v) for k, v in ask.items()}
    print(f"{n:5d} blocks: build exact/shapely = {mb['exact']/mb['shapely']:.2f} ({mb['exact']*1e3:.0f} vs {mb['shapely']*1e3:.0f} ms); "
          f"inside_wall+colliding_blocks per pose exact/shapely = {ma['exact']/ma['shapely']:.2f}; "
          f"local rule made + asked at one pose / whole exact build = {statistics.median(local)/mb['exact']:.3f} "
          f"({statistics.median(local)*1e3:.1f} ms)")
