"""CiA 301 SDO protocol: abort codes and byte-exact frame builders/parsers.

The client side lives in :class:`canopen.sdo_client.SdoClient`, the server side in
:mod:`canopen.devices`; both build their frames with the functions here so that the wire
format is defined once and tested byte for byte.
"""
from __future__ import annotations

import binascii
import struct

ABORT_CODES: dict[int, str] = {
    0x05030000: "toggle bit not alternated",
    0x05040000: "SDO protocol timed out",
    0x05040001: "client/server command specifier not valid or unknown",
    0x05040002: "invalid block size",
    0x05040003: "invalid sequence number",
    0x05040004: "CRC error",
    0x05040005: "out of memory",
    0x06010000: "unsupported access to an object",
    0x06010001: "attempt to read a write only object",
    0x06010002: "attempt to write a read only object",
    0x06020000: "object does not exist in the object dictionary",
    0x06040041: "object cannot be mapped to the PDO",
    0x06040042: "the number and length of the objects to be mapped would exceed PDO length",
    0x06040043: "general parameter incompatibility reason",
    0x06040047: "general internal incompatibility in the device",
    0x06060000: "access failed due to a hardware error",
    0x06070010: "data type does not match, length of service parameter does not match",
    0x06070012: "data type does not match, length of service parameter too high",
    0x06070013: "data type does not match, length of service parameter too low",
    0x06090011: "sub-index does not exist",
    0x06090030: "invalid value for parameter (download only)",
    0x06090031: "value of parameter written too high (download only)",
    0x06090032: "value of parameter written too low (download only)",
    0x06090036: "maximum value is less than minimum value",
    0x060A0023: "resource not available: SDO connection",
    0x08000000: "general error",
    0x08000020: "data cannot be transferred or stored to the application",
    0x08000021: "data cannot be transferred or stored to the application because of local control",
    0x08000022: "data cannot be transferred or stored to the application because of the present device state",
    0x08000023: "object dictionary dynamic generation fails or no object dictionary is present",
    0x08000024: "no data available",
}

# Named abort codes used by client and server
ABORT_TOGGLE = 0x05030000
ABORT_TIMEOUT = 0x05040000
ABORT_COMMAND = 0x05040001
ABORT_BLOCK_SIZE = 0x05040002
ABORT_SEQUENCE = 0x05040003
ABORT_CRC = 0x05040004
ABORT_OUT_OF_MEMORY = 0x05040005
ABORT_UNSUPPORTED = 0x06010000
ABORT_WRITE_ONLY = 0x06010001
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_PARAM_INCOMPATIBLE = 0x06040043
ABORT_LENGTH = 0x06070010
ABORT_LENGTH_HIGH = 0x06070012
ABORT_LENGTH_LOW = 0x06070013
ABORT_NO_SUBINDEX = 0x06090011
ABORT_VALUE_RANGE = 0x06090030
ABORT_VALUE_HIGH = 0x06090031
ABORT_VALUE_LOW = 0x06090032
ABORT_GENERAL = 0x08000000
ABORT_DEVICE_STATE = 0x08000022


def abort_meaning(code: int) -> str:
    return ABORT_CODES.get(int(code), "unknown abort code")


# ---- command specifiers --------------------------------------------------------------------
# client -> server (ccs, bits 7..5)
CCS_DOWNLOAD_SEGMENT = 0
CCS_DOWNLOAD_INITIATE = 1
CCS_UPLOAD_INITIATE = 2
CCS_UPLOAD_SEGMENT = 3
CS_ABORT = 4
CCS_BLOCK_UPLOAD = 5
CCS_BLOCK_DOWNLOAD = 6
# server -> client (scs, bits 7..5)
SCS_UPLOAD_SEGMENT = 0
SCS_DOWNLOAD_SEGMENT = 1
SCS_UPLOAD_INITIATE = 2
SCS_DOWNLOAD_INITIATE = 3
SCS_BLOCK_DOWNLOAD = 5
SCS_BLOCK_UPLOAD = 6

_MUX = struct.Struct("<BHB")


def _mux(cmd: int, index: int, sub: int, payload: bytes = b"") -> bytes:
    return (_MUX.pack(cmd, index, sub) + payload).ljust(8, b"\x00")


def parse_mux(data: bytes) -> tuple[int, int]:
    """Index and sub-index of an initiate/abort frame."""
    _, index, sub = _MUX.unpack_from(bytes(data).ljust(4, b"\x00"))
    return index, sub


# ---- client requests -----------------------------------------------------------------------
def download_initiate(index: int, sub: int, data: bytes) -> bytes:
    """Initiate download: expedited when ``len(data) <= 4``, otherwise segmented with size."""
    n = len(data)
    if 1 <= n <= 4:
        return _mux(0x20 | ((4 - n) << 2) | 0x03, index, sub, bytes(data))
    return _mux(0x21, index, sub, struct.pack("<I", n))


def download_segment(toggle: int, chunk: bytes, last: bool) -> bytes:
    n = len(chunk)
    assert 1 <= n <= 7 or (n == 0 and last)
    return bytes([(toggle & 1) << 4 | ((7 - n) << 1) | (1 if last else 0)]) + bytes(chunk).ljust(7, b"\x00")


def upload_initiate(index: int, sub: int) -> bytes:
    return _mux(0x40, index, sub)


def upload_segment_request(toggle: int) -> bytes:
    return bytes([0x60 | (toggle & 1) << 4]) + bytes(7)


