"""Record bus traffic to a trace file through python-can's loggers, read and replay it.

The file format follows the suffix, as python-can decides: ``.log`` candump (``candump -L``),
``.asc`` Vector ASC, ``.blf``, ``.csv``, ``.trc``.  Frames we sent are written as Tx, frames
we received as Rx (where the format can tell them apart).
"""
from __future__ import annotations

import os
import threading
import time
from typing import Iterable

import can

from .errors import CanOpenError
from .messages import CanMessage
from . import clock

TRACE_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc")


def _check_suffix(path: str, action: str) -> None:
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in TRACE_SUFFIXES:
        raise CanOpenError(f"cannot {action} trace {path}: use a file ending in "
                           f"{', '.join(TRACE_SUFFIXES)} (candump .log or Vector .asc)")


def _to_can(frame: CanMessage, channel) -> can.Message:
    return can.Message(timestamp=frame.timestamp or time.time(), arbitration_id=frame.can_id,
                       is_extended_id=False, is_remote_frame=frame.rtr, dlc=frame.dlc,
                       data=b"" if frame.rtr else frame.data, is_rx=frame.direction != "tx", channel=channel)


class TraceRecorder:
    """A bus listener that writes every frame to ``path``; use as ``server.add_listener``
    target (``CanOpenServer.start_trace`` does that for you).  Thread-safe."""

    def __init__(self, path, channel="can0"):
        self.path = os.fspath(path)
        _check_suffix(self.path, "record to")
        self.channel = channel
        self._lock = threading.Lock()
        self.count = 0
        try:
            self._writer = can.Logger(self.path)
        except Exception as exc:   # OSError, ValueError, ImportError of an optional writer ...
            raise CanOpenError(f"cannot record to trace {self.path}: {exc}") from None

    @property
    def filename(self) -> str:
        return self.path

    def __call__(self, frame: CanMessage) -> None:
        msg = _to_can(frame, self.channel)
        with self._lock:
            if self._writer is None:
                return
            self._writer.on_message_received(msg)
            self.count += 1

    def stop(self) -> None:
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is not None:
            writer.stop()

    close = stop

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def read_trace(path) -> list[CanMessage]:
    """All CAN 2.0A frames of a trace file, with timestamps and direction (``rx``/``tx``)."""
    path = os.fspath(path)
    _check_suffix(path, "read")
    if not os.path.exists(path):
        raise CanOpenError(f"cannot read trace {path}: no such file")
    from .files import check_regular

    try:
        check_regular(path, "trace")    # python-can's readers would block on a FIFO
    except OSError as exc:
        raise CanOpenError(f"cannot read trace {path}: {exc.strerror or exc}") from None
    out = []
    try:
        for n, msg in enumerate(can.LogReader(path), 1):
            if msg.is_error_frame or msg.is_extended_id:
                continue
            direction = "rx" if getattr(msg, "is_rx", True) else "tx"
            out.append(CanMessage(msg.arbitration_id, b"" if msg.is_remote_frame else bytes(msg.data),
                                  msg.is_remote_frame, msg.dlc if msg.is_remote_frame else None,
                                  msg.timestamp, direction))
    except CanOpenError as exc:
        raise CanOpenError(f"trace {path}, frame {len(out) + 1}: {exc}") from None
    except Exception as exc:
        raise CanOpenError(f"cannot read trace {path} (after {len(out)} frames): {exc}") from None
    return out


def replay(path_or_frames, server, speed: float | None = 1.0, only: str | None = None,
           cancel: threading.Event | None = None) -> int:
    """Send the frames of a trace onto ``server``'s bus, keeping their timing
    (``speed`` 2.0 = twice as fast, ``None`` = as fast as possible).  ``only='tx'`` replays
    just the frames the recording side sent.  Returns the number of frames sent."""
    frames: Iterable[CanMessage] = read_trace(path_or_frames) if isinstance(path_or_frames, (str, os.PathLike)) \
        else list(path_or_frames)
    sent = 0
    start_wall = clock.monotonic()
    first_ts = None
    for frame in frames:
        if only is not None and frame.direction != only:
            continue
        if cancel is not None and cancel.is_set():
            break
        if speed and frame.timestamp:
            if first_ts is None:
                first_ts = frame.timestamp
            due = start_wall + (frame.timestamp - first_ts) / speed
            delay = due - clock.monotonic()
            if delay > 0:
                if cancel is not None:
                    if cancel.wait(delay):
                        break
                else:
                    clock.sleep(delay)
        server.send_frame(CanMessage(frame.can_id, frame.data, frame.rtr, frame.dlc))
        sent += 1
    return sent
