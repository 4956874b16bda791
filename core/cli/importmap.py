"""``mrs import MAP.yaml|PLAN.dxf --out PROJECT.mrp`` and ``mrs export-map PROJECT --out MAP.yaml``
(``docs/spec/cli.md``, ``docs/maps.md``).

Exit 0 when the project (or map) was written, 2 for bad input or a refused output.  With
``--json`` one JSON object on stdout on every exit (``{"error": ...}`` on failure).
"""
from __future__ import annotations

import json
import math
import sys

from core.world.text import clean


def register(sub) -> None:
    p = sub.add_parser("import", help="a world from a ROS occupancy map (YAML + PGM/PNG) or a DXF floor plan")
    p.add_argument("map", metavar="MAP", help="a map_server YAML (.yaml) or a DXF floor plan (.dxf)")
    p.add_argument("--out", required=True, metavar="PROJECT.mrp", help="the project to write (.mrp archive)")
    p.add_argument("--start", metavar="X,Y,THETA", help="the robot's start (metres, degrees; default: chosen free; write --start=-1,2,0 for a leading minus)")
    p.add_argument("--goal", metavar="X,Y,THETA", help="the robot's goal (default: the free place farthest from the start)")
    p.add_argument("--robot", metavar="FROM.mrp", help="take the robot (shape, drives, limits) from this project")
    p.add_argument("--unknown", choices=("block", "free"), default="block", help="unknown cells (default: block)")
    p.add_argument("--simplify", type=float, default=0.25, metavar="CELLS",
                   help="simplification tolerance in cells (default 0.25, 0 for none)")
    p.add_argument("--speck-area", type=float, default=3.0, metavar="CELLS",
                   help="groups of fewer blocked cells are specks, holes of fewer free cells are filled (default 3)")
    p.add_argument("--keep-specks", action="store_true", help="keep specks instead of dropping them")
    p.add_argument("--occupied-thresh", type=float, metavar="P", help="instead of the YAML's occupied_thresh")
    p.add_argument("--free-thresh", type=float, metavar="P", help="instead of the YAML's free_thresh")
    p.add_argument("--layer", action="append", metavar="NAME", help="DXF: a layer to import (repeat; default all)")
    p.add_argument("--wall-layer", metavar="NAME", help="DXF: the layer whose outline is the wall (default: the outer boundary)")
    p.add_argument("--thickness", type=float, default=0.1, metavar="METRES", help="DXF: wall thickness of lines (default 0.1)")
    p.add_argument("--units", metavar="UNIT", help="DXF: drawing units instead of $INSUNITS (m, mm, cm, in, ft, ...)")
    p.add_argument("--height", type=float, default=0.4, metavar="METRES", help="block height (default 0.4)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists (a regular file only)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_import)

    p = sub.add_parser("export-map", help="write a project's world as a ROS occupancy map (PGM + YAML)")
    p.add_argument("project", metavar="PROJECT", help=".mrp file or unpacked project folder")
    p.add_argument("--out", required=True, metavar="MAP.yaml", help="the YAML to write; the PGM goes beside it")
    p.add_argument("--resolution", type=float, required=True, metavar="METRES", help="metres per cell")
    p.add_argument("--force", action="store_true", help="replace the map files if they exist (regular files only)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_export)


def _fail(args, message: str, code: int = 2, **extra) -> int:
    if args.json:
        print(json.dumps({"error": clean(message), **extra}))
    print(f"mrs {args.command}: {clean(message)}", file=sys.stderr)
    return code


def _pose(text: str | None, option: str):
    from core.world.maps import MapError
    from core.world.model import Pose

    if text is None:
        return None
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise MapError(None, f"must be x,y,theta: three numbers, metres and degrees (got {text[:60]!r})", option)
    return Pose.deg(*vals)


def _check_numbers(args) -> str | None:
    for opt, v, low in (("--simplify", args.simplify, 0.0), ("--speck-area", args.speck_area, 0.0)):
        if not (math.isfinite(v) and v >= low):
            return f"{opt} must be zero or more"
    for opt, v in (("--thickness", args.thickness), ("--height", args.height)):
        if not (math.isfinite(v) and v > 0):
            return f"{opt} must be a positive number of metres"
    for opt, v in (("--occupied-thresh", args.occupied_thresh), ("--free-thresh", args.free_thresh)):
        if v is not None and not (math.isfinite(v) and 0 <= v <= 1):
            return f"{opt} must be between 0 and 1"
    return None


def run_import(args) -> int:
    from core.world.maps import MapError
    from core.world.maps.build import ImportOptions, import_map, make_project
    from core.world.maps.files import check_output

    problem = _check_numbers(args)
    if problem:
        return _fail(args, problem)
    try:
        start, goal = _pose(args.start, "--start"), _pose(args.goal, "--goal")
        if not args.out.lower().endswith(".mrp"):
            raise MapError(args.out, "the project's name must end in .mrp", "--out")
        target = check_output(args.out, force=args.force)
        robot = None
        if args.robot:
            from core.cli.check import load_or_report

            src = load_or_report(args.robot, check=False)
            if src is None:
                return _fail(args, f"--robot {args.robot}: the project cannot be read (see above)")
            robot = src.robot
        opt = ImportOptions(unknown=args.unknown, simplify=args.simplify, speck_area=args.speck_area,
                            keep_specks=args.keep_specks, occupied_thresh=args.occupied_thresh,
                            free_thresh=args.free_thresh, layers=args.layer, wall_layer=args.wall_layer,
                            thickness=args.thickness, units=args.units, block_height=args.height)
        imp = import_map(args.map, opt)
        project = make_project(imp, robot=robot, start=start, goal=goal)
    except MapError as e:
        return _fail(args, str(e))
    except MemoryError:
        return _fail(args, f"{args.map}: not enough memory to import the map")
    from core.motion.validate import validate
    from core.world.project import ProjectError, save_project

    problems = [str(i) for i in validate(project)]
    try:
        save_project(project, target, folder=False, overwrite=args.force)
    except (ProjectError, OSError) as e:
        return _fail(args, f"cannot write {args.out}: {getattr(e, 'strerror', None) or e}")
    r = project.robot
    out = {"project": args.out, "source": args.map, "kind": imp.kind, **imp.stats,
           "start": [round(r.start.x, 6), round(r.start.y, 6), round(math.degrees(r.start.theta), 6)],
           "goal": [round(r.goal.x, 6), round(r.goal.y, 6), round(math.degrees(r.goal.theta), 6)],
           "warnings": [clean(w) for w in imp.warnings], "problems": problems}
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        s = imp.stats
        print(f"imported {clean(args.map)}: {s['blocks']} blocks, {s['vertices']} vertices, simplification error "
              f"{s['simplification_error_m']:.4f} m, area kept {100 * s['area_kept']:.1f} %")
        for w in imp.warnings:
            print(f"warning: {clean(w)}", file=sys.stderr)
        for p in problems:
            print(f"warning: {p}", file=sys.stderr)
        print(f"written {clean(args.out)}")
    return 0


def run_export(args) -> int:
    from core.world.maps import MapError
    from core.world.maps.export import export_map

    if not (math.isfinite(args.resolution) and args.resolution > 0):
        return _fail(args, "--resolution must be a positive number of metres per cell")
    from core.cli.check import load_or_report

    project = load_or_report(args.project, check=False)
    if project is None:
        return _fail(args, f"{args.project}: the project cannot be read (see above)")
    try:
        stats = export_map(project.world, args.out, args.resolution, force=args.force)
    except MapError as e:
        return _fail(args, str(e))
    except OSError as e:
        return _fail(args, f"cannot write {args.out}: {e.strerror or e}")
    if args.json:
        print(json.dumps(stats, allow_nan=False))
    else:
        w, h = stats["cells"]
        print(f"written {clean(stats['yaml'])} and {clean(stats['image'])}: {w} x {h} cells at {args.resolution:g} m")
    return 0
