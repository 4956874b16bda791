"""CiA 301 network management: NMT commands, node states, heartbeat and node guarding."""
from __future__ import annotations

import collections
import enum
import logging
import struct
import threading

from .errors import CanOpenError, CanOpenTimeoutError, NotConnectedError
from .messages import COB_HEARTBEAT, COB_NMT, check_node_id
from .network import call_each
from . import clock

log = logging.getLogger(__name__)


class NmtCommand(enum.IntEnum):
    START = 0x01
    STOP = 0x02
    PRE_OPERATIONAL = 0x80
    RESET_NODE = 0x81
    RESET_COMMUNICATION = 0x82


NMT_COMMAND_NAMES = {
    NmtCommand.START: "start remote node",
    NmtCommand.STOP: "stop remote node",
    NmtCommand.PRE_OPERATIONAL: "enter pre-operational",
    NmtCommand.RESET_NODE: "reset node",
    NmtCommand.RESET_COMMUNICATION: "reset communication",
}


class NodeState(enum.IntEnum):
    """NMT state as carried by heartbeat / node-guarding frames (bit 7 = toggle, masked off)."""

    INITIALISING = 0x00     # the boot-up message
    STOPPED = 0x04
    OPERATIONAL = 0x05
    PRE_OPERATIONAL = 0x7F

    @property
    def label(self) -> str:
        return {0x00: "initialising", 0x04: "stopped", 0x05: "operational",
                0x7F: "pre-operational"}[int(self)]

    def __str__(self) -> str:
        return self.label

    @classmethod
    def parse(cls, value) -> "NodeState":
        """Accept a NodeState, its byte value or a name like ``'pre-operational'``."""
        if isinstance(value, NodeState):
            return value
        if isinstance(value, int):
            try:
                return cls(value & 0x7F)
            except ValueError:
                raise CanOpenError(f"0x{value:02X} is not an NMT state") from None
        key = str(value).strip().lower().replace("_", "-").replace(" ", "-")
        aliases = {"pre-operational": cls.PRE_OPERATIONAL, "preoperational": cls.PRE_OPERATIONAL,
                   "pre-op": cls.PRE_OPERATIONAL, "operational": cls.OPERATIONAL,
                   "stopped": cls.STOPPED, "initialising": cls.INITIALISING,
                   "initializing": cls.INITIALISING, "boot-up": cls.INITIALISING, "bootup": cls.INITIALISING}
        if key not in aliases:
            raise CanOpenError(f"unknown NMT state {value!r}: use pre-operational, operational or stopped")
        return aliases[key]


def nmt_frame(command: int, node: int) -> bytes:
    """Data of the NMT command frame (COB-ID 0x000)."""
    return bytes([int(command), node])


def heartbeat_frame(state: NodeState | int) -> bytes:
    return bytes([int(state)])


def guard_response(state: NodeState | int, toggle: int) -> bytes:
    return bytes([(toggle & 1) << 7 | (int(state) & 0x7F)])


# ---------------------------------------------------------------------------------- the master
FUNCTION_NMT_ERROR_CONTROL = 0x700 >> 7     # heartbeat, boot-up and guarding answers: 0x701-0x77F


