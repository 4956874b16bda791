"""``mrs robot serve|send|status``: the robot's control unit and its clients over the robot link
(``docs/robot.md``, ``docs/spec/robot-link.md``).

Exit codes: ``serve`` 0 after SIGTERM/SIGINT (the drives stopped), 2 bad input or a bus/port
that cannot be opened; ``send`` 0 the goal (or the script's end) was reached, 1 the job was
stopped or failed, 2 it was refused or invalid (token, address, project, another controller);
``status`` 0, 2 when the control unit cannot be asked.  With ``--json`` every exit prints one
JSON object.
"""
from __future__ import annotations

import json
import sys
import threading

from core.world.text import clean


def register(sub) -> None:
    p = sub.add_parser("robot", help="the robot's control unit: serve the drives, send a job, ask the status")
    rsub = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")

    s = rsub.add_parser("serve", help="run the control unit: accept jobs over the network and drive the robot")
    s.add_argument("project", metavar="PROJECT")
    s.add_argument("--bus", metavar="INTERFACE:CHANNEL", default=None,
                   help="the CAN bus of the drives (python-can interface and channel, e.g. socketcan:can0)")
    s.add_argument("--listen", metavar="HOST:PORT", default="127.0.0.1:8765",
                   help="address to listen on (default 127.0.0.1:8765; only loopback unless you name another)")
    s.add_argument("--token-file", metavar="F", required=True, help="the shared secret (a private file, chmod 600)")
    s.add_argument("--simulate-drives", metavar="1,2,3", default=None,
                   help="serve simulated CiA 402 drives with these node ids on a virtual bus")
    s.add_argument("--cert", metavar="CERT.pem", default=None, help="TLS certificate (wss://); needs --key")
    s.add_argument("--key", metavar="KEY.pem", default=None, help="TLS private key")
    s.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                   help="run a path's motions K times faster (simulated drives only; default 1)")
    s.add_argument("--keepalive-timeout", type=float, default=None, metavar="S",
                   help="stop the drives when the controller is silent this long (default 0.15 s)")
    s.set_defaults(func=run_serve)

    for name, helptext in (("send", "run the project's planned path (or a .cos script) on the robot"),
                           ("status", "print the control unit's state")):
        c = rsub.add_parser(name, help=helptext)
        if name == "send":
            c.add_argument("project", metavar="PROJECT|FILE.cos")
            c.add_argument("--path", metavar="PATH.xml", default=None, help="a path file instead of the project's")
            c.add_argument("--seed", type=int, default=1, help="seed if a path has to be planned first")
        c.add_argument("--to", metavar="ws://HOST:PORT", required=True, help="the control unit's address")
        c.add_argument("--token-file", metavar="F", required=True)
        c.add_argument("--ca", metavar="CA.pem", default=None, help="the certificate authority for wss://")
        c.add_argument("--json", action="store_true", help="print one JSON object")
        c.set_defaults(func=run_send if name == "send" else run_status)
    p.set_defaults(func=lambda args: _missing(p))


def _missing(parser) -> int:
    parser.print_usage(sys.stderr)
    print("mrs robot: give a subcommand: serve, send or status", file=sys.stderr)
    return 2


