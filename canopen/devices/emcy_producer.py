"""EMCY producer of a simulated node: the error register (1001h), the pre-defined error field
(1003h) and the emergency message."""
from __future__ import annotations

import struct

from ..nmt import NodeState


class EmcyProducer:
    """Mixin of :class:`~canopen.devices.node.SimulatedNode`: ``emergency()``."""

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
