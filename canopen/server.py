"""The CANopen master: :class:`CanOpenServer`.

One python-can bus, one background receiver thread.  Requests (SDO transfers, LSS services,
node guarding, waits for boot-up or a state) register a *waiter* before they send, the
receiver thread hands every matching frame to it, and the request waits with a time-out.
Every public method is thread-safe; SDO transfers to one node are serialised, transfers to
different nodes may run in parallel.
"""
from __future__ import annotations

import collections
import contextlib
import datetime as _dt
import logging
import queue
import struct
import threading
import time
from typing import Callable, Iterable

import can

from . import lss as _lss
from . import sdo as _sdo
from .emcy import Emergency
from .errors import (BusError, CanFrameError, CanOpenError, CanOpenTimeoutError, LssError,
                     NotConnectedError, SdoAbortError, SdoTimeoutError)
from .messages import (COB_EMCY, COB_HEARTBEAT, COB_LSS_MASTER, COB_LSS_SLAVE, COB_NMT, COB_RPDO,
                       COB_SDO_RX, COB_SDO_TX, COB_SYNC, COB_TIME, COB_TPDO, CanMessage, check_node_id)
from .nmt import NmtCommand, NodeState, nmt_frame

log = logging.getLogger(__name__)

#: bit rates a CANopen bus may use (CiA 301 bit timing table)
VALID_BITRATES = tuple(sorted(_lss.BIT_TIMING_TABLE.values()))

_CLOSED = object()   # sentinel put into waiters' queues when the bus closes


def check_bitrate(bitrate) -> int:
    if isinstance(bitrate, bool) or not isinstance(bitrate, int):
        raise CanOpenError(f"bit rate must be an integer number of bit/s, got {bitrate!r}")
    if bitrate not in VALID_BITRATES:
        allowed = ", ".join(f"{b // 1000}k" for b in VALID_BITRATES)
        raise CanOpenError(f"bit rate {bitrate} bit/s is not a CANopen bit rate (use one of {allowed})")
    return bitrate


def _check_index(index, sub):
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= 0xFFFF:
        raise CanFrameError(f"object index must be 0 to 0xFFFF, got {index!r}")
    if isinstance(sub, bool) or not isinstance(sub, int) or not 0 <= sub <= 0xFF:
        raise CanFrameError(f"sub-index must be 0 to 255, got {sub!r}")


def _as_bytes(data, what="data") -> bytes:
    if isinstance(data, str):
        raise CanFrameError(f"{what} must be bytes, not text {data!r}")
    if isinstance(data, int) and not isinstance(data, bool):
        raise CanFrameError(f"{what} must be bytes (e.g. b'\\x03' or a list of byte values), got the integer {data}")
    try:
        return bytes(data)
    except (TypeError, ValueError) as exc:
        raise CanFrameError(f"{what} must be bytes or a list of 0..255 integers ({exc})") from None


class _Waiter:
    __slots__ = ("match", "queue")

    def __init__(self, match: Callable[[CanMessage], bool]):
        self.match = match
        self.queue: queue.Queue = queue.Queue()


