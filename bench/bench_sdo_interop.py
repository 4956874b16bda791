"""Interoperability with PyPI canopen 2.4.1, both ways, on one python-can virtual bus.

    .venv/bin/python bench/bench_sdo_interop.py            # about a minute; exit 1 on any failure

* PyPI client -> our SimulatedDrive (node 1): SDO download and upload of the DOMAIN 0x2000 for
  sizes 0 ... 4096 B (every size 0 ... 70 and the protocol boundaries up to 4096), expedited /
  segmented and block (``sdo.open(..., block_transfer=True)``, with the 0-byte block download
  PyPI sends as initiate + end), aborts (missing object, read-only object), NMT with the
  heartbeat PyPI waits for, node guarding by PyPI's ``start_node_guarding`` (every remote frame
  answered, toggle alternating, the state PyPI reads is the drive's), EMCY received by PyPI's
  consumer, a PDO remap read back by PyPI; LSS by PyPI's ``LssMaster`` against our simulated
  LSS slave (an unconfigured drive, node-ID 255): fast scan, inquire identity and node-ID,
  configure node-ID / bit timing, store, switch to waiting (the slave boots with the new id),
  switch selective.
* our CanOpenServer -> PyPI LocalNode (node 2, object dictionary from our drive.eds parsed by
  PyPI): the same sizes, expedited/segmented; block upload (PyPI's server has no block
  transfer: ours must fall back to a normal upload); block download (must end in a clean
  abort 0x05040001 from PyPI); aborts.  PyPI's server refuses to upload an empty object (abort
  0x08000024 "no data available"): for 0 B that abort is the expected answer.  NMT and
  heartbeat consumer: our NMT master starts / stops PyPI's node, which reports by heartbeat
  (1017h written by our SDO client), and notices when the heartbeat stops.
* LSS, ours on the same kind of slave, checked against PyPI: PyPI 2.4.1 has no LSS slave (nor
  a node-guarding responder), so our LssMaster runs the same services on a second
  unconfigured drive and on the slave PyPI scanned, and must find what PyPI found; our
  ``guard()`` of PyPI's node must end in a clean time-out.

PyPI canopen is loaded from bench/.vendor/ as bench_sdo_compare.py does (never the venv).
Every check prints one line only when it fails; the summary gives passed/total per group.
"""
from __future__ import annotations

