"""CiA 301 network management: NMT commands, node states, heartbeat and node guarding."""
from __future__ import annotations

import enum


class NmtCommand(enum.IntEnum):
    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


NMT_COMMAND_NAMES = {
    NmtCommand.START: "start remote node",
    NmtCommand.STOP: "stop remote node",
    NmtCommand.PRE_OPERATIONAL: "enter pre-operational",
    NmtCommand.RESET_NODE: "reset node",
    NmtCommand.RESET_COMMUNICATION: "reset communication",
}


class NodeState(enum.IntEnum):
    """NMT state as carried by heartbeat / node-guarding frames (bit 7 = toggle, masked off)."""

    INITIALISING = 0x00     # the boot-up message
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F

    @property
    def label(self) -> str:
        return {0x00: "initialising", 0x04: "stopped", 0x05: "operational",
                0x7F: "pre-operational"}[int(self)]

    def __str__(self) -> str:
        return self.label

    @classmethod
    def parse(cls, value) -> "NodeState":
        """Accept a NodeState, its byte value or a name like ``'pre-operational'``."""
        from .errors import CanOpenError

        if isinstance(value, NodeState):
            return value
        if isinstance(value, int):
            try:
                return cls(value & 0x7F)
            except ValueError:
                raise CanOpenError(f"0x{value:02X} is not an NMT state") from None
        key = str(value).strip().lower().replace("_", "-").replace(" ", "-")
        aliases = {"pre-operational": cls.PRE_OPERATIONAL, "preoperational": cls.PRE_OPERATIONAL,
                   "pre-op": cls.PRE_OPERATIONAL, "operational": cls.OPERATIONAL,
                   "stopped": cls.STOPPED, "initialising": cls.INITIALISING,
                   "initializing": cls.INITIALISING, "boot-up": cls.INITIALISING, "bootup": cls.INITIALISING}
        if key not in aliases:
            raise CanOpenError(f"unknown NMT state {value!r}: use pre-operational, operational or stopped")
        return aliases[key]


def nmt_frame(command: int, node: int) -> bytes:
    """Data of the NMT command frame (COB-ID 0x000)."""
    return bytes([int(command), node])


def heartbeat_frame(state: NodeState | int) -> bytes:
    return bytes([int(state)])


def guard_response(state: NodeState | int, toggle: int) -> bytes:
    return bytes([(toggle & 1) << 7 | (int(state) & 0x7F)])
