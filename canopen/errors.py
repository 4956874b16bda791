"""Exceptions of the canopen package.

Every error the package raises on purpose derives from :class:`CanOpenError`, so callers (the
script runner, the studio) can catch one class and show ``str(error)``, which is always a
complete sentence naming what was wrong.
"""
from __future__ import annotations


class CanOpenError(Exception):
    """Base class of every error raised by the canopen package.

    ``str(error)`` is a self-contained, human-readable message.
    """


class CanFrameError(CanOpenError, ValueError):
    """A CAN frame or CANopen message was built with out-of-range values
    (identifier above 0x7FF, more than 8 data bytes, bad node id, ...)."""


class BusError(CanOpenError):
    """The CAN bus cannot be opened, is not open, or failed (e.g. bus-off)."""


class NotConnectedError(BusError):
    """An operation needs an open bus but the server is not connected."""


class SdoError(CanOpenError):
    """Base class of SDO transfer errors."""


class SdoAbortError(SdoError):
    """The SDO transfer was aborted (by the server, or by us because of a protocol error).

    ``code`` is the 32-bit CiA 301 abort code, ``meaning`` its description.
    """

    def __init__(self, code: int, meaning: str | None = None, *, node: int | None = None,
                 index: int | None = None, subindex: int | None = None, sent_by_client: bool = False):
        from .sdo import abort_meaning

        self.code = int(code)
        self.meaning = meaning if meaning is not None else abort_meaning(code)
        self.node = node
        self.index = index
        self.subindex = subindex
        self.sent_by_client = sent_by_client
        where = ""
        if node is not None and index is not None:
            where = f" (node {node}, object 0x{index:04X}:{subindex or 0})"
        super().__init__(f"SDO abort 0x{self.code:08X} {self.meaning}{where}")


class SdoTimeoutError(SdoError, TimeoutError):
    """No SDO response came within the time-out."""

    def __init__(self, node: int, index: int, subindex: int, timeout: float, what: str = "response"):
        self.node = node
        self.index = index
        self.subindex = subindex
        self.timeout = timeout
        super().__init__(
            f"SDO time-out: node {node} sent no {what} for object 0x{index:04X}:{subindex} "
            f"within {timeout * 1000:.0f} ms")


class CanOpenTimeoutError(CanOpenError, TimeoutError):
    """A wait (boot-up, node state, LSS answer, ...) ran out of time."""


class LssError(CanOpenError):
    """An LSS slave answered a configuration service with an error code."""


class ObjectDictionaryError(CanOpenError, KeyError):
    """An object was not found in an object dictionary, or a value does not fit its type."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class EdsError(CanOpenError):
    """An EDS/DCF file is malformed; the message names the file, line and field."""
