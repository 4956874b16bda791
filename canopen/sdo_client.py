"""The SDO client (CiA 301): expedited, segmented and block transfers, and the node scan.

Requests go to 0x600 + node, answers come on 0x580 + node; the client takes a
:class:`~canopen.network.Waiter` for 0x580 + node for the whole transfer.  Transfers to one
node are serialised; transfers to different nodes may run in parallel.

**One deadline per transfer.**  A transfer ends with :class:`SdoTimeoutError` at
``start + timeout + moved / min_rate`` seconds, where ``moved`` is the number of bytes the
transfer has moved so far (a download's acknowledged bytes, an upload's received bytes) and
``min_rate`` is :attr:`SdoClient.min_rate` (bytes/s, default 100: below what a 10 kbit/s bus
carries with segmented transfer).  So a long transfer has all the time its size needs, frames
that move nothing (repeats, wrong sequence numbers, late answers) never buy time, and a node
that trickles data slower than ``min_rate`` is cut off.  Besides, a transfer also ends when no
step has moved it for ``timeout`` seconds (a dead node is noticed after ``timeout``, not after
the slack a long transfer has built).  ``min_rate=None`` leaves only that step limit.
"""
from __future__ import annotations

import collections
import contextlib
import logging
import struct
import threading
from typing import Iterable

from . import sdo as _sdo
from .errors import CanFrameError, CanOpenError, SdoAbortError, SdoError, SdoTimeoutError
from .messages import COB_SDO_RX, COB_SDO_TX, check_node_id
from .network import Network, Waiter, as_bytes
from . import clock as _clock

log = logging.getLogger(__name__)

#: default :attr:`SdoClient.min_rate` in bytes per second
MIN_RATE = 100.0


def check_index(index, sub) -> None:
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= 0xFFFF:
        raise CanFrameError(f"object index must be 0 to 0xFFFF, got {index!r}")
    if isinstance(sub, bool) or not isinstance(sub, int) or not 0 <= sub <= 0xFF:
        raise CanFrameError(f"sub-index must be 0 to 255, got {sub!r}")


class _Deadline:
    """The time limits of one transfer (see the module's docstring)."""

    __slots__ = ("clock", "timeout", "per_byte", "end", "step_end")

    def __init__(self, clock, timeout: float, min_rate: float | None):
        self.clock, self.timeout = clock, timeout
        self.per_byte = 1.0 / min_rate if min_rate else None
        now = clock()
        self.end = now + timeout            # the transfer's deadline: grows by per_byte per byte moved
        self.step_end = now + timeout       # no progress for ``timeout``

    def moved(self, nbytes: int) -> None:
        now = self.clock()
        self.step_end = now + self.timeout
        if self.per_byte is not None:
            self.end += nbytes * self.per_byte

    def remaining(self) -> float:
        limit = self.step_end if self.per_byte is None else min(self.end, self.step_end)
        return limit - self.clock()


