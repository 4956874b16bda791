"""A remote node as PyPI canopen users know it, composed over :class:`~canopen.server.CanOpenServer`.

::

    node = server.node(1, "drive.eds")          # or RemoteNode(server, 1, od)
    node.sdo["Controlword"].raw = 0x0F           # typed by the object dictionary
    node.sdo["Position actual value"].phys       # raw * Factor from the EDS
    node.sdo[0x6041].raw                         # by index (sub 0) ...
    node.sdo[0x1018][1].raw                      # ... and sub-index
    with node.sdo.open(0x2000, 0, "rb") as f:    # file-like access to a large object
        blob = f.read()
    node.nmt.state = "OPERATIONAL"; node.nmt.wait_for_bootup(5)
    node.emcy.active; node.emcy.wait(0x4310, timeout=2)
    node.tpdo[2].wait_for_reception(1.0)         # the TPDO's mapping is read at first use

The server's network stays the one owner of the bus, and each service (SDO client, NMT master,
EMCY consumer, PDO maps) serves every node; this module only gives them the shape of PyPI's
``RemoteNode``.  Without an object
dictionary, ``sdo[index][sub].raw`` is the raw bytes.
"""
from __future__ import annotations

import io

from . import datatypes as dt
from .emcy import Emergency
from .errors import CanOpenError, CanOpenTimeoutError, ObjectDictionaryError
from .nmt import NmtCommand
from .od import ObjectDictionary, Record, Variable
from . import clock

__all__ = ["RemoteNode", "SdoVariable", "SdoObject"]


class SdoVariable:
    """One object on the node: ``raw`` (decoded with its data type), ``phys`` (raw * factor),
    ``data`` (bytes), ``desc`` (the value's description, where the EDS has one)."""

    def __init__(self, node: "RemoteNode", index: int, subindex: int, var: Variable | None):
        self.node, self.index, self.subindex, self.od = node, index, subindex, var

    @property
    def name(self) -> str:
        return self.od.qualified_name if self.od is not None else f"0x{self.index:04X}:{self.subindex}"

    @property
    def data(self) -> bytes:
        return self.node.sdo.upload(self.index, self.subindex)

    @data.setter
    def data(self, value: bytes) -> None:
        self.node.sdo.download(self.index, self.subindex, value)

    @property
    def raw(self):
        data = self.data
        return data if self.od is None else self.od.decode(data)

    @raw.setter
    def raw(self, value) -> None:
        self.data = value if self.od is None else self.od.encode(value)

    @property
    def phys(self):
        value = self.raw
        factor = getattr(self.od, "factor", 1.0) if self.od is not None else 1.0
        return value * factor if isinstance(value, (int, float)) and factor != 1 else value

    @phys.setter
    def phys(self, value) -> None:
        factor = getattr(self.od, "factor", 1.0) if self.od is not None else 1.0
        if factor != 1 and self.od is not None and dt.limits(self.od.data_type) is not None:
            value = int(round(value / factor))
        self.raw = value

    @property
    def desc(self) -> str:
        descriptions = getattr(self.od, "value_descriptions", None) or {}
        value = self.raw
        if value not in descriptions:
            raise ObjectDictionaryError(f"{self.name}: no description for the value {value!r}")
        return descriptions[value]

    # PyPI canopen spellings
    def read(self, fmt: str = "raw"):
        return getattr(self, fmt)

    def write(self, value, fmt: str = "raw") -> None:
        setattr(self, fmt, value)

    def __repr__(self) -> str:
        return f"<SdoVariable node {self.node.id} {self.name}>"


class SdoObject:
    """An ARRAY/RECORD (or an index without an object dictionary): ``obj[sub]`` is the
    :class:`SdoVariable` of a sub-index (by number or name)."""

    def __init__(self, node: "RemoteNode", index: int, record: Record | None):
        self.node, self.index, self.od = node, index, record

    def __getitem__(self, sub) -> SdoVariable:
        if self.od is None:
            if not isinstance(sub, int):
                raise ObjectDictionaryError(f"node {self.node.id} has no object dictionary: "
                                            f"give the sub-index as a number")
            return SdoVariable(self.node, self.index, sub, None)
        var = self.od[sub]
        return SdoVariable(self.node, var.index, var.subindex, var)

    def __iter__(self):
        return iter(self.od) if self.od is not None else iter(())