def parse_listen(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--listen: {clean(text, 100)!r} is not HOST:PORT")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        n = int(port)
    except ValueError:
        raise ValueError(f"--listen: port {clean(port, 20)!r} is not a number") from None
    if not 0 <= n <= 65535:
        raise ValueError(f"--listen: port {n} is out of range (0 ... 65535)")
    return host, n


def parse_bus(text: str | None, simulate: bool) -> tuple[str, str | None]:
    if text is None:
        if simulate:
            return "virtual", None
        raise ValueError("--bus INTERFACE:CHANNEL is required (or --simulate-drives)")
    iface, _, channel = text.partition(":")
    if not iface.strip():
        raise ValueError(f"--bus: {clean(text, 100)!r} is not INTERFACE:CHANNEL")
    return iface.strip(), (channel.strip() or None)


# ---------------------------------------------------------------------------------- serve
def run_serve(args) -> int:
    import logging
    import signal
    import ssl

    from core.cli.check import load_or_report
    from core.cli.script import parse_nodes
    from core.robot import protocol as P
    from core.robot.server import RobotServer, ServerSetupError

    try:
        host, port = parse_listen(args.listen)
        nodes = parse_nodes(args.simulate_drives) if args.simulate_drives is not None else None
        interface, channel = parse_bus(args.bus, nodes is not None)
        if (args.cert is None) != (args.key is None):
            raise ValueError("--cert and --key go together")
        if args.keepalive_timeout is not None and not 0.02 <= args.keepalive_timeout <= 10:
            raise ValueError("--keepalive-timeout must be 0.02 ... 10 seconds")
        token = P.read_token(args.token_file)
    except (ValueError, P.TokenError) as e:
        print(f"mrs robot serve: {clean(e)}", file=sys.stderr)
        return 2
    ctx = None
    if args.cert:
        try:
            ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
            ctx.load_cert_chain(args.cert, args.key)
        except (OSError, ssl.SSLError) as e:
            print(f"mrs robot serve: --cert/--key: cannot load: {clean(e)}", file=sys.stderr)
            return 2
    project = load_or_report(args.project)
    if project is None:
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    logging.getLogger("mrs.robot.websockets").setLevel(logging.WARNING)
    kwargs = {} if args.keepalive_timeout is None else {"keepalive_timeout": args.keepalive_timeout}
    try:
        server = RobotServer(project, interface=interface, channel=channel, simulate=nodes, host=host, port=port,
                             token=token, ssl_context=ctx, time_scale=args.time_scale, **kwargs)
        server.start()
    except ServerSetupError as e:
        print(f"{clean(args.project)}: {clean(e)}", file=sys.stderr)
        return 2
    stop = threading.Event()
    why = {}

    def on_signal(signum, frame):
        why["signal"] = signal.Signals(signum).name
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    print(f"mrs robot: serving {clean(project.name)!r} on {server.url}", flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        server.close(f"the control unit got {why.get('signal', 'a shutdown request')}")
        for s, h in old.items():
            signal.signal(s, h)
    stopped = server.last_stop or {}
    print(f"mrs robot: stopped ({why.get('signal', 'shutdown')}); quick stop sent to drives "
          f"{stopped.get('stopped', [])}" + "".join(f"; drive {n} NOT stopped: {m}" for n, m in stopped.get("failures", [])),
          file=sys.stderr, flush=True)
    return 0


# ---------------------------------------------------------------------------------- clients
def _emit(args, obj: dict, code: int) -> int:
    if args.json:
        print(json.dumps(obj))
    elif code:
        print(f"mrs robot {args.robot_command}: {obj.get('outcome', 'error')}: {obj.get('message', '')}",
              file=sys.stderr)
    return code


def _connect(args, role: str):
    from core.robot import protocol as P
    from core.robot.client import RobotClient

    token = P.read_token(args.token_file)
    client = RobotClient(args.to, token, role, cafile=args.ca)
    client.connect()
    return client


def _job(args) -> dict:
    from core.cli.check import load_or_report
    from core.cli.script import _read_text
    from core.robot.client import LinkError, path_job, script_job

    if args.project.lower().endswith(".cos"):
        text = _read_text(args.project)
        if text is None:
            raise LinkError("invalid", f"{clean(args.project)}: cannot read the script")
        return script_job(text, args.project)
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        project = load_or_report(args.project)
    if project is None:
        raise LinkError("invalid", err.getvalue().strip() or f"{clean(args.project)}: cannot read the project")
    return path_job(project, seed=args.seed, path_file=args.path)


def run_send(args) -> int:
    from core.robot import protocol as P
    from core.robot.client import LinkError, run_job

    try:
        job = _job(args)
        client = _connect(args, "controller")
    except P.TokenError as e:
        return _emit(args, {"outcome": "invalid", "message": clean(e)}, 2)
    except LinkError as e:
        return _emit(args, {"outcome": "refused" if e.code != "invalid" else "invalid", "code": e.code,
                            "message": clean(e.message)}, 2)
    cancel = threading.Event()

    def show(ev):
        if not args.json and ev.get("kind") in ("stop", "done", "job", "heartbeat") or ev.get("type") == "error":
            print(f"mrs robot: {clean(ev.get('message', ''))}", file=sys.stderr, flush=True)

    try:
        try:
            result = run_job(client, job, on_event=show, cancel=cancel)
        except KeyboardInterrupt:
            cancel.set()
            client.estop("Ctrl+C at the client")
            result = {"outcome": "stopped", "message": "interrupted (Ctrl+C): E-stop sent"}
    finally:
        client.close()
    outcome = result.get("outcome", "failed")
    code = {"reached": 0, "refused": 2}.get(outcome, 1)
    result = {"outcome": outcome, **{k: v for k, v in result.items() if k != "outcome"}}
    if not args.json and code == 0:
        print(f"mrs robot: {outcome}: {clean(result.get('message', ''))}")
    return _emit(args, result, code)


def run_status(args) -> int:
    from core.robot import protocol as P
    from core.robot.client import LinkError

    try:
        client = _connect(args, "watcher")
        try:
            status = client.status()
        finally:
            client.close()
    except P.TokenError as e:
        return _emit(args, {"outcome": "invalid", "message": clean(e)}, 2)
    except LinkError as e:
        return _emit(args, {"outcome": "refused", "code": e.code, "message": clean(e.message)}, 2)
    status = {k: v for k, v in status.items() if k not in ("v", "type")}
    if args.json:
        print(json.dumps(status))
    else:
        job = status.get("job")
        print(f"controller: {'yes' if status['controller'] else 'no'}; job: "
              + ("none" if not job else f"{job['id']} {job['state']}"))
        for d in status["drives"]:
            print(f"drive {d['node']}: {d['state']}, position {d['position']}, velocity {d['velocity']}")
        stop = status.get("last_stop")
        print("last stop: " + ("none" if not stop else f"{stop['reason']} (t={stop['t']})"))
    return 0
