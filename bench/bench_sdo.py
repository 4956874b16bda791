"""SDO round trips per second over python-can's virtual bus.

A CanOpenServer talks to one SimulatedDrive (both in this process, each with its own
receiver thread).  Reported: expedited upload/download round trips per second, and 1 KiB
domain transfers per second with the segmented and the block protocol.

    .venv/bin/python bench/bench_sdo.py                  # 1 s per case
    .venv/bin/python bench/bench_sdo.py --seconds 3 --json bench/sdo.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import struct
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from canopen import CanOpenServer  # noqa: E402
from canopen.devices import SimulatedDrive  # noqa: E402

KIB = bytes((i * 7) & 0xFF for i in range(1024))


def measure(fn, seconds: float) -> tuple[int, float]:
    fn()   # warm up
    n = 0
    start = time.perf_counter()
    deadline = start + seconds
    while time.perf_counter() < deadline:
        fn()
        n += 1
    return n, time.perf_counter() - start


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="time per case (default 1 s)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)

    channel = f"bench-sdo-{os.getpid()}"
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    server = CanOpenServer(sdo_timeout=2.0)
    server.open("virtual", channel, bitrate=1_000_000)
    drive.start()
    cases = {
        "expedited upload (u16 0x6041)": (lambda: server.sdo_read(1, 0x6041, 0), 2),
        "expedited download (i32 0x607A)": (lambda: server.sdo_write(1, 0x607A, 0, struct.pack("<i", 1234)), 2),
        "segmented upload 1 KiB (0x2000)": (lambda: server.sdo_read(1, 0x2000, 0), 2 + 2 * 147),
        "segmented download 1 KiB (0x2000)": (lambda: server.sdo_write(1, 0x2000, 0, KIB), 2 + 2 * 147),
        "block upload 1 KiB (0x2000)": (lambda: server.sdo_block_read(1, 0x2000, 0), 2 + 147 + 2 + 2 + 1),
        "block download 1 KiB (0x2000)": (lambda: server.sdo_block_write(1, 0x2000, 0, KIB), 2 + 147 + 2 + 2),
    }
    results = {}
    try:
        assert server.sdo_read(1, 0x2000, 0) == bytes(range(256)) * 4
        print(f"SDO over the python-can virtual bus, {args.seconds:g} s per case "
              f"(Python {platform.python_version()}, {os.cpu_count()} CPUs)")
        print(f"{'case':38s} {'transfers/s':>12s} {'ms each':>9s} {'frames/s':>10s}")
        for name, (fn, frames) in cases.items():
            n, elapsed = measure(fn, args.seconds)
            rate = n / elapsed
            results[name] = {"transfers": n, "seconds": round(elapsed, 3), "per_second": round(rate, 1),
                             "ms_each": round(1000 / rate, 3), "frames_per_transfer": frames,
                             "frames_per_second": round(rate * frames)}
            print(f"{name:38s} {rate:12.1f} {1000 / rate:9.3f} {rate * frames:10.0f}")
        assert server.sdo_read(1, 0x2000, 0) == KIB
    finally:
        server.close()
        drive.stop()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"bench": "sdo", "seconds_per_case": args.seconds, "results": results}, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
