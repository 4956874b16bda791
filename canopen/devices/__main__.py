"""Run simulated CiA 402 drives on a CAN bus until Ctrl-C.

    python -m canopen.devices                                  # drives 1 2 3 on virtual:robot
    python -m canopen.devices --interface socketcan --channel vcan0 --nodes 1 2
    python -m canopen.devices --nodes 1 2 3 --slcan-pty        # behind an slcan adapter on /dev/pts/N
    python -m canopen.devices --nodes 1 2 3 --remote 54701     # served on ws://127.0.0.1:54701/

The first line printed names where the drives are; with ``--slcan-pty`` it ends with the
pseudo-terminal's path (``Open slcan:/dev/pts/N``), with ``--remote`` with the URL
(``Open remote:ws://127.0.0.1:PORT/``, python-can-remote).
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
import uuid

from ..errors import CanOpenError
from .drive import SimulatedRobot
from .. import clock


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m canopen.devices", description=__doc__.splitlines()[0])
    ap.add_argument("--interface", default="virtual", help="python-can interface (default virtual)")
    ap.add_argument("--channel", default="robot", help="python-can channel (default robot)")
    ap.add_argument("--bitrate", type=int, default=None,
                    help="bit rate of the bus (with --slcan-pty: the rate an adapter must be opened at, default 500000)")
    ap.add_argument("--nodes", type=int, nargs="+", default=[1, 2, 3], help="node ids (default 1 2 3)")
    ap.add_argument("--time-mode", choices=["realtime", "sync", "manual"], default="realtime")
    ap.add_argument("--drive-speed", type=float, default=1.0, metavar="F",
                    help="the drives reach only F (0 < F <= 10) of the demanded velocity (default 1)")
    ap.add_argument("--heartbeat", type=int, default=1000, help="heartbeat period in ms (0 = off)")
    ap.add_argument("--status", type=float, default=1.0, help="print the drives' state every N s (0 = never)")
    ap.add_argument("--duration", type=float, default=None, help="stop after N s (default: run until Ctrl-C)")
    front = ap.add_mutually_exclusive_group()
    front.add_argument("--slcan-pty", action="store_true",
                       help="put the drives behind an slcan (Lawicel) adapter emulated on a pseudo-terminal")
    front.add_argument("--remote", type=int, default=None, metavar="PORT",
                       help="serve the drives' bus with python-can-remote on HOST:PORT (WebSocket; 0: a free port)")
    ap.add_argument("--host", default="127.0.0.1",
                    help="with --remote: the address to listen on (default 127.0.0.1: this computer only; "
                         "python-can-remote does not authenticate clients)")
    return ap


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    for n in args.nodes:
        if not 1 <= n <= 127:
            print(f"error: node id {n} is out of range (1 to 127)", file=sys.stderr)
            return 2
    if not 0 < args.drive_speed <= 10:
        print(f"error: --drive-speed {args.drive_speed:g} is out of range (more than 0, at most 10)", file=sys.stderr)
        return 2
    if args.remote is not None and not 0 <= args.remote <= 65535:
        print(f"error: --remote {args.remote} is not a TCP port (0 = any free one ... 65535)", file=sys.stderr)
        return 2
    interface, channel = args.interface, args.channel
    if args.slcan_pty or args.remote is not None:      # the drives on a private bus behind the front
        interface, channel = "virtual", f"mrs-devices-{uuid.uuid4().hex[:8]}"
    robot = SimulatedRobot(tuple(args.nodes), interface, channel, time_mode=args.time_mode,
                           heartbeat_ms=args.heartbeat, bitrate=None if args.slcan_pty else args.bitrate,
                           speed=args.drive_speed)
    front = None
    names = ", ".join(map(str, args.nodes))
    try:
        robot.start()
        if args.slcan_pty:
            from .slcan_pty import SlcanPty

            front = SlcanPty(interface, channel, bitrate=args.bitrate or 500_000).start()
            where = f"simulated drives {names} behind an slcan adapter ({front.bitrate // 1000}k) on {front.path}"
        elif args.remote is not None:
            front = _RemoteFront(args.host, args.remote, interface, channel).start()
            where = f"simulated drives {names} served by python-can-remote on remote:{front.url}"
        else:
            where = f"simulated drives {names} on {interface}:{channel}"
    except (CanOpenError, OSError) as exc:
        robot.stop()
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(where, flush=True)
    print("Ctrl-C stops", file=sys.stderr, flush=True)
    old_term = _interrupt_on_sigterm()
    start = clock.monotonic()
    try:
        while args.duration is None or clock.monotonic() - start < args.duration:
            clock.sleep(args.status or 0.2)
            if args.status:
                for d in robot:
                    print(d.describe(), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if front is not None:
            front.close()
        robot.stop()
    return 0


def _interrupt_on_sigterm():
    """SIGTERM (kill, a test's terminate()) ends the drives as Ctrl-C does; returns the old
    handler (None when not in the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def interrupt(signum, frame):
        raise KeyboardInterrupt
    return signal.signal(signal.SIGTERM, interrupt)


class _RemoteFront:
    """python-can-remote's server (``can_remote.server.RemoteServer``) for one bus, in a thread."""

    def __init__(self, host: str, port: int, interface: str, channel):
        self.host, self.port, self.interface, self.channel = host, port, interface, channel
        self._server = None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}/"

    def start(self) -> "_RemoteFront":
        import logging

        from can_remote.server import RemoteServer

        logging.getLogger("can_remote").setLevel(logging.WARNING)
        try:
            self._server = RemoteServer(self.host, self.port, bustype=self.interface, channel=self.channel)
        except OSError as exc:
            raise OSError(f"cannot listen on {self.host}:{self.port}: {exc.strerror or exc}") from None
        self.port = self._server.server_port
        self._thread = threading.Thread(target=self._server.serve_forever, name="can-remote", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None


if __name__ == "__main__":
    raise SystemExit(main())
