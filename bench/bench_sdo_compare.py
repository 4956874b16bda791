"""Our SDO client vs PyPI's `canopen` library, against the same simulated drive, side by side.

One SimulatedDrive (ours, node 1) sits on one python-can ``virtual`` channel in this process.
Two clients are on that channel at the same time: our ``canopen.CanOpenServer`` and the
reference library from PyPI (christiansandberg/canopen, ``canopen.Network`` + ``RemoteNode``).
Each case is measured in rounds A, B, A, B, ... (``--seconds`` per slot); the table shows the
median rate of each client and the ratio ours/theirs (> 1: ours is faster), taken as the median
of the per-round ratios (A and B of one round see the same machine load).  Frames per transfer
are counted by an extra listener on the bus, once per client and case.  Every transfer's
result is checked (uploaded bytes must equal what was written).

Our package is also called ``canopen``, so the PyPI library is NEVER installed into the venv:
on first run this script installs it with ``pip install --no-deps --target bench/.vendor/pypi-canopen``
(it uses the venv's python-can, so both clients share one virtual bus), imports it with only that
folder in front of sys.path, and renames its modules to ``pypi_canopen.*`` before importing ours.

    .venv/bin/python bench/bench_sdo_compare.py                     # 5 rounds x 0.4 s per client and case
    .venv/bin/python bench/bench_sdo_compare.py --rounds 7 --seconds 1 --json bench/out/sdo_compare.json
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import queue
import statistics
import struct
import subprocess
import sys
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
VENDOR = os.path.join(HERE, ".vendor", "pypi-canopen")
PYPI_SPEC = "canopen==2.4.1"
TIMEOUT = 2.0          # seconds per SDO request/response step, both clients
KIB = bytes((i * 7) & 0xFF for i in range(1024))
KIB2 = bytes((i * 13 + 5) & 0xFF for i in range(1024))

import can  # noqa: E402  (the venv's python-can: one module, so one set of virtual channels)


# ---------------------------------------------------------------------------- loading PyPI canopen
def ensure_vendor(spec: str) -> None:
    if os.path.isfile(os.path.join(VENDOR, "canopen", "__init__.py")):
        return
    cmd = [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", VENDOR, spec]
    print("installing the PyPI library for this benchmark only:", " ".join(cmd), flush=True)
    try:
        subprocess.run(cmd, check=True, timeout=300)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        raise SystemExit(f"bench_sdo_compare: could not install {spec} into {VENDOR}: {exc}")


def load_pypi_canopen():
    """Import PyPI's canopen from VENDOR and rename it to ``pypi_canopen`` in sys.modules."""
    if any(n == "canopen" or n.startswith("canopen.") for n in sys.modules):
        raise RuntimeError("our canopen was imported before the PyPI one; cannot load both")
    saved_path, saved_meta = list(sys.path), list(sys.meta_path)
    repo_dirs = {os.path.realpath(p) for p in ("", ".", REPO, HERE)}
    sys.path[:] = [VENDOR] + [p for p in saved_path if os.path.realpath(p or ".") not in repo_dirs]
    # the editable install of our package is a meta-path finder: take it out while importing
    sys.meta_path[:] = [f for f in saved_meta if "editable" not in repr(f).lower()]
    try:
        importlib.invalidate_caches()
        mod = importlib.import_module("canopen")
        # import everything the library would otherwise import lazily (import_od -> eds/epf)
        for sub in ("network", "sdo", "sdo.client", "objectdictionary", "objectdictionary.eds",
                    "objectdictionary.epf", "node", "node.remote"):
            importlib.import_module("canopen." + sub)
        if not os.path.realpath(mod.__file__).startswith(os.path.realpath(VENDOR)):
            raise RuntimeError(f"imported the wrong canopen: {mod.__file__}")
    finally:
        sys.path[:], sys.meta_path[:] = saved_path, saved_meta
    for name in [n for n in sys.modules if n == "canopen" or n.startswith("canopen.")]:
        sys.modules["pypi_" + name] = sys.modules.pop(name)
    importlib.invalidate_caches()
    return sys.modules["pypi_canopen"]


def vendor_modules_under_canopen() -> list[str]:
    """Names ``canopen.*`` in sys.modules that point into VENDOR (a lazy import that leaked)."""
    vend = os.path.realpath(VENDOR)
    return [n for n, m in list(sys.modules.items())
            if (n == "canopen" or n.startswith("canopen."))
            and os.path.realpath(getattr(m, "__file__", "") or "").startswith(vend)]


