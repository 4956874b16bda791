"""CAN 2.0A frames and CANopen messages.

:class:`CanMessage` is one CAN 2.0A data or remote frame: an 11-bit identifier, 0 to 8 data
bytes and the RTR flag.  :class:`CanOpenMessage` views the same frame the CANopen way: the
COB-ID split into a 4-bit function code and a 7-bit node id (CiA 301 pre-defined connection
set).  Both convert to and from :class:`can.Message` and refuse out-of-range values with a
:class:`~canopen.errors.CanFrameError`.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import can

from .errors import CanFrameError

MAX_STD_ID = 0x7FF
MAX_DLC = 8


def _check_data(data, what: str = "data") -> bytes:
    if data is None:
        return b""
    if isinstance(data, str):
        raise CanFrameError(f"CAN {what} must be bytes, not text {data!r}")
    try:
        raw = bytes(data)
    except (TypeError, ValueError) as exc:
        raise CanFrameError(f"CAN {what} must be bytes or a list of 0..255 integers ({exc})") from None
    if len(raw) > MAX_DLC:
        raise CanFrameError(f"a CAN 2.0A frame carries 0 to 8 data bytes, got {len(raw)}")
    return raw


def _check_id(can_id) -> int:
    if isinstance(can_id, bool) or not isinstance(can_id, int):
        raise CanFrameError(f"a CAN identifier must be an integer, got {can_id!r}")
    if not 0 <= can_id <= MAX_STD_ID:
        raise CanFrameError(
            f"CAN identifier 0x{can_id:X} is out of range: CAN 2.0A identifiers are 11 bits (0 to 0x7FF)"
            if can_id >= 0 else f"CAN identifier {can_id} is negative")
    return can_id


@dataclass(frozen=True)
class CanMessage:
    """A CAN 2.0A frame.

    ``direction`` is ``"tx"`` for frames we sent and ``"rx"`` for frames we received (set by the
    server when it hands frames to listeners); ``timestamp`` is seconds since the epoch.
    """

    can_id: int
    data: bytes = b""
    rtr: bool = False
    dlc: int | None = None       # only for RTR frames: requested length (defaults to len(data))
    timestamp: float = field(default=0.0, compare=False)
    direction: str = field(default="", compare=False)

    def __post_init__(self):
        object.__setattr__(self, "can_id", _check_id(self.can_id))
        object.__setattr__(self, "data", _check_data(self.data))
        if self.rtr and self.data:
            raise CanFrameError("a remote (RTR) frame carries no data bytes; give its length as dlc")
        dlc = len(self.data) if self.dlc is None else self.dlc
        if isinstance(dlc, bool) or not isinstance(dlc, int) or not 0 <= dlc <= MAX_DLC:
            raise CanFrameError(f"the DLC of a CAN 2.0A frame is 0 to 8, got {dlc!r}")
        if not self.rtr and dlc != len(self.data):
            raise CanFrameError(f"DLC {dlc} does not match the {len(self.data)} data bytes")
        object.__setattr__(self, "dlc", dlc)
        object.__setattr__(self, "rtr", bool(self.rtr))

    # -- conversions -------------------------------------------------------------------------
    def to_can(self) -> can.Message:
        return can.Message(arbitration_id=self.can_id, data=self.data, is_extended_id=False,
                           is_remote_frame=self.rtr, dlc=self.dlc)

    @classmethod
    def from_can(cls, msg: can.Message, direction: str = "") -> "CanMessage":
        if msg.is_extended_id:
            raise CanFrameError(f"frame 0x{msg.arbitration_id:X} has a 29-bit identifier; "
                                f"CANopen uses CAN 2.0A (11-bit) identifiers")
        if getattr(msg, "is_fd", False) and len(msg.data) > MAX_DLC:
            raise CanFrameError("CAN FD frames with more than 8 bytes are not CAN 2.0A")
        if msg.is_remote_frame:
            return cls(msg.arbitration_id, b"", True, msg.dlc, msg.timestamp or 0.0, direction)
        return cls(msg.arbitration_id, bytes(msg.data), False, None, msg.timestamp or 0.0, direction)

    # -- presentation -----------------------------------------------------------------------
    @property
    def cob_id(self) -> int:
        return self.can_id

    def hex(self) -> str:
        return " ".join(f"{b:02X}" for b in self.data)

    def __str__(self) -> str:
        if self.rtr:
            return f"{self.can_id:03X} [{self.dlc}] RTR"
        return f"{self.can_id:03X} [{len(self.data)}] {self.hex()}".rstrip()


class FunctionCode(enum.IntEnum):
    """4-bit function codes of the CiA 301 pre-defined connection set (COB-ID bits 10..7)."""

    NMT = 0x0          # 0x000
    SYNC_EMCY = 0x1    # 0x080 SYNC, 0x081..0x0FF EMCY
    TIME = 0x2         # 0x100
    TPDO1 = 0x3        # 0x180
    RPDO1 = 0x4        # 0x200
    TPDO2 = 0x5        # 0x280
    RPDO2 = 0x6        # 0x300
    TPDO3 = 0x7        # 0x380
    RPDO3 = 0x8        # 0x400
    TPDO4 = 0x9        # 0x480
    RPDO4 = 0xA        # 0x500
    SDO_TX = 0xB       # 0x580 server -> client
    SDO_RX = 0xC       # 0x600 client -> server
    NMT_ERROR = 0xE    # 0x700 heartbeat / boot-up / node guarding
    LSS = 0xF          # 0x7E4 / 0x7E5


# Well-known COB-IDs
COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY = 0x080
COB_TIME = 0x100
COB_TPDO = (0x180, 0x280, 0x380, 0x480)
COB_RPDO = (0x200, 0x300, 0x400, 0x500)
COB_SDO_TX = 0x580
COB_SDO_RX = 0x600
COB_HEARTBEAT = 0x700
COB_LSS_SLAVE = 0x7E4
COB_LSS_MASTER = 0x7E5


def check_node_id(node: int, *, allow_broadcast: bool = False, what: str = "node id") -> int:
    """Return ``node`` if it is a valid CANopen node id (1..127, or 0 with ``allow_broadcast``)."""
    if isinstance(node, bool) or not isinstance(node, int):
        raise CanFrameError(f"{what} must be an integer, got {node!r}")
    low = 0 if allow_broadcast else 1
    if not low <= node <= 127:
        rng = "0 (all nodes) to 127" if allow_broadcast else "1 to 127"
        raise CanFrameError(f"{what} {node} is out of range: CANopen node ids are {rng}")
    return node


@dataclass(frozen=True)
class CanOpenMessage:
    """A CANopen message: function code + node id (together the COB-ID) and data."""

    function: int
    node_id: int = 0
    data: bytes = b""
    rtr: bool = False

    def __post_init__(self):
        fc = self.function
        if isinstance(fc, bool) or not isinstance(fc, int) or not 0 <= fc <= 0xF:
            raise CanFrameError(f"a CANopen function code is 4 bits (0 to 15), got {fc!r}")
        nid = self.node_id
        if isinstance(nid, bool) or not isinstance(nid, int) or not 0 <= nid <= 0x7F:
            raise CanFrameError(f"the node-id part of a COB-ID is 7 bits (0 to 127), got {nid!r}")
        try:
            fc = FunctionCode(fc)
        except ValueError:
            pass
        object.__setattr__(self, "function", fc)
        object.__setattr__(self, "data", _check_data(self.data))

    @property
    def cob_id(self) -> int:
        return (int(self.function) << 7) | self.node_id

    @classmethod
    def from_cob_id(cls, cob_id: int, data=b"", rtr: bool = False) -> "CanOpenMessage":
        _check_id(cob_id)
        return cls(cob_id >> 7, cob_id & 0x7F, data, rtr)

    def to_frame(self) -> CanMessage:
        return CanMessage(self.cob_id, b"" if self.rtr else self.data, self.rtr,
                          len(self.data) if self.rtr else None)

    @classmethod
    def from_frame(cls, frame: CanMessage) -> "CanOpenMessage":
        return cls(frame.can_id >> 7, frame.can_id & 0x7F, frame.data, frame.rtr)

    def to_can(self) -> can.Message:
        return self.to_frame().to_can()

    @classmethod
    def from_can(cls, msg: can.Message) -> "CanOpenMessage":
        return cls.from_frame(CanMessage.from_can(msg))

    def __str__(self) -> str:
        name = self.function.name if isinstance(self.function, FunctionCode) else f"FC{int(self.function)}"
        return f"{name} node {self.node_id} [{len(self.data)}] " + " ".join(f"{b:02X}" for b in self.data)
