"""The SDO server of a simulated node: expedited, segmented and block transfers over the
node's object dictionary (the server side of :mod:`canopen.sdo_client`)."""
from __future__ import annotations

import logging
import struct

from .. import sdo as _sdo
from ..od import Variable
from .. import clock

log = logging.getLogger("canopen.devices.node")


class SdoAbort(Exception):
    """Raised inside the simulated SDO server to answer with an abort code."""

    def __init__(self, code: int):
        super().__init__(f"0x{code:08X} {_sdo.abort_meaning(code)}")
        self.code = code



class SdoServer:
    """Server side of the SDO protocol over a node's object dictionary."""

    #: a transfer that waits longer than this for the client's next frame is aborted (seconds)
    timeout = 1.0

    def __init__(self, node):
        self.node = node
        self.reset()

    def reset(self):
        self.state = None
        self.last_frame = clock.monotonic()

    def check_timeout(self, now: float) -> list[bytes]:
        """The abort to send when a transfer has waited too long for the client (and forget it)."""
        st = self.state
        if st is None or now - self.last_frame <= self.timeout:
            return []
        index, sub = (st[2], st[3]) if st[0] in ("blkdn", "blkup", "dn", "up") else (0, 0)
        self.state = None
        return [_sdo.abort(index, sub, _sdo.ABORT_TIMEOUT)]

    def handle(self, data: bytes) -> list[bytes]:
        self.last_frame = clock.monotonic()
        cmd = data[0]
        cs = cmd >> 5
        st = self.state
        if st is not None and st[0] == "blkdn" and st[1] != "end":
            if cmd == 0x80:   # abort (a segment always has a sequence number >= 1)
                self.state = None
                return []
            if st[1] == "seg" and st[7] == 1 and not st[5] and st[6] in (0, None) and cmd & 0xE3 == 0xC1:
                # nothing to send: the client (PyPI canopen) sends the end frame at once
                st[1] = "end"
            else:
                return self._block_download_segment(data)
        if cs == _sdo.CS_ABORT:
            self.state = None
            return []
        index, sub = _sdo.parse_mux(data)
        try:
            if cs == _sdo.CCS_DOWNLOAD_INITIATE:
                return [self._download_initiate(cmd, index, sub, data)]
            if cs == _sdo.CCS_DOWNLOAD_SEGMENT:
                return [self._download_segment(cmd, data)]
            if cs == _sdo.CCS_UPLOAD_INITIATE:
                return [self._upload_initiate(index, sub)]
            if cs == _sdo.CCS_UPLOAD_SEGMENT:
                return [self._upload_segment(cmd)]
            if cs == _sdo.CCS_BLOCK_DOWNLOAD:
                return self._block_download(cmd, index, sub, data)
            if cs == _sdo.CCS_BLOCK_UPLOAD:
                return self._block_upload(cmd, index, sub, data)
            raise SdoAbort(_sdo.ABORT_COMMAND)
        except Exception as exc:
            code = exc.code if isinstance(exc, SdoAbort) else _sdo.ABORT_GENERAL
            if not isinstance(exc, SdoAbort):
                log.exception("simulated node %s: SDO request failed", self.node.node_id)
            if self.state is not None and cs in (0, 3, 5, 6) and len(self.state) > 2:
                index, sub = self.state[2], self.state[3]
            self.state = None
            return [_sdo.abort(index, sub, code)]

    def _var(self, index, sub) -> Variable:
        var = self.node.od.get(index, sub)
        if var is None:
            if self.node.od.objects.get(index) is None:
                raise SdoAbort(_sdo.ABORT_NO_OBJECT)
            raise SdoAbort(_sdo.ABORT_NO_SUBINDEX)
        return var

    # -- download --------------------------------------------------------------------------
    def _download_initiate(self, cmd, index, sub, data):
        self.state = None
        var = self._var(index, sub)
        if not var.writable:
            raise SdoAbort(_sdo.ABORT_READ_ONLY)
        if cmd & 0x02:   # expedited
            if cmd & 0x01:
                n = 4 - ((cmd >> 2) & 3)
            else:
                n = var.size if var.size is not None and var.size <= 4 else 4
            self.node.write_object(var, bytes(data[4:4 + n]))
            return _sdo.download_initiate_response(index, sub)
        size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x01 else None
        if var.size is not None and size is not None:
            if size > var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
            if size < var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
        self.state = ("dn", var, index, sub, bytearray(), size, 0)
        return _sdo.download_initiate_response(index, sub)

    def _download_segment(self, cmd, data):
        st = self.state
        if st is None or st[0] != "dn":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, var, index, sub, buf, size, toggle = st
        if (cmd >> 4) & 1 != toggle:
            raise SdoAbort(_sdo.ABORT_TOGGLE)
        n = 7 - ((cmd >> 1) & 7)
        buf += data[1:1 + n]
        if size is not None and len(buf) > size:
            raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
        if cmd & 0x01:
            self.state = None
            if size is not None and len(buf) != size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
            self.node.write_object(var, bytes(buf))
        else:
            self.state = ("dn", var, index, sub, buf, size, toggle ^ 1)
        return _sdo.download_segment_response(toggle)

    # -- upload ----------------------------------------------------------------------------
    def _upload_initiate(self, index, sub):
        self.state = None
        var = self._var(index, sub)
        raw = self.node.read_object(var)
        if 1 <= len(raw) <= 4:
            return _sdo.upload_initiate_response(index, sub, raw)
        self.state = ("up", var, index, sub, raw, 0, 0)
        return _sdo.upload_initiate_response(index, sub, raw)

    def _upload_segment(self, cmd):
        st = self.state
        if st is None or st[0] != "up":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, var, index, sub, raw, pos, toggle = st
        if (cmd >> 4) & 1 != toggle:
            raise SdoAbort(_sdo.ABORT_TOGGLE)
        chunk = raw[pos:pos + 7]
        pos += len(chunk)
        last = pos >= len(raw)
        self.state = None if last else ("up", var, index, sub, raw, pos, toggle ^ 1)
        return _sdo.upload_segment_response(toggle, chunk, last)

    # -- block download ----------------------------------------------------------------------
    def _block_download(self, cmd, index, sub, data):
        if cmd & 0x01 == 0:   # initiate
            self.state = None
            var = self._var(index, sub)
            if not var.writable:
                raise SdoAbort(_sdo.ABORT_READ_ONLY)
            size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x02 else None
            if var.size is not None and size is not None and size != var.size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH if size > var.size else _sdo.ABORT_LENGTH_LOW)
            blksize = 127
            self.state = ["blkdn", "seg", index, sub, var, bytearray(), size, 1, blksize, bool(cmd & 0x04), 0]
            return [_sdo._mux(0xA4, index, sub, bytes([blksize]))]
        st = self.state
        if st is None or st[0] != "blkdn" or st[1] != "end":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        _, _, index, sub, var, buf, size, _, _, crc_on, last_len = st
        unused = (cmd >> 2) & 7
        if unused:
            del buf[-unused:]
        if size is not None and len(buf) != size:
            raise SdoAbort(_sdo.ABORT_LENGTH)
        if crc_on and struct.unpack_from("<H", data, 1)[0] != _sdo.crc16_ccitt(buf):
            raise SdoAbort(_sdo.ABORT_CRC)
        self.state = None
        self.node.write_object(var, bytes(buf))
        return [bytes([0xA1]) + bytes(7)]

    def _block_download_segment(self, data):
        st = self.state
        seqno, last = data[0] & 0x7F, bool(data[0] & 0x80)
        expected, blksize = st[7], st[8]
        out = []
        if seqno == expected:
            st[5] += data[1:8]
            st[7] = expected + 1
            if last:
                st[1] = "end"
        if last or seqno >= blksize:
            out.append(bytes([0xA2, st[7] - 1, blksize]) + bytes(5))
            st[7] = 1
        return out

    # -- block upload ----------------------------------------------------------------------
    def _block_upload(self, cmd, index, sub, data):
        sub_cmd = cmd & 0x03
        if sub_cmd == 0:   # initiate
            self.state = None
            var = self._var(index, sub)
            raw = self.node.read_object(var)
            blksize = data[4]
            if not 1 <= blksize <= 127:
                raise SdoAbort(_sdo.ABORT_BLOCK_SIZE)
            self.state = ["blkup", "init", index, sub, raw, 0, blksize, bool(cmd & 0x04), 0]
            return [_sdo._mux(0xC6, index, sub, struct.pack("<I", len(raw)))]
        st = self.state
        if st is None or st[0] != "blkup":
            raise SdoAbort(_sdo.ABORT_COMMAND)
        if sub_cmd == 3:   # start
            if st[1] != "init":
                raise SdoAbort(_sdo.ABORT_COMMAND)
            st[1] = "blk"
            return self._send_block(st)
        if sub_cmd == 2:   # ack
            ackseq, blksize = data[1], data[2]
            if not 1 <= blksize <= 127:
                raise SdoAbort(_sdo.ABORT_BLOCK_SIZE)
            st[5] = st[8] + 7 * ackseq    # bytes confirmed
            st[6] = blksize
            if st[5] >= len(st[4]):
                raw = st[4]
                unused = (7 - len(raw) % 7) % 7 if raw else 7
                st[1] = "end"
                crc = _sdo.crc16_ccitt(raw) if st[7] else 0
                return [bytes([0xC1 | unused << 2]) + struct.pack("<H", crc) + bytes(5)]
            return self._send_block(st)
        if sub_cmd == 1:   # end response from the client
            self.state = None
            return []
        raise SdoAbort(_sdo.ABORT_COMMAND)

    def _send_block(self, st):
        raw, pos, blksize = st[4], st[5], st[6]
        st[8] = pos
        out = []
        for seq in range(1, blksize + 1):
            chunk = raw[pos:pos + 7]
            pos += 7
            last = pos >= len(raw)
            out.append(bytes([(0x80 if last else 0) | seq]) + chunk.ljust(7, b"\x00"))
            if last:
                break
        return out
