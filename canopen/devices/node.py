"""A simulated CiA 301 slave on any python-can bus.

:class:`SimulatedNode` answers NMT, SDO (expedited, segmented and block transfer) over its
object dictionary, produces boot-up and heartbeat, answers node guarding, runs RPDO/TPDO
mapped from its object dictionary (SYNC-triggered or event-driven), produces EMCY and is an
LSS slave.  :class:`~canopen.devices.drive.SimulatedDrive` adds the CiA 402 drive on top.
"""
from __future__ import annotations

import logging
import struct
import threading

import can

from .. import datatypes as dt
from .. import lss as _lss
from .. import sdo as _sdo
from ..pdo import DUMMY_INDICES, field_raw, field_value, mapping_bits, pack_bits, unpack_bits
from ..errors import BusError
from ..messages import COB_HEARTBEAT, COB_LSS_MASTER, COB_LSS_SLAVE, COB_NMT, COB_TIME, CanMessage
from ..nmt import NmtCommand, NodeState
from ..od import ObjectDictionary, Variable
from .. import clock

log = logging.getLogger(__name__)

UNCONFIGURED = 0xFF


class SdoAbort(Exception):
    """Raised inside the simulated SDO server to answer with an abort code."""

    def __init__(self, code: int):
        super().__init__(f"0x{code:08X} {_sdo.abort_meaning(code)}")
        self.code = code


def add_cia301_objects(od: ObjectDictionary, *, device_type: int, name: str, vendor: int, product: int,
                       revision: int, serial: int, heartbeat_ms: int) -> None:
    """The communication profile area every simulated node has."""
    U8, U16, U32 = dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32
    od.add_var(0x1000, "Device type", U32, "ro", device_type)
    od.add_var(0x1001, "Error register", U8, "ro", 0, pdo=True)
    od.add_record(0x1003, "Pre-defined error field",
                  [(0, "Number of errors", U8, "rw", 0)] + [(i, f"Standard error field {i}", U32, "ro", 0)
                                                            for i in range(1, 9)], object_type=8)
    od.add_var(0x1005, "COB-ID SYNC", U32, "rw", 0x80)
    od.add_var(0x1006, "Communication cycle period", U32, "rw", 10_000)
    od.add_var(0x1008, "Manufacturer device name", dt.VISIBLE_STRING, "const", name)
    od.add_var(0x1009, "Manufacturer hardware version", dt.VISIBLE_STRING, "const", "1.0")
    od.add_var(0x100A, "Manufacturer software version", dt.VISIBLE_STRING, "const", "mrs-sim 1.0")
    od.add_var(0x100C, "Guard time", U16, "rw", 0)
    od.add_var(0x100D, "Life time factor", U8, "rw", 0)
    v = od.add_var(0x1014, "COB-ID EMCY", U32, "rw", 0x80)
    v.node_relative = True
    od.add_var(0x1017, "Producer heartbeat time", U16, "rw", heartbeat_ms)
    od.add_record(0x1018, "Identity object", [
        (1, "Vendor-ID", U32, "ro", vendor), (2, "Product code", U32, "ro", product),
        (3, "Revision number", U32, "ro", revision), (4, "Serial number", U32, "ro", serial)])
    rec = od.add_record(0x1200, "SDO server parameter", [
        (1, "COB-ID client to server", U32, "ro", 0x600), (2, "COB-ID server to client", U32, "ro", 0x580)])
    rec.subs[1].node_relative = rec.subs[2].node_relative = True


