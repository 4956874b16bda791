"""``mrs script check FILE``, ``mrs script run FILE [--simulate-drives 1,2,3] [--log TRACE]``
and ``mrs export-script PROJECT [--path PATH.xml] --out FILE.cos``.

Exit codes: 0 success, 1 a script step failed (``FILE:LINE: message``), 2 bad input (compile
errors as ``FILE:LINE: message``, unreadable files, bad options), 130 the run was interrupted
(Ctrl+C).  Ctrl+C cancels the run; like a failing step it quick-stops every drive the run set
moving unless ``--leave-drives-running`` is given (``canopen.script_runner``).
"""
from __future__ import annotations

import sys

from core.world.text import clean


def _at(name: str, line: int | None, message: object) -> str:
    """``FILE:LINE: message`` with the untrusted parts (file name, script text, messages that
    quote it) made one printable line by ``core.world.text.clean``."""
    return f"{clean(name)}:{'' if line is None else f'{line}:'} {clean(message)}"


def register(sub) -> None:
    p = sub.add_parser("script", help="check or run a CANopen script (.cos)")
    ssub = p.add_subparsers(dest="script_command", metavar="SUBCOMMAND")
    c = ssub.add_parser("check", help="compile a script: every error as FILE:LINE: message (exit 2)")
    c.add_argument("file", metavar="FILE.cos")
    c.set_defaults(func=run_check)
    r = ssub.add_parser("run", help="compile and run a script on the bus its Open line names")
    r.add_argument("file", metavar="FILE.cos")
    r.add_argument("--simulate-drives", metavar="1,2,3", default=None,
                   help="run on a virtual bus on which simulated CiA 402 drives with these node ids answer")
    r.add_argument("--drive-speed", type=float, default=None, metavar="F",
                   help="with --simulate-drives: the drives reach only F (0 < F <= 10) of the demanded velocity")
    r.add_argument("--bus", metavar="INTERFACE:CHANNEL", default=None,
                   help="run every Open on this bus instead (e.g. slcan:/dev/ttyACM0, remote:ws://host:54701/)")
    r.add_argument("--log", metavar="TRACE.asc", default=None,
                   help="record every frame (python-can writer by extension: .asc, .log, .blf, .csv, .trc)")
    r.add_argument("--quiet", "-q", action="store_true", help="print only failures")
    r.add_argument("--leave-drives-running", action="store_true",
                   help="on Ctrl+C or a failing step, do not quick-stop the drives the script set moving")
    r.set_defaults(func=run_run)
    p.set_defaults(func=lambda args: _missing(p))

    e = sub.add_parser("export-script", help="turn the project's planned path into a CANopen script")
    e.add_argument("project", metavar="PROJECT")
    e.add_argument("--path", metavar="PATH.xml", default=None, help="a path file instead of the project's path")
    e.add_argument("--out", metavar="FILE.cos", required=True)
    e.add_argument("--bus", default="virtual:robot", metavar="INTERFACE:CHANNEL",
                   help="the bus the script opens (default virtual:robot)")
    e.add_argument("--bitrate", default="500k", help="bit rate for Init (default 500k)")
    e.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                   help="run the motion K times faster (simulation only; default 1)")
    e.add_argument("--max-deviation", type=float, default=0.01, metavar="METRES",
                   help="largest distance from the planned straight segments (default 0.01)")
    e.add_argument("--no-verify", action="store_true",
                   help="do not check each drive's position after a motion with 'expect'")
    e.add_argument("--seed", type=int, default=1, help="seed if a path has to be planned first")
    e.set_defaults(func=run_export)


def _missing(parser) -> int:
    parser.print_usage(sys.stderr)
    print("mrs script: give a subcommand: check or run", file=sys.stderr)
    return 2


def _read_text(name: str) -> str | None:
    from core.session.script_session import ScriptFileError, read_script

    try:
        return read_script(name)
    except ScriptFileError as e:
        print(_at(name, e.line, f"cannot read: {e.message}" if e.unreadable else e.message), file=sys.stderr)
        return None


def _compile(name: str):
    from canopen.script import CommandParser

    text = _read_text(name)
    if text is None:
        return None, None
    parser = CommandParser(None)
    parser.set_source(text)
    errors = parser.compile()
    for line, message in errors:
        print(_at(name, line, message), file=sys.stderr)
    return parser, errors


def run_check(args) -> int:
    parser, errors = _compile(args.file)
    if parser is None or errors:
        return 2
    print(_at(args.file, None, f"ok ({len(parser.commands)} commands)"))
    return 0


def parse_nodes(text: str) -> list[int]:
    nodes = []
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        try:
            n = int(part, 0)
        except ValueError:
            raise ValueError(f"--simulate-drives: {part!r} is not a node id") from None
        if not 1 <= n <= 127:
            raise ValueError(f"--simulate-drives: node id {n} is out of range (1 ... 127)")
        if n in nodes:
            raise ValueError(f"--simulate-drives: node id {n} is given twice")
        nodes.append(n)
    if not nodes:
        raise ValueError("--simulate-drives: give node ids, e.g. 1,2,3")
    return nodes


