"""CiA 301 TIME object (TIME_OF_DAY): 28-bit milliseconds after midnight + 16-bit days since 1984-01-01."""
from __future__ import annotations

import datetime as _dt
import struct

EPOCH = _dt.datetime(1984, 1, 1, tzinfo=_dt.timezone.utc)


def encode_time(when: _dt.datetime | None = None) -> bytes:
    if when is None:
        when = _dt.datetime.now(_dt.timezone.utc)
    if when.tzinfo is None:
        when = when.replace(tzinfo=_dt.timezone.utc)
    delta = when - EPOCH
    ms = (delta.seconds * 1000 + delta.microseconds // 1000) & 0x0FFFFFFF
    return struct.pack("<IH", ms, delta.days & 0xFFFF)


def decode_time(data: bytes) -> _dt.datetime:
    ms, days = struct.unpack_from("<IH", bytes(data).ljust(6, b"\x00"))
    return EPOCH + _dt.timedelta(days=days, milliseconds=ms & 0x0FFFFFFF)
