"""Interoperability with PyPI canopen 2.4.1, both ways, on one python-can virtual bus.

    .venv/bin/python bench/bench_sdo_interop.py            # about a minute; exit 1 on any failure

* PyPI client -> our SimulatedDrive (node 1): SDO download and upload of the DOMAIN 0x2000 for
  sizes 0 ... 4096 B (every size 0 ... 70 and the protocol boundaries up to 4096), expedited /
  segmented and block (``sdo.open(..., block_transfer=True)``, with the 0-byte block download
  PyPI sends as initiate + end), aborts (missing object, read-only object), NMT with the
  heartbeat PyPI waits for, EMCY received by PyPI's consumer, a PDO remap read back by PyPI.
* our CanOpenServer -> PyPI LocalNode (node 2, object dictionary from our drive.eds parsed by
  PyPI): the same sizes, expedited/segmented; block upload (PyPI's server has no block
  transfer: ours must fall back to a normal upload); block download (must end in a clean
  abort 0x05040001 from PyPI); aborts.  PyPI's server refuses to upload an empty object (abort
  0x08000024 "no data available"): for 0 B that abort is the expected answer.

PyPI canopen is loaded from bench/.vendor/ as bench_sdo_compare.py does (never the venv).
Every check prints one line only when it fails; the summary gives passed/total per group.
"""
from __future__ import annotations

import importlib.util
import os
import struct
import sys


HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
SIZES = sorted(set(list(range(0, 71)) + [126, 127, 128, 255, 256, 511, 512, 889, 890, 891, 1023, 1024, 1025,
                                         2047, 2048, 4095, 4096]))