def abort(index: int, sub: int, code: int) -> bytes:
    return _mux(0x80, index, sub, struct.pack("<I", code))


def parse_abort_code(data: bytes) -> int:
    return struct.unpack_from("<I", bytes(data).ljust(8, b"\x00"), 4)[0]


# ---- server responses ----------------------------------------------------------------------
def download_initiate_response(index: int, sub: int) -> bytes:
    return _mux(0x60, index, sub)


def download_segment_response(toggle: int) -> bytes:
    return bytes([0x20 | (toggle & 1) << 4]) + bytes(7)


def upload_initiate_response(index: int, sub: int, data: bytes) -> bytes:
    """Expedited response for up to 4 bytes, else a segmented response announcing the size."""
    n = len(data)
    if 1 <= n <= 4:
        return _mux(0x43 | ((4 - n) << 2), index, sub, bytes(data))
    return _mux(0x41, index, sub, struct.pack("<I", n))


def upload_segment_response(toggle: int, chunk: bytes, last: bool) -> bytes:
    n = len(chunk)
    return bytes([(toggle & 1) << 4 | ((7 - n) << 1) | (1 if last else 0)]) + bytes(chunk).ljust(7, b"\x00")


# ---- block transfer (CiA 301 7.2.4.3.9 ff.) --------------------------------------------------
def crc16_ccitt(data: bytes, crc: int = 0) -> int:
    """CRC-16-CCITT (polynomial 0x1021, initial 0) as used by SDO block transfer.

    ``binascii.crc_hqx`` is exactly this CRC, in C (about 100x faster than a Python loop)."""
    return binascii.crc_hqx(bytes(data), crc & 0xFFFF)


def _crc16_ccitt_reference(data: bytes, crc: int = 0) -> int:
    """The same CRC bit by bit, as CiA 301 writes it down (kept for the tests)."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def block_download_initiate(index: int, sub: int, size: int, crc: bool = True) -> bytes:
    # ccs=6, cc (bit2) client CRC support, s (bit1) size indicated, cs=0 initiate
    return _mux(0xC0 | (0x04 if crc else 0) | 0x02, index, sub, struct.pack("<I", size))


def block_download_end(n_unused: int, crc: int) -> bytes:
    return bytes([0xC1 | (n_unused & 7) << 2]) + struct.pack("<H", crc) + bytes(5)


def block_upload_initiate(index: int, sub: int, blksize: int = 127, pst: int = 0, crc: bool = True) -> bytes:
    return _mux(0xA0 | (0x04 if crc else 0), index, sub, bytes([blksize, pst]))


def block_upload_start() -> bytes:
    return bytes([0xA3]) + bytes(7)


def block_upload_ack(ackseq: int, blksize: int) -> bytes:
    return bytes([0xA2, ackseq, blksize]) + bytes(5)


def block_upload_end_response() -> bytes:
    return bytes([0xA1]) + bytes(7)


def describe(data: bytes, from_server: bool) -> str:
    """Short human-readable summary of an SDO frame (for the bus monitor)."""
    data = bytes(data).ljust(8, b"\x00")
    cmd = data[0]
    cs = cmd >> 5
    index, sub = parse_mux(data)
    where = f"0x{index:04X}:{sub}"
    if cs == CS_ABORT:
        code = parse_abort_code(data)
        return f"abort {where} 0x{code:08X} {abort_meaning(code)}"
    if not from_server:
        if cs == CCS_DOWNLOAD_INITIATE:
            if cmd & 0x02:
                n = 4 - ((cmd >> 2) & 3) if cmd & 0x01 else 4
                return f"write {where} = {data[4:4 + n].hex(' ').upper()}"
            size = struct.unpack_from('<I', data, 4)[0] if cmd & 1 else None
            return f"write {where} segmented" + (f" ({size} bytes)" if size is not None else "")
        if cs == CCS_DOWNLOAD_SEGMENT:
            n = 7 - ((cmd >> 1) & 7)
            return f"download segment t={cmd >> 4 & 1} {n} bytes" + (" last" if cmd & 1 else "")
        if cs == CCS_UPLOAD_INITIATE:
            return f"read {where}"
        if cs == CCS_UPLOAD_SEGMENT:
            return f"upload segment request t={cmd >> 4 & 1}"
        if cs == CCS_BLOCK_DOWNLOAD:
            return f"block download {where}" if cmd & 1 == 0 else "block download end"
        if cs == CCS_BLOCK_UPLOAD:
            return f"block upload {where}" if cmd & 3 == 0 else "block upload"
        return "block segment"
    if cs == SCS_UPLOAD_INITIATE:
        if cmd & 0x02:
            n = 4 - ((cmd >> 2) & 3) if cmd & 0x01 else 4
            return f"value {where} = {data[4:4 + n].hex(' ').upper()}"
        size = struct.unpack_from('<I', data, 4)[0] if cmd & 1 else None
        return f"value {where} segmented" + (f" ({size} bytes)" if size is not None else "")
    if cs == SCS_DOWNLOAD_INITIATE:
        return f"written {where}"
    if cs == SCS_UPLOAD_SEGMENT:
        n = 7 - ((cmd >> 1) & 7)
        return f"upload segment t={cmd >> 4 & 1} {n} bytes" + (" last" if cmd & 1 else "")
    if cs == SCS_DOWNLOAD_SEGMENT:
        return f"download segment ack t={cmd >> 4 & 1}"
    if cs in (SCS_BLOCK_DOWNLOAD, SCS_BLOCK_UPLOAD):
        return "block transfer"
    return "SDO"
