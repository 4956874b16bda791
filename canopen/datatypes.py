"""CANopen basic data types (CiA 301 table 44) and their little-endian encodings."""
from __future__ import annotations

import math
import re
import struct

from .errors import CanOpenError

BOOLEAN = 0x0001
INTEGER8 = 0x0002
INTEGER16 = 0x0003
INTEGER32 = 0x0004
UNSIGNED8 = 0x0005
UNSIGNED16 = 0x0006
UNSIGNED32 = 0x0007
REAL32 = 0x0008
VISIBLE_STRING = 0x0009
OCTET_STRING = 0x000A
UNICODE_STRING = 0x000B
DOMAIN = 0x000F
INTEGER24 = 0x0010
REAL64 = 0x0011
INTEGER64 = 0x0015
INTEGER40 = 0x0012
INTEGER48 = 0x0013
INTEGER56 = 0x0014
UNSIGNED24 = 0x0016
UNSIGNED40 = 0x0018
UNSIGNED48 = 0x0019
UNSIGNED56 = 0x001A
UNSIGNED64 = 0x001B

# type -> (struct format or None, size in bytes or None for variable, short name)
_TYPES = {
    BOOLEAN: ("<?", 1, "bool"),
    INTEGER8: ("<b", 1, "i8"),
    INTEGER16: ("<h", 2, "i16"),
    INTEGER32: ("<i", 4, "i32"),
    INTEGER64: ("<q", 8, "i64"),
    UNSIGNED8: ("<B", 1, "u8"),
    UNSIGNED16: ("<H", 2, "u16"),
    UNSIGNED32: ("<I", 4, "u32"),
    UNSIGNED64: ("<Q", 8, "u64"),
    REAL32: ("<f", 4, "f32"),
    REAL64: ("<d", 8, "f64"),
    INTEGER24: (None, 3, "i24"),
    UNSIGNED24: (None, 3, "u24"),
    INTEGER40: (None, 5, "i40"),
    INTEGER48: (None, 6, "i48"),
    INTEGER56: (None, 7, "i56"),
    UNSIGNED40: (None, 5, "u40"),
    UNSIGNED48: (None, 6, "u48"),
    UNSIGNED56: (None, 7, "u56"),
    VISIBLE_STRING: (None, None, "str"),
    OCTET_STRING: (None, None, "octets"),
    UNICODE_STRING: (None, None, "unicode"),
    DOMAIN: (None, None, "domain"),
}

TYPE_NAMES = {
    BOOLEAN: "BOOLEAN", INTEGER8: "INTEGER8", INTEGER16: "INTEGER16", INTEGER32: "INTEGER32",
    UNSIGNED8: "UNSIGNED8", UNSIGNED16: "UNSIGNED16", UNSIGNED32: "UNSIGNED32", REAL32: "REAL32",
    VISIBLE_STRING: "VISIBLE_STRING", OCTET_STRING: "OCTET_STRING", UNICODE_STRING: "UNICODE_STRING",
    DOMAIN: "DOMAIN", INTEGER24: "INTEGER24", REAL64: "REAL64", INTEGER64: "INTEGER64",
    UNSIGNED24: "UNSIGNED24", UNSIGNED64: "UNSIGNED64", INTEGER40: "INTEGER40", INTEGER48: "INTEGER48",
    INTEGER56: "INTEGER56", UNSIGNED40: "UNSIGNED40", UNSIGNED48: "UNSIGNED48", UNSIGNED56: "UNSIGNED56",
}

SHORT_NAMES = {v[2]: k for k, v in _TYPES.items()}


def type_from_name(name: str) -> int:
    key = name.strip().lower()
    if key in SHORT_NAMES:
        return SHORT_NAMES[key]
    for code, long in TYPE_NAMES.items():
        if long.lower() == key:
            return code
    raise CanOpenError(f"unknown data type {name!r}: use one of {', '.join(sorted(SHORT_NAMES))}")


def size_of(data_type: int) -> int | None:
    """Size in bytes, or None for variable-length types."""
    return _TYPES.get(data_type, (None, None, ""))[1]


def is_numeric(data_type: int) -> bool:
    return size_of(data_type) is not None


def is_signed(data_type: int) -> bool:
    return data_type in (INTEGER8, INTEGER16, INTEGER24, INTEGER32, INTEGER40, INTEGER48, INTEGER56, INTEGER64)


