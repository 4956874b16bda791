"""PDO and SYNC of a simulated node: the PDO parameters (1400h/1600h/1800h/1A00h), RPDOs
(applied at once or at the next SYNC), TPDOs (SYNC-triggered or event-driven)."""
from __future__ import annotations

import logging

from .. import datatypes as dt
from .. import sdo as _sdo
from ..nmt import NodeState
from ..od import ObjectDictionary, Variable
from ..pdo import DUMMY_INDICES, field_raw, field_value, mapping_bits, pack_bits, unpack_bits
from .sdo_server import SdoAbort

log = logging.getLogger("canopen.devices.node")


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


class PdoSlave:
    """Mixin of :class:`~canopen.devices.node.SimulatedNode`: the PDO state (set up by
    :meth:`_pdo_init`), RPDO/TPDO/SYNC handling and the checks of the mapping parameters."""

    def _pdo_init(self) -> None:
        self._sync_count = 0
        self._rpdo_buffer: dict[int, bytes] = {}
        self._tpdo_last: dict[int, bytes] = {}
        self._tpdo_sync_count: dict[int, int] = {}
        self._tpdo_event_time: dict[int, float] = {}

    def _pdo_reset(self) -> None:
        self._rpdo_buffer.clear()
        self._tpdo_last.clear()
        self._tpdo_sync_count.clear()

    def _validate_pdo_mapping(self, var: Variable, value):
        """Refuse a PDO mapping parameter (1600h..1603h, 1A00h..1A03h) that maps too much or what cannot be mapped."""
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

    def pdo_mapping(self, index: int) -> list[Variable]:
        """The objects mapped by mapping parameter ``index`` (dummy entries left out)."""
        return [var for var, _ in self.pdo_fields(index) if var is not None]

    def pdo_fields(self, index: int) -> list[tuple[Variable | None, int]]:
        """``(object or None for a dummy, bits)`` of every entry of mapping parameter ``index``."""
        count = self.od_value(index, 0)
        out = []
        for i in range(1, count + 1):
            entry = self.od_value(index, i)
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
        ttype = self.od_value(0x1400 + n, 2, 255)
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
        cobid = self.od_value(0x1800 + n, 1, 0x80000000)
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
            ttype = self.od_value(0x1800 + n, 2, 255)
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
            ttype = self.od_value(0x1800 + n, 2, 255)
            if ttype < 254:
                continue
            data = self._tpdo_data(n)
            timer = self.od_value(0x1800 + n, 5)
            due = timer and now - self._tpdo_event_time.get(n, 0.0) >= timer / 1000.0
            if data != self._tpdo_last.get(n) or due:
                self._tpdo_event_time[n] = now
                self._send_tpdo(n, data)

    def request_tpdo(self, n: int) -> None:
        """Send TPDO ``n`` (1..4) now (e.g. from a test)."""
        with self._lock:
            self._send_tpdo(n - 1)
