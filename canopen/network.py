"""The owner of the CAN bus: :class:`Network`.

One python-can bus, received through a :class:`can.Notifier`.  Every received frame goes to
the handlers registered for its COB-ID (``subscribe(cob, handler)``) or for its function code
(``subscribe_function(code, handler)``, for services that cover a COB-ID range such as the
heartbeats 0x701-0x77F): a dict look-up, never a scan of every waiter.  Requests that wait for
an answer take a :class:`Waiter` (a handler with a queue) with :meth:`Network.waiter`.

The services (SDO client, NMT master, EMCY consumer, PDO maps, LSS master, SYNC producer) live
in their own modules and only talk to the bus through this class;
:class:`~canopen.server.CanOpenServer` composes them.

Receive errors: python-can's Notifier would end its thread on an exception from ``recv``; our
listener's ``on_error`` records the problem in :attr:`Network.bus_error`, backs off briefly and
returns True, so the Notifier keeps receiving and the bus can recover (bus-off, a pulled cable).
"""
from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from typing import Callable, Iterable

import can

from .errors import BusError, CanFrameError, CanOpenTimeoutError, NotConnectedError
from .messages import CanMessage
from . import clock

log = logging.getLogger(__name__)

CLOSED = object()    # put into waiters' queues when the bus closes

Handler = Callable[[CanMessage], None]


def as_bytes(data, what="data") -> bytes:
    """``data`` as bytes, or a CanFrameError that says what was given (one rule for every service)."""
    if isinstance(data, str):
        raise CanFrameError(f"{what} must be bytes, not text {data!r}")
    if isinstance(data, int) and not isinstance(data, bool):
        raise CanFrameError(f"{what} must be bytes (e.g. b'\\x03' or a list of byte values), got the integer {data}")
    try:
        return bytes(data)
    except (TypeError, ValueError) as exc:
        raise CanFrameError(f"{what} must be bytes or a list of 0..255 integers ({exc})") from None


def call_each(callbacks, *args, what: str = "callback") -> None:
    """Call every callback with ``args``; one that raises is logged, the others still run (a
    service's callbacks run in the Notifier's thread, which must not die of them)."""
    for cb in list(callbacks):
        try:
            cb(*args)
        except Exception:
            log.exception("%s %r failed", what, cb)


class Waiter:
    """A handler that queues the frames ``match`` accepts; see :meth:`Network.waiter`."""

    __slots__ = ("match", "queue")

    def __init__(self, match: Callable[[CanMessage], bool]):
        self.match = match
        self.queue: queue.Queue = queue.Queue()

    def __call__(self, frame: CanMessage) -> None:
        if self.match(frame):
            self.queue.put(frame)


class _Receiver(can.Listener):
    """The Notifier's one listener: hands every message to the network."""

    def __init__(self, network: "Network", stop: threading.Event):
        self.network, self.stop_event = network, stop
        self.failures, self._frames_then = 0, -1

    def __call__(self, msg: can.Message) -> None:      # the Notifier calls this for every message
        self.network._on_message(msg)

    on_message_received = __call__

    def on_error(self, exc: Exception) -> bool:
        """A failing ``recv``: record it, back off (10 ms per failure in a row, at most 0.5 s)
        and go on receiving (True tells the Notifier the error is handled)."""
        if self.network.frames_received != self._frames_then:   # frames came since the last one
            self.failures = 0
        self.failures += 1
        self._frames_then = self.network.frames_received
        self.network._receive_failed(exc, self.failures)
        self.stop_event.wait(min(0.5, 0.01 * self.failures))
        return True

    def stop(self) -> None:
        self.stop_event.set()


def shutdown_bus(bus) -> str | None:
    """Shut down a bus we opened; never raises: the failure's text, or None.  When the driver's
    ``shutdown()`` raises, the bus is still marked shut down by python-can's own
    ``can.BusABC.shutdown`` (it sets ``_is_shutdown`` and stops the periodic tasks; it returns at
    once when the driver got that far), so that ``BusABC.__del__`` does not try again when the
    object is collected -- a "was not properly shut down" warning and the driver's failure once
    more as an "Exception ignored in __del__" at exit.  The one rule for every owner of a bus
    (``canopen.devices.bus.shutdown_bus`` uses it)."""
    if bus is None:
        return None
    try:
        bus.shutdown()
        return None
    except Exception as exc:  # driver specific: OSError, CanOperationError, ...
        detail = str(exc) or type(exc).__name__
        if isinstance(bus, can.BusABC):
            with contextlib.suppress(Exception):
                can.BusABC.shutdown(bus)
        return detail