def run_run(args) -> int:
    from canopen.script_runner import quick_stop_message
    from canopen.trace import TraceRecorder
    from canopen.errors import CanOpenError
    from core.session.script_session import ScriptSession

    nodes = None
    if args.simulate_drives is not None:
        try:
            nodes = parse_nodes(args.simulate_drives)
        except ValueError as e:
            print(f"mrs: {clean(e)}", file=sys.stderr)
            return 2
    bus = None
    if args.bus is not None:
        from canopen.script_table import parse_bus
        try:
            bus = parse_bus(args.bus)
        except ValueError as e:
            print(f"mrs: --bus: {clean(e)}", file=sys.stderr)
            return 2
        if nodes is not None:
            print("mrs: --bus and --simulate-drives both name the bus: give one", file=sys.stderr)
            return 2
    if args.drive_speed is not None and (nodes is None or not 0 < args.drive_speed <= 10):
        print("mrs: --drive-speed needs --simulate-drives and a factor more than 0 and at most 10", file=sys.stderr)
        return 2
    compiled, errors = _compile(args.file)
    if compiled is None or errors:
        return 2

    def on_event(kind, ev):
        if kind == "step" and not args.quiet and ev.kind == "ok":
            print(_at(args.file, ev.line, f"{ev.text}  ->  {ev.message}"), flush=True)

    session = ScriptSession(on_event=on_event, channel_prefix="mrs-sim")
    recorder = None
    try:
        if args.log:
            from core.world.storage import PathRefused, check_output

            try:  # the one output rule: never a device, FIFO or folder; a link's target
                check_output(args.log, "trace")
                recorder = TraceRecorder(args.log)
            except PathRefused as e:
                print(_at(args.log, None, f"--log: {e}"), file=sys.stderr)
                return 2
            except CanOpenError as e:
                print(f"mrs: {clean(e)}", file=sys.stderr)
                return 2
            session.open_server().add_listener(recorder)
        parser = session.parser(simulated_nodes=nodes, redirect_open=bus, stop_drives=not args.leave_drives_running,
                                drive_speed=args.drive_speed or 1.0)
        parser.set_compiled(compiled.source, compiled.commands)

        def interrupted():
            print("mrs: interrupted: cancelling the run and stopping the drives (Ctrl+C again quits at once)",
                  file=sys.stderr, flush=True)

        outcome = session.run(parser, on_interrupt=interrupted)
        stop = quick_stop_message(outcome.stopped, outcome.stop_failures)
        if outcome.status == "failed":
            print(_at(args.file, outcome.line, outcome.message), file=sys.stderr)
            if stop:
                print(_at(args.file, outcome.line, stop), file=sys.stderr)
            return 1
        run = outcome.run
        if outcome.status == "cancelled":
            print(_at(args.file, None, f"interrupted after {len(run.results)} steps" + (f"; {stop}" if stop else "")),
                  file=sys.stderr)
            return 130
        if not args.quiet:
            print(_at(args.file, None, f"{len(run.results)} steps ok in {run.elapsed:.2f} s"
                      + (f"; {recorder.count} frames recorded to {args.log}" if recorder else "")))
        return 0
    except KeyboardInterrupt:  # a second Ctrl+C: quit at once
        session.close(wait=0)
        raise
    finally:
        session.close()
        if recorder is not None:
            recorder.close()


def _path_for(project, args):
    """The path to export: --path, the project's, or one planned now (None + message)."""
    from core.session.path_source import path_to_export

    return path_to_export(project, path_file=args.path, seed=args.seed, project_name=args.project)


def _export_options(args) -> str | None:
    """What is wrong with export-script's options (named), or None."""
    import math

    from core.world.storage import PathRefused, check_output

    if not (math.isfinite(args.time_scale) and 1e-3 <= args.time_scale <= 1e3):
        return f"--time-scale must be a number from 0.001 to 1000, not {args.time_scale!r}"
    if not (math.isfinite(args.max_deviation) and 1e-6 <= args.max_deviation <= 1e3):
        return f"--max-deviation must be a number of metres from 1e-06 to 1000, not {args.max_deviation!r}"
    if not 0 <= args.seed < 2**32:
        return f"--seed must be a whole number from 0 to {2**32 - 1}, not {args.seed}"
    try:
        check_output(args.out, "script")
    except PathRefused as e:
        return f"--out {clean(args.out)}: {e}"
    return None


def run_export(args) -> int:
    from core.drive.drives import DriveError, export_script
    from core.world.project import atomic_write
    from core.cli.check import load_or_report

    problem = _export_options(args)
    if problem:
        print(f"mrs export-script: {problem}", file=sys.stderr)
        return 2
    project = load_or_report(args.project)
    if project is None:
        return 2
    path, message = _path_for(project, args)
    if path is None:
        print(message, file=sys.stderr)
        return 2
    from canopen.script import ScriptError, compile_line, compile_script
    try:
        compile_line(f"Open {args.bus}")
        compile_line(f"Init {args.bitrate}")
    except ScriptError as e:
        print(f"mrs: {clean(e.message)}", file=sys.stderr)
        return 2
    try:
        text = export_script(project, path, bus=args.bus, bitrate=args.bitrate, time_scale=args.time_scale,
                             max_deviation=args.max_deviation, verify=not args.no_verify)
    except DriveError as e:
        print(_at(args.project, None, e), file=sys.stderr)
        return 2
    except (OverflowError, ValueError, ZeroDivisionError) as e:  # a number the motion maths cannot take
        print(_at(args.project, None, f"cannot export the path: {type(e).__name__}: {e} (check the robot's drives, "
                                      "limits and --time-scale)"), file=sys.stderr)
        return 2
    errors = compile_script(text)[1]
    if errors:        # never write a script that would not run as it was generated
        for line, message in errors:
            print(_at(args.out, line, f"generated script: {message}"), file=sys.stderr)
        return 2
    try:
        atomic_write(args.out, text.encode("utf-8"))
    except OSError as e:
        print(_at(args.out, None, f"cannot write: {e.strerror or e}"), file=sys.stderr)
        return 2
    n = sum(1 for line in text.splitlines() if line.startswith("# motion "))
    print(_at(args.out, None, f"{n} motions for drives {[d.node for d in project.robot.drives]}"))
    return 0
