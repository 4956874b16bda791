"""PDO mapping on the master side: read and configure a node's PDOs over SDO, decode
received TPDOs / encode RPDOs with the mapped objects of its object dictionary, and
:class:`PdoMaps`, the service that receives TPDOs and sends (periodic) RPDOs."""
from __future__ import annotations

import logging
import struct
import threading
from dataclasses import dataclass, field

from . import datatypes as dt
from .errors import CanFrameError, CanOpenError
from .messages import COB_RPDO, COB_TPDO, check_node_id
from .network import as_bytes, call_each
from .od import ObjectDictionary, Variable
from . import clock

log = logging.getLogger(__name__)

#: index of the dummy mapping objects (CiA 301: a data type's index maps that many zero bits)
DUMMY_INDICES = range(0x0001, 0x0008)


# ---------------------------------------------------------------------------- bits (one place)
def unpack_bits(data: bytes, widths: list[int]) -> list[int]:
    """The unsigned fields of ``widths`` bits packed from bit 0 of ``data`` upwards (CiA 301:
    the first mapped object takes the lowest bits)."""
    whole = int.from_bytes(bytes(data), "little")
    out, pos = [], 0
    for w in widths:
        out.append((whole >> pos) & ((1 << w) - 1))
        pos += w
    return out


def pack_bits(fields: list[tuple[int, int]]) -> bytes:
    """``(width, unsigned value)`` fields packed from bit 0 upwards; ceil(total / 8) bytes."""
    whole, pos = 0, 0
    for w, v in fields:
        whole |= (int(v) & ((1 << w) - 1)) << pos
        pos += w
    return whole.to_bytes((pos + 7) // 8, "little")


def field_value(var: Variable | None, bits: int, raw: int):
    """A mapped field's value: decoded with the object's type when it is mapped whole, else the
    integer (sign-extended for a signed type)."""
    if var is not None and var.size is not None and var.size * 8 == bits:
        return var.decode(raw.to_bytes(var.size, "little"))
    if var is not None and dt.is_signed(var.data_type) and raw >> (bits - 1) & 1:
        return raw - (1 << bits)
    return raw


def field_raw(var: Variable | None, bits: int, value) -> int:
    """The unsigned field of ``bits`` bits for ``value`` (the inverse of :func:`field_value`)."""
    if var is not None and var.size is not None and var.size * 8 == bits:
        return int.from_bytes(var.encode(value), "little")
    value = int(value)
    lo, hi = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if var is not None and dt.is_signed(var.data_type) \
        else (0, (1 << bits) - 1)
    if not lo <= value <= hi:
        name = var.qualified_name if var is not None else "the value"
        raise CanOpenError(f"{name} {value} does not fit the {bits} bits it is mapped with ({lo} ... {hi})")
    return value & ((1 << bits) - 1)


def mapping_bits(var: Variable) -> int:
    """How many bits ``var`` takes in a PDO: 1 for a BOOLEAN, else its size."""
    return 1 if var.data_type == dt.BOOLEAN else var.size * 8


@dataclass
class MappedObject:
    index: int
    subindex: int
    bits: int
    var: Variable | None = None

    @property
    def name(self) -> str:
        """The object's qualified name; when its record has another sub-object of the same name
        (CANopenDemo's demoDevice.eds: 2110:1 and 2110:2 both "int32"), the name with the
        sub-index, ``"INTEGER32 values.int32 (0x2110:2)"``, so that both values are kept."""
        v = self.var
        if v is None:
            return f"0x{self.index:04X}:{self.subindex}"
        parent = v.parent
        if parent is not None and sum(1 for s in parent.subs.values() if s.name == v.name) > 1:
            return f"{v.qualified_name} (0x{self.index:04X}:{self.subindex})"
        return v.qualified_name

    @property
    def dummy(self) -> bool:
        return self.index in DUMMY_INDICES

    @property
    def entry(self) -> int:
        return self.index << 16 | self.subindex << 8 | self.bits


@dataclass
class PdoMap:
    """One PDO: direction, number, COB-ID, transmission type and the mapped objects."""

    node: int
    kind: str                   # "tpdo" (node -> master) or "rpdo" (master -> node)
    number: int                 # 1..4
    cob_id: int
    transmission_type: int
    enabled: bool = True
    event_timer: int = 0
    objects: list[MappedObject] = field(default_factory=list)
    #: the :class:`PdoMaps` that receives this PDO (set when it is read or configured through one)
    maps: "PdoMaps | None" = field(default=None, repr=False, compare=False)

    def wait_for_reception(self, timeout: float = 10.0) -> float | None:
        """Wait for the next reception of this TPDO (as PyPI canopen's ``PdoBase.wait_for_reception``):
        its timestamp, or None after ``timeout`` seconds."""
        if self.maps is None or self.kind != "tpdo":
            raise CanOpenError(f"{self.kind.upper()}{self.number} of node {self.node} is not received by a "
                               f"server: read it with server.read_pdo(node, 'tpdo', n)")
        return self.maps.wait_reception(self.cob_id, timeout)

    @property
    def length(self) -> int:
        """Bytes the PDO carries (the mapped bits rounded up)."""
        return (sum(o.bits for o in self.objects) + 7) // 8

    def decode(self, data: bytes) -> dict[str, object]:
        """Values of the mapped objects (by qualified name) from the PDO's data; bit-level
        entries (a 1-bit BOOLEAN, a 4-bit field) too; dummy entries are left out."""
        if len(data) < self.length:
            raise CanOpenError(f"{self.kind.upper()}{self.number} of node {self.node} carries {len(data)} bytes, "
                               f"its mapping needs {self.length}")
        out = {}
        for o, raw in zip(self.objects, unpack_bits(data, [o.bits for o in self.objects])):
            if not o.dummy:
                out[o.name] = field_value(o.var, o.bits, raw)
        return out

    def encode(self, values: dict) -> bytes:
        """PDO data from ``values`` (by object name, short name or (index, sub))."""
        fields = []
        for o in self.objects:
            if o.dummy:
                fields.append((o.bits, 0))
                continue
            keys = [o.name, (o.index, o.subindex)]
            if o.var is not None:
                keys.append(o.var.name)
            for k in keys:
                if k in values:
                    value = values[k]
                    break
            else:
                raise CanOpenError(f"no value given for {o.name}, which {self.kind.upper()}{self.number} maps")
            fields.append((o.bits, field_raw(o.var, o.bits, value)))
        return pack_bits(fields)


def _base(kind: str, n: int) -> tuple[int, int]:
    if kind not in ("tpdo", "rpdo"):
        raise CanOpenError(f"PDO kind must be 'tpdo' or 'rpdo', got {kind!r}")
    if not 1 <= n <= 4:
        raise CanOpenError(f"PDO number must be 1 to 4, got {n}")
    comm = (0x1800 if kind == "tpdo" else 0x1400) + n - 1
    return comm, comm + 0x200


def _client(server):
    """The SDO client of ``server`` (a CanOpenServer) or ``server`` itself (an SdoClient)."""
    return getattr(server, "sdo_client", server)


def read_pdo(server, node: int, kind: str, n: int, od: ObjectDictionary | None = None) -> PdoMap:
    """Read PDO ``n``'s communication and mapping parameters from ``node`` over SDO
    (``server``: a CanOpenServer or an SdoClient)."""
    comm, mapping = _base(kind, n)
    od = od if od is not None else getattr(server, "nodes", {}).get(node)
    sdo = _client(server)
    u32 = lambda b: struct.unpack("<I", b.ljust(4, b"\x00")[:4])[0]   # noqa: E731
    cob = u32(sdo.upload(node, comm, 1))
    ttype = sdo.upload(node, comm, 2)[0]
    timer = 0
    if kind == "tpdo":
        try:
            timer = struct.unpack("<H", sdo.upload(node, comm, 5))[0]
        except CanOpenError:
            timer = 0
    count = sdo.upload(node, mapping, 0)[0]
    objects = []
    for i in range(1, count + 1):
        entry = u32(sdo.upload(node, mapping, i))
        idx, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
        var = od.get(idx, sub) if od is not None else None
        objects.append(MappedObject(idx, sub, bits, var))
    return PdoMap(node, kind, n, cob & 0x7FF, ttype, not cob & 0x80000000, timer, objects)


def configure_pdo(server, node: int, kind: str, n: int, objects, *, transmission_type: int | None = None,
                  cob_id: int | None = None, event_timer: int | None = None,
                  od: ObjectDictionary | None = None) -> PdoMap:
    """Map ``objects`` (names, (index, sub) pairs, (index, sub, bits) triples or Variables) into
    PDO ``n`` of ``node`` following CiA 301: disable the PDO, clear the mapping, write the
    entries, set the count, set the communication parameters, enable.  Returns the resulting
    PdoMap.  A BOOLEAN takes 1 bit; ``(0x0005, 0, 8)`` is a dummy entry (8 unused bits)."""
    comm, mapping = _base(kind, n)
    od = od if od is not None else getattr(server, "nodes", {}).get(node)
    sdo = _client(server)
    entries = []
    for obj in objects:
        if isinstance(obj, tuple) and len(obj) == 3:
            idx, sub, bits = obj
            if not 1 <= bits <= 64:
                raise CanOpenError(f"mapping {obj}: a PDO entry has 1 to 64 bits")
            var = None if idx in DUMMY_INDICES else (od.get(idx, sub) if od is not None else None)
            entries.append(MappedObject(idx, sub, bits, var))
            continue
        if isinstance(obj, Variable):
            var = obj
        elif isinstance(obj, tuple):
            var = od.find(*obj) if od is not None else None
            if var is None:
                raise CanOpenError(f"mapping {obj} needs the object's size: register node {node}'s EDS with add_node()")
        else:
            if od is None:
                raise CanOpenError(f"mapping {obj!r} by name needs node {node}'s object dictionary (add_node())")
            var = od.find(obj)
        if var.size is None:
            raise CanOpenError(f"{var.qualified_name} has no fixed size and cannot be mapped to a PDO")
        entries.append(MappedObject(var.index, var.subindex, mapping_bits(var), var))
    if sum(e.bits for e in entries) > 64:
        raise CanOpenError(f"the mapped objects need {sum(e.bits for e in entries) // 8} bytes; a PDO carries at most 8")
    cur = struct.unpack("<I", sdo.upload(node, comm, 1))[0]
    base = cur & 0x7FF if cob_id is None else cob_id
    sdo.download(node, comm, 1, struct.pack("<I", base | 0x80000000))        # disable
    sdo.download(node, mapping, 0, b"\x00")
    for i, e in enumerate(entries, 1):
        sdo.download(node, mapping, i, struct.pack("<I", e.entry))
    sdo.download(node, mapping, 0, bytes([len(entries)]))
    if transmission_type is not None:
        sdo.download(node, comm, 2, bytes([transmission_type]))
    if event_timer is not None and kind == "tpdo":
        sdo.download(node, comm, 5, struct.pack("<H", event_timer))
    sdo.download(node, comm, 1, struct.pack("<I", base))                     # enable
    pdo = read_pdo(server, node, kind, n, od)
    return pdo


# ---------------------------------------------------------------------------------- the service
#: function codes of the default TPDO COB-IDs 0x181-0x1FF, 0x281-, 0x381-, 0x481-0x4FF
TPDO_FUNCTIONS = tuple(c >> 7 for c in COB_TPDO)


def pdo_cob(node: int, n: int, receive: bool) -> int:
    """The default COB-ID of RPDO (``receive``) or TPDO ``n`` of ``node``."""
    check_node_id(node)
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 4:
        raise CanFrameError(f"PDO number must be 1 to 4, got {n!r}")
    return (COB_RPDO if receive else COB_TPDO)[n - 1] + node


class PdoMaps:
    """TPDO reception and RPDO transmission on a :class:`~canopen.network.Network`.

    TPDOs arrive at the default COB-IDs (four function-code entries in the network's dispatch)
    or at the COB-ID a mapping read or configured says (an exact entry); known mappings are
    decoded on reception.  ``sdo`` is the SDO client that reads and writes the mappings,
    ``nodes`` the node id -> ObjectDictionary dict they are decoded with."""

    def __init__(self, network, sdo, nodes: dict):
        self.network, self.sdo, self.nodes = network, sdo, nodes
        self._cond = threading.Condition()
        self._last: dict[int, tuple[float, bytes]] = {}   # COB-ID -> (monotonic time, data)
        self._count: dict[int, int] = {}                  # COB-ID -> receptions
        self._stamp: dict[int, float] = {}                # COB-ID -> timestamp of the last frame
        self._callbacks: list = []
        self._tpdos: dict[int, PdoMap] = {}               # COB-ID -> TPDO map
        self._rpdos: dict[tuple[int, int], PdoMap] = {}   # (node, n) -> RPDO map
        self._values: dict[int, dict[str, object]] = {}   # node -> name -> last value
        self._exact: set[int] = set()                     # configured COB-IDs outside the defaults
        self._periodic: dict[tuple[int, int], tuple[threading.Event, threading.Thread]] = {}
        for code in TPDO_FUNCTIONS:
            network.subscribe_function(code, self._on_default)

    # ------------------------------------------------------------------ reception
    def _on_default(self, frame) -> None:
        if frame.can_id & 0x7F or frame.can_id in self._tpdos:
            self._on_frame(frame)

    def _on_frame(self, frame) -> None:
        if frame.rtr:
            return
        pdo = self._tpdos.get(frame.can_id)
        values = None
        if pdo is not None:
            try:
                values = pdo.decode(frame.data)
            except CanOpenError as exc:
                log.info("%s", exc)
        with self._cond:
            self._last[frame.can_id] = (clock.monotonic(), frame.data)
            self._count[frame.can_id] = self._count.get(frame.can_id, 0) + 1
            self._stamp[frame.can_id] = frame.timestamp
            if values is not None:
                self._values.setdefault(pdo.node, {}).update(values)
            self._cond.notify_all()
        call_each(self._callbacks, frame, what="PDO callback")

    def wait_reception(self, cob: int, timeout: float) -> float | None:
        """The timestamp of the next frame on ``cob``, or None after ``timeout`` seconds."""
        deadline = clock.monotonic() + timeout
        with self._cond:
            seen = self._count.get(cob, 0)
            while self._count.get(cob, 0) == seen:
                remaining = deadline - clock.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            return self._stamp[cob]

    def add_callback(self, callback) -> None:
        self._callbacks.append(callback)

    def on_tpdo(self, node: int, n: int, callback) -> None:
        default = pdo_cob(node, n, False)

        def cb(frame):
            pdo = self._tpdos.get(frame.can_id)
            if pdo is not None and (pdo.node, pdo.kind, pdo.number) == (node, "tpdo", n):
                try:
                    values = pdo.decode(frame.data)
                except CanOpenError:
                    values = None
                callback(values, frame)
            elif pdo is None and frame.can_id == default:
                callback(None, frame)
        self.add_callback(cb)

    def last(self, node: int, n: int) -> bytes | None:
        with self._cond:
            item = self._last.get(pdo_cob(node, n, False))
        return None if item is None else item[1]

    def values(self, node: int) -> dict[str, object]:
        with self._cond:
            return dict(self._values.get(node, {}))

    # ------------------------------------------------------------------ mappings
    def read(self, node: int, kind: str, n: int) -> PdoMap:
        return self.register(read_pdo(self.sdo, node, kind, n, self.nodes.get(node)))

    def configure(self, node: int, kind: str, n: int, objects, **kwargs) -> PdoMap:
        kwargs.setdefault("od", self.nodes.get(node))
        return self.register(configure_pdo(self.sdo, node, kind, n, objects, **kwargs))

    def register(self, pdo: PdoMap) -> PdoMap:
        """Receive (a TPDO) or send (an RPDO) with this mapping from now on."""
        pdo.maps = self
        with self._cond:
            for cob, old in list(self._tpdos.items()):
                if (old.node, old.kind, old.number) == (pdo.node, pdo.kind, pdo.number):
                    del self._tpdos[cob]
            if pdo.kind == "tpdo":
                if pdo.enabled:
                    self._tpdos[pdo.cob_id] = pdo
            else:
                self._rpdos[(pdo.node, pdo.number)] = pdo
            wanted = {c for c in self._tpdos if c >> 7 not in TPDO_FUNCTIONS}
            added, dropped = wanted - self._exact, self._exact - wanted
            self._exact = wanted
        if dropped:
            self.network.unsubscribe(dropped, self._on_frame)
        if added:
            self.network.subscribe(added, self._on_frame)
        return pdo

    def rpdo(self, node: int, n: int) -> PdoMap | None:
        return self._rpdos.get((node, n))

    def known(self, node: int, kind: str, n: int) -> PdoMap | None:
        """The mapping of PDO ``n`` read or configured last, or None."""
        if kind == "rpdo":
            return self._rpdos.get((node, n))
        with self._cond:
            return next((p for p in self._tpdos.values() if (p.node, p.number) == (node, n)), None)

    # ------------------------------------------------------------------ transmission
    def frame_for(self, node: int, n: int, value) -> tuple[int, bytes]:
        """COB-ID and data of RPDO ``n``: ``value`` as bytes, or a dict of values encoded with
        the known mapping."""
        pdo = self._rpdos.get((node, n))
        if isinstance(value, dict):
            if pdo is None:
                raise CanOpenError(f"RPDO{n} of node {node} has no known mapping: call read_pdo({node}, 'rpdo', {n}) first")
            return pdo.cob_id, pdo.encode(value)
        return (pdo.cob_id if pdo is not None else pdo_cob(node, n, True)), as_bytes(value, "PDO data")

    def start(self, node: int, n: int, data, period: float) -> None:
        if period <= 0:
            raise CanOpenError(f"PDO period must be positive, got {period}")
        self.network.require_bus()
        pdo_cob(node, n, True)
        self.stop(node, n)
        stop = threading.Event()
        frame_data = (lambda: self.frame_for(node, n, data())) if callable(data) else \
            (lambda: self.frame_for(node, n, data))
        frame_data()                                   # a bad value is an error here, not in the thread

        def run():
            nxt = clock.monotonic()
            while not stop.is_set():
                try:
                    self.network.send(*frame_data())
                except CanOpenError as exc:
                    log.warning("periodic RPDO%d of node %d stopped: %s", n, node, exc)
                    break
                nxt += period
                if nxt < clock.monotonic() - period:   # fell behind: do not burst
                    nxt = clock.monotonic()
                stop.wait(max(0.0, nxt - clock.monotonic()))

        thread = threading.Thread(target=run, name=f"canopen-rpdo{n}-{node}", daemon=True)
        self._periodic[(node, n)] = (stop, thread)
        thread.start()

    def stop(self, node: int | None = None, n: int | None = None) -> None:
        keys = [k for k in list(self._periodic) if (node is None or k[0] == node) and (n is None or k[1] == n)]
        for k in keys:
            stop, thread = self._periodic.pop(k)
            stop.set()
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)