def add_pdo_objects(od: ObjectDictionary, rpdo_maps, tpdo_maps, tpdo_types) -> None:
    """RPDO/TPDO communication (1400h/1800h) and mapping (1600h/1A00h) parameters.
    ``*_maps`` are lists of four lists of (index, sub, bits)."""
    U8, U16, U32 = dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32
    for n in range(4):
        rec = od.add_record(0x1400 + n, f"RPDO{n + 1} communication parameter", [
            (1, "COB-ID used by RPDO", U32, "rw", 0x200 + 0x100 * n), (2, "Transmission type", U8, "rw", 255)])
        rec.subs[1].node_relative = True
        entries = [(0, "Number of mapped objects", U8, "rw", len(rpdo_maps[n]))]
        entries += [(i + 1, f"Mapped object {i + 1}", U32, "rw",
                     (m[0] << 16 | m[1] << 8 | m[2]) if i < len(rpdo_maps[n]) else 0)
                    for i, m in enumerate(list(rpdo_maps[n]) + [None] * (8 - len(rpdo_maps[n])))]
        od.add_record(0x1600 + n, f"RPDO{n + 1} mapping parameter", entries)
        rec = od.add_record(0x1800 + n, f"TPDO{n + 1} communication parameter", [
            (1, "COB-ID used by TPDO", U32, "rw", 0x180 + 0x100 * n),
            (2, "Transmission type", U8, "rw", tpdo_types[n]),
            (3, "Inhibit time", U16, "rw", 0), (5, "Event timer", U16, "rw", 0)])
        rec.subs[0].default = rec.subs[0].value = 5
        rec.subs[1].node_relative = True
        entries = [(0, "Number of mapped objects", U8, "rw", len(tpdo_maps[n]))]
        entries += [(i + 1, f"Mapped object {i + 1}", U32, "rw",
                     (m[0] << 16 | m[1] << 8 | m[2]) if i < len(tpdo_maps[n]) else 0)
                    for i, m in enumerate(list(tpdo_maps[n]) + [None] * (8 - len(tpdo_maps[n])))]
        od.add_record(0x1A00 + n, f"TPDO{n + 1} mapping parameter", entries)


