"""PDO mapping on the master side: read and configure a node's PDOs over SDO, and decode
received TPDOs / encode RPDOs with the mapped objects of its object dictionary."""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

from . import datatypes as dt
from .errors import CanOpenError
from .od import ObjectDictionary, Variable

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
        return self.var.qualified_name if self.var is not None else f"0x{self.index:04X}:{self.subindex}"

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


def read_pdo(server, node: int, kind: str, n: int, od: ObjectDictionary | None = None) -> PdoMap:
    """Read PDO ``n``'s communication and mapping parameters from ``node`` over SDO."""
    comm, mapping = _base(kind, n)
    od = od if od is not None else server.nodes.get(node)
    u32 = lambda b: struct.unpack("<I", b.ljust(4, b"\x00")[:4])[0]   # noqa: E731
    cob = u32(server.sdo_read(node, comm, 1))
    ttype = server.sdo_read(node, comm, 2)[0]
    timer = 0
    if kind == "tpdo":
        try:
            timer = struct.unpack("<H", server.sdo_read(node, comm, 5))[0]
        except CanOpenError:
            timer = 0
    count = server.sdo_read(node, mapping, 0)[0]
    objects = []
    for i in range(1, count + 1):
        entry = u32(server.sdo_read(node, mapping, i))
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
    od = od if od is not None else server.nodes.get(node)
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
    cur = struct.unpack("<I", server.sdo_read(node, comm, 1))[0]
    base = cur & 0x7FF if cob_id is None else cob_id
    server.sdo_write(node, comm, 1, struct.pack("<I", base | 0x80000000))        # disable
    server.sdo_write(node, mapping, 0, b"\x00")
    for i, e in enumerate(entries, 1):
        server.sdo_write(node, mapping, i, struct.pack("<I", e.entry))
    server.sdo_write(node, mapping, 0, bytes([len(entries)]))
    if transmission_type is not None:
        server.sdo_write(node, comm, 2, bytes([transmission_type]))
    if event_timer is not None and kind == "tpdo":
        server.sdo_write(node, comm, 5, struct.pack("<H", event_timer))
    server.sdo_write(node, comm, 1, struct.pack("<I", base))                     # enable
    pdo = read_pdo(server, node, kind, n, od)
    return pdo
