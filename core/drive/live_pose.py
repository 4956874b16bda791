"""The drives' positions while a drive script runs, sampled for the live robot pose.

Two sources, one face (``latest()``: one count per node, or None while some are unknown):

- :class:`BusPositions` -- a CAN bus (real, or drives on a python-can ``virtual`` channel that
  the studio sees only through its :class:`canopen.CanOpenServer`).  As soon as the script has
  opened the bus, each drive's position actual value (6064h) is mapped alone into one TPDO
  (TPDO4 by default), sent on change and at least every ``period_ms`` (CiA 301 transmission type
  254 with an event timer), so the positions arrive without SYNC: extra SYNCs would move the
  script's synchronous set-points.  The answers to the script's own SDO reads of 6064h count
  too: a generated script reads every drive's position right after homing it, so the moment all
  drives stand at 0 (the start pose) is never missed, even when the TPDOs come late.  The
  received frames are decoded from a listener of the server.  The drive's own set-up of that
  TPDO is read first and, when the bus is still open after the run, written back (mapping,
  transmission type, event timer, COB-ID, enabled or not); a script that ends with ``Close``
  leaves the feed's mapping until the drives are reset.

  The drives' TPDOs come at their own instants, up to a period apart; chaining odometry over
  positions of different instants drifts (on a loaded machine by centimetres over a run).  So a
  sample is taken at ONE instant -- the newest that every drive has reported -- and each
  drive's position is interpolated there between its frames' timestamps.
- a function reading the positions directly (the studio's own simulated drives).

:class:`PositionSampler` reads a source every ``period_ms`` in a thread of its own and appends
the samples to a deque, so a slow 3D repaint on the GUI thread drops none.

Plain Python: the Command editor (``app.command_editor``) turns the samples into poses
(:func:`core.drive.drives.pose_from_counts`) on the GUI thread; tests/core/test_live_pose.py runs it
headless on a virtual bus.
"""
from __future__ import annotations

import collections
import logging
import struct
import threading
import time
from typing import Callable, Iterable

log = logging.getLogger(__name__)

POSITION_ACTUAL = 0x6064
LIVE_TPDO = 4            # the TPDO the feed takes over (1-3 carry the drive's own defaults)
TPDO_ASYNC = 254         # CiA 301: event-driven, manufacturer-specific (the event timer sends it)