class CanOpenServer:
    """CANopen master on a python-can bus.

    >>> server = CanOpenServer()
    >>> server.open("virtual", "robot", bitrate=500_000)   # doctest: +SKIP
    """

    def __init__(self, sdo_timeout: float = 1.0, timeout: float = 1.0):
        #: default time-out of one SDO request/response step, in seconds
        self.sdo_timeout = float(sdo_timeout)
        #: default time-out of other waits (LSS, guarding), in seconds
        self.timeout = float(timeout)
        self.interface: str | None = None
        self.channel = None
        self.bitrate: int | None = None
        self._bus_kwargs: dict = {}
        self._bus: can.BusABC | None = None
        self._owns_bus = True
        self._rx_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.RLock()          # open/close/init
        self._send_lock = threading.Lock()
        self._order_lock = threading.RLock()
        self._waiters_lock = threading.Lock()
        self._waiters: list[_Waiter] = []                   # every waiter (to wake them at close)
        self._waiters_by_cob: dict[int, tuple[_Waiter, ...]] = {}   # COB-ID -> its waiters
        self._waiters_any: tuple[_Waiter, ...] = ()          # waiters without COB-IDs: see every frame
        self._listeners: list[Callable[[CanMessage], None]] = []
        self._sdo_locks: dict[int, threading.Lock] = collections.defaultdict(threading.Lock)
        self._sdo_locks_guard = threading.Lock()
        self._lss_lock = threading.Lock()
        self._state_cond = threading.Condition()
        self._states: dict[int, NodeState] = {}
        self._state_times: dict[int, float] = {}      # monotonic time of the last state report
        self._bootup_times: dict[int, float] = {}     # monotonic time of the last boot-up
        self._nmt_times: dict[int, float] = {}        # monotonic time of the last NMT command per node
        self._heartbeat_seen: dict[int, float] = {}
        self._guard_toggle: dict[int, int] = {}
        self._guarding: dict[int, tuple[threading.Event, threading.Thread]] = {}
        self._state_callbacks: list[Callable[[int, NodeState, bool], None]] = []
        self._guard_lost: set[int] = set()
        self._emcy_cond = threading.Condition()
        self.emergencies: collections.deque[Emergency] = collections.deque(maxlen=256)
        self._emcy_unread: collections.deque[Emergency] = collections.deque(maxlen=256)
        self._emcy_callbacks: list[Callable[[Emergency], None]] = []
        self._pdo_cond = threading.Condition()
        self._pdo_last: dict[int, tuple[float, bytes]] = {}   # COB-ID -> (time, data)
        self._pdo_callbacks: list[Callable[[CanMessage], None]] = []
        self._pdo_maps: dict[int, object] = {}               # COB-ID -> pdo.PdoMap (TPDO decoders)
        self._rpdo_maps: dict[tuple[int, int], object] = {}  # (node, n) -> pdo.PdoMap
        self._pdo_values: dict[int, dict[str, object]] = {}  # node -> name -> last value
        self._periodic_pdos: dict[tuple[int, int], tuple[threading.Event, threading.Thread]] = {}
        self._sync_thread: threading.Thread | None = None
        self._sync_stop = threading.Event()
        self._sync_counter = 0
        #: the bus problem seen by the receiver (error frame, bus-off, failing recv/send), or None;
        #: cleared when frames flow again (``last_bus_error`` keeps the last one)
        self.bus_error: str | None = None
        self.last_bus_error: str | None = None
        self.frames_sent = 0
        self.frames_received = 0
        self.nodes: dict[int, object] = {}     # node id -> ObjectDictionary (see add_node)

    # ------------------------------------------------------------------ connection
    @property
    def is_open(self) -> bool:
        return self._bus is not None

    @property
    def bus(self) -> can.BusABC | None:
        return self._bus

    def open(self, interface: str, channel=None, bitrate: int | None = None, **kwargs) -> None:
        """Open a python-can bus (``interface`` as python-can names it, e.g. ``virtual``,
        ``socketcan``, ``slcan``, ``pcan``, ``kvaser``, ``ixxat``) and start the receiver.

        If the server is already open, the old bus is closed first.  Raises
        :class:`~canopen.errors.BusError` (a CanOpenError) when the bus cannot be opened;
        the server then stays closed and usable.
        """
        if not isinstance(interface, str) or not interface.strip():
            raise BusError(f"CAN interface must be a name such as 'virtual' or 'socketcan', got {interface!r}")
        if bitrate is not None:
            check_bitrate(bitrate)
        with self._lock:
            self.close()
            if bitrate is None:
                bitrate = self.bitrate          # set by init() before open()
            bus = self._make_bus(interface.strip(), channel, bitrate, kwargs)
            self.interface, self.channel, self._bus_kwargs = interface.strip(), channel, dict(kwargs)
            if bitrate is not None:
                self.bitrate = bitrate
            self._start(bus, owns=True)

    def attach(self, bus: can.BusABC, bitrate: int | None = None) -> None:
        """Use an already opened python-can bus (the server will not shut it down)."""
        with self._lock:
            self.close()
            self.interface = getattr(bus, "interface", None) or type(bus).__name__
            self.channel = getattr(bus, "channel_info", None)
            self.bitrate = bitrate
            self._start(bus, owns=False)

    def _make_bus(self, interface, channel, bitrate, kwargs) -> can.BusABC:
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

    def _start(self, bus, owns):
        self._bus = bus
        self._owns_bus = owns
        self.bus_error = None
        self._stop = threading.Event()     # one per receiver thread: a stuck old one stays stopped
        now = time.monotonic()
        with self._state_cond:
            self._opened_at = now
        self._rx_thread = threading.Thread(target=self._receive_loop, args=(bus, self._stop),
                                           name="canopen-receiver", daemon=True)
        self._rx_thread.start()

    def init(self, bitrate: int) -> None:
        """Set the bit rate (10k ... 1M).  An open hardware bus is re-opened at the new rate
        (python-can sets the rate when a bus is created); a virtual bus just records it; a
        closed server uses it at the next :meth:`open`."""
        check_bitrate(bitrate)
        with self._lock:
            if self._bus is not None and bitrate != self.bitrate and self._owns_bus \
                    and self.interface != "virtual":   # a virtual bus has no bit rate to change
                interface, channel, kwargs = self.interface, self.channel, self._bus_kwargs
                self.close()
                self.open(interface, channel, bitrate, **kwargs)
            self.bitrate = bitrate

    def close(self) -> None:
        """Stop the receiver and shut the bus down.  Closing a closed server does nothing."""
        with self._lock:
            self.stop_sync()
            self.stop_pdo()
            self.stop_node_guarding()
            self.stop_trace()
            bus, self._bus = self._bus, None
            if bus is None:
                return
            self._stop.set()
            if self._rx_thread is not None and self._rx_thread is not threading.current_thread():
                self._rx_thread.join(timeout=2.0)
            self._rx_thread = None
            with self._waiters_lock:
                for w in self._waiters:
                    w.queue.put(_CLOSED)
            if self._owns_bus:
                try:
                    bus.shutdown()
                except Exception as exc:  # pragma: no cover - driver specific
                    log.warning("shutting down the CAN bus failed: %s", exc)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ listeners
    def add_listener(self, callback: Callable[[CanMessage], None]) -> None:
        """Call ``callback(frame)`` for every frame sent (``frame.direction == 'tx'``) and
        received (``'rx'``), in bus order.  Called from the sending thread / the receiver
        thread: keep it short, thread-safe and non-blocking (e.g. put the frame into a queue)."""
        with self._waiters_lock:
            self._listeners = self._listeners + [callback]

    def remove_listener(self, callback) -> None:
        with self._waiters_lock:
            self._listeners = [c for c in self._listeners if c is not callback]

    def _notify(self, frame: CanMessage):
        for callback in self._listeners:
            try:
                callback(frame)
            except Exception:  # a broken listener must not kill the receiver
                log.exception("CAN listener %r failed", callback)

    # ------------------------------------------------------------------ sending
    def _require_bus(self) -> can.BusABC:
        bus = self._bus
        if bus is None:
            raise NotConnectedError("the CAN bus is not open: call open() (script: Open INTERFACE:CHANNEL) first")
        return bus

    def send_frame(self, frame: CanMessage) -> None:
        bus = self._require_bus()
        msg = frame.to_can()
        # _order_lock keeps listeners seeing a request before its answer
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
                self._recovered()
            if self._listeners:
                self._notify(CanMessage(frame.can_id, frame.data, frame.rtr, frame.dlc, time.time(), "tx"))

    def send(self, cob_id: int, data=b"", rtr: bool = False) -> None:
        """Send one raw CAN 2.0A frame (COB-ID 0..0x7FF, 0..8 data bytes)."""
        if rtr:
            self.send_frame(CanMessage(cob_id, b"", True, len(_as_bytes(data)) if data else 0))
        else:
            self.send_frame(CanMessage(cob_id, _as_bytes(data)))

    # ------------------------------------------------------------------ receiving
    def _receive_loop(self, bus, stop: threading.Event):
        failures = 0
        while not stop.is_set():
            try:
                msg = bus.recv(timeout=0.05)
            except Exception as exc:
                failures += 1
                self.bus_error = f"receive error: {exc}"
                if failures == 1:
                    log.warning("CAN receive failed: %s", exc)
                stop.wait(min(0.5, 0.01 * failures))
                continue
            failures = 0
            if msg is None:
                continue
            if msg.is_error_frame:
                self._on_error_frame(msg)
                continue
            if self.bus_error is not None:       # frames flow again: the bus has recovered
                self._recovered()
            try:
                frame = CanMessage.from_can(msg, "rx")
            except CanFrameError:
                continue   # 29-bit or FD frames are not ours
            self.frames_received += 1
            try:
                self._dispatch(frame)
            except Exception:
                log.exception("dispatching %s failed", frame)

    def _recovered(self):
        if self.bus_error is not None:
            log.info("CAN bus recovered from: %s", self.bus_error)
            self.last_bus_error, self.bus_error = self.bus_error, None

    def _on_error_frame(self, msg):
        # SocketCAN error classes (linux/can/error.h): 0x40 bus-off, 0x04 controller problems,
        # 0x100 the controller restarted (recovered from bus-off)
        cls = msg.arbitration_id
        if cls & 0x100 and not cls & 0x40:
            self._recovered()
            return
        if cls & 0x40:
            self.bus_error = "bus-off"
        elif cls & 0x04:
            self.bus_error = "controller error (error passive / warning)"
        else:
            self.bus_error = f"error frame 0x{cls:X}"
        log.warning("CAN %s", self.bus_error)

    def _dispatch(self, frame: CanMessage):
        if self._listeners:
            with self._order_lock:
                self._notify(frame)
        cob = frame.can_id
        if 0x701 <= cob <= 0x77F:
            if not frame.rtr and frame.data:
                self._on_state(cob - COB_HEARTBEAT, frame.data[0])
        elif 0x081 <= cob <= 0x0FF:
            if not frame.rtr:
                self._on_emcy(cob - COB_EMCY, frame)
        elif (cob in self._pdo_maps or (0x181 <= cob <= 0x4FF and (cob & 0x7F) and (cob >> 7) in (3, 5, 7, 9))) \
                and not frame.rtr:
            self._on_pdo(frame)
        # frames go by COB-ID to the waiters for it (no scan of every waiter for every frame)
        for w in self._waiters_by_cob.get(cob, ()):
            if w.match(frame):
                w.queue.put(frame)
        for w in self._waiters_any:
            if w.match(frame):
                w.queue.put(frame)

    @contextlib.contextmanager
    def _subscribe(self, match: Callable[[CanMessage], bool], cobs: Iterable[int] | None = None):
        """A waiter for the received frames that ``match``; with ``cobs`` only frames with these
        COB-IDs are offered to it (the receiver looks them up by COB-ID)."""
        w = _Waiter(match)
        cobs = None if cobs is None else tuple(set(cobs))
        with self._waiters_lock:
            self._waiters.append(w)
            if cobs is None:
                self._waiters_any = self._waiters_any + (w,)
            else:
                for c in cobs:
                    self._waiters_by_cob[c] = self._waiters_by_cob.get(c, ()) + (w,)
        try:
            yield w
        finally:
            with self._waiters_lock:
                with contextlib.suppress(ValueError):
                    self._waiters.remove(w)
                if cobs is None:
                    self._waiters_any = tuple(x for x in self._waiters_any if x is not w)
                else:
                    for c in cobs:
                        rest = tuple(x for x in self._waiters_by_cob.get(c, ()) if x is not w)
                        if rest:
                            self._waiters_by_cob[c] = rest
                        else:
                            self._waiters_by_cob.pop(c, None)

    def _get(self, waiter: _Waiter, deadline: float):
        """Next frame for ``waiter`` or None at the deadline; BusError if the bus closed."""
        remaining = deadline - time.monotonic()
        try:
            item = waiter.queue.get(timeout=max(0.0, remaining))
        except queue.Empty:
            return None
        if item is _CLOSED:
            raise NotConnectedError("the CAN bus was closed while waiting for an answer")
        return item

    def wait_frame(self, match: Callable[[CanMessage], bool] | int, timeout: float | None = None,
                   send: Callable[[], None] | None = None, cob: int | None = None) -> CanMessage:
        """Wait for the next received frame that matches (a COB-ID or a predicate; with
        ``cob`` the predicate only sees frames with that COB-ID).
        ``send`` (optional) is called after subscribing, so an answer cannot be missed."""
        if isinstance(match, int):
            cob = match
            match = lambda f: True  # noqa: E731
        self._require_bus()
        timeout = self.timeout if timeout is None else timeout
        with self._subscribe(match, None if cob is None else (cob,)) as w:
            if send is not None:
                send()
            frame = self._get(w, time.monotonic() + timeout)
        if frame is None:
            raise CanOpenTimeoutError(f"no matching CAN frame within {timeout * 1000:.0f} ms")
        return frame

    # ------------------------------------------------------------------ NMT
    def nmt(self, command: int | NmtCommand, node: int = 0) -> None:
        """Send an NMT command to ``node`` (0 = all nodes)."""
        check_node_id(node, allow_broadcast=True)
        command = NmtCommand(command)
        now = time.monotonic()
        with self._state_cond:
            if node == 0:
                for n in set(self._states) | set(self._nmt_times) | set(self._bootup_times):
                    self._nmt_times[n] = now
                self._nmt_times[0] = now
            else:
                self._nmt_times[node] = now
        self.send(COB_NMT, nmt_frame(command, node))

    def nmt_start(self, node: int = 0) -> None:
        self.nmt(NmtCommand.START, node)

    def nmt_stop(self, node: int = 0) -> None:
        self.nmt(NmtCommand.STOP, node)

    def nmt_pre_operational(self, node: int = 0) -> None:
        self.nmt(NmtCommand.PRE_OPERATIONAL, node)

    def nmt_reset_node(self, node: int = 0) -> None:
        self.nmt(NmtCommand.RESET_NODE, node)

    def nmt_reset_communication(self, node: int = 0) -> None:
        self.nmt(NmtCommand.RESET_COMMUNICATION, node)

    def _on_state(self, node: int, byte: int):
        now = time.monotonic()
        raw = byte & 0x7F
        try:
            state = NodeState(raw)
        except ValueError:
            return
        bootup = state is NodeState.INITIALISING
        with self._state_cond:
            if bootup:
                self._bootup_times[node] = now
                self._guard_toggle.pop(node, None)     # the node starts toggling afresh
                state = NodeState.PRE_OPERATIONAL   # a node enters pre-operational after boot-up
            changed = bootup or self._states.get(node) != state
            self._states[node] = state
            self._state_times[node] = now
            self._state_cond.notify_all()
        if changed:
            for cb in list(self._state_callbacks):
                try:
                    cb(node, state, bootup)
                except Exception:
                    log.exception("node state callback failed")

    def on_node_state(self, callback: Callable[[int, NodeState, bool], None]) -> None:
        """Call ``callback(node, state, bootup)`` from the receiver thread whenever a node
        boots (``bootup`` True) or reports a different NMT state."""
        self._state_callbacks.append(callback)

    def node_state(self, node: int) -> NodeState | None:
        """Last NMT state reported by ``node`` (boot-up, heartbeat or guarding), or None."""
        check_node_id(node)
        with self._state_cond:
            return self._states.get(node)

    def known_nodes(self) -> dict[int, NodeState]:
        with self._state_cond:
            return dict(self._states)

    def _since(self, node):
        return max(self._nmt_times.get(node, 0.0), self._nmt_times.get(0, 0.0),
                   getattr(self, "_opened_at", 0.0))

    def wait_bootup(self, node: int, timeout: float = 5.0) -> None:
        """Wait until ``node`` has sent a boot-up message since the last NMT command to it
        (or since the bus was opened).  Raises CanOpenTimeoutError."""
        check_node_id(node)
        self._require_bus()
        deadline = time.monotonic() + timeout
        with self._state_cond:
            while self._bootup_times.get(node, -1.0) < self._since(node):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise CanOpenTimeoutError(
                        f"node {node} sent no boot-up message within {timeout * 1000:.0f} ms")
                if self._bus is None:
                    raise NotConnectedError("the CAN bus was closed while waiting for a boot-up")
                self._state_cond.wait(min(remaining, 0.1))

    def wait_state(self, node: int, state, timeout: float = 5.0, guard_interval: float = 0.1) -> None:
        """Wait until ``node`` reports ``state`` ('pre-operational', 'operational', 'stopped').

        Only reports newer than the last NMT command to the node count.  If no heartbeat
        arrives, the node is polled with node-guarding remote frames every ``guard_interval``.
        """
        check_node_id(node)
        want = NodeState.parse(state)
        self._require_bus()
        deadline = time.monotonic() + timeout
        last_guard = time.monotonic()
        while True:
            with self._state_cond:
                since = self._since(node)
                if self._states.get(node) == want and self._state_times.get(node, -1.0) >= since:
                    return
                now = time.monotonic()
                if now >= deadline:
                    seen = self._states.get(node)
                    raise CanOpenTimeoutError(
                        f"node {node} did not report state {want.label} within {timeout * 1000:.0f} ms"
                        + (f" (last reported: {seen.label})" if seen is not None else " (no report at all)"))
                self._state_cond.wait(min(deadline - now, guard_interval / 2))
            now = time.monotonic()
            if now - last_guard >= guard_interval and now - self._state_times.get(node, 0.0) >= guard_interval:
                last_guard = now
                try:   # no heartbeat lately: ask with a node-guarding remote frame
                    self.guard(node, timeout=max(0.001, min(guard_interval, deadline - now)))
                except NotConnectedError:
                    raise
                except CanOpenError:
                    pass

    def guard(self, node: int, timeout: float | None = None) -> NodeState:
        """Node guarding: send a remote frame to 0x700+node and return the reported state.
        The toggle bit is checked; a repeated toggle raises CanOpenError."""
        check_node_id(node)
        timeout = self.timeout if timeout is None else timeout
        cob = COB_HEARTBEAT + node
        with self._sdo_lock(-node):   # one guarding request per node at a time
            # a boot-up message (0x00) is not an answer to the guarding request
            try:
                frame = self.wait_frame(
                    lambda f: f.can_id == cob and not f.rtr and len(f.data) == 1 and f.data[0] & 0x7F,
                    timeout, send=lambda: self.send(cob, rtr=True, data=b"\x00"), cob=cob)
            except CanOpenTimeoutError:
                raise CanOpenTimeoutError(f"node {node} did not answer node guarding within "
                                          f"{timeout * 1000:.0f} ms") from None
            toggle = frame.data[0] >> 7
            with self._state_cond:
                prev = self._guard_toggle.get(node)
                self._guard_toggle[node] = toggle
        state = NodeState.parse(frame.data[0] & 0x7F)
        if prev is not None and prev == toggle:
            raise CanOpenError(f"node guarding of node {node}: toggle bit did not alternate")
        return state

    def start_node_guarding(self, node: int, guard_time: float = 0.1, life_time_factor: int = 3,
                            on_lost: Callable[[int], None] | None = None, configure: bool = True) -> None:
        """Guard ``node`` every ``guard_time`` seconds in a background thread.  If it does not
        answer for ``guard_time * life_time_factor``, ``on_lost(node)`` is called once and
        :meth:`guarding_lost` turns True (until the node answers again).  With ``configure``
        the node's guard time (100Ch) and life time factor (100Dh) are written first, so the
        node can detect a lost master (life guarding)."""
        check_node_id(node)
        if guard_time <= 0 or life_time_factor < 1:
            raise CanOpenError("guard time must be positive and the life time factor at least 1")
        if configure:
            self.sdo_write(node, 0x100C, 0, struct.pack("<H", int(round(guard_time * 1000))))
            self.sdo_write(node, 0x100D, 0, bytes([life_time_factor]))
        self.stop_node_guarding(node)
        stop = threading.Event()
        lost_after = guard_time * life_time_factor

        def run():
            last_ok = time.monotonic()
            while not stop.is_set():
                t0 = time.monotonic()
                try:
                    self.guard(node, timeout=guard_time)
                    last_ok = time.monotonic()
                    self._guard_lost.discard(node)
                except NotConnectedError:
                    break
                except CanOpenError:
                    if time.monotonic() - last_ok >= lost_after and node not in self._guard_lost:
                        self._guard_lost.add(node)
                        log.warning("node guarding: node %d lost", node)
                        if on_lost is not None:
                            try:
                                on_lost(node)
                            except Exception:
                                log.exception("on_lost callback failed")
                stop.wait(max(0.0, guard_time - (time.monotonic() - t0)))

        thread = threading.Thread(target=run, name=f"canopen-guard-{node}", daemon=True)
        self._guarding[node] = (stop, thread)
        thread.start()

    def stop_node_guarding(self, node: int | None = None) -> None:
        """Stop guarding ``node`` (or every node)."""
        nodes = list(self._guarding) if node is None else [node]
        for n in nodes:
            item = self._guarding.pop(n, None)
            if item is not None:
                item[0].set()
                if item[1] is not threading.current_thread():
                    item[1].join(timeout=2.0)

    def guarding_lost(self, node: int) -> bool:
        return node in self._guard_lost

    def heartbeat_age(self, node: int) -> float | None:
        """Seconds since ``node`` last reported its state, or None if it never did."""
        with self._state_cond:
            t = self._state_times.get(node)
        return None if t is None else time.monotonic() - t

    def lost_nodes(self, consumer_time: float) -> list[int]:
        """Heartbeat consumer: nodes whose last report is older than ``consumer_time`` seconds."""
        now = time.monotonic()
        with self._state_cond:
            return sorted(n for n, t in self._state_times.items() if now - t > consumer_time)

    # ------------------------------------------------------------------ SDO client
    def _sdo_lock(self, node) -> threading.Lock:
        with self._sdo_locks_guard:
            return self._sdo_locks[node]

    #: the answers an initiate request (by its client command specifier) can get, besides an abort
    _INITIATE_ANSWERS = {_sdo.CCS_UPLOAD_INITIATE: (_sdo.SCS_UPLOAD_INITIATE,),
                         _sdo.CCS_DOWNLOAD_INITIATE: (_sdo.SCS_DOWNLOAD_INITIATE,),
                         _sdo.CCS_BLOCK_DOWNLOAD: (_sdo.SCS_BLOCK_DOWNLOAD,),
                         _sdo.CCS_BLOCK_UPLOAD: (_sdo.SCS_BLOCK_UPLOAD, _sdo.SCS_UPLOAD_INITIATE)}

    def _sdo_exchange(self, w: _Waiter, node, payload: bytes, index, sub, timeout, what="response",
                      initiate: bool = False):
        """Send one SDO request and return the 8 answer bytes.  For an initiate request, answers
        about another object or of another kind (late answers of an earlier, timed-out transfer,
        or of another master's transfer to the node) are skipped."""
        self.send(COB_SDO_RX + node, payload)
        deadline = time.monotonic() + timeout
        while True:
            resp = self._get(w, deadline)
            if resp is None:
                with contextlib.suppress(CanOpenError):
                    self.send(COB_SDO_RX + node, _sdo.abort(index, sub, _sdo.ABORT_TIMEOUT))
                raise SdoTimeoutError(node, index, sub, timeout, what)
            data = resp.data
            if len(data) != 8:
                self._client_abort(node, index, sub, _sdo.ABORT_COMMAND)
            if initiate and (_sdo.parse_mux(data) != (index, sub) or (
                    data[0] >> 5 != _sdo.CS_ABORT
                    and data[0] >> 5 not in self._INITIATE_ANSWERS.get(payload[0] >> 5, (data[0] >> 5,)))):
                log.info("node %d: ignoring a late SDO answer %s", node, data.hex(" "))
                continue
            if data[0] >> 5 == _sdo.CS_ABORT:
                raise SdoAbortError(_sdo.parse_abort_code(data), node=node, index=index, subindex=sub)
            return data

    def _client_abort(self, node, index, sub, code):
        with contextlib.suppress(CanOpenError):
            self.send(COB_SDO_RX + node, _sdo.abort(index, sub, code))
        raise SdoAbortError(code, node=node, index=index, subindex=sub, sent_by_client=True)

    def _check_mux(self, node, data, index, sub):
        if _sdo.parse_mux(data) != (index, sub):
            self._client_abort(node, index, sub, _sdo.ABORT_COMMAND)

    def sdo_read(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
                 block: bool = False) -> bytes:
        """SDO upload of object ``index:subindex`` from ``node``; expedited or segmented as the
        server chooses (``block=True`` asks for a block upload).  Returns the raw bytes.

        Raises SdoAbortError (code and CiA 301 meaning) or SdoTimeoutError.
        """
        check_node_id(node)
        _check_index(index, subindex)
        if block:
            return self.sdo_block_read(node, index, subindex, timeout)
        timeout = self.sdo_timeout if timeout is None else timeout
        cob = COB_SDO_TX + node
        with self._sdo_lock(node), self._subscribe(lambda f: not f.rtr, (cob,)) as w:
            return self._upload(w, node, index, subindex, timeout)

    def _upload(self, w, node, index, subindex, timeout, data: bytes | None = None) -> bytes:
        """A normal (expedited or segmented) upload; ``data`` is the initiate answer if it has
        already come (a block upload the server switched to a normal one)."""
        if data is None:
            data = self._sdo_exchange(w, node, _sdo.upload_initiate(index, subindex), index, subindex, timeout,
                                      initiate=True)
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
        while True:
            seg = self._sdo_exchange(w, node, _sdo.upload_segment_request(toggle), index, subindex,
                                     timeout, "upload segment")
            if seg[0] >> 5 != _sdo.SCS_UPLOAD_SEGMENT:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            if (seg[0] >> 4) & 1 != toggle:
                self._client_abort(node, index, subindex, _sdo.ABORT_TOGGLE)
            n = 7 - ((seg[0] >> 1) & 7)
            buf += seg[1:1 + n]
            if size is not None and len(buf) > size:
                self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_HIGH)
            if seg[0] & 0x01:
                break
            toggle ^= 1
        if size is not None and len(buf) != size:
            self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_LOW)
        return bytes(buf)

    def sdo_write(self, node: int, index: int, subindex: int, data, timeout: float | None = None,
                  segmented: bool | None = None, block: bool = False) -> None:
        """SDO download of ``data`` (bytes) to ``node``'s object ``index:subindex``.

        Up to 4 bytes go expedited, longer data segmented (``segmented=True`` forces the
        segmented protocol, ``block=True`` uses block download).
        Raises SdoAbortError (code and CiA 301 meaning) or SdoTimeoutError.
        """
        check_node_id(node)
        _check_index(index, subindex)
        data = _as_bytes(data, "SDO data")
        if len(data) > 0xFFFFFFFF:
            raise CanFrameError("SDO data longer than 4 GiB")
        if block:
            return self.sdo_block_write(node, index, subindex, data, timeout)
        timeout = self.sdo_timeout if timeout is None else timeout
        cob = COB_SDO_TX + node
        expedited = 1 <= len(data) <= 4 and not segmented
        with self._sdo_lock(node), self._subscribe(lambda f: not f.rtr, (cob,)) as w:
            if expedited:
                init = _sdo.download_initiate(index, subindex, data)
            else:
                init = _sdo._mux(0x21, index, subindex, struct.pack("<I", len(data)))
            resp = self._sdo_exchange(w, node, init, index, subindex, timeout, initiate=True)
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
                resp = self._sdo_exchange(w, node, _sdo.download_segment(toggle, chunk, last), index,
                                          subindex, timeout, "segment acknowledgement")
                if resp[0] >> 5 != _sdo.SCS_DOWNLOAD_SEGMENT:
                    self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
                if (resp[0] >> 4) & 1 != toggle:
                    self._client_abort(node, index, subindex, _sdo.ABORT_TOGGLE)
                if last:
                    return
                toggle ^= 1

    # -- block transfer ---------------------------------------------------------------------
    def sdo_block_write(self, node: int, index: int, subindex: int, data, timeout: float | None = None) -> None:
        """SDO block download (CiA 301 7.2.4.3.9) with CRC."""
        check_node_id(node)
        _check_index(index, subindex)
        data = _as_bytes(data, "SDO data")
        timeout = self.sdo_timeout if timeout is None else timeout
        cob = COB_SDO_TX + node
        with self._sdo_lock(node), self._subscribe(lambda f: not f.rtr, (cob,)) as w:
            resp = self._sdo_exchange(w, node, _sdo.block_download_initiate(index, subindex, len(data)),
                                      index, subindex, timeout, initiate=True)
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
                    self.send(COB_SDO_RX + node, bytes([(0x80 if done else 0) | seqno]) + chunk.ljust(7, b"\x00"))
                resp = self._get(w, time.monotonic() + timeout)
                if resp is None:
                    self._timeout_abort(node, index, subindex, timeout, "block acknowledgement")
                d = self._block_frame(node, index, subindex, resp)
                if d[0] != 0xA2:
                    self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
                ackseq, blksize = d[1], d[2]
                if ackseq > seqno:
                    self._client_abort(node, index, subindex, _sdo.ABORT_SEQUENCE)
                if ackseq != seqno:   # resend from the first lost segment
                    pos = block_start + 7 * ackseq
                    done = False
                if not 1 <= blksize <= 127:
                    self._client_abort(node, index, subindex, _sdo.ABORT_BLOCK_SIZE)
            crc = _sdo.crc16_ccitt(data) if server_crc else 0
            resp = self._sdo_exchange(w, node, _sdo.block_download_end(7 - last_len if data else 7, crc),
                                      index, subindex, timeout)
            if resp[0] != 0xA1:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)

    def _timeout_abort(self, node, index, sub, timeout, what):
        with contextlib.suppress(CanOpenError):
            self.send(COB_SDO_RX + node, _sdo.abort(index, sub, _sdo.ABORT_TIMEOUT))
        raise SdoTimeoutError(node, index, sub, timeout, what)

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

    def sdo_block_read(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
                       blksize: int = 127) -> bytes:
        """SDO block upload (CiA 301 7.2.4.3.13) with CRC.  Falls back to a normal upload if
        the server answers the initiate with a normal upload (protocol switch) or refuses it as
        an unknown command (abort 0x05040001: a server without block transfer).

        ``timeout`` bounds every step and runs from the last frame that took the transfer
        further: frames that do not (wrong sequence numbers, repeats) do not extend it."""
        check_node_id(node)
        _check_index(index, subindex)
        timeout = self.sdo_timeout if timeout is None else timeout
        cob = COB_SDO_TX + node
        with self._sdo_lock(node), self._subscribe(lambda f: not f.rtr, (cob,)) as w:
            try:
                resp = self._sdo_exchange(w, node, _sdo.block_upload_initiate(index, subindex, blksize),
                                          index, subindex, timeout, initiate=True)
            except SdoAbortError as e:
                if e.code != _sdo.ABORT_COMMAND or getattr(e, "sent_by_client", False):
                    raise
                log.info("node %d has no SDO block upload: using a normal upload", node)
                return self._upload(w, node, index, subindex, timeout)
            if resp[0] >> 5 == _sdo.SCS_UPLOAD_INITIATE:       # protocol switch
                return self._upload(w, node, index, subindex, timeout, resp)
            if resp[0] >> 5 != _sdo.SCS_BLOCK_UPLOAD or resp[0] & 0x01 != 0:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            self._check_mux(node, resp, index, subindex)
            server_crc = bool(resp[0] & 0x04)
            size = struct.unpack_from("<I", resp, 4)[0] if resp[0] & 0x02 else None
            buf = bytearray()
            self.send(COB_SDO_RX + node, _sdo.block_upload_start())
            deadline = time.monotonic() + timeout
            while True:
                expected = 1
                last_seg = False
                block_bytes = bytearray()
                while True:
                    seg = self._get(w, deadline)
                    if seg is None:
                        self._timeout_abort(node, index, subindex, timeout, "block segment")
                    d = self._block_frame(node, index, subindex, seg, segment=True)
                    seqno = d[0] & 0x7F
                    if seqno == expected:
                        block_bytes += d[1:8]
                        last_seg = bool(d[0] & 0x80)
                        expected += 1
                        deadline = time.monotonic() + timeout     # progress: the next step's time-out
                    if last_seg or seqno >= blksize:
                        break
                buf += block_bytes
                if size is not None and len(buf) > size + 7:
                    self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH_HIGH)
                self.send(COB_SDO_RX + node, _sdo.block_upload_ack(expected - 1, blksize))
                if last_seg:
                    break
            end = self._get(w, time.monotonic() + timeout)
            if end is None:
                self._timeout_abort(node, index, subindex, timeout, "block end")
            d = self._block_frame(node, index, subindex, end)
            if d[0] & 0xE3 != 0xC1:
                self._client_abort(node, index, subindex, _sdo.ABORT_COMMAND)
            unused = (d[0] >> 2) & 7
            if unused:
                del buf[-unused:]
            if size is not None and len(buf) != size:
                self._client_abort(node, index, subindex, _sdo.ABORT_LENGTH)
            if server_crc and struct.unpack_from("<H", d, 1)[0] != _sdo.crc16_ccitt(buf):
                self._client_abort(node, index, subindex, _sdo.ABORT_CRC)
            self.send(COB_SDO_RX + node, _sdo.block_upload_end_response())
            return bytes(buf)

    # -- typed / named access through an object dictionary ----------------------------------
    def add_node(self, node: int, od) -> None:
        """Register an object dictionary (``canopen.od.ObjectDictionary`` or an EDS/DCF path)
        for ``node``, so its objects can be addressed by name with :meth:`read` / :meth:`write`
        and its TPDOs decoded."""
        from .od import ObjectDictionary
        check_node_id(node)
        if not isinstance(od, ObjectDictionary):
            from .eds import load_eds
            od = load_eds(od, node_id=node)
        self.nodes[node] = od

    def node(self, node: int, od=None):
        """The node as PyPI canopen's ``RemoteNode``: ``.sdo["Controlword"].raw``, ``.sdo.open()``,
        ``.nmt.state``, ``.emcy.active`` (see :mod:`canopen.remote`); ``od`` as :meth:`add_node`."""
        from .remote import RemoteNode
        return RemoteNode(self, node, od)

    def _var(self, node, key, subindex=None):
        od = self.nodes.get(node)
        if od is None:
            from .errors import ObjectDictionaryError
            if isinstance(key, int) and subindex is not None:
                return None
            raise ObjectDictionaryError(f"node {node} has no object dictionary: call add_node() first")
        return od.find(key, subindex)

    def read(self, node: int, key, subindex: int | None = None, timeout: float | None = None):
        """Read an object by name (``'Statusword'``, ``'Identity object.Vendor-ID'``) or index,
        decoded with its data type from the node's object dictionary.  ``read(node, index, sub)``
        of a node without an object dictionary returns the raw bytes (as :meth:`sdo_read`)."""
        var = self._var(node, key, subindex)
        if var is None:
            return self.sdo_read(node, key, subindex, timeout)
        raw = self.sdo_read(node, var.index, var.subindex, timeout)
        return var.decode(raw)

    def write(self, node: int, key, value, subindex: int | None = None, timeout: float | None = None) -> None:
        """Write an object by name or index, encoded with its data type; ``write(node, index,
        value, sub)`` of a node without an object dictionary takes ``value`` as raw bytes."""
        var = self._var(node, key, subindex)
        if var is None:
            return self.sdo_write(node, key, subindex, value, timeout)
        self.sdo_write(node, var.index, var.subindex, var.encode(value), timeout)

    # ------------------------------------------------------------------ SYNC / TIME
    def sync(self, counter: int | None = None) -> None:
        """Send one SYNC object (COB-ID 0x080), optionally with a counter byte (1..240)."""
        if counter is None:
            self.send(COB_SYNC, b"")
        else:
            if not 1 <= counter <= 240:
                raise CanFrameError(f"SYNC counter must be 1 to 240, got {counter}")
            self.send(COB_SYNC, bytes([counter]))

    def start_sync(self, period: float, counter_overflow: int = 0) -> None:
        """Produce SYNC every ``period`` seconds in a background thread until :meth:`stop_sync`."""
        if period <= 0:
            raise CanOpenError(f"SYNC period must be positive, got {period}")
        self._require_bus()
        self.stop_sync()
        stop = self._sync_stop = threading.Event()

        def run():
            nxt = time.monotonic()
            counter = 0
            while not stop.is_set():
                try:
                    if counter_overflow >= 2:
                        counter = counter % counter_overflow + 1
                        self.sync(counter)
                    else:
                        self.sync()
                except CanOpenError:
                    break
                nxt += period
                if nxt < time.monotonic() - period:   # fell behind (a loaded machine): do not burst
                    nxt = time.monotonic()
                stop.wait(max(0.0, nxt - time.monotonic()))

        self._sync_thread = threading.Thread(target=run, name="canopen-sync", daemon=True)
        self._sync_thread.start()

    def stop_sync(self) -> None:
        self._sync_stop.set()
        t, self._sync_thread = self._sync_thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)

    def send_time(self, when: _dt.datetime | None = None) -> None:
        """Send the TIME object (0x100): milliseconds after midnight and days since 1984-01-01."""
        from .timeobj import encode_time
        self.send(COB_TIME, encode_time(when))

    # ------------------------------------------------------------------ EMCY
    def _on_emcy(self, node, frame):
        emcy = Emergency.from_data(node, frame.data, frame.timestamp)
        with self._emcy_cond:
            self.emergencies.append(emcy)
            self._emcy_unread.append(emcy)
            self._emcy_cond.notify_all()
        for cb in list(self._emcy_callbacks):
            try:
                cb(emcy)
            except Exception:
                log.exception("EMCY callback failed")

    def on_emergency(self, callback: Callable[[Emergency], None]) -> None:
        self._emcy_callbacks.append(callback)

    def wait_emergency(self, node: int | None = None, timeout: float = 1.0) -> Emergency:
        """Return the oldest not yet taken EMCY (from ``node`` or any node), waiting up to
        ``timeout`` for one.  Every received EMCY is also kept in :attr:`emergencies`."""
        deadline = time.monotonic() + timeout
        with self._emcy_cond:
            while True:
                for e in list(self._emcy_unread):
                    if node is None or e.node_id == node:
                        self._emcy_unread.remove(e)
                        return e
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise CanOpenTimeoutError(
                        f"no emergency message{'' if node is None else f' from node {node}'} within "
                        f"{timeout * 1000:.0f} ms")
                self._emcy_cond.wait(remaining)

    def clear_emergencies(self) -> None:
        with self._emcy_cond:
            self._emcy_unread.clear()
            self.emergencies.clear()

    # ------------------------------------------------------------------ PDO
    @staticmethod
    def _pdo_cob(node: int, n: int, receive: bool) -> int:
        check_node_id(node)
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 4:
            raise CanFrameError(f"PDO number must be 1 to 4, got {n!r}")
        return (COB_RPDO if receive else COB_TPDO)[n - 1] + node

    def pdo_write(self, node: int, n: int, data) -> None:
        """Send RPDO ``n`` (1..4) of ``node`` at its default COB-ID (0x200/0x300/0x400/0x500 + node)."""
        self.send(self._pdo_cob(node, n, True), data)

    def _on_pdo(self, frame):
        pdo = self._pdo_maps.get(frame.can_id)
        values = None
        if pdo is not None:
            try:
                values = pdo.decode(frame.data)
            except CanOpenError as exc:
                log.info("%s", exc)
        with self._pdo_cond:
            self._pdo_last[frame.can_id] = (time.monotonic(), frame.data)
            if values is not None:
                self._pdo_values.setdefault(pdo.node, {}).update(values)
            self._pdo_cond.notify_all()
        for cb in list(self._pdo_callbacks):
            try:
                cb(frame)
            except Exception:
                log.exception("PDO callback failed")

    def on_pdo(self, callback: Callable[[CanMessage], None]) -> None:
        self._pdo_callbacks.append(callback)

    def on_tpdo(self, node: int, n: int, callback: Callable[[dict | None, CanMessage], None]) -> None:
        """Call ``callback(values, frame)`` for every TPDO ``n`` of ``node`` (its default
        COB-ID, or the one read/configured); ``values`` are decoded when the mapping is known
        (read_pdo/configure_pdo), else None.  From the receiver thread: keep it short."""
        self._pdo_cob(node, n, False)

        def cb(frame):
            pdo = self._pdo_maps.get(frame.can_id)
            if pdo is not None and (pdo.node, pdo.kind, pdo.number) == (node, "tpdo", n):
                try:
                    values = pdo.decode(frame.data)
                except CanOpenError:
                    values = None
                callback(values, frame)
            elif pdo is None and frame.can_id == self._pdo_cob(node, n, False):
                callback(None, frame)
        self.on_pdo(cb)

    def start_pdo(self, node: int, n: int, data, period: float) -> None:
        """Send RPDO ``n`` of ``node`` every ``period`` seconds until :meth:`stop_pdo` (or close).
        ``data``: bytes, a dict of values for the known mapping (as :meth:`send_pdo`), or a
        callable returning either, called before every transmission."""
        if period <= 0:
            raise CanOpenError(f"PDO period must be positive, got {period}")
        self._require_bus()
        self._pdo_cob(node, n, True)
        self.stop_pdo(node, n)
        stop = threading.Event()

        def frame_data():
            value = data() if callable(data) else data
            if isinstance(value, dict):
                pdo = self._rpdo_maps.get((node, n))
                if pdo is None:
                    raise CanOpenError(f"RPDO{n} of node {node} has no known mapping: call "
                                       f"read_pdo({node}, 'rpdo', {n}) first")
                return pdo.cob_id, pdo.encode(value)
            pdo = self._rpdo_maps.get((node, n))
            return (pdo.cob_id if pdo is not None else self._pdo_cob(node, n, True)), _as_bytes(value, "PDO data")

        frame_data()                                   # a bad value is an error here, not in the thread

        def run():
            nxt = time.monotonic()
            while not stop.is_set():
                try:
                    cob, payload = frame_data()
                    self.send(cob, payload)
                except CanOpenError as exc:
                    log.warning("periodic RPDO%d of node %d stopped: %s", n, node, exc)
                    break
                nxt += period
                if nxt < time.monotonic() - period:   # fell behind: do not burst
                    nxt = time.monotonic()
                stop.wait(max(0.0, nxt - time.monotonic()))

        thread = threading.Thread(target=run, name=f"canopen-rpdo{n}-{node}", daemon=True)
        self._periodic_pdos[(node, n)] = (stop, thread)
        thread.start()

    def stop_pdo(self, node: int | None = None, n: int | None = None) -> None:
        """Stop the periodic RPDO ``n`` of ``node`` (or all of them)."""
        keys = [k for k in list(self._periodic_pdos) if (node is None or k[0] == node) and (n is None or k[1] == n)]
        for k in keys:
            stop, thread = self._periodic_pdos.pop(k)
            stop.set()
            if thread is not threading.current_thread():
                thread.join(timeout=2.0)

    def last_pdo(self, node: int, n: int) -> bytes | None:
        """Data of the last TPDO ``n`` received from ``node`` (default COB-IDs), or None."""
        with self._pdo_cond:
            item = self._pdo_last.get(self._pdo_cob(node, n, False))
        return None if item is None else item[1]

    def wait_pdo(self, node: int, n: int, timeout: float = 1.0) -> bytes:
        """Wait for the next TPDO ``n`` from ``node``; return its data."""
        cob = self._pdo_cob(node, n, False)
        frame = self.wait_frame(lambda f: not f.rtr, timeout, cob=cob)
        return frame.data

    def read_pdo(self, node: int, kind: str, n: int):
        """Read PDO ``n`` ('tpdo' or 'rpdo') of ``node`` over SDO; TPDOs are then decoded on
        reception (see :meth:`pdo_values`), RPDOs can be sent with :meth:`send_pdo`."""
        from .pdo import read_pdo
        pdo = read_pdo(self, node, kind, n)
        self._register_pdo(pdo)
        return pdo

    def read_pdos(self, node: int) -> list:
        """Read all four TPDOs and RPDOs of ``node``."""
        return [self.read_pdo(node, kind, n) for kind in ("tpdo", "rpdo") for n in range(1, 5)]

    def configure_pdo(self, node: int, kind: str, n: int, objects, **kwargs):
        """Map ``objects`` (names from the node's object dictionary, or (index, sub)) into PDO
        ``n``; see :func:`canopen.pdo.configure_pdo` for the keyword arguments."""
        from .pdo import configure_pdo
        pdo = configure_pdo(self, node, kind, n, objects, **kwargs)
        self._register_pdo(pdo)
        return pdo

    def _register_pdo(self, pdo):
        with self._pdo_cond:
            for cob, old in list(self._pdo_maps.items()):
                if old.node == pdo.node and old.kind == pdo.kind and old.number == pdo.number:
                    del self._pdo_maps[cob]
            if pdo.kind == "tpdo":
                if pdo.enabled:
                    self._pdo_maps[pdo.cob_id] = pdo
            else:
                self._rpdo_maps[(pdo.node, pdo.number)] = pdo

    def pdo_values(self, node: int) -> dict[str, object]:
        """Last values of the objects ``node`` sent in mapped TPDOs (after :meth:`read_pdo`)."""
        with self._pdo_cond:
            return dict(self._pdo_values.get(node, {}))

    def send_pdo(self, node: int, n: int, values: dict) -> None:
        """Encode ``values`` with RPDO ``n``'s mapping (read it first with read_pdo) and send it."""
        pdo = self._rpdo_maps.get((node, n))
        if pdo is None:
            raise CanOpenError(f"RPDO{n} of node {node} has no known mapping: call read_pdo({node}, 'rpdo', {n}) first")
        self.send(pdo.cob_id, pdo.encode(values))

    # ------------------------------------------------------------------ LSS
    def _lss_request(self, payload: bytes, expect_cs: int | None, timeout: float | None):
        timeout = self.timeout if timeout is None else timeout
        if expect_cs is None:
            self.send(COB_LSS_MASTER, payload)
            return None
        with self._lss_lock:
            try:
                frame = self.wait_frame(lambda f: f.can_id == COB_LSS_SLAVE and f.data[:1] == bytes([expect_cs]),
                                        timeout, send=lambda: self.send(COB_LSS_MASTER, payload),
                                        cob=COB_LSS_SLAVE)
            except CanOpenTimeoutError:
                name = _lss.COMMAND_NAMES.get(expect_cs, f"0x{expect_cs:02X}")
                raise CanOpenTimeoutError(f"no LSS slave answered '{name}' within {timeout * 1000:.0f} ms "
                                          f"(is a slave in configuration state?)") from None
            return frame.data

    def _lss_config(self, payload, cs, timeout):
        data = self._lss_request(payload, cs, timeout)
        if data[1] != 0:
            meaning = _lss.CONFIG_ERRORS.get(cs, {}).get(data[1], f"error code {data[1]}")
            raise LssError(f"LSS {_lss.COMMAND_NAMES[cs]} failed: {meaning}")

    def lss_switch_global(self, mode) -> None:
        """Switch all LSS slaves to 'configuration' or 'waiting' mode (no answer expected)."""
        self._lss_request(_lss.switch_global(_lss.parse_mode(mode)), None, None)

    def lss_switch_selective(self, vendor: int, product: int, revision: int, serial: int,
                             timeout: float | None = None) -> None:
        """Switch the one slave with this identity (1018h) to configuration mode."""
        with self._lss_lock:
            self.send(COB_LSS_MASTER, _lss.switch_selective(_lss.CS_SWITCH_SELECTIVE_VENDOR, vendor))
            self.send(COB_LSS_MASTER, _lss.switch_selective(_lss.CS_SWITCH_SELECTIVE_PRODUCT, product))
            self.send(COB_LSS_MASTER, _lss.switch_selective(_lss.CS_SWITCH_SELECTIVE_REVISION, revision))
        self._lss_request(_lss.switch_selective(_lss.CS_SWITCH_SELECTIVE_SERIAL, serial),
                          _lss.CS_SWITCH_SELECTIVE_RESPONSE, timeout)

    def lss_set_node_id(self, node_id: int, timeout: float | None = None) -> None:
        """Configure the node-ID of the slave in configuration mode (1..127, or 255 = unconfigured)."""
        if node_id != 0xFF:
            check_node_id(node_id)
        self._lss_config(_lss.configure_node_id(node_id), _lss.CS_CONFIGURE_NODE_ID, timeout)

    def lss_set_bit_timing(self, index: int, timeout: float | None = None) -> None:
        """Configure the bit timing (CiA 301 table index: 0 = 1M, 1 = 800k, 2 = 500k, 3 = 250k,
        4 = 125k, 6 = 50k, 7 = 20k, 8 = 10k)."""
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= 255:
            raise CanOpenError(f"LSS bit timing index must be 0 to 8, got {index!r}")
        self._lss_config(_lss.configure_bit_timing(index), _lss.CS_CONFIGURE_BIT_TIMING, timeout)

    def lss_activate_bit_timing(self, delay_ms: int = 100) -> None:
        self._lss_request(_lss.activate_bit_timing(delay_ms), None, None)

    def lss_store(self, timeout: float | None = None) -> None:
        """Store the configured node-ID and bit timing in the slave's non-volatile memory."""
        self._lss_config(_lss.store_configuration(), _lss.CS_STORE_CONFIGURATION, timeout)

    def lss_inquire_node_id(self, timeout: float | None = None) -> int:
        return self._lss_request(_lss.inquire(_lss.CS_INQUIRE_NODE_ID), _lss.CS_INQUIRE_NODE_ID, timeout)[1]

    def lss_fast_scan(self, timeout: float = 0.05) -> tuple[int, int, int, int] | None:
        """CiA 305 fast scan: find one unconfigured slave (node-ID 255, waiting mode) by its
        identity, bit by bit, and leave it in configuration mode; its identity (vendor, product,
        revision, serial), or None when no unconfigured slave answers.

        ``timeout`` is the wait for the answers to one step.  The first step counts the
        slaves taking part (it always waits ``timeout``); a later step is over as soon as all
        slaves still in the race have answered, so only a 1 bit (nobody answers) and a step at
        which the slaves split cost a time-out.  One subscription for the whole scan: an answer
        is never counted for the next step."""
        match = lambda f: f.data[:1] == bytes([_lss.CS_IDENTIFY_SLAVE])  # noqa: E731
        with self._lss_lock, self._subscribe(match, (COB_LSS_SLAVE,)) as w:
            def step(id_number, bit, sub, nxt, expect: int | None) -> int:
                self.send(COB_LSS_MASTER, _lss.fast_scan(id_number, bit, sub, nxt))
                deadline = time.monotonic() + timeout
                got = 0
                while expect is None or got < expect:
                    if self._get(w, deadline) is None:
                        break
                    got += 1
                return got

            racing = step(0, _lss.FAST_SCAN_RESET, 0, 0, None)
            if not racing:
                return None
            ident = [0, 0, 0, 0]
            for sub in range(4):
                for bit in range(31, -1, -1):
                    got = step(ident[sub], bit, sub, sub, racing)
                    if got:
                        racing = got               # those with a 1 here left the race
                    else:
                        ident[sub] |= 1 << bit     # all still racing have a 1 here
                if not step(ident[sub], 0, sub, (sub + 1) & 3, racing):
                    raise LssError(f"LSS fast scan: no slave confirmed identity entry {sub} = 0x{ident[sub]:08X} "
                                   f"(a slave left during the scan)")
            return tuple(ident)

    def lss_inquire_identity(self, timeout: float | None = None) -> tuple[int, int, int, int]:
        out = []
        for cs in (_lss.CS_INQUIRE_VENDOR, _lss.CS_INQUIRE_PRODUCT, _lss.CS_INQUIRE_REVISION,
                   _lss.CS_INQUIRE_SERIAL):
            out.append(struct.unpack_from("<I", self._lss_request(_lss.inquire(cs), cs, timeout), 1)[0])
        return tuple(out)

    # ------------------------------------------------------------------ tracing
    def start_trace(self, path, channel="can0"):
        """Record all traffic (sent and received) to ``path`` (.log candump, .asc, .blf, .csv, .trc)
        until :meth:`stop_trace`.  Returns the recorder."""
        from .trace import TraceRecorder
        self.stop_trace()
        rec = TraceRecorder(path, channel)
        self._trace = rec
        self.add_listener(rec)
        return rec

    def stop_trace(self) -> int:
        """Stop recording; returns the number of frames written."""
        rec, self._trace = getattr(self, "_trace", None), None
        if rec is None:
            return 0
        self.remove_listener(rec)
        rec.stop()
        return rec.count

    def replay(self, path, speed: float | None = 1.0, only: str | None = None, cancel=None) -> int:
        """Send the frames of a trace file onto the bus (see :func:`canopen.trace.replay`)."""
        from .trace import replay
        return replay(path, self, speed, only, cancel)

    # ------------------------------------------------------------------ misc
    def identify(self, node: int, timeout: float | None = None) -> dict[str, object]:
        """Device type, name and identity (1000h, 1008h, 1018h) of ``node``; objects the
        node does not have are left out."""
        out: dict[str, object] = {}
        items = [("device_type", 0x1000, 0, "<I"), ("name", 0x1008, 0, None), ("vendor_id", 0x1018, 1, "<I"),
                 ("product_code", 0x1018, 2, "<I"), ("revision", 0x1018, 3, "<I"), ("serial", 0x1018, 4, "<I")]
        for key, index, sub, fmt in items:
            try:
                raw = self.sdo_read(node, index, sub, timeout)
            except SdoAbortError:
                continue
            if fmt is None:
                out[key] = raw.split(b"\x00", 1)[0].decode("latin-1")
            elif len(raw) == 4:
                out[key] = struct.unpack(fmt, raw)[0]
        return out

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
        self._require_bus()
        cobs = {COB_SDO_TX + n: n for n in wanted}
        found: set[int] = set()
        with contextlib.ExitStack() as stack:
            for n in sorted(wanted):                       # one order: no deadlock with another scan
                stack.enter_context(self._sdo_lock(n))

            def answer(f):
                return f.can_id in cobs and not f.rtr and len(f.data) == 8 and _sdo.parse_mux(f.data) == (0x1000, 0) \
                    and f.data[0] >> 5 in (_sdo.SCS_UPLOAD_INITIATE, _sdo.CS_ABORT)
            w = stack.enter_context(self._subscribe(answer, cobs))
            request = _sdo.upload_initiate(0x1000, 0)
            for n in wanted:
                self.send(COB_SDO_RX + n, request)
            deadline = time.monotonic() + timeout
            while len(found) < len(wanted):
                frame = self._get(w, deadline)
                if frame is None:
                    break
                n = cobs[frame.can_id]
                found.add(n)
                if frame.data[0] >> 5 == _sdo.SCS_UPLOAD_INITIATE and not frame.data[0] & 0x02:
                    # a segmented answer (1000h is 4 bytes: a strange node) waits for us: end it
                    with contextlib.suppress(CanOpenError):
                        self.send(COB_SDO_RX + n, _sdo.abort(0x1000, 0, _sdo.ABORT_GENERAL))
        return sorted(found)

    def __repr__(self) -> str:
        if not self.is_open:
            return "<CanOpenServer closed>"
        rate = f" {self.bitrate} bit/s" if self.bitrate else ""
        return f"<CanOpenServer {self.interface}:{self.channel}{rate}>"
