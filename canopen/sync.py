"""CiA 301 SYNC producer (COB-ID 0x080) and TIME producer (0x100)."""
from __future__ import annotations

import datetime as _dt
import threading

from .errors import CanFrameError, CanOpenError
from .messages import COB_SYNC, COB_TIME
from .timeobj import encode_time
from . import clock


class SyncProducer:
    """Sends SYNC on a :class:`~canopen.network.Network`, once or every ``period`` seconds."""

    def __init__(self, network):
        self.network = network
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def transmit(self, counter: int | None = None) -> None:
        """One SYNC object, optionally with a counter byte (1..240)."""
        if counter is None:
            self.network.send(COB_SYNC, b"")
        else:
            if not 1 <= counter <= 240:
                raise CanFrameError(f"SYNC counter must be 1 to 240, got {counter}")
            self.network.send(COB_SYNC, bytes([counter]))

    def start(self, period: float, counter_overflow: int = 0) -> None:
        if period <= 0:
            raise CanOpenError(f"SYNC period must be positive, got {period}")
        self.network.require_bus()
        self.stop()
        stop = self._stop = threading.Event()

        def run():
            nxt = clock.monotonic()
            counter = 0
            while not stop.is_set():
                try:
                    if counter_overflow >= 2:
                        counter = counter % counter_overflow + 1
                        self.transmit(counter)
                    else:
                        self.transmit()
                except CanOpenError:
                    break
                nxt += period
                if nxt < clock.monotonic() - period:   # fell behind (a loaded machine): do not burst
                    nxt = clock.monotonic()
                stop.wait(max(0.0, nxt - clock.monotonic()))

        self._thread = threading.Thread(target=run, name="canopen-sync", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)


def send_time(network, when: _dt.datetime | None = None) -> None:
    """The TIME object: milliseconds after midnight and days since 1984-01-01."""
    network.send(COB_TIME, encode_time(when))
