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
import importlib as _importlib

#: public name -> the module that owns it; imported on first use (PEP 562), so that taking one
#: small module (``canopen.clock``, ``canopen.cia402``) does not load python-can and the server
_EXPORTS = {
    "Emergency": "emcy",
    **dict.fromkeys(("BusError", "CanFrameError", "CanOpenError", "CanOpenTimeoutError", "EdsError", "LssError",
                     "NotConnectedError", "ObjectDictionaryError", "SdoAbortError", "SdoError", "SdoTimeoutError"),
                    "errors"),
    **dict.fromkeys(("CanMessage", "CanOpenMessage", "FunctionCode"), "messages"),
    **dict.fromkeys(("NmtCommand", "NodeState"), "nmt"),
    **dict.fromkeys(("VALID_BITRATES", "CanOpenServer"), "server"),
}

__all__ = [
    "CanOpenServer", "CanMessage", "CanOpenMessage", "FunctionCode", "NodeState", "NmtCommand",
    "Emergency", "CanOpenError", "CanFrameError", "BusError", "NotConnectedError", "SdoError",
    "SdoAbortError", "SdoTimeoutError", "CanOpenTimeoutError", "LssError", "ObjectDictionaryError",
    "EdsError", "VALID_BITRATES",
]


def __getattr__(name: str):
    owner = _EXPORTS.get(name)
    if owner is not None:
        value = getattr(_importlib.import_module(f"{__name__}.{owner}"), name)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:  # a submodule (``canopen.sdo``) as an attribute, as it was when the package imported the server
            return _importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