class NmtMaster:
    """NMT master on a :class:`~canopen.network.Network`: NMT commands (0x000), the node states
    from boot-up, heartbeat and node-guarding answers (0x701-0x77F, one function-code entry in
    the network's dispatch), heartbeat consumer and node guarding.  ``sdo`` (an
    :class:`~canopen.sdo_client.SdoClient`) writes 100Ch/100Dh when guarding starts."""

    def __init__(self, network, sdo=None):
        self.network, self.sdo = network, sdo
        self._cond = threading.Condition()
        self._states: dict[int, NodeState] = {}
        self._state_times: dict[int, float] = {}      # monotonic time of the last state report
        self._bootup_times: dict[int, float] = {}     # monotonic time of the last boot-up
        self._nmt_times: dict[int, float] = {}        # monotonic time of the last NMT command per node
        self._guard_toggle: dict[int, int] = {}
        self._guard_locks = collections.defaultdict(threading.Lock)
        self._guarding: dict[int, tuple] = {}
        self._guard_lost: set[int] = set()
        self._callbacks: list = []
        network.subscribe_function(FUNCTION_NMT_ERROR_CONTROL, self._on_frame)

    # ------------------------------------------------------------------ commands
    def send_command(self, command, node: int = 0) -> None:
        """Send an NMT command to ``node`` (0 = all nodes)."""
        check_node_id(node, allow_broadcast=True)
        command = NmtCommand(command)
        now = clock.monotonic()
        with self._cond:
            if node == 0:
                for n in set(self._states) | set(self._nmt_times) | set(self._bootup_times):
                    self._nmt_times[n] = now
                self._nmt_times[0] = now
            else:
                self._nmt_times[node] = now
        self.network.send(COB_NMT, nmt_frame(command, node))

    # ------------------------------------------------------------------ states
    def _on_frame(self, frame) -> None:
        if frame.rtr or not frame.data or not frame.can_id & 0x7F:
            return
        self._on_state(frame.can_id & 0x7F, frame.data[0])

    def _on_state(self, node: int, byte: int) -> None:
        now = clock.monotonic()
        try:
            state = NodeState(byte & 0x7F)
        except ValueError:
            return
        bootup = state is NodeState.INITIALISING
        with self._cond:
            if bootup:
                self._bootup_times[node] = now
                self._guard_toggle.pop(node, None)     # the node starts toggling afresh
                state = NodeState.PRE_OPERATIONAL      # a node enters pre-operational after boot-up
            changed = bootup or self._states.get(node) != state
            self._states[node] = state
            self._state_times[node] = now
            self._cond.notify_all()
        if changed:
            call_each(self._callbacks, node, state, bootup, what="node state callback")

    def on_state(self, callback) -> None:
        """Call ``callback(node, state, bootup)`` from the receiving thread whenever a node
        boots (``bootup`` True) or reports a different NMT state."""
        self._callbacks.append(callback)

    def state(self, node: int) -> NodeState | None:
        with self._cond:
            return self._states.get(node)

    def states(self) -> dict[int, NodeState]:
        with self._cond:
            return dict(self._states)

    def _since(self, node):
        return max(self._nmt_times.get(node, 0.0), self._nmt_times.get(0, 0.0), self.network.opened_at)

    def wait_bootup(self, node: int, timeout: float = 5.0) -> None:
        """Wait until ``node`` has sent a boot-up message since the last NMT command to it
        (or since the bus was opened).  Raises CanOpenTimeoutError."""
        self.network.require_bus()
        deadline = clock.monotonic() + timeout
        with self._cond:
            while self._bootup_times.get(node, -1.0) < self._since(node):
                remaining = deadline - clock.monotonic()
                if remaining <= 0:
                    raise CanOpenTimeoutError(f"node {node} sent no boot-up message within {timeout * 1000:.0f} ms")
                if not self.network.is_open:
                    raise NotConnectedError("the CAN bus was closed while waiting for a boot-up")
                self._cond.wait(min(remaining, 0.1))

    def wait_state(self, node: int, state, timeout: float = 5.0, guard_interval: float = 0.1) -> None:
        """Wait until ``node`` reports ``state``; only reports newer than the last NMT command
        count.  Without heartbeats the node is polled by node guarding every ``guard_interval``."""
        want = NodeState.parse(state)
        self.network.require_bus()
        deadline = clock.monotonic() + timeout
        last_guard = clock.monotonic()
        while True:
            with self._cond:
                since = self._since(node)
                if self._states.get(node) == want and self._state_times.get(node, -1.0) >= since:
                    return
                now = clock.monotonic()
                if now >= deadline:
                    seen = self._states.get(node)
                    raise CanOpenTimeoutError(
                        f"node {node} did not report state {want.label} within {timeout * 1000:.0f} ms"
                        + (f" (last reported: {seen.label})" if seen is not None else " (no report at all)"))
                self._cond.wait(min(deadline - now, guard_interval / 2))
            now = clock.monotonic()
            if now - last_guard >= guard_interval and now - self._state_times.get(node, 0.0) >= guard_interval:
                last_guard = now
                try:   # no heartbeat lately: ask with a node-guarding remote frame
                    self.guard(node, timeout=max(0.001, min(guard_interval, deadline - now)))
                except NotConnectedError:
                    raise
                except CanOpenError:
                    pass

    # ------------------------------------------------------------------ heartbeat consumer
    def heartbeat_age(self, node: int) -> float | None:
        with self._cond:
            t = self._state_times.get(node)
        return None if t is None else clock.monotonic() - t

    def lost_nodes(self, consumer_time: float) -> list[int]:
        now = clock.monotonic()
        with self._cond:
            return sorted(n for n, t in self._state_times.items() if now - t > consumer_time)

    # ------------------------------------------------------------------ node guarding
    def guard(self, node: int, timeout: float | None = None) -> NodeState:
        """Send a guarding remote frame to 0x700+node and return the state it reports; a toggle
        bit that did not alternate raises CanOpenError."""
        timeout = self.network.timeout if timeout is None else timeout
        cob = COB_HEARTBEAT + node
        with self._guard_locks[node]:   # one guarding request per node at a time
            # a boot-up message (0x00) is not an answer to the guarding request
            try:
                frame = self.network.wait_frame(
                    lambda f: not f.rtr and len(f.data) == 1 and f.data[0] & 0x7F,
                    timeout, send=lambda: self.network.send(cob, rtr=True, data=b"\x00"), cob=cob)
            except CanOpenTimeoutError:
                raise CanOpenTimeoutError(f"node {node} did not answer node guarding within "
                                          f"{timeout * 1000:.0f} ms") from None
            toggle = frame.data[0] >> 7
            with self._cond:
                prev = self._guard_toggle.get(node)
                self._guard_toggle[node] = toggle
        state = NodeState.parse(frame.data[0] & 0x7F)
        if prev is not None and prev == toggle:
            raise CanOpenError(f"node guarding of node {node}: toggle bit did not alternate")
        return state

    def start_guarding(self, node: int, guard_time: float = 0.1, life_time_factor: int = 3,
                       on_lost=None, configure: bool = True) -> None:
        """Guard ``node`` every ``guard_time`` s in a thread; see CanOpenServer.start_node_guarding."""
        if guard_time <= 0 or life_time_factor < 1:
            raise CanOpenError("guard time must be positive and the life time factor at least 1")
        if configure:
            self.sdo.download(node, 0x100C, 0, struct.pack("<H", int(round(guard_time * 1000))))
            self.sdo.download(node, 0x100D, 0, bytes([life_time_factor]))
        self.stop_guarding(node)
        stop = threading.Event()
        lost_after = guard_time * life_time_factor

        def run():
            last_ok = clock.monotonic()
            while not stop.is_set():
                t0 = clock.monotonic()
                try:
                    self.guard(node, timeout=guard_time)
                    last_ok = clock.monotonic()
                    self._guard_lost.discard(node)
                except NotConnectedError:
                    break
                except CanOpenError:
                    if clock.monotonic() - last_ok >= lost_after and node not in self._guard_lost:
                        self._guard_lost.add(node)
                        log.warning("node guarding: node %d lost", node)
                        if on_lost is not None:
                            try:
                                on_lost(node)
                            except Exception:
                                log.exception("on_lost callback failed")
                stop.wait(max(0.0, guard_time - (clock.monotonic() - t0)))

        thread = threading.Thread(target=run, name=f"canopen-guard-{node}", daemon=True)
        self._guarding[node] = (stop, thread)
        thread.start()

    def stop_guarding(self, node: int | None = None) -> None:
        nodes = list(self._guarding) if node is None else [node]
        for n in nodes:
            item = self._guarding.pop(n, None)
            if item is not None:
                item[0].set()
                if item[1] is not threading.current_thread():
                    item[1].join(timeout=2.0)

    def guarding_lost(self, node: int) -> bool:
        return node in self._guard_lost