class SimulatedNode:
    """A CiA 301 slave that lives on a python-can bus in its own thread.

    ``od`` is the object dictionary (copied); the node binds ``$NODEID`` values to
    ``node_id``.  Pass ``bus=`` to use an existing python-can bus instead of opening one.
    """

    def __init__(self, node_id: int, interface: str = "virtual", channel="robot", *, od: ObjectDictionary,
                 bitrate: int | None = None, bus: can.BusABC | None = None, tick: float = 0.01, **bus_kwargs):
        if not (1 <= node_id <= 127 or node_id == UNCONFIGURED):
            raise ValueError(f"node id must be 1 to 127 (or 255 = LSS unconfigured), got {node_id}")
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self._bus_kwargs = bus_kwargs
        self._bus = bus
        self._owns_bus = bus is None
        self.tick = tick
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.od = od.copy()
        self.node_id = node_id
        self.nmt_state: NodeState | None = None
        self._guard_toggle = 0
        self._sdo = _SdoServer(self)
        # LSS
        self.lss_mode = _lss.MODE_WAITING
        self.pending_node_id = node_id
        self.pending_bit_timing: int | None = None
        self.stored_config: dict = {"node_id": node_id, "bit_timing": None}
        self._lss_selective: list[int] = []
        # PDO
        self._sync_count = 0
        self._rpdo_buffer: dict[int, bytes] = {}
        self._tpdo_last: dict[int, bytes] = {}
        self._tpdo_sync_count: dict[int, int] = {}
        self._tpdo_event_time: dict[int, float] = {}
        self._last_heartbeat = 0.0
        self._last_guard_request = 0.0
        self._life_guarding = False
        self.life_guarding_errors = 0
        self.time_of_day = None
        self.frames_in = 0
        self.frames_out = 0
        self.od.bind_node_id(node_id if node_id != UNCONFIGURED else 0)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "SimulatedNode":
        """Open the bus (unless one was given), start the thread and boot (boot-up message)."""
        if self._thread is not None:
            return self
        if self._bus is None:
            args = dict(self._bus_kwargs)
            if self.bitrate is not None:
                args["bitrate"] = self.bitrate
            try:
                self._bus = can.Bus(interface=self.interface, channel=self.channel, **args)
            except Exception as exc:
                raise BusError(f"simulated node {self.node_id}: cannot open CAN bus "
                               f"{self.interface}:{self.channel}: {exc}") from None
        self._stop.clear()
        with self._lock:
            self._boot()
        self._thread = threading.Thread(target=self._run, name=f"sim-node-{self.node_id}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._bus is not None and self._owns_bus:
            try:
                self._bus.shutdown()
            except Exception:  # pragma: no cover
                pass
            self._bus = None
        self.nmt_state = None

    @property
    def running(self) -> bool:
        return self._thread is not None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------------ bus I/O
    def _send(self, cob_id: int, data: bytes = b"", rtr: bool = False) -> None:
        bus = self._bus
        if bus is None:
            return
        try:
            bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
            self.frames_out += 1
        except Exception as exc:  # a simulated node never dies of a send error
            log.warning("simulated node %s: send failed: %s", self.node_id, exc)

    def _run(self):
        bus = self._bus
        next_tick = clock.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, next_tick - clock.monotonic())
            try:
                msg = bus.recv(timeout=timeout)
            except Exception:
                if self._stop.wait(0.05):
                    break
                continue
            if msg is not None and not msg.is_error_frame and not msg.is_extended_id:
                try:
                    frame = CanMessage.from_can(msg, "rx")
                except Exception:
                    frame = None
                if frame is not None:
                    self.frames_in += 1
                    with self._lock:
                        try:
                            self._handle(frame)
                        except Exception:
                            log.exception("simulated node %s failed on %s", self.node_id, frame)
            now = clock.monotonic()
            if now >= next_tick:
                next_tick = now + self.tick
                with self._lock:
                    try:
                        self._periodic(now)
                    except Exception:
                        log.exception("simulated node %s: periodic task failed", self.node_id)

    # ------------------------------------------------------------------ NMT
    def _boot(self):
        """Initialisation finished: send the boot-up message, enter pre-operational."""
        self._guard_toggle = 0
        self._life_guarding = False
        self._sdo.reset()
        self._rpdo_buffer.clear()
        self._tpdo_last.clear()
        self._tpdo_sync_count.clear()
        if self.node_id == UNCONFIGURED:
            self.nmt_state = None   # an unconfigured LSS slave takes no part in NMT
            return
        self.nmt_state = NodeState.PRE_OPERATIONAL
        self._send(COB_HEARTBEAT + self.node_id, b"\x00")
        self._last_heartbeat = clock.monotonic()

    def _reset_communication(self):
        if self.pending_node_id != self.node_id:
            self.node_id = self.pending_node_id
        self.od.bind_node_id(self.node_id if self.node_id != UNCONFIGURED else 0, (0x1000, 0x1FFF))
        self._boot()

    def _reset_node(self):
        self.pending_node_id = self.stored_config.get("node_id", self.node_id)
        if self.pending_node_id != self.node_id:
            self.node_id = self.pending_node_id
        self.od.bind_node_id(self.node_id if self.node_id != UNCONFIGURED else 0)
        self.on_reset_application()
        self._boot()

    def on_reset_application(self):
        """Hook: the application area was reset (NMT reset node)."""

    def _on_nmt(self, cs: int, target: int):
        if target not in (0, self.node_id) or self.node_id == UNCONFIGURED:
            return
        if cs == NmtCommand.START:
            self.nmt_state = NodeState.OPERATIONAL
        elif cs == NmtCommand.STOP:
            self.nmt_state = NodeState.STOPPED
        elif cs == NmtCommand.PRE_OPERATIONAL:
            self.nmt_state = NodeState.PRE_OPERATIONAL
        elif cs == NmtCommand.RESET_NODE:
            self._reset_node()
        elif cs == NmtCommand.RESET_COMMUNICATION:
            self._reset_communication()
        self.on_nmt_state(self.nmt_state)

    def on_nmt_state(self, state):
        """Hook: the NMT state changed."""

    # ------------------------------------------------------------------ frame handling
    def _handle(self, frame: CanMessage):
        cob = frame.can_id
        if cob == COB_NMT:
            if len(frame.data) == 2:
                self._on_nmt(frame.data[0], frame.data[1])
            return
        if cob == COB_LSS_MASTER:
            if len(frame.data) == 8:
                self._on_lss(frame.data)
            return
        if self.node_id == UNCONFIGURED or self.nmt_state is None:
            return
        nid = self.node_id
        if cob == self.od.get(0x1005).value & 0x7FF and not frame.rtr:
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL):
                self._on_sync(frame.data)
            return
        if cob == COB_HEARTBEAT + nid and frame.rtr:
            self._send(COB_HEARTBEAT + nid, bytes([self._guard_toggle << 7 | int(self.nmt_state)]))
            self._guard_toggle ^= 1
            self._last_guard_request = clock.monotonic()
            self._life_guarding = True
            return
        if cob == 0x600 + nid and not frame.rtr:
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL) and len(frame.data) == 8:
                for resp in self._sdo.handle(frame.data):
                    self._send(0x580 + nid, resp)
            return
        if cob == COB_TIME and len(frame.data) == 6:
            from ..timeobj import decode_time
            self.time_of_day = decode_time(frame.data)
            return
        if self.nmt_state == NodeState.OPERATIONAL and not frame.rtr:
            for n in range(4):
                cobid = self.od.get(0x1400 + n, 1).value
                if not cobid & 0x80000000 and cobid & 0x7FF == cob:
                    self._on_rpdo(n, frame.data)
                    return

    # ------------------------------------------------------------------ periodic work
    def _periodic(self, now: float):
        for resp in self._sdo.check_timeout(now):
            self._send(0x580 + self.node_id, resp)
        if self.nmt_state is None:
            return
        gt, lf = self.od.get(0x100C).value, self.od.get(0x100D).value
        if self._life_guarding and gt and lf and now - self._last_guard_request > gt * lf / 1000.0:
            self._life_guarding = False            # report once, until guarding starts again
            self.life_guarding_errors += 1
            self.emergency(0x8130, 0x10)           # life guard error
        hb = self.od.get(0x1017).value
        if hb and now - self._last_heartbeat >= hb / 1000.0:
            self._last_heartbeat = now
            self._send(COB_HEARTBEAT + self.node_id, bytes([int(self.nmt_state)]))
        self.on_tick(now)
        if self.nmt_state == NodeState.OPERATIONAL:
            self._send_event_tpdos(now)

    def on_tick(self, now: float):
        """Hook: called every ``tick`` seconds from the node's thread (with the lock held)."""

    # ------------------------------------------------------------------ object access
    def read_object(self, var: Variable) -> bytes:
        """Raw bytes of an object for an SDO upload (hook for computed values)."""
        if not var.readable:
            raise SdoAbort(_sdo.ABORT_WRITE_ONLY)
        self.before_read(var)
        return var.encode(var.value)

    def before_read(self, var: Variable):
        """Hook: refresh a computed value before it is read."""

    def write_object(self, var: Variable, raw: bytes, *, from_pdo: bool = False) -> None:
        """Store raw bytes into an object (SDO download or RPDO)."""
        if not var.writable:
            raise SdoAbort(_sdo.ABORT_READ_ONLY)
        size = var.size
        if size is not None:
            if len(raw) > size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
            if len(raw) < size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
        value = dt.decode(var.data_type, raw)
        code = var.check_range(value)
        if code is not None:
            raise SdoAbort(code)
        self.validate_write(var, value)
        old = var.value
        var.value = value
        try:
            self.after_write(var, value, old)
        except SdoAbort:
            var.value = old
            raise

    def validate_write(self, var: Variable, value):
        """Hook: raise SdoAbort to refuse a value.  The base checks PDO parameters."""
        idx, sub = var.index, var.subindex
        if 0x1600 <= idx <= 0x1603 or 0x1A00 <= idx <= 0x1A03:
            if sub == 0:
                if value > 8:
                    raise SdoAbort(_sdo.ABORT_PDO_LENGTH)
                total = 0
                for i in range(1, value + 1):
                    entry = self.od.get(idx, i).value
                    total += self._check_mapping_entry(entry, receive=idx < 0x1A00)
                if total > 64:
                    raise SdoAbort(_sdo.ABORT_PDO_LENGTH)
            elif value:
                self._check_mapping_entry(value, receive=idx < 0x1A00)
        if idx == 0x1003 and sub == 0 and value != 0:
            raise SdoAbort(_sdo.ABORT_VALUE_RANGE)

    def _check_mapping_entry(self, entry: int, receive: bool) -> int:
        index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        if index in DUMMY_INDICES:           # dummy entry: that many bits, ignored or zero
            if not receive or dt.size_of(index) is None or bits != (1 if index == dt.BOOLEAN else dt.size_of(index) * 8):
                raise SdoAbort(_sdo.ABORT_NOT_MAPPABLE)
            return bits
        var = self.od.get(index, sub)
        if var is None:
            raise SdoAbort(_sdo.ABORT_NO_OBJECT)
        if not var.pdo_mapping or var.size is None or bits != mapping_bits(var):
            raise SdoAbort(_sdo.ABORT_NOT_MAPPABLE)
        if receive and not var.writable:
            raise SdoAbort(_sdo.ABORT_NOT_MAPPABLE)
        return bits

    def after_write(self, var: Variable, value, old):
        """Hook: react to a written value.  The base clears the error history on 1003h:0 = 0."""
        if var.index == 0x1003 and var.subindex == 0:
            for i in range(1, 9):
                self.od.get(0x1003, i).value = 0

    # ------------------------------------------------------------------ EMCY
    def emergency(self, error_code: int, register_bits: int = 0x01, manufacturer: bytes = b"") -> None:
        """Produce an EMCY: update 1001h/1003h and send on the EMCY COB-ID."""
        with self._lock:
            reg = self.od.get(0x1001)
            if error_code == 0:
                reg.value = 0
            else:
                reg.value |= register_bits | 0x01
                hist = [self.od.get(0x1003, i).value for i in range(1, 9)]
                hist = [error_code] + hist[:7]
                for i, v in enumerate(hist, 1):
                    self.od.get(0x1003, i).value = v
                n = self.od.get(0x1003, 0)
                n.value = min(8, n.value + 1)
            cob = self.od.get(0x1014).value
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL) and not cob & 0x80000000:
                data = struct.pack("<HB", error_code, reg.value) + bytes(manufacturer).ljust(5, b"\x00")[:5]
                self._send(cob & 0x7FF, data)

    # ------------------------------------------------------------------ PDO
    def pdo_mapping(self, index: int) -> list[Variable]:
        """The objects mapped by mapping parameter ``index`` (dummy entries left out)."""
        return [var for var, _ in self.pdo_fields(index) if var is not None]

    def pdo_fields(self, index: int) -> list[tuple[Variable | None, int]]:
        """``(object or None for a dummy, bits)`` of every entry of mapping parameter ``index``."""
        count = self.od.get(index, 0).value
        out = []
        for i in range(1, count + 1):
            entry = self.od.get(index, i).value
            idx, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            if idx in DUMMY_INDICES:
                out.append((None, bits))
                continue
            var = self.od.get(idx, sub)
            if var is not None:
                out.append((var, bits))
        return out

    def _on_rpdo(self, n: int, data: bytes):
        length = (sum(bits for _, bits in self.pdo_fields(0x1600 + n)) + 7) // 8
        if len(data) < length:
            self.emergency(0x8210, 0x10)   # PDO not processed due to length error
            return
        ttype = self.od.get(0x1400 + n, 2).value
        if ttype <= 240:
            self._rpdo_buffer[n] = bytes(data)   # takes effect with the next SYNC
        else:
            self._apply_rpdo(n, data)

    def _apply_rpdo(self, n: int, data: bytes):
        fields = self.pdo_fields(0x1600 + n)
        for (var, bits), raw in zip(fields, unpack_bits(data, [b for _, b in fields])):
            if var is None:
                continue
            try:
                self.write_object(var, dt.encode(var.data_type, field_value(var, bits, raw)) if var.size * 8 != bits
                                  else raw.to_bytes(var.size, "little"), from_pdo=True)
            except SdoAbort as exc:
                log.info("simulated node %s: RPDO%d value for %s refused: %s", self.node_id, n + 1,
                         var.qualified_name, exc)

    def _tpdo_data(self, n: int) -> bytes:
        fields = []
        for var, bits in self.pdo_fields(0x1A00 + n):
            if var is None:
                fields.append((bits, 0))
                continue
            self.before_read(var)
            fields.append((bits, field_raw(var, bits, var.value)))
        return pack_bits(fields)

    def _send_tpdo(self, n: int, data: bytes | None = None):
        cobid = self.od.get(0x1800 + n, 1).value
        if cobid & 0x80000000:
            return
        if data is None:
            data = self._tpdo_data(n)
        self._tpdo_last[n] = data
        self._send(cobid & 0x7FF, data)

    def _on_sync(self, data: bytes):
        self._sync_count += 1
        for n, buffered in sorted(self._rpdo_buffer.items()):
            self._apply_rpdo(n, buffered)
        self._rpdo_buffer.clear()
        self.on_sync()
        if self.nmt_state != NodeState.OPERATIONAL:
            return
        for n in range(4):
            ttype = self.od.get(0x1800 + n, 2).value
            if ttype == 0:
                data = self._tpdo_data(n)
                if data != self._tpdo_last.get(n):
                    self._send_tpdo(n, data)
            elif 1 <= ttype <= 240:
                count = self._tpdo_sync_count.get(n, 0) + 1
                if count >= ttype:
                    count = 0
                    self._send_tpdo(n)
                self._tpdo_sync_count[n] = count

    def on_sync(self):
        """Hook: a SYNC arrived (after buffered RPDOs were applied)."""

    def _send_event_tpdos(self, now: float):
        for n in range(4):
            ttype = self.od.get(0x1800 + n, 2).value
            if ttype < 254:
                continue
            data = self._tpdo_data(n)
            timer = self.od.get(0x1800 + n, 5).value
            due = timer and now - self._tpdo_event_time.get(n, 0.0) >= timer / 1000.0
            if data != self._tpdo_last.get(n) or due:
                self._tpdo_event_time[n] = now
                self._send_tpdo(n, data)

    def request_tpdo(self, n: int) -> None:
        """Send TPDO ``n`` (1..4) now (e.g. from a test)."""
        with self._lock:
            self._send_tpdo(n - 1)

    # ------------------------------------------------------------------ LSS slave
    def identity(self) -> tuple[int, int, int, int]:
        return tuple(self.od.get(0x1018, i).value for i in range(1, 5))

    def _on_fast_scan(self, data: bytes):
        """CiA 305 fast scan: an unconfigured slave in waiting mode takes part."""
        id_number, bit, sub, nxt = struct.unpack_from("<IBBB", data, 1)
        if self.lss_mode != _lss.MODE_WAITING or self.node_id != UNCONFIGURED:
            return
        if bit == _lss.FAST_SCAN_RESET:
            self._lss_fast_pos = 0
            self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_IDENTIFY_SLAVE))
            return
        if getattr(self, "_lss_fast_pos", None) != sub or not 0 <= sub <= 3 or bit > 31:
            return
        if _lss.fast_scan_matches(self.identity(), id_number, bit, sub):
            if bit == 0:
                self._lss_fast_pos = nxt
                if nxt < sub:                       # the whole identity matched: selected
                    self.lss_mode = _lss.MODE_CONFIGURATION
                    self._lss_fast_pos = None
            self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_IDENTIFY_SLAVE))

    def _on_lss(self, data: bytes):
        cs = data[0]
        if cs == _lss.CS_FAST_SCAN:
            self._on_fast_scan(data)
            return
        if cs == _lss.CS_SWITCH_GLOBAL:
            mode = data[1]
            if mode == _lss.MODE_WAITING and self.lss_mode == _lss.MODE_CONFIGURATION \
                    and self.node_id == UNCONFIGURED and self.pending_node_id != UNCONFIGURED:
                self.lss_mode = mode
                self._reset_communication()   # an unconfigured slave starts with its new id
                return
            if mode in (0, 1):
                self.lss_mode = mode
            return
        if _lss.CS_SWITCH_SELECTIVE_VENDOR <= cs <= _lss.CS_SWITCH_SELECTIVE_SERIAL:
            value = struct.unpack_from("<I", data, 1)[0]
            step = cs - _lss.CS_SWITCH_SELECTIVE_VENDOR
            if step == 0:
                self._lss_selective = []
            if len(self._lss_selective) == step:
                self._lss_selective.append(value)
            if step == 3 and tuple(self._lss_selective) == self.identity():
                self.lss_mode = _lss.MODE_CONFIGURATION
                self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_SWITCH_SELECTIVE_RESPONSE))
            return
        if cs in (_lss.CS_INQUIRE_VENDOR, _lss.CS_INQUIRE_PRODUCT, _lss.CS_INQUIRE_REVISION,
                  _lss.CS_INQUIRE_SERIAL, _lss.CS_INQUIRE_NODE_ID):
            if self.lss_mode != _lss.MODE_CONFIGURATION:
                return
            if cs == _lss.CS_INQUIRE_NODE_ID:
                value = self.node_id
            else:
                value = self.identity()[cs - _lss.CS_INQUIRE_VENDOR]
            self._send(COB_LSS_SLAVE, _lss.inquire_response(cs, value))
            return
        if self.lss_mode != _lss.MODE_CONFIGURATION:
            return
        if cs == _lss.CS_CONFIGURE_NODE_ID:
            nid = data[1]
            if 1 <= nid <= 127 or nid == UNCONFIGURED:
                self.pending_node_id = nid
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))
            else:
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 1))
        elif cs == _lss.CS_CONFIGURE_BIT_TIMING:
            table, index = data[1], data[2]
            if table == 0 and index in _lss.BIT_TIMING_TABLE and index != 5:
                self.pending_bit_timing = index
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))
            else:
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 1))
        elif cs == _lss.CS_ACTIVATE_BIT_TIMING:
            if self.pending_bit_timing is not None:
                self.bitrate = _lss.BIT_TIMING_TABLE[self.pending_bit_timing]
        elif cs == _lss.CS_STORE_CONFIGURATION:
            self.stored_config = {"node_id": self.pending_node_id, "bit_timing": self.pending_bit_timing}
            self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))