# ---------------------------------------------------------------------------- measuring
def quiesce(channel, pypi_sdo, limit: float = 2.0) -> None:
    """Wait until every receiver on the virtual channel has taken all its frames, then drop
    responses the PyPI client queued while ours was talking (both clients hear all 0x581 frames;
    without this a late frame of one client's transfer would be read by the other)."""
    from can.interfaces import virtual
    deadline = time.monotonic() + limit
    quiet = 0
    while quiet < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
        with virtual.channels_lock:
            queues = list(virtual.channels.get(channel, []))
        quiet = quiet + 1 if all(q.empty() for q in queues) else 0
    pypi_sdo.responses = queue.Queue()


def count_frames(channel, pypi_sdo, fn) -> int:
    """Frames on the bus (requests + responses) for one call of fn, seen by an extra listener."""
    spy = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        quiesce(channel, pypi_sdo)
        fn()
        time.sleep(0.05)
        n = 0
        while spy.recv(timeout=0) is not None:
            n += 1
        return n
    finally:
        spy.shutdown()


def measure(fn, seconds: float) -> float:
    fn()   # warm up
    n = 0
    start = time.perf_counter()
    deadline = start + seconds
    while time.perf_counter() < deadline:
        fn()
        n += 1
    return n / (time.perf_counter() - start)


def checked(fn, expected):
    def run():
        got = fn()
        if expected is not None and got != expected:
            raise AssertionError(f"wrong data: {bytes(got)[:16]!r}... != {expected[:16]!r}...")
    return run


