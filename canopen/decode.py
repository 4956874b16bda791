"""Human-readable description of CAN frames for the bus monitor."""
from __future__ import annotations

import struct

from . import lss as _lss
from . import sdo as _sdo
from .emcy import Emergency
from .messages import CanMessage
from .nmt import NMT_COMMAND_NAMES, NmtCommand, NodeState


def _frame(frame) -> CanMessage:
    if isinstance(frame, CanMessage):
        return frame
    return CanMessage.from_can(frame)


def classify(frame) -> str:
    """Service name of a frame: NMT, SYNC, EMCY, TIME, TPDO1..4, RPDO1..4, SDO, HEARTBEAT, GUARD, LSS, CAN."""
    f = _frame(frame)
    cob = f.can_id
    if cob == 0x000:
        return "NMT"
    if cob == 0x080:
        return "SYNC"
    if 0x081 <= cob <= 0x0FF:
        return "EMCY"
    if cob == 0x100:
        return "TIME"
    if cob in (0x7E4, 0x7E5):
        return "LSS"
    node = cob & 0x7F
    fc = cob >> 7
    if node == 0:
        return "CAN"
    if fc in (3, 5, 7, 9):
        return f"TPDO{(fc - 1) // 2}"
    if fc in (4, 6, 8, 10):
        return f"RPDO{(fc - 2) // 2}"
    if fc in (0xB, 0xC):
        return "SDO"
    if fc == 0xE:
        return "GUARD" if f.rtr else "HEARTBEAT"
    return "CAN"


def describe(frame) -> str:
    """One line describing a CAN frame as CANopen (e.g. ``SDO read node 1 0x6041:0``).

    Accepts a :class:`~canopen.messages.CanMessage` or a ``can.Message``; never raises for a
    valid 11-bit frame."""
    f = _frame(frame)
    kind = classify(f)
    cob, data = f.can_id, f.data
    node = cob & 0x7F
    try:
        if kind == "NMT":
            if len(data) != 2:
                return f"NMT (malformed, {len(data)} bytes)"
            try:
                name = NMT_COMMAND_NAMES[NmtCommand(data[0])]
            except ValueError:
                name = f"command 0x{data[0]:02X}"
            target = "all nodes" if data[1] == 0 else f"node {data[1]}"
            return f"NMT {name}, {target}"
        if kind == "SYNC":
            return "SYNC" + (f" counter {data[0]}" if data else "")
        if kind == "EMCY":
            return str(Emergency.from_data(node, data))
        if kind == "TIME":
            from .timeobj import decode_time
            return f"TIME {decode_time(data).isoformat(sep=' ', timespec='milliseconds')}" if len(data) == 6 \
                else "TIME (malformed)"
        if kind == "LSS":
            side = "slave" if cob == 0x7E4 else "master"
            return f"LSS {side}: {_lss.describe(data, cob == 0x7E4)}"
        if kind.startswith(("TPDO", "RPDO")):
            return f"{kind} node {node}" + (f": {f.hex()}" if data else "" if not f.rtr else " (remote request)")
        if kind == "SDO":
            from_server = cob >> 7 == 0xB
            if len(data) != 8:
                return f"SDO {'response from' if from_server else 'request to'} node {node} (malformed, {len(data)} bytes)"
            return f"SDO {'response from' if from_server else 'request to'} node {node}: {_sdo.describe(data, from_server)}"
        if kind == "GUARD":
            return f"node guarding request, node {node}"
        if kind == "HEARTBEAT":
            if len(data) != 1:
                return f"heartbeat node {node} (malformed)"
            if data[0] == 0:
                return f"boot-up node {node}"
            try:
                state = NodeState(data[0] & 0x7F).label
            except ValueError:
                state = f"state 0x{data[0]:02X}"
            toggle = " (toggle 1)" if data[0] & 0x80 else ""
            return f"heartbeat node {node}: {state}{toggle}"
    except (struct.error, IndexError, ValueError):
        pass
    return f"CAN 0x{cob:03X}" + (" RTR" if f.rtr else f" [{len(data)}] {f.hex()}".rstrip())
