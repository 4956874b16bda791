"""CAN 2.0A and CANopen (CiA 301/305/306/402) on python-can.

Public face (see docs/canopen.md)::

    from canopen import CanOpenServer
    server = CanOpenServer()
    server.open("virtual", "robot", bitrate=500_000)
    server.nmt_start(1)
    server.sdo_write(1, 0x6060, 0, b"\\x03")
    data = server.sdo_read(1, 0x6041, 0)
    server.close()

This package shadows the PyPI library named ``canopen``; the project never uses that one.
"""
from .emcy import Emergency
from .errors import (BusError, CanFrameError, CanOpenError, CanOpenTimeoutError, EdsError, LssError,
                     NotConnectedError, ObjectDictionaryError, SdoAbortError, SdoError, SdoTimeoutError)
from .messages import CanMessage, CanOpenMessage, FunctionCode
from .nmt import NmtCommand, NodeState
from .server import VALID_BITRATES, CanOpenServer

__all__ = [
    "CanOpenServer", "CanMessage", "CanOpenMessage", "FunctionCode", "NodeState", "NmtCommand",
    "Emergency", "CanOpenError", "CanFrameError", "BusError", "NotConnectedError", "SdoError",
    "SdoAbortError", "SdoTimeoutError", "CanOpenTimeoutError", "LssError", "ObjectDictionaryError",
    "EdsError", "VALID_BITRATES",
]