def watchdog(limit: float) -> None:
    def fire():
        print(f"\nbench_sdo_compare: gave up after {limit:.0f} s (something hung)", file=sys.stderr, flush=True)
        os._exit(3)
    t = threading.Timer(limit, fire)
    t.daemon = True
    t.start()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=0.4, help="time per client per round (default 0.4 s)")
    ap.add_argument("--rounds", type=int, default=5, help="rounds A,B per case; medians reported (default 5)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    ap.add_argument("--pypi", default=PYPI_SPEC, help=f"pip spec installed on first run (default {PYPI_SPEC})")
    args = ap.parse_args(argv)
    if args.seconds <= 0 or args.rounds < 1:
        ap.error("--seconds must be > 0 and --rounds >= 1")

    ensure_vendor(args.pypi)
    pypi = load_pypi_canopen()
    sys.path.insert(0, REPO)
    from canopen import CanOpenServer            # ours
    from canopen.devices import SimulatedDrive
    import canopen as ours_pkg
    if not os.path.realpath(ours_pkg.__file__).startswith(os.path.realpath(REPO) + os.sep + "canopen"):
        raise SystemExit(f"bench_sdo_compare: our canopen came from {ours_pkg.__file__}")
    eds_path = os.path.join(REPO, "canopen", "devices", "drive.eds")

    n_cases = 6
    watchdog(60 + n_cases * args.rounds * 2 * (args.seconds + 3 * TIMEOUT))

    channel = f"bench-sdo-compare-{os.getpid()}"
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    server = CanOpenServer(sdo_timeout=TIMEOUT)
    network = pypi.Network()
    results = {}
    try:
        drive.start()
        server.open("virtual", channel, bitrate=1_000_000)
        network.connect(interface="virtual", channel=channel)
        od = pypi.objectdictionary.eds.import_eds(eds_path, 1)   # our shipped EDS, parsed by their parser
        node = network.add_node(1, od)
        node.sdo.RESPONSE_TIMEOUT = TIMEOUT
        sdo = node.sdo

        # honesty checks: each client reads what the other wrote, through the same drive
        q = lambda: quiesce(channel, sdo)  # noqa: E731
        server.sdo_write(1, 0x2000, 0, KIB); q()
        assert sdo.upload(0x2000, 0) == KIB, "PyPI upload of what ours wrote"
        sdo.download(0x2000, 0, KIB2); q()
        assert server.sdo_read(1, 0x2000, 0) == KIB2, "our upload of what PyPI wrote"
        q()
        with sdo.open(0x2000, 0, "wb", size=len(KIB), block_transfer=True) as fh:
            fh.write(KIB)
        q()
        assert server.sdo_block_read(1, 0x2000, 0) == KIB, "our block upload of PyPI's block download"
        server.sdo_block_write(1, 0x2000, 0, KIB2); q()
        with sdo.open(0x2000, 0, "rb", block_transfer=True) as fh:
            assert fh.read() == KIB2, "PyPI block upload of our block download"
        q()
        status = server.sdo_read(1, 0x6041, 0); q()
        assert sdo.upload(0x6041, 0) == status and len(status) == 2
        q()
        server.sdo_write(1, 0x2000, 0, KIB)          # content for the upload cases

        def pypi_block_read():
            with sdo.open(0x2000, 0, "rb", block_transfer=True) as fh:
                return fh.read()

        def pypi_block_write():
            with sdo.open(0x2000, 0, "wb", size=len(KIB), block_transfer=True) as fh:
                fh.write(KIB)

        pos = struct.pack("<i", 1234)
        cases = [  # name, ours, theirs, expected upload result (None for downloads)
            ("expedited upload (u16 0x6041)", lambda: server.sdo_read(1, 0x6041, 0),
             lambda: sdo.upload(0x6041, 0), status),
            ("expedited download (i32 0x607A)", lambda: server.sdo_write(1, 0x607A, 0, pos),
             lambda: sdo.download(0x607A, 0, pos), None),
            ("segmented upload 1 KiB (0x2000)", lambda: server.sdo_read(1, 0x2000, 0),
             lambda: sdo.upload(0x2000, 0), KIB),
            ("segmented download 1 KiB (0x2000)", lambda: server.sdo_write(1, 0x2000, 0, KIB),
             lambda: sdo.download(0x2000, 0, KIB), None),
            ("block upload 1 KiB (0x2000)", lambda: server.sdo_block_read(1, 0x2000, 0),
             pypi_block_read, KIB),
            ("block download 1 KiB (0x2000)", lambda: server.sdo_block_write(1, 0x2000, 0, KIB),
             pypi_block_write, None),
        ]
        assert len(cases) == n_cases
        print(f"SDO over one python-can virtual bus: ours (CanOpenServer) vs PyPI canopen "
              f"{getattr(pypi, '__version__', '?')}, same SimulatedDrive, time-out {TIMEOUT:g} s both")
        print(f"{args.rounds} rounds x {args.seconds:g} s per client, alternating A,B; medians; "
              f"ratio = median of per-round ratios "
              f"(Python {platform.python_version()}, python-can {can.__version__}, {os.cpu_count()} CPUs)")
        print(f"{'case':36s} {'ours /s':>9s} {'PyPI /s':>9s} {'ours/PyPI':>10s} {'frames ours/PyPI':>17s}")
        for name, ours_fn, theirs_fn, expected in cases:
            a, b = checked(ours_fn, expected), checked(theirs_fn, expected)
            frames = (count_frames(channel, sdo, a), count_frames(channel, sdo, b))
            ours_rates, theirs_rates = [], []
            for _ in range(args.rounds):
                quiesce(channel, sdo)
                ours_rates.append(measure(a, args.seconds))
                quiesce(channel, sdo)
                theirs_rates.append(measure(b, args.seconds))
            mo, mt = statistics.median(ours_rates), statistics.median(theirs_rates)
            # the machine's state changes between rounds (it is shared; both clients' rates jump
            # together), so the ratio is the median of the per-round ratios of adjacent A,B slots
            ratio = statistics.median(o / t for o, t in zip(ours_rates, theirs_rates))
            results[name] = {"ours_per_s": round(mo, 1), "pypi_per_s": round(mt, 1), "ratio": round(ratio, 2),
                             "ratio_of_medians": round(mo / mt, 2),
                             "frames_per_transfer_ours": frames[0], "frames_per_transfer_pypi": frames[1],
                             "ours_rounds": [round(r, 1) for r in ours_rates],
                             "pypi_rounds": [round(r, 1) for r in theirs_rates]}
            print(f"{name:36s} {mo:9.1f} {mt:9.1f} {ratio:9.2f}x {frames[0]:>8d}/{frames[1]:<8d}", flush=True)
        q()
        assert server.sdo_read(1, 0x2000, 0) == KIB, "our final read-back"
        q()
        assert sdo.upload(0x2000, 0) == KIB, "PyPI final read-back"
        leaked = vendor_modules_under_canopen()
        if leaked:
            raise SystemExit(f"bench_sdo_compare: PyPI modules re-imported as {leaked}")
    finally:
        try:
            network.disconnect()
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
        server.close()
        drive.stop()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"bench": "sdo_compare", "pypi": getattr(pypi, "__version__", "?"),
                       "seconds_per_slot": args.seconds, "rounds": args.rounds,
                       "timeout_s": TIMEOUT, "results": results}, fh, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