import importlib.util
import os
import struct
import sys
import time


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
    from canopen import CanOpenServer, CanOpenTimeoutError, SdoAbortError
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

        def pypi_guarding():
            seen = {"rtr": 0, "answers": []}

            def count(frame):
                if frame.can_id == 0x701 and frame.direction == "rx":
                    if frame.rtr:
                        seen["rtr"] += 1
                    elif frame.data:
                        seen["answers"].append(frame.data[0])
            server.add_listener(count)
            try:
                node.nmt.state = "OPERATIONAL"
                server.wait_state(1, "operational", timeout=5)   # (may guard by itself: not counted)
                time.sleep(0.1)
                seen["rtr"], seen["answers"] = 0, []
                node.nmt.start_node_guarding(0.02)
                deadline = time.monotonic() + 10
                while len(seen["answers"]) < 20 and time.monotonic() < deadline:
                    time.sleep(0.01)
                node.nmt.stop_node_guarding()
                time.sleep(0.1)                       # the last answer arrives
            finally:
                server.remove_listener(count)
            answers = seen["answers"]
            toggles = [a >> 7 for a in answers]
            state = node.nmt.state
            node.nmt.state = "PRE-OPERATIONAL"
            check("PyPI -> ours: node guarding", len(answers) >= 20 and seen["rtr"] == len(answers),
                  f"{seen['rtr']} remote frames, {len(answers)} answers")
            check("PyPI -> ours: node guarding", all(t != u for t, u in zip(toggles, toggles[1:])),
                  f"toggle bits {toggles}")
            check("PyPI -> ours: node guarding", all(a & 0x7F == 0x05 for a in answers) and state == "OPERATIONAL",
                  f"states {[hex(a & 0x7F) for a in answers]}, PyPI read {state}")
            return True
        attempt("PyPI -> ours: node guarding", "ran", pypi_guarding)

        # ------------------------------------------------------------ LSS: PyPI master -> our slave
        lss_mod = sys.modules["pypi_canopen.lss"]
        lss = network.lss
        lss.RESPONSE_TIMEOUT = 0.2
        slave = SimulatedDrive(0xFF, "virtual", channel, time_mode="manual", heartbeat_ms=0, serial=0x5A5A0001)
        slave.start()
        ident = slave.identity()
        try:
            found = lss.fast_scan()
            check("PyPI -> ours: LSS", found[0] and tuple(found[1]) == ident, f"fast scan {found} vs {ident}")
            attempt("PyPI -> ours: LSS", "inquire identity", lambda: tuple(lss.inquire_lss_address(cs) for cs in (
                lss_mod.CS_INQUIRE_VENDOR_ID, lss_mod.CS_INQUIRE_PRODUCT_CODE, lss_mod.CS_INQUIRE_REVISION_NUMBER,
                lss_mod.CS_INQUIRE_SERIAL_NUMBER)) == ident)
            attempt("PyPI -> ours: LSS", "inquire node-ID (unconfigured)", lambda: lss.inquire_node_id() == 0xFF)
            # our master on the slave PyPI scanned: back to waiting, then our own fast scan
            lss.send_switch_state_global(lss.WAITING_STATE)
            attempt("ours -> PyPI's result: LSS", "fast scan of the same slave finds what PyPI found",
                    lambda: server.lss_fast_scan(timeout=0.2) == tuple(found[1]))
            time.sleep(0.2)   # two masters on one bus: the scan's last answers reach PyPI's queue too
            attempt("PyPI -> ours: LSS", "configure node-ID 5", lambda: lss.configure_node_id(5) is None)
            attempt("PyPI -> ours: LSS", "configure bit timing 500k", lambda: lss.configure_bit_timing(2) is None
                    and slave.pending_bit_timing == 2)
            attempt("PyPI -> ours: LSS", "store configuration", lambda: lss.store_configuration() is None
                    and slave.stored_config["node_id"] == 5)
            lss.send_switch_state_global(lss.WAITING_STATE)
            attempt("PyPI -> ours: LSS", "boots as node 5", lambda: server.wait_bootup(5, timeout=5) is None
                    and slave.node_id == 5)
            attempt("PyPI -> ours: LSS", "switch selective", lambda: lss.send_switch_state_selective(*ident) is True)
            attempt("PyPI -> ours: LSS", "inquire node-ID 5", lambda: lss.inquire_node_id() == 5)
            lss.send_switch_state_global(lss.WAITING_STATE)
        finally:
            slave.stop()
        slave = SimulatedDrive(0xFF, "virtual", channel, time_mode="manual", heartbeat_ms=0, serial=0x5A5A0002)
        slave.start()
        ident = slave.identity()
        try:
            attempt("ours -> ours (as PyPI): LSS", "fast scan", lambda: server.lss_fast_scan(timeout=0.2) == ident)
            attempt("ours -> ours (as PyPI): LSS", "inquire identity", lambda: server.lss_inquire_identity() == ident)
            attempt("ours -> ours (as PyPI): LSS", "inquire node-ID", lambda: server.lss_inquire_node_id() == 0xFF)
            attempt("ours -> ours (as PyPI): LSS", "configure node-ID 6", lambda: server.lss_set_node_id(6) is None)
            attempt("ours -> ours (as PyPI): LSS", "store", lambda: server.lss_store() is None
                    and slave.stored_config["node_id"] == 6)
            server.lss_switch_global("waiting")
            attempt("ours -> ours (as PyPI): LSS", "boots as node 6", lambda: server.wait_bootup(6, timeout=5) is None)
            attempt("ours -> ours (as PyPI): LSS", "switch selective + inquire",
                    lambda: server.lss_switch_selective(*ident) is None and server.lss_inquire_node_id() == 6)
            server.lss_switch_global("waiting")
        finally:
            slave.stop()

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

        def ours_heartbeat():
            server.sdo_write(2, 0x1017, 0, struct.pack("<H", 20))     # PyPI's node: heartbeat 20 ms
            server.nmt_start(2)
            server.wait_state(2, "operational", timeout=5)
            server.nmt_pre_operational(2)
            server.wait_state(2, "pre-operational", timeout=5)
            ok = server.heartbeat_age(2) is not None and local.nmt.state == "PRE-OPERATIONAL"
            server.sdo_write(2, 0x1017, 0, struct.pack("<H", 0))      # heartbeat off: the consumer notices
            deadline = time.monotonic() + 10
            while 2 not in server.lost_nodes(0.2) and time.monotonic() < deadline:
                time.sleep(0.01)
            return ok and 2 in server.lost_nodes(0.2)
        attempt("ours -> PyPI: NMT/heartbeat", "start, pre-operational, heartbeat lost", ours_heartbeat)

        def ours_guard_times_out():
            try:
                server.guard(2, timeout=0.2)
            except CanOpenTimeoutError:
                return True
            return False
        attempt("ours -> PyPI: node guarding (PyPI has no responder)", "clean time-out", ours_guard_times_out)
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
