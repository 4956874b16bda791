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
            register = 0 if error_code == 0 else register_bits | 0x01
            if reg is not None:
                reg.value = 0 if error_code == 0 else (reg.value or 0) | register
                register = reg.value
            history = [self.od.get(0x1003, i) for i in range(1, 9)]
            history = [v for v in history if v is not None]      # an EDS may have fewer fields, or none
            if error_code != 0 and history:
                values = [error_code] + [v.value or 0 for v in history][:len(history) - 1]
                for var, value in zip(history, values):
                    var.value = value
                n = self.od.get(0x1003, 0)
                if n is not None:
                    n.value = min(len(history), (n.value or 0) + 1)
            cob = self.od_value(0x1014, default=0x80 + self.node_id)
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL) and not cob & 0x80000000:
                data = struct.pack("<HB", error_code, register) + bytes(manufacturer).ljust(5, b"\x00")[:5]
                self._send(cob & 0x7FF, data)