class _Reader:
    """What the Notifier reads from when a bus-like object lacks BusABC's ``fileno`` (a test
    double or a third-party driver that only has ``recv``/``send``)."""

    def __init__(self, bus):
        self.bus, self.channel_info = bus, getattr(bus, "channel_info", type(bus).__name__)

    def recv(self, timeout=None):
        return self.bus.recv(timeout)

    def fileno(self):
        raise NotImplementedError


class Network:
    """A python-can bus with a Notifier, dispatch by COB-ID and the bus state.

    ``timeout`` is the default wait of :meth:`wait_frame` (and of the services that have no
    time-out of their own: NMT guarding, LSS)."""

    #: seconds the Notifier's thread blocks in one ``recv`` (also the longest wait at close)
    RECV_TIMEOUT = 0.05

    def __init__(self, timeout: float = 1.0):
        self.timeout = float(timeout)
        self.interface: str | None = None
        self.channel = None
        self.bitrate: int | None = None
        self.bus_kwargs: dict = {}
        self.bus: can.BusABC | None = None
        self.owns_bus = True
        self.opened_at = 0.0                     # monotonic time of the last open / attach
        self._notifier: can.Notifier | None = None
        self._stop = threading.Event()
        self.lock = threading.RLock()            # open / close
        self._send_lock = threading.Lock()
        self._order_lock = threading.RLock()     # listeners see a request before its answer
        self._handlers_lock = threading.Lock()
        self._by_cob: dict[int, tuple[Handler, ...]] = {}
        self._by_function: dict[int, tuple[Handler, ...]] = {}
        self._every: tuple[Handler, ...] = ()
        self.waiters: list[Waiter] = []          # every open waiter (to wake them at close)
        self._listeners: tuple[Handler, ...] = ()
        #: the bus problem seen (error frame, bus-off, failing recv/send), or None; cleared when
        #: frames flow again (``last_bus_error`` keeps the last one)
        self.bus_error: str | None = None
        self.last_bus_error: str | None = None
        self.frames_sent = 0
        self.frames_received = 0
        self.frames_at_open = 0                   # frames_received when the bus was opened
        self.receive_failures = 0                 # failing reads in a row (see link_lost)

    # ------------------------------------------------------------------ connection
    @property
    def is_open(self) -> bool:
        return self.bus is not None

    def make_bus(self, interface, channel, bitrate, kwargs) -> can.BusABC:
        args = dict(kwargs)
        if bitrate is not None:
            args["bitrate"] = bitrate
        where = f"{interface}:{channel}" if channel is not None else interface
        try:
            return can.Bus(interface=interface, channel=channel, **args)
        except can.CanInterfaceNotImplementedError as exc:
            raise BusError(f"cannot open CAN bus {where}: {exc} (python-can interfaces: "
                           f"{', '.join(sorted(can.interfaces.VALID_INTERFACES))})") from None
        except Exception as exc:  # python-can raises OSError, CanError, ValueError, ImportError ...
            detail = str(exc) or type(exc).__name__
            raise BusError(f"cannot open CAN bus {where}: {detail}") from None

    def start(self, bus: can.BusABC, owns: bool) -> None:
        """Receive from ``bus`` (already opened) through a new Notifier."""
        self.bus_error = None
        self._stop = threading.Event()           # one per Notifier: a stuck old one stays stopped
        self.opened_at = clock.monotonic()
        self.frames_at_open = self.frames_received
        self.receive_failures = 0
        try:
            reader = bus if hasattr(bus, "fileno") else _Reader(bus)
            notifier = can.Notifier(reader, [_Receiver(self, self._stop)], timeout=self.RECV_TIMEOUT)
        except Exception as exc:   # ValueError: the bus has an active Notifier of someone else
            if owns:
                shutdown_bus(bus)
            raise BusError(f"cannot receive from the CAN bus: {exc}") from None
        self.bus, self.owns_bus, self._notifier = bus, owns, notifier

    def close(self) -> None:
        """Stop the Notifier, wake every waiter (NotConnectedError) and shut the bus down if
        it is ours.  Closing a closed network does nothing."""
        with self.lock:
            bus, self.bus = self.bus, None
            if bus is None:
                return
            self._stop.set()
            notifier, self._notifier = self._notifier, None
            if notifier is not None:   # a handler may close the bus: the Notifier cannot join itself
                in_notifier = threading.current_thread() in getattr(notifier, "_readers", ())
                notifier.stop(timeout=0 if in_notifier else 2.0)
            with self._handlers_lock:
                for w in self.waiters:
                    w.queue.put(CLOSED)
            if self.owns_bus:
                failure = shutdown_bus(bus)
                if failure is not None:
                    log.warning("shutting down the CAN bus failed: %s", failure)

    def require_bus(self) -> can.BusABC:
        bus = self.bus
        if bus is None:
            raise NotConnectedError("the CAN bus is not open: call open() (script: Open INTERFACE:CHANNEL) first")
        return bus

    # ------------------------------------------------------------------ sending
    def send_frame(self, frame: CanMessage) -> None:
        bus = self.require_bus()
        msg = frame.to_can()
        with self._order_lock, self._send_lock:
            try:
                bus.send(msg, timeout=0.5)
            except Exception as exc:
                detail = str(exc) or type(exc).__name__
                hint = f" (the bus reported {self.bus_error})" if self.bus_error else ""
                if self.bus_error is None:
                    self.bus_error = f"send failed: {detail}"
                raise BusError(f"sending frame {frame} failed: {detail}{hint}") from None
            self.frames_sent += 1
            if self.bus_error is not None:
                self.recovered()
            if self._listeners:
                self._notify(CanMessage(frame.can_id, frame.data, frame.rtr, frame.dlc, time.time(), "tx"))

    def send(self, cob_id: int, data=b"", rtr: bool = False) -> None:
        """Send one raw CAN 2.0A frame (COB-ID 0..0x7FF, 0..8 data bytes)."""
        if rtr:
            self.send_frame(CanMessage(cob_id, b"", True, len(as_bytes(data)) if data else 0))
        else:
            self.send_frame(CanMessage(cob_id, as_bytes(data)))

    # ------------------------------------------------------------------ bus monitor listeners
    def add_listener(self, callback: Handler) -> None:
        with self._handlers_lock:
            self._listeners = self._listeners + (callback,)

    def remove_listener(self, callback: Handler) -> None:
        with self._handlers_lock:
            self._listeners = tuple(c for c in self._listeners if c != callback)

    def _notify(self, frame: CanMessage) -> None:
        for callback in self._listeners:
            try:
                callback(frame)
            except Exception:  # a broken listener must not stop the receiver
                log.exception("CAN listener %r failed", callback)

    # ------------------------------------------------------------------ dispatch
    def subscribe(self, cobs: Iterable[int] | None, handler: Handler) -> None:
        """Call ``handler(frame)`` (from the Notifier's thread) for every received frame with one
        of the COB-IDs ``cobs`` (None: every frame)."""
        with self._handlers_lock:
            if cobs is None:
                self._every = self._every + (handler,)
            else:
                for c in set(cobs):
                    self._by_cob[c] = self._by_cob.get(c, ()) + (handler,)

    def unsubscribe(self, cobs: Iterable[int] | None, handler: Handler) -> None:
        with self._handlers_lock:
            if cobs is None:
                self._every = tuple(h for h in self._every if h != handler)
                return
            for c in set(cobs):
                rest = tuple(h for h in self._by_cob.get(c, ()) if h != handler)
                if rest:
                    self._by_cob[c] = rest
                else:
                    self._by_cob.pop(c, None)

    def subscribe_function(self, code: int, handler: Handler) -> None:
        """Call ``handler(frame)`` for every frame whose function code (COB-ID bits 10..7) is
        ``code`` — a service's whole COB-ID range in one entry (e.g. 0xE: 0x700-0x77F)."""
        with self._handlers_lock:
            self._by_function[code] = self._by_function.get(code, ()) + (handler,)

    def unsubscribe_function(self, code: int, handler: Handler) -> None:
        with self._handlers_lock:
            rest = tuple(h for h in self._by_function.get(code, ()) if h != handler)
            if rest:
                self._by_function[code] = rest
            else:
                self._by_function.pop(code, None)

    def handlers(self, cob: int) -> tuple[Handler, ...]:
        """The handlers a frame with COB-ID ``cob`` goes to, in call order."""
        return self._by_function.get(cob >> 7, ()) + self._by_cob.get(cob, ()) + self._every

    def _on_message(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self._on_error_frame(msg)
            return
        if self.bus_error is not None:       # frames flow again: the bus has recovered
            self.recovered()
        try:
            frame = CanMessage.from_can(msg, "rx")
        except CanFrameError:
            return   # 29-bit or FD frames are not ours
        self.frames_received += 1
        if self._listeners:
            with self._order_lock:
                self._notify(frame)
        cob = frame.can_id
        for handlers in (self._by_function.get(cob >> 7), self._by_cob.get(cob), self._every):
            if handlers:
                for h in handlers:
                    try:
                        h(frame)
                    except Exception:
                        log.exception("handling %s failed", frame)

    #: this many failing reads in a row (about 0.15 s with the back-off) and the link is lost
    LINK_LOST_FAILURES = 5

    @property
    def link_lost(self) -> str | None:
        """The receive error, when reading the bus has failed LINK_LOST_FAILURES times in a row
        with no frame between (an adapter unplugged, a network link down); else None."""
        if self.receive_failures >= self.LINK_LOST_FAILURES and self.bus_error:
            return self.bus_error
        return None

    def _receive_failed(self, exc: Exception, failures: int) -> None:
        self.receive_failures = failures
        self.bus_error = f"receive error: {exc}"
        if failures == 1:
            log.warning("CAN receive failed: %s", exc)

    def recovered(self) -> None:
        self.receive_failures = 0
        if self.bus_error is not None:
            log.info("CAN bus recovered from: %s", self.bus_error)
            self.last_bus_error, self.bus_error = self.bus_error, None

    def _on_error_frame(self, msg) -> None:
        # SocketCAN error classes (linux/can/error.h): 0x40 bus-off, 0x04 controller problems,
        # 0x100 the controller restarted (recovered from bus-off)
        cls = msg.arbitration_id
        if cls & 0x100 and not cls & 0x40:
            self.recovered()
            return
        if cls & 0x40:
            self.bus_error = "bus-off"
        elif cls & 0x04:
            self.bus_error = "controller error (error passive / warning)"
        else:
            self.bus_error = f"error frame 0x{cls:X}"
        log.warning("CAN %s", self.bus_error)

    # ------------------------------------------------------------------ waiting
    @contextlib.contextmanager
    def waiter(self, match: Callable[[CanMessage], bool], cobs: Iterable[int] | None = None):
        """A :class:`Waiter` for the received frames that ``match``, offered only the frames with
        the COB-IDs ``cobs`` (None: every frame), for the ``with`` block."""
        w = Waiter(match)
        cobs = None if cobs is None else tuple(set(cobs))
        with self._handlers_lock:
            self.waiters.append(w)
        self.subscribe(cobs, w)
        try:
            yield w
        finally:
            self.unsubscribe(cobs, w)
            with self._handlers_lock:
                with contextlib.suppress(ValueError):
                    self.waiters.remove(w)

    @staticmethod
    def get(waiter: Waiter, timeout: float):
        """The next frame for ``waiter`` within ``timeout`` seconds, or None; NotConnectedError
        if the bus closed meanwhile."""
        try:
            item = waiter.queue.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None
        if item is CLOSED:
            raise NotConnectedError("the CAN bus was closed while waiting for an answer")
        return item

    def wait_frame(self, match: Callable[[CanMessage], bool] | int, timeout: float | None = None,
                   send: Callable[[], None] | None = None, cob: int | None = None) -> CanMessage:
        """Wait for the next received frame that matches (a COB-ID or a predicate; with ``cob``
        the predicate only sees frames with that COB-ID).  ``send`` (optional) is called after
        subscribing, so an answer cannot be missed."""
        if isinstance(match, int):
            cob = match
            match = lambda f: True  # noqa: E731
        self.require_bus()
        timeout = self.timeout if timeout is None else timeout
        with self.waiter(match, None if cob is None else (cob,)) as w:
            if send is not None:
                send()
            frame = self.get(w, timeout)
        if frame is None:
            raise CanOpenTimeoutError(f"no matching CAN frame within {timeout * 1000:.0f} ms")
        return frame