class _SdoStream(io.RawIOBase):
    """``sdo.open()``: reading uploads the object at the first read, writing downloads it when
    the stream is closed (one SDO transfer each way; segmented or block as asked)."""

    def __init__(self, sdo: "_Sdo", index, subindex, mode, block):
        super().__init__()
        self._sdo, self._index, self._sub, self._mode, self._block = sdo, index, subindex, mode, block
        self._buf: io.BytesIO | None = None if "r" in mode else io.BytesIO()

    def readable(self):
        return "r" in self._mode

    def writable(self):
        return "w" in self._mode

    def readinto(self, b):
        if not self.readable():
            raise io.UnsupportedOperation("not open for reading")
        if self._buf is None:
            self._buf = io.BytesIO(self._sdo.upload(self._index, self._sub, block=self._block))
        data = self._buf.read(len(b))
        b[:len(data)] = data
        return len(data)

    def write(self, b):
        if not self.writable():
            raise io.UnsupportedOperation("not open for writing")
        return self._buf.write(bytes(b))

    def close(self):
        if not self.closed and self.writable():
            data = self._buf.getvalue()
            super().close()
            self._sdo.download(self._index, self._sub, data, block=self._block)
            return
        super().close()


class _Sdo:
    def __init__(self, node: "RemoteNode"):
        self.node = node

    def __getitem__(self, key):
        server, od = self.node.server, self.node.od
        if od is None:
            if not isinstance(key, int):
                raise ObjectDictionaryError(f"node {self.node.id} has no object dictionary: "
                                            f"address objects by index (node.sdo[0x6041])")
            return _Unknown(self.node, key)
        obj = od[key]
        if isinstance(obj, Record):
            return SdoObject(self.node, obj.index, obj)
        return SdoVariable(self.node, obj.index, obj.subindex, obj)

    def upload(self, index: int, subindex: int = 0, block: bool = False) -> bytes:
        return self.node.server.sdo_read(self.node.id, index, subindex, block=block)

    def download(self, index: int, subindex: int, data: bytes, block: bool = False) -> None:
        self.node.server.sdo_write(self.node.id, index, subindex, data, block=block)

    def open(self, index, subindex: int = 0, mode: str = "rb", block_transfer: bool = False):
        """A file-like object for ``index:subindex`` (``mode`` 'rb', 'wb', 'r' or 'w'; text
        modes decode/encode UTF-8).  Names work as in ``sdo[...]``."""
        if not isinstance(index, int):
            var = self[index] if not isinstance(self[index], SdoObject) else self[index][subindex]
            index, subindex = var.index, var.subindex
        if mode not in ("rb", "wb", "r", "w"):
            raise CanOpenError(f"sdo.open mode must be 'rb', 'wb', 'r' or 'w', got {mode!r}")
        raw = _SdoStream(self, index, subindex, mode, block_transfer)
        stream = io.BufferedReader(raw) if "r" in mode else io.BufferedWriter(raw)
        return stream if "b" in mode else io.TextIOWrapper(stream, encoding="utf-8")


class _Unknown(SdoVariable):
    """An index of a node without an object dictionary: sub-index 0 as a variable, ``[sub]``
    for the others; values are raw bytes."""

    def __init__(self, node, index):
        super().__init__(node, index, 0, None)

    def __getitem__(self, sub: int) -> SdoVariable:
        return SdoObject(self.node, self.index, None)[sub]


