"""Run simulated CiA 402 drives on a CAN bus until Ctrl-C.

    python -m canopen.devices                                  # drives 1 2 3 on virtual:robot
    python -m canopen.devices --interface socketcan --channel vcan0 --nodes 1 2
"""
from __future__ import annotations

import argparse
import sys
import time

from ..errors import CanOpenError
from .drive import SimulatedRobot


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m canopen.devices", description=__doc__.splitlines()[0])
    ap.add_argument("--interface", default="virtual", help="python-can interface (default virtual)")
    ap.add_argument("--channel", default="robot", help="python-can channel (default robot)")
    ap.add_argument("--bitrate", type=int, default=None)
    ap.add_argument("--nodes", type=int, nargs="+", default=[1, 2, 3], help="node ids (default 1 2 3)")
    ap.add_argument("--time-mode", choices=["realtime", "sync", "manual"], default="realtime")
    ap.add_argument("--drive-speed", type=float, default=1.0, metavar="F",
                    help="the drives reach only F (0 < F <= 10) of the demanded velocity (default 1)")
    ap.add_argument("--heartbeat", type=int, default=1000, help="heartbeat period in ms (0 = off)")
    ap.add_argument("--status", type=float, default=1.0, help="print the drives' state every N s (0 = never)")
    ap.add_argument("--duration", type=float, default=None, help="stop after N s (default: run until Ctrl-C)")
    args = ap.parse_args(argv)
    for n in args.nodes:
        if not 1 <= n <= 127:
            print(f"error: node id {n} is out of range (1 to 127)", file=sys.stderr)
            return 2
    if not 0 < args.drive_speed <= 10:
        print(f"error: --drive-speed {args.drive_speed:g} is out of range (more than 0, at most 10)", file=sys.stderr)
        return 2
    robot = SimulatedRobot(tuple(args.nodes), args.interface, args.channel, time_mode=args.time_mode,
                           heartbeat_ms=args.heartbeat, bitrate=args.bitrate, speed=args.drive_speed)
    try:
        robot.start()
    except CanOpenError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"simulated drives {', '.join(map(str, args.nodes))} on {args.interface}:{args.channel}; Ctrl-C stops")
    start = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            time.sleep(args.status or 0.2)
            if args.status:
                for d in robot:
                    print(d.describe())
    except KeyboardInterrupt:
        pass
    finally:
        robot.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
