"""LSS slave (CiA 305) of a simulated node: switch mode global/selective, inquire identity,
configure node-ID and bit timing, store, fast scan."""
from __future__ import annotations

import struct

from .. import lss as _lss
from ..messages import COB_LSS_SLAVE

UNCONFIGURED = 0xFF


class LssSlave:
    """Mixin of :class:`~canopen.devices.node.SimulatedNode`: the LSS state (set up by
    :meth:`_lss_init`) and the handling of LSS master frames."""

    def _lss_init(self, node_id: int) -> None:
        self.lss_mode = _lss.MODE_WAITING
        self.pending_node_id = node_id
        self.pending_bit_timing: int | None = None
        self.stored_config: dict = {"node_id": node_id, "bit_timing": None}
        self._lss_selective: list[int] = []

    def identity(self) -> tuple[int, int, int, int]:
        return tuple(self.od_value(0x1018, i) for i in range(1, 5))

    def _on_fast_scan(self, data: bytes):
        """CiA 305 fast scan: an unconfigured slave in waiting mode takes part."""
        id_number, bit, sub, nxt = struct.unpack_from("<IBBB", data, 1)
        if self.lss_mode != _lss.MODE_WAITING or self.node_id != UNCONFIGURED:
            return
        if bit == _lss.FAST_SCAN_RESET:
            self._lss_fast_pos = 0
            self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_IDENTIFY_SLAVE))
            return
        if getattr(self, "_lss_fast_pos", None) != sub or not 0 <= sub <= 3 or bit > 31:
            return
        if _lss.fast_scan_matches(self.identity(), id_number, bit, sub):
            if bit == 0:
                self._lss_fast_pos = nxt
                if nxt < sub:                       # the whole identity matched: selected
                    self.lss_mode = _lss.MODE_CONFIGURATION
                    self._lss_fast_pos = None
            self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_IDENTIFY_SLAVE))

    def _on_lss(self, data: bytes):
        cs = data[0]
        if cs == _lss.CS_FAST_SCAN:
            self._on_fast_scan(data)
            return
        if cs == _lss.CS_SWITCH_GLOBAL:
            mode = data[1]
            if mode == _lss.MODE_WAITING and self.lss_mode == _lss.MODE_CONFIGURATION \
                    and self.node_id == UNCONFIGURED and self.pending_node_id != UNCONFIGURED:
                self.lss_mode = mode
                self._reset_communication()   # an unconfigured slave starts with its new id
                return
            if mode in (0, 1):
                self.lss_mode = mode
            return
        if _lss.CS_SWITCH_SELECTIVE_VENDOR <= cs <= _lss.CS_SWITCH_SELECTIVE_SERIAL:
            value = struct.unpack_from("<I", data, 1)[0]
            step = cs - _lss.CS_SWITCH_SELECTIVE_VENDOR
            if step == 0:
                self._lss_selective = []
            if len(self._lss_selective) == step:
                self._lss_selective.append(value)
            if step == 3 and tuple(self._lss_selective) == self.identity():
                self.lss_mode = _lss.MODE_CONFIGURATION
                self._send(COB_LSS_SLAVE, _lss.frame(_lss.CS_SWITCH_SELECTIVE_RESPONSE))
            return
        if cs in (_lss.CS_INQUIRE_VENDOR, _lss.CS_INQUIRE_PRODUCT, _lss.CS_INQUIRE_REVISION,
                  _lss.CS_INQUIRE_SERIAL, _lss.CS_INQUIRE_NODE_ID):
            if self.lss_mode != _lss.MODE_CONFIGURATION:
                return
            if cs == _lss.CS_INQUIRE_NODE_ID:
                value = self.node_id
            else:
                value = self.identity()[cs - _lss.CS_INQUIRE_VENDOR]
            self._send(COB_LSS_SLAVE, _lss.inquire_response(cs, value))
            return
        if self.lss_mode != _lss.MODE_CONFIGURATION:
            return
        if cs == _lss.CS_CONFIGURE_NODE_ID:
            nid = data[1]
            if 1 <= nid <= 127 or nid == UNCONFIGURED:
                self.pending_node_id = nid
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))
            else:
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 1))
        elif cs == _lss.CS_CONFIGURE_BIT_TIMING:
            table, index = data[1], data[2]
            if table == 0 and index in _lss.BIT_TIMING_TABLE and index != 5:
                self.pending_bit_timing = index
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))
            else:
                self._send(COB_LSS_SLAVE, _lss.config_response(cs, 1))
        elif cs == _lss.CS_ACTIVATE_BIT_TIMING:
            if self.pending_bit_timing is not None:
                self.bitrate = _lss.BIT_TIMING_TABLE[self.pending_bit_timing]
        elif cs == _lss.CS_STORE_CONFIGURATION:
            self.stored_config = {"node_id": self.pending_node_id, "bit_timing": self.pending_bit_timing}
            self._send(COB_LSS_SLAVE, _lss.config_response(cs, 0))