def limits(data_type: int) -> tuple[float, float] | None:
    size = size_of(data_type)
    if data_type in (REAL32, REAL64) or size is None:
        return None
    if data_type == BOOLEAN:
        return (0, 1)
    bits = size * 8
    if is_signed(data_type):
        return (-(1 << (bits - 1)), (1 << (bits - 1)) - 1)
    return (0, (1 << bits) - 1)


def encode(data_type: int, value) -> bytes:
    """Encode ``value`` as ``data_type``; out-of-range values raise CanOpenError."""
    if data_type not in _TYPES:
        raise CanOpenError(f"data type 0x{data_type:04X} is not supported")
    fmt, size, short = _TYPES[data_type]
    if size is None:
        if isinstance(value, str):
            return value.encode("utf-16-le" if data_type == UNICODE_STRING else "latin-1", "replace")
        return bytes(value)
    if data_type in (REAL32, REAL64):
        try:
            return struct.pack(fmt, float(value))
        except (TypeError, ValueError, OverflowError) as exc:
            raise CanOpenError(f"{value!r} is not a {short} value ({exc})") from None
    if isinstance(value, float):
        if not value.is_integer() or math.isinf(value):
            raise CanOpenError(f"{value!r} is not an integer, but {short} needs one")
        value = int(value)
    if not isinstance(value, int):
        raise CanOpenError(f"{value!r} is not an integer, but {short} needs one")
    lo, hi = limits(data_type)
    if not lo <= value <= hi:
        raise CanOpenError(f"{value} is out of range for {short} ({lo} to {hi})")
    if fmt is None:  # 24, 40, 48, 56 bits
        return int(value).to_bytes(size, "little", signed=is_signed(data_type))
    return struct.pack(fmt, value)


def decode(data_type: int, raw: bytes):
    if data_type not in _TYPES:
        return bytes(raw)
    fmt, size, short = _TYPES[data_type]
    raw = bytes(raw)
    if size is None:
        if data_type == VISIBLE_STRING:
            return raw.split(b"\x00", 1)[0].decode("latin-1")
        if data_type == UNICODE_STRING:
            return raw.decode("utf-16-le", "replace")
        return raw
    if len(raw) != size:
        raise CanOpenError(f"{short} needs {size} bytes, got {len(raw)}")
    if fmt is None:
        return int.from_bytes(raw, "little", signed=is_signed(data_type))
    return struct.unpack(fmt, raw)[0]


_C_INT = re.compile(r"([+-]?)(0[xX][0-9a-fA-F]+|[0-9]+)(?:[uU]?[lL]{0,2}|[lL]{1,2}[uU])")


def parse_int_text(text: str, data_type: int | None = None) -> int:
    """An integer as EDS files and C sources write it: decimal, ``0x`` hex, a C suffix
    (``LL``, ``U``, ``ULL``) dropped; ``010`` is ten (as PyPI canopen reads it), ``0b``/``0o``
    as Python reads them.  A hexadecimal value of a signed ``data_type`` that only fits as its
    bit pattern is read as two's complement (INTEGER32 ``0xFFFFFFFF`` is -1).  ValueError
    otherwise."""
    t = text.strip().replace(" ", "")
    if len(t) > 80:
        raise ValueError(f"{t[:20]}... is too long for a number")
    m = _C_INT.fullmatch(t)
    if m:
        sign, body = m.group(1), m.group(2)
        value = int(body, 16) if body[:2].lower() == "0x" else int(body, 10)
        if sign == "-":
            value = -value
    else:
        value = int(t, 0)
        sign, body = "", t
    if data_type is not None and is_signed(data_type) and body[:2].lower() == "0x" and sign != "-":
        bits = size_of(data_type) * 8
        if (1 << (bits - 1)) <= value < (1 << bits):
            value -= 1 << bits
    return value


def parse_value(data_type: int, text: str):
    """Parse a value as written in EDS files (decimal, 0x hex, C suffixes; hex bytes for
    OCTET_STRING/DOMAIN).  ``$NODEID`` is the caller's business (canopen.eds)."""
    text = text.strip()
    if data_type in (VISIBLE_STRING, UNICODE_STRING):
        return text
    if data_type in (OCTET_STRING, DOMAIN):
        clean = text.replace(" ", "")
        if clean.lower().startswith("0x"):
            clean = clean[2:]
        return bytes.fromhex(clean) if clean else b""
    if data_type in (REAL32, REAL64):
        return float(text) if text else 0.0
    if not text:
        return 0
    if data_type == BOOLEAN and text.lower() in ("true", "false"):
        return int(text.lower() == "true")
    return parse_int_text(text, data_type)
