"""CiA 301 emergency (EMCY) objects: error code and error register decoded; the consumer."""
from __future__ import annotations

import collections
import logging
import struct
import threading
from dataclasses import dataclass

from .errors import CanOpenTimeoutError
from .network import call_each
from . import clock

log = logging.getLogger(__name__)

# (code, mask) -> meaning; the most specific entry wins (CiA 301 table 21, CiA 402 additions)
_ERROR_CLASSES = [
    (0x0000, 0xFF00, "error reset or no error"),
    (0x1000, 0xFF00, "generic error"),
    (0x2000, 0xF000, "current"),
    (0x2100, 0xFF00, "current, device input side"),
    (0x2200, 0xFF00, "current inside the device"),
    (0x2300, 0xFF00, "current, device output side"),
    (0x2310, 0xFFFF, "continuous over-current"),
    (0x2320, 0xFFFF, "short circuit / earth leakage"),
    (0x3000, 0xF000, "voltage"),
    (0x3100, 0xFF00, "mains voltage"),
    (0x3200, 0xFF00, "voltage inside the device"),
    (0x3210, 0xFFFF, "DC link over-voltage"),
    (0x3220, 0xFFFF, "DC link under-voltage"),
    (0x3300, 0xFF00, "output voltage"),
    (0x4000, 0xF000, "temperature"),
    (0x4100, 0xFF00, "ambient temperature"),
    (0x4200, 0xFF00, "device temperature"),
    (0x4310, 0xFFFF, "drive excess temperature"),
    (0x5000, 0xF000, "device hardware"),
    (0x6000, 0xF000, "device software"),
    (0x6100, 0xFF00, "internal software"),
    (0x6200, 0xFF00, "user software"),
    (0x6300, 0xFF00, "data set"),
    (0x7000, 0xF000, "additional modules"),
    (0x7300, 0xFF00, "sensor"),
    (0x7305, 0xFFFF, "incremental sensor 1 fault"),
    (0x8000, 0xF000, "monitoring"),
    (0x8100, 0xFF00, "communication"),
    (0x8110, 0xFFFF, "CAN overrun (objects lost)"),
    (0x8120, 0xFFFF, "CAN in error passive mode"),
    (0x8130, 0xFFFF, "life guard error or heartbeat error"),
    (0x8140, 0xFFFF, "recovered from bus off"),
    (0x8150, 0xFFFF, "CAN-ID collision"),
    (0x8200, 0xFF00, "protocol error"),
    (0x8210, 0xFFFF, "PDO not processed due to length error"),
    (0x8220, 0xFFFF, "PDO length exceeded"),
    (0x8230, 0xFFFF, "DAM MPDO not processed, destination object not available"),
    (0x8240, 0xFFFF, "unexpected SYNC data length"),
    (0x8250, 0xFFFF, "RPDO time-out"),
    (0x8400, 0xFF00, "velocity speed controller"),
    (0x8500, 0xFF00, "position controller"),
    (0x8611, 0xFFFF, "following error"),
    (0x9000, 0xFF00, "external error"),
    (0xF000, 0xFF00, "additional functions"),
    (0xFF00, 0xFF00, "device specific"),
]

ERROR_REGISTER_BITS = {
    0: "generic error",
    1: "current",
    2: "voltage",
    3: "temperature",
    4: "communication error",
    5: "device profile specific",
    6: "reserved",
    7: "manufacturer specific",
}


def error_code_meaning(code: int) -> str:
    best = None
    for value, mask, meaning in _ERROR_CLASSES:
        if code & mask == value:
            if best is None or bin(mask).count("1") > bin(best[0]).count("1"):
                best = (mask, meaning)
    return best[1] if best else "unknown error"


def error_register_meaning(register: int) -> list[str]:
    return [name for bit, name in ERROR_REGISTER_BITS.items() if register & (1 << bit)]


@dataclass(frozen=True)
class Emergency:
    node_id: int
    error_code: int
    error_register: int
    manufacturer: bytes = b""
    timestamp: float = 0.0

    @property
    def meaning(self) -> str:
        return error_code_meaning(self.error_code)

    @property
    def register_bits(self) -> list[str]:
        return error_register_meaning(self.error_register)

    @property
    def is_reset(self) -> bool:
        return self.error_code == 0

    @classmethod
    def from_data(cls, node_id: int, data: bytes, timestamp: float = 0.0) -> "Emergency":
        data = bytes(data).ljust(8, b"\x00")
        code, reg = struct.unpack_from("<HB", data)
        return cls(node_id, code, reg, data[3:8], timestamp)

    def to_data(self) -> bytes:
        return struct.pack("<HB", self.error_code, self.error_register) + bytes(self.manufacturer).ljust(5, b"\x00")[:5]

    def __str__(self) -> str:
        bits = ", ".join(self.register_bits) or "none"
        return (f"EMCY node {self.node_id}: 0x{self.error_code:04X} {self.meaning} "
                f"(error register 0x{self.error_register:02X}: {bits})")


FUNCTION_EMCY = 0x080 >> 7        # 0x081-0x0FF (0x080 itself is SYNC)


class EmcyConsumer:
    """EMCY consumer on a :class:`~canopen.network.Network` (0x081-0x0FF, one function-code
    entry in the network's dispatch): every emergency is kept in :attr:`emergencies` (the
    last 256), handed to the callbacks and can be waited for."""

    def __init__(self, network):
        self._cond = threading.Condition()
        self.emergencies: collections.deque[Emergency] = collections.deque(maxlen=256)
        self._unread: collections.deque[Emergency] = collections.deque(maxlen=256)
        self._callbacks: list = []
        network.subscribe_function(FUNCTION_EMCY, self._on_frame)

    def _on_frame(self, frame) -> None:
        node = frame.can_id & 0x7F
        if frame.rtr or not node:
            return
        emcy = Emergency.from_data(node, frame.data, frame.timestamp)
        with self._cond:
            self.emergencies.append(emcy)
            self._unread.append(emcy)
            self._cond.notify_all()
        call_each(self._callbacks, emcy, what="EMCY callback")

    def add_callback(self, callback) -> None:
        self._callbacks.append(callback)

    def wait(self, node: int | None = None, timeout: float = 1.0) -> Emergency:
        """The oldest emergency not yet taken (from ``node`` or any node), waiting up to
        ``timeout`` for one; CanOpenTimeoutError."""
        deadline = clock.monotonic() + timeout
        with self._cond:
            while True:
                for e in list(self._unread):
                    if node is None or e.node_id == node:
                        self._unread.remove(e)
                        return e
                remaining = deadline - clock.monotonic()
                if remaining <= 0:
                    raise CanOpenTimeoutError(
                        f"no emergency message{'' if node is None else f' from node {node}'} within "
                        f"{timeout * 1000:.0f} ms")
                self._cond.wait(remaining)

    def clear(self) -> None:
        with self._cond:
            self._unread.clear()
            self.emergencies.clear()