class SdoClient:
    """SDO client for every node on ``network``.  ``timeout``: see the module's docstring;
    ``clock``: the monotonic clock the deadlines are counted on (None: ``clock.monotonic``)."""

    def __init__(self, network: Network, timeout: float = 1.0, min_rate: float | None = MIN_RATE,
                 clock=None):
        self.network = network
        self.timeout = float(timeout)
        self.min_rate = min_rate
        self.clock = clock
        self._locks: dict[int, threading.Lock] = collections.defaultdict(threading.Lock)
        self._locks_guard = threading.Lock()
        #: per node, the objects of transfers that timed out (their answers may still come late)
        self._timed_out: dict[int, collections.deque] = collections.defaultdict(lambda: collections.deque(maxlen=8))
        #: per node, the last answer taken (a duplicate of it may come after its transfer ended)
        self._last_answer: dict[int, bytes] = {}

    def lock(self, node: int) -> threading.Lock:
        """The lock that serialises transfers to ``node``."""
        with self._locks_guard:
            return self._locks[node]

    def _deadline(self, timeout) -> _Deadline:
        return _Deadline(self.clock or _clock.monotonic, self.timeout if timeout is None else timeout, self.min_rate)

    @contextlib.contextmanager
    def _transfer(self, node):
        with self.lock(node), self.network.waiter(lambda f: not f.rtr, (COB_SDO_TX + node,)) as w:
            yield w

    def _send(self, node, payload):
        self.network.send(COB_SDO_RX + node, payload)

    # ------------------------------------------------------------------ steps
    #: the answers an initiate request (by its client command specifier) can get, besides an abort
    _INITIATE_ANSWERS = {_sdo.CCS_UPLOAD_INITIATE: (_sdo.SCS_UPLOAD_INITIATE,),
                         _sdo.CCS_DOWNLOAD_INITIATE: (_sdo.SCS_DOWNLOAD_INITIATE,),
                         _sdo.CCS_BLOCK_DOWNLOAD: (_sdo.SCS_BLOCK_DOWNLOAD,),
                         _sdo.CCS_BLOCK_UPLOAD: (_sdo.SCS_BLOCK_UPLOAD, _sdo.SCS_UPLOAD_INITIATE)}

    def _next(self, w: Waiter, dl: _Deadline, node, index, sub, what):
        """The next answer frame, or the time-out (an abort sent, SdoTimeoutError)."""
        frame = self.network.get(w, dl.remaining())   # past the deadline: only a frame already here
        if frame is None:
            self._timeout_abort(node, index, sub, dl.timeout, what)
        return frame

    def _exchange(self, w: Waiter, dl: _Deadline, node, payload: bytes, index, sub, what="response",
                  initiate: bool = False, previous: bytes | None = None) -> bytes:
        """Send one SDO request and return the 8 answer bytes.  For an initiate request, answers
        of another kind (another master's transfer to the node) and answers about an object
        whose transfer timed out here (a late answer) are skipped; an answer of the right kind
        about another object is an error at once (SdoError naming both objects).  ``previous``:
        the answer before this one in a segmented transfer; a repeat of it (a duplicated frame)
        is skipped (consecutive answers always differ: the toggle bit alternates)."""
        self._send(node, payload)
        while True:
            data = self._next(w, dl, node, index, sub, what).data
            if len(data) != 8:
                self._client_abort(node, index, sub, _sdo.ABORT_COMMAND)
            if bytes(data) == previous:
                log.info("node %d: ignoring a repeated SDO answer %s", node, data.hex(" "))
                continue
            if initiate:
                kind = data[0] >> 5
                right_kind = kind == _sdo.CS_ABORT or kind in self._INITIATE_ANSWERS.get(payload[0] >> 5, (kind,))
                mux = _sdo.parse_mux(data)
                stale = mux in self._timed_out[node] or bytes(data) == self._last_answer.get(node)
                if mux != (index, sub) and right_kind and not stale:
                    with contextlib.suppress(CanOpenError):
                        self._send(node, _sdo.abort(index, sub, _sdo.ABORT_GENERAL))
                    raise SdoError(f"SDO: node {node} answered for object 0x{mux[0]:04X}:{mux[1]} instead of "
                                   f"0x{index:04X}:{sub}")
                if mux != (index, sub) or not right_kind:
                    log.info("node %d: ignoring a late SDO answer %s", node, data.hex(" "))
                    continue
            self._last_answer[node] = bytes(data)
            if data[0] >> 5 == _sdo.CS_ABORT:
                raise SdoAbortError(_sdo.parse_abort_code(data), node=node, index=index, subindex=sub)
            return data

    def _client_abort(self, node, index, sub, code):
        with contextlib.suppress(CanOpenError):
            self._send(node, _sdo.abort(index, sub, code))
        raise SdoAbortError(code, node=node, index=index, subindex=sub, sent_by_client=True)

    def _timeout_abort(self, node, index, sub, timeout, what):
        self._timed_out[node].append((index, sub))
        with contextlib.suppress(CanOpenError):
            self._send(node, _sdo.abort(index, sub, _sdo.ABORT_TIMEOUT))
        raise SdoTimeoutError(node, index, sub, timeout, what)

    def _check_mux(self, node, data, index, sub):
        if _sdo.parse_mux(data) != (index, sub):
            self._client_abort(node, index, sub, _sdo.ABORT_COMMAND)

    def _block_frame(self, node, index, sub, frame, segment: bool = False) -> bytes:
        """The 8 bytes of a block-transfer frame from the server; an abort from it raises
        SdoAbortError, a frame of another length is answered with an abort (and raises).
        In an upload ``segment`` the first byte is a sequence number: only 0x80 with this
        transfer's index and sub-index is an abort there."""
        d = frame.data
        if len(d) != 8:
            self._client_abort(node, index, sub, _sdo.ABORT_COMMAND)
        if (d[0] == 0x80 and _sdo.parse_mux(d) == (index, sub)) if segment else d[0] >> 5 == _sdo.CS_ABORT:
            raise SdoAbortError(_sdo.parse_abort_code(d), node=node, index=index, subindex=sub)
        return d

    # ------------------------------------------------------------------ upload
    def upload(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
               block: bool = False) -> bytes:
        """SDO upload of ``index:subindex`` from ``node``; expedited or segmented as the server
        chooses (``block=True``: a block upload).  SdoAbortError or SdoTimeoutError."""
        check_node_id(node)
        check_index(index, subindex)
        if block:
            return self.block_upload(node, index, subindex, timeout)
        with self._transfer(node) as w:
            return self._upload(w, self._deadline(timeout), node, index, subindex)

    def _upload(self, w, dl, node, index, subindex, data: bytes | None = None) -> bytes:
        """A normal (expedited or segmented) upload; ``data`` is the initiate answer if it has
        already come (a block upload the server switched to a normal one)."""
        if data is None:
            data = self._exchange(w, dl, node, _sdo.upload_initiate(index, subindex), index, subindex, initiate=True)
        if data[0] >> 5 != _sdo.SCS_UPLOAD_INITIATE:
            self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
        self._check_mux(node, data, index, subindex)
        cmd = data[0]
        if cmd & 0x02:   # expedited
            n = 4 - ((cmd >> 2) & 3) if cmd & 0x01 else 4
            return bytes(data[4:4 + n])
        size = struct.unpack_from("<I", data, 4)[0] if cmd & 0x01 else None
        buf = bytearray()
        toggle = 0
        previous = bytes(data)
        while True:
            seg = self._exchange(w, dl, node, _sdo.upload_segment_request(toggle), index, subindex, "upload segment",
                                 previous=previous)
            previous = bytes(seg)
            if seg[0] >> 5 != _sdo.SCS_UPLOAD_SEGMENT:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            if (seg[0] >> 4) & 1 != toggle:
                self._client_abort(node, index, subindex, _sdo.ABORT_TOGGLE)
            n = 7 - ((seg[0] >> 1) & 7)
            buf += seg[1:1 + n]
            dl.moved(n)
            if size is not None and len(buf) > size:
                self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_HIGH)
            if seg[0] & 0x01:
                break
            toggle ^= 1
        if size is not None and len(buf) != size:
            self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_LOW)
        return bytes(buf)

    # ------------------------------------------------------------------ download
    def download(self, node: int, index: int, subindex: int, data, timeout: float | None = None,
                 segmented: bool | None = None, block: bool = False) -> None:
        """SDO download of ``data`` to ``node``'s ``index:subindex``: up to 4 bytes expedited,
        longer data segmented (``segmented=True`` forces it; ``block=True``: block download)."""
        check_node_id(node)
        check_index(index, subindex)
        data = as_bytes(data, "SDO data")
        if len(data) > 0xFFFFFFFF:
            raise CanFrameError("SDO data longer than 4 GiB")
        if block:
            return self.block_download(node, index, subindex, data, timeout)
        expedited = 1 <= len(data) <= 4 and not segmented
        with self._transfer(node) as w:
            dl = self._deadline(timeout)
            if expedited:
                init = _sdo.download_initiate(index, subindex, data)
            else:
                init = _sdo._mux(0x21, index, subindex, struct.pack("<I", len(data)))
            resp = self._exchange(w, dl, node, init, index, subindex, initiate=True)
            if resp[0] >> 5 != _sdo.SCS_DOWNLOAD_INITIATE:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            self._check_mux(node, resp, index, subindex)
            if expedited:
                return
            toggle = 0
            pos = 0
            while True:
                chunk = data[pos:pos + 7]
                pos += len(chunk)
                last = pos >= len(data)
                previous = bytes(resp)
                resp = self._exchange(w, dl, node, _sdo.download_segment(toggle, chunk, last), index, subindex,
                                      "segment acknowledgement", previous=previous)
                if resp[0] >> 5 != _sdo.SCS_DOWNLOAD_SEGMENT:
                    self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
                if (resp[0] >> 4) & 1 != toggle:
                    self._client_abort(node, index, subindex, _sdo.ABORT_TOGGLE)
                dl.moved(len(chunk))
                if last:
                    return
                toggle ^= 1

    # ------------------------------------------------------------------ block transfer
    def block_download(self, node: int, index: int, subindex: int, data, timeout: float | None = None) -> None:
        """SDO block download (CiA 301 7.2.4.3.9) with CRC."""
        check_node_id(node)
        check_index(index, subindex)
        data = as_bytes(data, "SDO data")
        with self._transfer(node) as w:
            dl = self._deadline(timeout)
            resp = self._exchange(w, dl, node, _sdo.block_download_initiate(index, subindex, len(data)),
                                  index, subindex, initiate=True)
            if resp[0] >> 5 != _sdo.SCS_BLOCK_DOWNLOAD or resp[0] & 0x03 != 0:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            self._check_mux(node, resp, index, subindex)
            server_crc = bool(resp[0] & 0x04)
            blksize = resp[4]
            if not 1 <= blksize <= 127:
                self._client_abort(node, index, subindex, _sdo.ABORT_BLOCK_SIZE)
            pos = 0
            last_len = 0
            done = False
            while not done:
                seqno = 0
                block_start = pos
                while seqno < blksize and not done:
                    seqno += 1
                    chunk = data[pos:pos + 7]
                    pos += len(chunk)
                    done = pos >= len(data)
                    last_len = len(chunk)
                    self._send(node, bytes([(0x80 if done else 0) | seqno]) + chunk.ljust(7, b"\x00"))
                d = self._block_frame(node, index, subindex,
                                      self._next(w, dl, node, index, subindex, "block acknowledgement"))
                if d[0] != 0xA2:
                    self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
                ackseq, blksize = d[1], d[2]
                if ackseq > seqno:
                    self._client_abort(node, index, subindex, _sdo.ABORT_SEQUENCE)
                if ackseq != seqno:   # resend from the first lost segment
                    pos = block_start + 7 * ackseq
                    done = False
                if ackseq:
                    dl.moved(min(pos, block_start + 7 * ackseq) - block_start)
                if not 1 <= blksize <= 127:
                    self._client_abort(node, index, subindex, _sdo.ABORT_BLOCK_SIZE)
            crc = _sdo.crc16_ccitt(data) if server_crc else 0
            resp = self._exchange(w, dl, node, _sdo.block_download_end(7 - last_len if data else 7, crc),
                                  index, subindex)
            if resp[0] != 0xA1:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)

    def block_upload(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
                     blksize: int = 127) -> bytes:
        """SDO block upload (CiA 301 7.2.4.3.13) with CRC.  Falls back to a normal upload if
        the server answers the initiate with a normal upload (protocol switch) or refuses it as
        an unknown command (abort 0x05040001: a server without block transfer)."""
        check_node_id(node)
        check_index(index, subindex)
        with self._transfer(node) as w:
            dl = self._deadline(timeout)
            try:
                resp = self._exchange(w, dl, node, _sdo.block_upload_initiate(index, subindex, blksize),
                                      index, subindex, initiate=True)
            except SdoAbortError as e:
                if e.code != _sdo.ABORT_COMMAND or getattr(e, "sent_by_client", False):
                    raise
                log.info("node %d has no SDO block upload: using a normal upload", node)
                return self._upload(w, dl, node, index, subindex)
            if resp[0] >> 5 == _sdo.SCS_UPLOAD_INITIATE:       # protocol switch
                return self._upload(w, dl, node, index, subindex, resp)
            if resp[0] >> 5 != _sdo.SCS_BLOCK_UPLOAD or resp[0] & 0x01 != 0:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            self._check_mux(node, resp, index, subindex)
            server_crc = bool(resp[0] & 0x04)
            size = struct.unpack_from("<I", resp, 4)[0] if resp[0] & 0x02 else None
            buf = bytearray()
            self._send(node, _sdo.block_upload_start())
            while True:
                expected = 1
                last_seg = False
                block_bytes = bytearray()
                while True:
                    d = self._block_frame(node, index, subindex,
                                          self._next(w, dl, node, index, subindex, "block segment"), segment=True)
                    seqno = d[0] & 0x7F
                    if seqno == expected:
                        block_bytes += d[1:8]
                        last_seg = bool(d[0] & 0x80)
                        expected += 1
                        dl.moved(7)
                    # the end of the block (its last segment, or the last of the data), even out of
                    # order: acknowledge what came in sequence, and the server resends the rest
                    if last_seg or seqno >= blksize or d[0] & 0x80:
                        break
                buf += block_bytes
                if size is not None and len(buf) > size + 7:
                    self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_HIGH)
                self._send(node, _sdo.block_upload_ack(expected - 1, blksize))
                if last_seg:
                    break
            d = self._block_frame(node, index, subindex, self._next(w, dl, node, index, subindex, "block end"))
            if d[0] & 0xE3 != 0xC1:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            unused = (d[0] >> 2) & 7
            if unused:
                del buf[-unused:]
            if size is not None and len(buf) != size:
                self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH)
            if server_crc and struct.unpack_from("<H", d, 1)[0] != _sdo.crc16_ccitt(buf):
                self._client_abort(node, index, subindex, _sdo.ABORT_CRC)
            self._send(node, _sdo.block_upload_end_response())
            return bytes(buf)

    # ------------------------------------------------------------------ scan
    def scan(self, nodes: Iterable[int] = range(1, 128), timeout: float = 0.2) -> list[int]:
        """Nodes that answer an SDO read of 1000h (device type), in ascending order.

        The requests go to all ``nodes`` at once (as PyPI canopen's ``NodeScanner.search``)
        and the answers are collected until ``timeout`` seconds after the last request, or
        until every node has answered; an abort counts as an answer.  SDO transfers to the
        scanned nodes wait meanwhile."""
        wanted = []
        for n in nodes:
            check_node_id(n)
            if n not in wanted:
                wanted.append(n)
        if not wanted:
            return []
        self.network.require_bus()
        cobs = {COB_SDO_TX + n: n for n in wanted}
        found: set[int] = set()
        with contextlib.ExitStack() as stack:
            for n in sorted(wanted):                       # one order: no deadlock with another scan
                stack.enter_context(self.lock(n))

            def answer(f):
                return not f.rtr and len(f.data) == 8 and _sdo.parse_mux(f.data) == (0x1000, 0) \
                    and f.data[0] >> 5 in (_sdo.SCS_UPLOAD_INITIATE, _sdo.CS_ABORT)
            w = stack.enter_context(self.network.waiter(answer, cobs))
            request = _sdo.upload_initiate(0x1000, 0)
            for n in wanted:
                self._send(n, request)
            clock = self.clock or _clock.monotonic
            deadline = clock() + timeout
            while len(found) < len(wanted):
                frame = self.network.get(w, deadline - clock())
                if frame is None:
                    break
                n = cobs[frame.can_id]
                found.add(n)
                if frame.data[0] >> 5 == _sdo.SCS_UPLOAD_INITIATE and not frame.data[0] & 0x02:
                    # a segmented answer (1000h is 4 bytes: a strange node) waits for us: end it
                    with contextlib.suppress(CanOpenError):
                        self._send(n, _sdo.abort(0x1000, 0, _sdo.ABORT_GENERAL))
        return sorted(found)