class _SdoServer:
    """Server side of the SDO protocol over a node's object dictionary."""

    #: a transfer that waits longer than this for the client's next frame is aborted (seconds)
    timeout = 1.0

    def __init__(self, node: SimulatedNode):
        self.node = node
        self.reset()

    def reset(self):
        self.state = None
        self.last_frame = clock.monotonic()

    def check_timeout(self, now: float) -> list[bytes]:
        """The abort to send when a transfer has waited too long for the client (and forget it)."""
        st = self.state
        if st is None or now - self.last_frame <= self.timeout:
            return []
        index, sub = (st[2], st[3]) if st[0] in ("blkdn", "blkup", "dn", "up") else (0, 0)
        self.state = None
        return [_sdo.abort(index, sub, _sdo.ABORT_TIMEOUT)]

    def handle(self, data: bytes) -> list[bytes]:
        self.last_frame = clock.monotonic()
        cmd = data[0]
        cs = cmd >> 5
        st = self.state
        if st is not None and st[0] == "blkdn" and st[1] != "end":
            if cmd == 0x80:   # abort (a segment always has a sequence number >= 1)
                self.state = None
                return []
            if st[1] == "seg" and st[7] == 1 and not st[5] and st[6] in (0, None) and cmd & 0xE3 == 0xC1:
                # nothing to send: the client (PyPI canopen) sends the end frame at once
                st[1] = "end"
            else:
                return self._block_download_segment(data)
        if cs == _sdo.CS_ABORT:
            self.state = None
            return []
        index, sub = _sdo.parse_mux(data)
        try:
            if cs == _sdo.CCS_DOWNLOAD_INITIATE:
                return [self._download_initiate(cmd, index, sub, data)]
            if cs == _sdo.CCS_DOWNLOAD_SEGMENT:
                return [self._download_segment(cmd, data)]
            if cs == _sdo.CCS_UPLOAD_INITIATE:
                return [self._upload_initiate(index, sub)]
            if cs == _sdo.CCS_UPLOAD_SEGMENT:
                return [self._upload_segment(cmd)]
            if cs == _sdo.CCS_BLOCK_DOWNLOAD:
                return self._block_download(cmd, index, sub, data)
            if cs == _sdo.CCS_BLOCK_UPLOAD:
                return self._block_upload(cmd, index, sub, data)
            raise SdoAbort(_sdo.ABORT_COMMAND)
        except Exception as exc:
            code = exc.code if isinstance(exc, SdoAbort) else _sdo.ABORT_GENERAL
            if not isinstance(exc, SdoAbort):
                log.exception("simulated node %s: SDO request failed", self.node.node_id)
            if self.state is not None and cs in (0, 3, 5, 6) and len(self.state) > 2:
                index, sub = self.state[2], self.state[3]
            self.state = None
            return [_sdo.abort(index, sub, code)]

    def _var(self, index, sub) -> Variable:
        var = self.node.od.get(index, sub)
        if var is None:
            if self.node.od.objects.get(index) is None:
                raise SdoAbort(_sdo.ABORT_NO_OBJECT)
            raise SdoAbort(_sdo.ABORT_NO_SUBINDEX)
        return var

    # -- download --------------------------------------------------------------------------
    def _download_initiate(self, cmd, index, sub, data):
        self.state = None
        var = self._var(index, sub)
        if not var.writable:
            raise SdoAbort(_sdo.ABORT_READ_ONLY)
        if cmd & 0x02:   # expedited
            if cmd & 0x01:
                n = 4 - ((cmd >> 2) & 3)
            else:
                n = var.size if var.size is not None and var.size <= 4 else 4
            self.node.write_object(var, bytes(data[4:4 + n]))
            return _sdo.download_initiate_response(index, sub)
        size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x01 else None
        if var.size is not None and size is not None:
            if size > var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
            if size < var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
        self.state = ("dn", var, index, sub, bytearray(), size, 0)
        return _sdo.download_initiate_response(index, sub)

    def _download_segment(self, cmd, data):
        st = self.state
        if st is None or st[0] != "dn":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, var, index, sub, buf, size, toggle = st
        if (cmd >> 4) & 1 != toggle:
            raise SdoAbort(_sdo.ABORT_TOGGLE)
        n = 7 - ((cmd >> 1) & 7)
        buf += data[1:1 + n]
        if size is not None and len(buf) > size:
            raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
        if cmd & 0x01:
            self.state = None
            if size is not None and len(buf) != size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
            self.node.write_object(var, bytes(buf))
        else:
            self.state = ("dn", var, index, sub, buf, size, toggle ^ 1)
        return _sdo.download_segment_response(toggle)

    # -- upload ----------------------------------------------------------------------------
    def _upload_initiate(self, index, sub):
        self.state = None
        var = self._var(index, sub)
        raw = self.node.read_object(var)
        if 1 <= len(raw) <= 4:
            return _sdo.upload_initiate_response(index, sub, raw)
        self.state = ("up", var, index, sub, raw, 0, 0)
        return _sdo.upload_initiate_response(index, sub, raw)

    def _upload_segment(self, cmd):
        st = self.state
        if st is None or st[0] != "up":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, var, index, sub, raw, pos, toggle = st
        if (cmd >> 4) & 1 != toggle:
            raise SdoAbort(_sdo.ABORT_TOGGLE)
        chunk = raw[pos:pos + 7]
        pos += len(chunk)
        last = pos >= len(raw)
        self.state = None if last else ("up", var, index, sub, raw, pos, toggle ^ 1)
        return _sdo.upload_segment_response(toggle, chunk, last)

    # -- block download ----------------------------------------------------------------------
    def _block_download(self, cmd, index, sub, data):
        if cmd & 0x01 == 0:   # initiate
            self.state = None
            var = self._var(index, sub)
            if not var.writable:
                raise SdoAbort(_sdo.ABORT_READ_ONLY)
            size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x02 else None
            if var.size is not None and size is not None and size != var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH if size > var.size else _sdo.ABORT_LENGTH_LOW)
            blksize = 127
            self.state = ["blkdn", "seg", index, sub, var, bytearray(), size, 1, blksize, bool(cmd & 0x04), 0]
            return [_sdo._mux(0xA4, index, sub, bytes([blksize]))]
        st = self.state
        if st is None or st[0] != "blkdn" or st[1] != "end":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, _, index, sub, var, buf, size, _, _, crc_on, last_len = st
        unused = (cmd >> 2) & 7
        if unused:
            del buf[-unused:]
        if size is not None and len(buf) != size:
            raise SdoAbort(_sdo.ABORT_LENGTH)
        if crc_on and struct.unpack_from("<H", data, 1)[0] != _sdo.crc16_ccitt(buf):
            raise SdoAbort(_sdo.ABORT_CRC)
        self.state = None
        self.node.write_object(var, bytes(buf))
        return [bytes([0xA1]) + bytes(7)]

    def _block_download_segment(self, data):
        st = self.state
        seqno, last = data[0] & 0x7F, bool(data[0] & 0x80)
        expected, blksize = st[7], st[8]
        out = []
        if seqno == expected:
            st[5] += data[1:8]
            st[7] = expected + 1
            if last:
                st[1] = "end"
        if last or seqno >= blksize:
            out.append(bytes([0xA2, st[7] - 1, blksize]) + bytes(5))
            st[7] = 1
        return out

    # -- block upload ----------------------------------------------------------------------
    def _block_upload(self, cmd, index, sub, data):
        sub_cmd = cmd & 0x03
        if sub_cmd == 0:   # initiate
            self.state = None
            var = self._var(index, sub)
            raw = self.node.read_object(var)
            blksize = data[4]
            if not 1 <= blksize <= 127:
                raise SdoAbort(_sdo.ABORT_BLOCK_SIZE)
            self.state = ["blkup", "init", index, sub, raw, 0, blksize, bool(cmd & 0x04), 0]
            return [_sdo._mux(0xC6, index, sub, struct.pack("<I", len(raw)))]
        st = self.state
        if st is None or st[0] != "blkup":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        if sub_cmd == 3:   # start
            if st[1] != "init":
                raise SdoAbort(_sdo.ABORT_COMMAND)
            st[1] = "blk"
            return self._send_block(st)
        if sub_cmd == 2:   # ack
            ackseq, blksize = data[1], data[2]
            if not 1 <= blksize <= 127:
                raise SdoAbort(_sdo.ABORT_BLOCK_SIZE)
            st[5] = st[8] + 7 * ackseq    # bytes confirmed
            st[6] = blksize
            if st[5] >= len(st[4]):
                raw = st[4]
                unused = (7 - len(raw) % 7) % 7 if raw else 7
                st[1] = "end"
                crc = _sdo.crc16_ccitt(raw) if st[7] else 0
                return [bytes([0xC1 | unused << 2]) + struct.pack("<H", crc) + bytes(5)]
            return self._send_block(st)
        if sub_cmd == 1:   # end response from the client
            self.state = None
            return []
        raise SdoAbort(_sdo.ABORT_COMMAND)

    def _send_block(self, st):
        raw, pos, blksize = st[4], st[5], st[6]
        st[8] = pos
        out = []
        for seq in range(1, blksize + 1):
            chunk = raw[pos:pos + 7]
            pos += 7
            last = pos >= len(raw)
            out.append(bytes([(0x80 if last else 0) | seq]) + chunk.ljust(7, b"\x00"))
            if last:
                break
        return out