def _compare_module():
    spec = importlib.util.spec_from_file_location("bench_sdo_compare", os.path.join(HERE, "bench_sdo_compare.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def payload(n: int, seed: int) -> bytes:
    return bytes((i * 37 + seed * 11 + 5) & 0xFF for i in range(n))


def main() -> int:
    cmp = _compare_module()
    cmp.ensure_vendor(cmp.PYPI_SPEC)
    pypi = cmp.load_pypi_canopen()
    cmp.watchdog(600)
    sys.path.insert(0, REPO)
    from canopen import CanOpenServer, SdoAbortError
    from canopen.devices import SimulatedDrive

    eds = os.path.join(REPO, "canopen", "devices", "drive.eds")
    channel = f"bench-interop-{os.getpid()}"
    results: dict[str, list[bool]] = {}

    def check(group, ok, what):
        results.setdefault(group, []).append(bool(ok))
        if not ok:
            print(f"FAIL {group}: {what}", flush=True)

    def attempt(group, what, fn):
        try:
            check(group, fn(), what)
        except Exception as exc:  # a failure is a line in the report, not the end of the run
            check(group, False, f"{what}: {type(exc).__name__}: {exc}")

    server = CanOpenServer(sdo_timeout=2.0)
    server.open("virtual", channel)
    network = pypi.Network()
    network.connect(interface="virtual", channel=channel)
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    drive.start()
    server.wait_bootup(1, timeout=5)
    eds_mod = sys.modules["pypi_canopen.objectdictionary.eds"]
    node = network.add_node(1, eds_mod.import_eds(eds, 1))
    node.sdo.RESPONSE_TIMEOUT = 2.0
    local = pypi.LocalNode(2, eds_mod.import_eds(eds, 2))
    network.add_node(local)
    try:
        # ------------------------------------------------------------ PyPI client -> our drive
        sdo = node.sdo
        for n in SIZES:
            data = payload(n, 1)

            def seg_down_up():
                sdo.download(0x2000, 0, data)
                return drive.od.get(0x2000).value == data and sdo.upload(0x2000, 0) == data
            attempt("PyPI -> ours: expedited/segmented", f"{n} B", seg_down_up)

            def block_down_up():
                with sdo.open(0x2000, 0, "wb", size=n, block_transfer=True) as fh:
                    fh.write(data)
                with sdo.open(0x2000, 0, "rb", block_transfer=True) as fh:
                    back = fh.read()
                return drive.od.get(0x2000).value == data and back == data
            attempt("PyPI -> ours: block", f"{n} B", block_down_up)

        def abort_code(fn):
            try:
                fn()
            except pypi.SdoAbortedError as e:
                return e.code
            return None
        check("PyPI -> ours: aborts", abort_code(lambda: sdo.upload(0x5555, 0)) == 0x06020000, "missing object")
        check("PyPI -> ours: aborts", abort_code(lambda: sdo.download(0x1000, 0, b"\0\0\0\0")) == 0x06010002,
              "read-only object")
        check("PyPI -> ours: aborts", abort_code(lambda: sdo.upload(0x1018, 9)) == 0x06090011, "missing sub-index")

        def nmt_heartbeat():
            sdo.download(0x1017, 0, struct.pack("<H", 50))        # producer heartbeat 50 ms
            node.nmt.state = "OPERATIONAL"
            node.nmt.wait_for_heartbeat(timeout=2)
            ok = node.nmt.state == "OPERATIONAL"
            node.nmt.state = "PRE-OPERATIONAL"
            node.nmt.wait_for_heartbeat(timeout=2)
            ok = ok and node.nmt.state == "PRE-OPERATIONAL"
            sdo.download(0x1017, 0, struct.pack("<H", 0))
            return ok
        attempt("PyPI -> ours: NMT/heartbeat", "state by heartbeat", nmt_heartbeat)

        def emcy():
            node.emcy.reset()
            drive.inject_fault(0x4310)
            e = node.emcy.wait(0x4310, timeout=2)
            drive.od.get(0x6040).value = 0
            return e is not None and e.code == 0x4310
        attempt("PyPI -> ours: EMCY", "fault 0x4310", emcy)

        def pdo_remap():
            node.tpdo.read()
            tp = node.tpdo[4]
            tp.clear()
            tp.add_variable(0x6064, 0)
            tp.add_variable(0x6061, 0)
            tp.trans_type = 1
            tp.enabled = True
            tp.save()
            back = server.read_pdo(1, "tpdo", 4)
            return [(o.index, o.subindex, o.bits) for o in back.objects] == [(0x6064, 0, 32), (0x6061, 0, 8)] \
                and back.transmission_type == 1 and back.enabled
        attempt("PyPI -> ours: PDO remap", "TPDO4 mapped by PyPI, read by ours", pdo_remap)

        # ------------------------------------------------------------ our client -> PyPI LocalNode
        for n in SIZES:
            data = payload(n, 2)

            def ours_down_up():
                server.sdo_write(2, 0x2000, 0, data)
                if n == 0:   # PyPI's SDO server answers an empty object with abort 0x08000024 (no data)
                    try:
                        server.sdo_read(2, 0x2000, 0)
                    except SdoAbortError as e:
                        return e.code == 0x08000024 and local.data_store[0x2000][0] == b""
                    return False
                return server.sdo_read(2, 0x2000, 0) == data
            attempt("ours -> PyPI: expedited/segmented", f"{n} B", ours_down_up)

            def ours_block_up():
                server.sdo_write(2, 0x2000, 0, data)
                if n == 0:   # as above: PyPI refuses to upload an empty object
                    try:
                        server.sdo_block_read(2, 0x2000, 0)
                    except SdoAbortError as e:
                        return e.code == 0x08000024
                    return False
                return server.sdo_block_read(2, 0x2000, 0) == data      # PyPI has no block: fallback
            attempt("ours -> PyPI: block upload (fallback)", f"{n} B", ours_block_up)

        def ours_block_down():
            try:
                server.sdo_block_write(2, 0x2000, 0, payload(100, 3))
            except SdoAbortError as e:
                return e.code == 0x05040001 and not e.sent_by_client
            return False
        attempt("ours -> PyPI: block download refused cleanly", "100 B", ours_block_down)
        attempt("ours -> PyPI: block download refused cleanly", "then a normal transfer works",
                lambda: server.sdo_read(2, 0x1000, 0) == struct.pack("<I", 0x00020192))

        def ours_abort(index, sub, code):
            try:
                server.sdo_read(2, index, sub)
            except SdoAbortError as e:
                return e.code == code
            return False
        attempt("ours -> PyPI: aborts", "missing object", lambda: ours_abort(0x5555, 0, 0x06020000))
    finally:
        network.disconnect()
        drive.stop()
        server.close()

    total_ok = total = 0
    print(f"interop with {cmp.PYPI_SPEC}, sizes {SIZES[0]} ... {SIZES[-1]} B ({len(SIZES)} sizes):")
    for group, oks in results.items():
        total_ok += sum(oks)
        total += len(oks)
        print(f"  {group:48s} {sum(oks):4d} / {len(oks):4d}")
    print(f"  {'all':48s} {total_ok:4d} / {total:4d}  ({100.0 * total_ok / total:.1f} %)")
    return 0 if total_ok == total else 1


if __name__ == "__main__":
    sys.exit(main())