class _Nmt:
    def __init__(self, node: "RemoteNode"):
        self.node = node

    @property
    def state(self) -> str | None:
        """The last state the node reported ('PRE-OPERATIONAL', 'OPERATIONAL', 'STOPPED'), or
        None; setting it sends the NMT command."""
        s = self.node.server.node_state(self.node.id)
        return None if s is None else s.label.upper()

    @state.setter
    def state(self, value: str) -> None:
        key = str(value).strip().lower().replace("_", "-").replace(" ", "-")
        commands = {"operational": NmtCommand.START, "stopped": NmtCommand.STOP,
                    "pre-operational": NmtCommand.PRE_OPERATIONAL, "reset": NmtCommand.RESET_NODE,
                    "reset-communication": NmtCommand.RESET_COMMUNICATION}
        if key not in commands:
            raise CanOpenError(f"NMT state {value!r} is unknown (use {', '.join(k.upper() for k in commands)})")
        self.node.server.nmt(commands[key], self.node.id)

    def wait_for_bootup(self, timeout: float = 10.0) -> None:
        self.node.server.wait_bootup(self.node.id, timeout)

    def wait_for_state(self, state, timeout: float = 5.0) -> None:
        self.node.server.wait_state(self.node.id, state, timeout)


class _Emcy:
    """The node's emergencies: ``log`` (all received), ``active`` (since the last error reset,
    code 0x0000), ``wait(code)``."""

    def __init__(self, node: "RemoteNode"):
        self.node = node

    @property
    def log(self) -> list[Emergency]:
        return [e for e in list(self.node.server.emergencies) if e.node_id == self.node.id]

    @property
    def active(self) -> list[Emergency]:
        out: list[Emergency] = []
        for e in self.log:
            if e.is_reset:
                out.clear()
            else:
                out.append(e)
        return out

    def wait(self, code: int | None = None, timeout: float = 10.0) -> Emergency:
        """The next emergency of this node (with ``code`` if given); CanOpenTimeoutError."""
        deadline = clock.monotonic() + timeout
        while True:
            remaining = deadline - clock.monotonic()
            if remaining <= 0:
                raise CanOpenTimeoutError(f"no emergency{'' if code is None else f' 0x{code:04X}'} from "
                                          f"node {self.node.id} within {timeout * 1000:.0f} ms")
            try:
                e = self.node.server.wait_emergency(self.node.id, timeout=remaining)
            except CanOpenTimeoutError:
                continue
            if code is None or e.error_code == code:
                return e

    def reset(self) -> None:
        """Forget this server's record of emergencies (of all nodes)."""
        self.node.server.clear_emergencies()


class _Pdos:
    """``node.tpdo[n]`` / ``node.rpdo[n]``: the PDO's :class:`~canopen.pdo.PdoMap`, read from
    the node over SDO at the first use (``read()`` reads all four again)."""

    def __init__(self, node: "RemoteNode", kind: str):
        self.node, self.kind = node, kind

    def __getitem__(self, n: int):
        known = self.node.server.pdo_maps.known(self.node.id, self.kind, n)
        return known if known is not None else self.node.server.read_pdo(self.node.id, self.kind, n)

    def read(self) -> list:
        return [self.node.server.read_pdo(self.node.id, self.kind, n) for n in range(1, 5)]


class RemoteNode:
    """Node ``node_id`` seen through ``server``: ``od``, ``sdo``, ``nmt``, ``emcy``, ``tpdo``,
    ``rpdo``."""

    def __init__(self, server, node_id: int, od: ObjectDictionary | str | None = None):
        from .messages import check_node_id
        check_node_id(node_id)
        self.server, self.id = server, node_id
        if od is not None:
            server.add_node(node_id, od)
        self.sdo, self.nmt, self.emcy = _Sdo(self), _Nmt(self), _Emcy(self)
        self.tpdo, self.rpdo = _Pdos(self, "tpdo"), _Pdos(self, "rpdo")

    @property
    def od(self) -> ObjectDictionary | None:
        return self.server.nodes.get(self.id)

    def __repr__(self) -> str:
        return f"<RemoteNode {self.id} on {self.server!r}>"
