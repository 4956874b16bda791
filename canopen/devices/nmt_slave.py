"""NMT slave of a simulated node: boot-up, the NMT commands (start, stop, pre-operational,
reset node, reset communication), heartbeat production and node/life guarding."""
from __future__ import annotations


from ..messages import COB_HEARTBEAT
from ..nmt import NmtCommand, NodeState
from .lss_slave import UNCONFIGURED
from .. import clock


class NmtSlave:
    """Mixin of :class:`~canopen.devices.node.SimulatedNode`: the NMT state (set up by
    :meth:`_nmt_init`), the NMT commands and the heartbeat/guarding part of the periodic work."""

    def _nmt_init(self) -> None:
        self.nmt_state: NodeState | None = None
        self._guard_toggle = 0
        self._last_heartbeat = 0.0
        self._last_guard_request = 0.0
        self._life_guarding = False
        self.life_guarding_errors = 0

    def _boot(self):
        """Initialisation finished: send the boot-up message, enter pre-operational."""
        self._guard_toggle = 0
        self._life_guarding = False
        self._sdo.reset()
        self._pdo_reset()
        if self.node_id == UNCONFIGURED:
            self.nmt_state = None   # an unconfigured LSS slave takes no part in NMT
            return
        self.nmt_state = NodeState.PRE_OPERATIONAL
        self._send(COB_HEARTBEAT + self.node_id, b"\x00")
        self._last_heartbeat = clock.monotonic()

    def _reset_communication(self):
        if self.pending_node_id != self.node_id:
            self.node_id = self.pending_node_id
        self.od.bind_node_id(self.node_id if self.node_id != UNCONFIGURED else 0, (0x1000, 0x1FFF))
        self._boot()

    def _reset_node(self):
        self.pending_node_id = self.stored_config.get("node_id", self.node_id)
        if self.pending_node_id != self.node_id:
            self.node_id = self.pending_node_id
        self.od.bind_node_id(self.node_id if self.node_id != UNCONFIGURED else 0)
        self.on_reset_application()
        self._boot()

    def on_reset_application(self):
        """Hook: the application area was reset (NMT reset node)."""

    def _on_nmt(self, cs: int, target: int):
        if target not in (0, self.node_id) or self.node_id == UNCONFIGURED:
            return
        if cs == NmtCommand.START:
            self.nmt_state = NodeState.OPERATIONAL
        elif cs == NmtCommand.STOP:
            self.nmt_state = NodeState.STOPPED
        elif cs == NmtCommand.PRE_OPERATIONAL:
            self.nmt_state = NodeState.PRE_OPERATIONAL
        elif cs == NmtCommand.RESET_NODE:
            self._reset_node()
        elif cs == NmtCommand.RESET_COMMUNICATION:
            self._reset_communication()
        self.on_nmt_state(self.nmt_state)

    def on_nmt_state(self, state):
        """Hook: the NMT state changed."""


    def _on_guard_request(self) -> None:
        """A remote request on the node's error-control COB-ID (node guarding): answer it."""
        nid = self.node_id
        self._send(COB_HEARTBEAT + nid, bytes([self._guard_toggle << 7 | int(self.nmt_state)]))
        self._guard_toggle ^= 1
        self._last_guard_request = clock.monotonic()
        self._life_guarding = True

    def _nmt_periodic(self, now: float) -> None:
        """Life guarding (an EMCY when the master stopped guarding) and the heartbeat."""
        gt, lf = self.od_value(0x100C), self.od_value(0x100D)   # optional objects (CiA 301)
        if self._life_guarding and gt and lf and now - self._last_guard_request > gt * lf / 1000.0:
            self._life_guarding = False            # report once, until guarding starts again
            self.life_guarding_errors += 1
            self.emergency(0x8130, 0x10)           # life guard error
        hb = self.od_value(0x1017)
        if hb and now - self._last_heartbeat >= hb / 1000.0:
            self._last_heartbeat = now
            self._send(COB_HEARTBEAT + self.node_id, bytes([int(self.nmt_state)]))
