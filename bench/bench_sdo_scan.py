"""scan(): our CanOpenServer.scan() vs PyPI canopen's NodeScanner, 3 simulated drives, side by side.

Three SimulatedDrives (nodes 2, 40, 100) answer on one python-can ``virtual`` channel.  Both
clients ask all 127 node ids for 1000h.  Ours: ``server.scan(timeout=T)`` returns when every
node has answered or T s after the requests, so it always waits T on a bus with fewer than 127
nodes.  PyPI's ``NodeScanner.search()`` only sends; the caller then waits: measured here as
"search(), then wait T" (the same listening window as ours) and, as a lower bound nobody can
use without knowing the answer, "search(), then wait until the 3 drives are in scanner.nodes".
Rounds A, B, A, B ...; medians, ratio = PyPI's time / ours (> 0.5: ours within 2x of PyPI's).
PyPI canopen is loaded from bench/.vendor/ as bench_sdo_compare.py does (never the venv).

    .venv/bin/python bench/bench_sdo_scan.py                 # 7 rounds, T = 0.2 s
    .venv/bin/python bench/bench_sdo_scan.py --rounds 11 --window 0.3 --json bench/out/scan.json
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
NODES = (2, 40, 100)


def _compare_module():
    spec = importlib.util.spec_from_file_location("bench_sdo_compare", os.path.join(HERE, "bench_sdo_compare.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--window", type=float, default=0.2, help="listening window T in seconds (default 0.2)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    cmp = _compare_module()
    cmp.ensure_vendor(cmp.PYPI_SPEC)
    pypi = cmp.load_pypi_canopen()
    sys.path.insert(0, REPO)
    from canopen import CanOpenServer
    from canopen.devices import SimulatedRobot

    channel = f"bench-scan-{os.getpid()}"
    robot = SimulatedRobot(NODES, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    server = CanOpenServer(sdo_timeout=1.0)
    network = pypi.Network()
    ours, theirs_window, theirs_found = [], [], []
    try:
        server.open("virtual", channel)
        network.connect(interface="virtual", channel=channel)
        robot.start()
        for n in NODES:
            server.wait_bootup(n, timeout=5)
        scanner = network.scanner
        for _ in range(args.rounds):
            t0 = time.perf_counter()
            found = server.scan(timeout=args.window)
            ours.append(time.perf_counter() - t0)
            assert found == list(NODES), f"ours found {found}"
            time.sleep(0.05)

            scanner.reset()
            t0 = time.perf_counter()
            scanner.search()
            end = time.monotonic() + 5
            while not set(NODES) <= set(scanner.nodes) and time.monotonic() < end:
                time.sleep(0.001)
            theirs_found.append(time.perf_counter() - t0)
            time.sleep(max(0.0, args.window - theirs_found[-1]))
            theirs_window.append(time.perf_counter() - t0)
            assert sorted(scanner.nodes) == list(NODES), f"PyPI found {scanner.nodes}"
            time.sleep(0.05)
    finally:
        network.disconnect()
        server.close()
        robot.stop()
    med = statistics.median
    out = {"rounds": args.rounds, "window_s": args.window, "nodes": list(NODES),
           "ours_scan_s": round(med(ours), 4), "pypi_search_plus_window_s": round(med(theirs_window), 4),
           "pypi_search_until_found_s": round(med(theirs_found), 4),
           "ratio_pypi_window_over_ours": round(med(w / o for w, o in zip(theirs_window, ours)), 3),
           "ratio_pypi_found_over_ours": round(med(f / o for f, o in zip(theirs_found, ours)), 3)}
    print(f"scan of 127 node ids, drives {list(NODES)}, window {args.window} s, {args.rounds} rounds (medians):")
    print(f"  ours   scan(timeout={args.window})              {out['ours_scan_s'] * 1000:8.1f} ms")
    print(f"  PyPI   search() + wait {args.window} s             {out['pypi_search_plus_window_s'] * 1000:8.1f} ms"
          f"   ratio PyPI/ours {out['ratio_pypi_window_over_ours']}")
    print(f"  PyPI   search() until the 3 are found   {out['pypi_search_until_found_s'] * 1000:8.1f} ms"
          f"   ratio PyPI/ours {out['ratio_pypi_found_over_ours']}")
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