class BusPositions:
    """The drives' positions from their TPDOs, as a CanOpenServer receives them."""

    def __init__(self, server, nodes: Iterable[int], *, period_ms: int = 25, tpdo: int = LIVE_TPDO):
        self.server = server
        self.nodes = [int(n) for n in nodes]
        self.period_ms = int(period_ms)
        self.tpdo = int(tpdo)
        self._cob = {0x180 + 0x100 * (self.tpdo - 1) + n: n for n in self.nodes}
        self._nodes = set(self.nodes)
        self._lock = threading.Lock()
        self._frames: dict[int, collections.deque] = {}  # node -> its last (timestamp, position)s
        self.frames = 0                 # TPDO frames taken
        self.configured: list[int] = []  # nodes whose TPDO was set up
        self.error = ""                 # why a node could not be set up (the last one)
        self._listening = False
        self._saved: dict = {}          # node -> its own PdoMap of the TPDO, before the feed took it
        #: called with the positions the moment every drive stands at 0 (the homed start), so
        #: that a periodic sampler cannot miss it (PositionSampler sets it)
        self.sink: Callable[[list[int]], None] | None = None
        self._at_zero = False

    # ------------------------------------------------------------------ frames
    def _on_frame(self, frame) -> None:
        if getattr(frame, "direction", "rx") != "rx" or getattr(frame, "rtr", False):
            return
        data = bytes(frame.data)
        node = self._cob.get(frame.can_id)
        if node is not None and len(data) >= 4:             # the feed's TPDO
            value = struct.unpack_from("<i", data, 0)[0]
        elif (frame.can_id - 0x580) in self._nodes and len(data) == 8 and data[0] & 0xE3 == 0x43 \
                and data[1:4] == b"\x64\x60\x00":       # an expedited SDO upload answer of 6064h:0
            node, value = frame.can_id - 0x580, struct.unpack_from("<i", data, 4)[0]
        else:
            return
        stamp = getattr(frame, "timestamp", 0.0) or time.time()
        with self._lock:
            history = self._frames.setdefault(node, collections.deque(maxlen=8))
            if history and stamp < history[-1][0]:
                stamp = history[-1][0]  # never back in time
            history.append((stamp, value))
            self.frames += 1
            known = len(self._frames) == len(self.nodes)
            zero = known and not any(h[-1][1] for h in self._frames.values())
            push = zero and not self._at_zero
            self._at_zero = zero
            counts = [0] * len(self.nodes) if push else None
        if push and self.sink is not None:
            self.sink(counts)

    def latest(self) -> list[float] | None:
        """Every drive's position at the newest instant all of them have reported (interpolated
        between each drive's frames), or None until each has sent one."""
        with self._lock:
            if len(self._frames) < len(self.nodes):
                return None
            t = min(self._frames[n][-1][0] for n in self.nodes)
            return [_position_at(self._frames[n], t) for n in self.nodes]

    # ------------------------------------------------------------------ set-up
    def start(self, stop: threading.Event) -> bool:
        """Wait (until ``stop``) for the bus to be open, then listen and set up every drive's
        TPDO; True when listening.  Runs in the sampler's thread, never on the GUI thread."""
        while not self.server.is_open:
            if stop.wait(0.01):
                return False
        self.server.add_listener(self._on_frame)
        self._listening = True
        for n in self.nodes:
            if stop.is_set():
                break
            try:
                # the drive's own set-up of this TPDO, put back in close()
                self._saved[n] = self.server.read_pdo(n, "tpdo", self.tpdo)
                self.server.configure_pdo(n, "tpdo", self.tpdo, [(POSITION_ACTUAL, 0, 32)],
                                          transmission_type=TPDO_ASYNC, event_timer=self.period_ms)
                self.configured.append(n)
            except Exception as e:  # noqa: BLE001 - no live pose from this drive; the run goes on
                self.error = f"drive {n}: {e}"
                log.info("live pose: cannot set up TPDO%d of node %d: %s", self.tpdo, n, e)
        return True

    def close(self) -> None:
        """Stop listening and give every drive its own set-up of the TPDO back (mapping,
        transmission type, event timer, COB-ID, enabled or not), best effort."""
        if self._listening:
            self.server.remove_listener(self._on_frame)
            self._listening = False
        comm = 0x1800 + self.tpdo - 1
        for n in self.configured:
            if not self.server.is_open:
                break
            saved = self._saved.get(n)
            try:
                self.server.configure_pdo(n, "tpdo", self.tpdo,
                                          [(o.index, o.subindex, o.bits) for o in saved.objects],
                                          transmission_type=saved.transmission_type,
                                          event_timer=saved.event_timer, cob_id=saved.cob_id)
                if not saved.enabled:
                    self.server.sdo_write(n, comm, 1, struct.pack("<I", saved.cob_id | 0x80000000))
            except Exception as e:  # noqa: BLE001 - the drive went away: nothing to put back
                log.info("live pose: cannot restore TPDO%d of node %d: %s", self.tpdo, n, e)
        self.configured = []
        self._saved = {}


def _position_at(history, t: float):
    """The position at time ``t`` from (timestamp, position) pairs, linear between two frames
    (the oldest one's position before them; ints stay ints where no interpolation is needed)."""
    newer = None
    for stamp, value in reversed(history):
        if stamp <= t:
            if newer is None or newer[0] == stamp or newer[1] == value:
                return value
            return value + (newer[1] - value) * (t - stamp) / (newer[0] - stamp)
        newer = (stamp, value)
    return history[0][1]


class PositionSampler:
    """Every ``period_ms``, ``read()`` (a list of counts or None) appended to ``samples``.

    ``source`` (optional) has ``start(stop) -> bool`` and ``close()``, run in the thread before
    the first and after the last reading (a :class:`BusPositions`)."""

    def __init__(self, read: Callable[[], list | None], period_ms: int = 25, source=None,
                 maxlen: int = 100_000):
        self.read = read
        self.period = period_ms / 1000.0
        self.source = source
        self.samples: collections.deque = collections.deque(maxlen=maxlen)
        self._stop = threading.Event()
        if source is not None and hasattr(source, "sink"):
            source.sink = self.samples.append
        self._thread = threading.Thread(target=self._loop, name="live-pose-sampler", daemon=True)

    def start(self) -> "PositionSampler":
        self._thread.start()
        return self

    def _loop(self) -> None:
        try:
            if self.source is not None and not self.source.start(self._stop):
                return
            while True:
                stopping = self._stop.wait(self.period)
                try:  # stopping: one last reading, the positions at the end of the run
                    counts = self.read()
                except Exception:  # noqa: BLE001 - the drives were stopped under us
                    return
                if counts is not None:
                    self.samples.append(list(counts))
                if stopping:
                    return
        finally:
            if self.source is not None:
                self.source.close()

    def take(self) -> list[list]:
        """Every sample since the last call."""
        out = []
        while self.samples:
            out.append(self.samples.popleft())
        return out

    def stop(self, timeout: float = 2.0) -> bool:
        self._stop.set()
        if self._thread.ident is not None:
            self._thread.join(timeout)
        return not self._thread.is_alive()
