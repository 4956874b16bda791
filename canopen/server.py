"""The CANopen master the scripts and the studio use: :class:`CanOpenServer` (the thesis's name).

A facade over the layered stack (docs/canopen.md has the table):

* :class:`~canopen.network.Network` owns the python-can bus, receives through a
  ``can.Notifier`` and hands every frame to the handlers of its COB-ID / function code;
* the services, each in its own module, talk to the bus only through the network:
  :class:`~canopen.sdo_client.SdoClient`, :class:`~canopen.nmt.NmtMaster` (NMT, heartbeat,
  node guarding), :class:`~canopen.emcy.EmcyConsumer`, :class:`~canopen.pdo.PdoMaps`,
  :class:`~canopen.lss.LssMaster`, :class:`~canopen.sync.SyncProducer`.

Every public method is thread-safe; SDO transfers to one node are serialised, transfers to
different nodes may run in parallel.
"""
from __future__ import annotations

import datetime as _dt
import logging
import struct
from typing import Callable, Iterable

import can

from . import lss as _lss
from . import sync as _sync
from .emcy import EmcyConsumer, Emergency
from .errors import BusError, CanOpenError, SdoAbortError
from .messages import CanMessage, check_node_id
from .network import Network
from .nmt import NmtCommand, NmtMaster, NodeState
from .pdo import PdoMaps, pdo_cob
from .sdo_client import SdoClient

log = logging.getLogger(__name__)

#: bit rates a CANopen bus may use (CiA 301 bit timing table)
VALID_BITRATES = tuple(sorted(_lss.BIT_TIMING_TABLE.values()))


def check_bitrate(bitrate) -> int:
    if isinstance(bitrate, bool) or not isinstance(bitrate, int):
        raise CanOpenError(f"bit rate must be an integer number of bit/s, got {bitrate!r}")
    if bitrate not in VALID_BITRATES:
        allowed = ", ".join(f"{b // 1000}k" for b in VALID_BITRATES)
        raise CanOpenError(f"bit rate {bitrate} bit/s is not a CANopen bit rate (use one of {allowed})")
    return bitrate


def _network_attribute(name: str, doc: str):
    def get(self):
        return getattr(self.network, name)

    def set_(self, value):
        setattr(self.network, name, value)
    return property(get, set_, doc=doc)


class CanOpenServer:
    """CANopen master on a python-can bus.

    >>> server = CanOpenServer()
    >>> server.open("virtual", "robot", bitrate=500_000)   # doctest: +SKIP

    ``sdo_timeout``: the time-out of an SDO transfer (see :mod:`canopen.sdo_client`: one
    deadline per transfer, ``sdo_min_rate`` bytes/s more per byte moved); ``timeout``: the
    default of the other waits (LSS, guarding, :meth:`wait_frame`).
    """

    def __init__(self, sdo_timeout: float = 1.0, timeout: float = 1.0, sdo_min_rate: float | None = None):
        self.network = Network(timeout)
        self.sdo_client = SdoClient(self.network, sdo_timeout)
        if sdo_min_rate is not None:
            self.sdo_client.min_rate = sdo_min_rate
        self.nodes: dict[int, object] = {}     # node id -> ObjectDictionary (see add_node)
        self.nmt_master = NmtMaster(self.network, self.sdo_client)
        self.emcy_consumer = EmcyConsumer(self.network)
        self.pdo_maps = PdoMaps(self.network, self.sdo_client, self.nodes)
        self.lss_master = _lss.LssMaster(self.network)
        self.sync_producer = _sync.SyncProducer(self.network)
        self._trace = None

    # ------------------------------------------------------------------ settings and state
    @property
    def sdo_timeout(self) -> float:
        """Default time-out of an SDO transfer, in seconds."""
        return self.sdo_client.timeout

    @sdo_timeout.setter
    def sdo_timeout(self, value: float) -> None:
        self.sdo_client.timeout = float(value)

    @property
    def sdo_min_rate(self) -> float | None:
        """Bytes per second an SDO transfer must keep up (None: only the per-step limit)."""
        return self.sdo_client.min_rate

    @sdo_min_rate.setter
    def sdo_min_rate(self, value: float | None) -> None:
        self.sdo_client.min_rate = value

    timeout = _network_attribute("timeout", "Default time-out of other waits (LSS, guarding), in seconds.")
    interface = _network_attribute("interface", "The python-can interface name of the open bus.")
    channel = _network_attribute("channel", "The channel of the open bus.")
    bitrate = _network_attribute("bitrate", "The bit rate (set by open() or init()), or None.")
    bus_error = _network_attribute("bus_error", "The bus problem seen (error frame, bus-off, failing "
                                   "recv/send), or None; cleared when frames flow again.")
    last_bus_error = _network_attribute("last_bus_error", "The last bus problem, also after recovery.")
    frames_sent = _network_attribute("frames_sent", "Frames sent since the server was made.")
    frames_received = _network_attribute("frames_received", "CAN 2.0A frames received.")

    @property
    def emergencies(self):
        """Every EMCY received (the last 256), oldest first."""
        return self.emcy_consumer.emergencies

    @property
    def is_open(self) -> bool:
        return self.network.is_open

    @property
    def bus(self) -> can.BusABC | None:
        return self.network.bus

    # ------------------------------------------------------------------ connection
    def open(self, interface: str, channel=None, bitrate: int | None = None, **kwargs) -> None:
        """Open a python-can bus (``interface`` as python-can names it, e.g. ``virtual``,
        ``socketcan``, ``slcan``, ``pcan``, ``kvaser``, ``ixxat``) and start receiving.

        If the server is already open, the old bus is closed first.  Raises
        :class:`~canopen.errors.BusError` (a CanOpenError) when the bus cannot be opened;
        the server then stays closed and usable.
        """
        if not isinstance(interface, str) or not interface.strip():
            raise BusError(f"CAN interface must be a name such as 'virtual' or 'socketcan', got {interface!r}")
        if bitrate is not None:
            check_bitrate(bitrate)
        net = self.network
        with net.lock:
            self.close()
            if bitrate is None:
                bitrate = net.bitrate          # set by init() before open()
            bus = net.make_bus(interface.strip(), channel, bitrate, kwargs)
            net.interface, net.channel, net.bus_kwargs = interface.strip(), channel, dict(kwargs)
            if bitrate is not None:
                net.bitrate = bitrate
            net.start(bus, owns=True)

    def attach(self, bus: can.BusABC, bitrate: int | None = None) -> None:
        """Use an already opened python-can bus (the server will not shut it down).  The bus
        must not have a running ``can.Notifier`` of its own (python-can allows one per bus):
        add listeners with :meth:`add_listener` instead; BusError otherwise."""
        net = self.network
        with net.lock:
            self.close()
            net.interface = getattr(bus, "interface", None) or type(bus).__name__
            net.channel = getattr(bus, "channel_info", None)
            net.bitrate = bitrate
            net.start(bus, owns=False)

    def init(self, bitrate: int) -> None:
        """Set the bit rate (10k ... 1M).  An open hardware bus is re-opened at the new rate
        (python-can sets the rate when a bus is created); a virtual bus just records it; a
        closed server uses it at the next :meth:`open`."""
        check_bitrate(bitrate)
        net = self.network
        with net.lock:
            if net.bus is not None and bitrate != net.bitrate and net.owns_bus \
                    and net.interface != "virtual":   # a virtual bus has no bit rate to change
                interface, channel, kwargs = net.interface, net.channel, net.bus_kwargs
                self.close()
                self.open(interface, channel, bitrate, **kwargs)
            net.bitrate = bitrate

    def close(self) -> None:
        """Stop the services' threads, the receiver and shut the bus down.  Closing a closed
        server does nothing."""
        with self.network.lock:
            self.sync_producer.stop()
            self.pdo_maps.stop()
            self.nmt_master.stop_guarding()
            self.stop_trace()
            self.network.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ raw frames
    def add_listener(self, callback: Callable[[CanMessage], None]) -> None:
        """Call ``callback(frame)`` for every frame sent (``frame.direction == 'tx'``) and
        received (``'rx'``), in bus order.  Called from the sending thread / the receiving
        thread: keep it short, thread-safe and non-blocking (e.g. put the frame into a queue)."""
        self.network.add_listener(callback)

    def remove_listener(self, callback) -> None:
        self.network.remove_listener(callback)

    def send_frame(self, frame: CanMessage) -> None:
        self.network.send_frame(frame)

    def send(self, cob_id: int, data=b"", rtr: bool = False) -> None:
        """Send one raw CAN 2.0A frame (COB-ID 0..0x7FF, 0..8 data bytes)."""
        self.network.send(cob_id, data, rtr)

    def wait_frame(self, match: Callable[[CanMessage], bool] | int, timeout: float | None = None,
                   send: Callable[[], None] | None = None, cob: int | None = None) -> CanMessage:
        """Wait for the next received frame that matches (a COB-ID or a predicate; with
        ``cob`` the predicate only sees frames with that COB-ID).
        ``send`` (optional) is called after subscribing, so an answer cannot be missed."""
        return self.network.wait_frame(match, timeout, send, cob)

    # ------------------------------------------------------------------ NMT
    def nmt(self, command: int | NmtCommand, node: int = 0) -> None:
        """Send an NMT command to ``node`` (0 = all nodes)."""
        self.nmt_master.send_command(command, node)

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

    def on_node_state(self, callback: Callable[[int, NodeState, bool], None]) -> None:
        """Call ``callback(node, state, bootup)`` from the receiving thread whenever a node
        boots (``bootup`` True) or reports a different NMT state."""
        self.nmt_master.on_state(callback)

    def node_state(self, node: int) -> NodeState | None:
        """Last NMT state reported by ``node`` (boot-up, heartbeat or guarding), or None."""
        check_node_id(node)
        return self.nmt_master.state(node)

    def known_nodes(self) -> dict[int, NodeState]:
        return self.nmt_master.states()

    def wait_bootup(self, node: int, timeout: float = 5.0) -> None:
        """Wait until ``node`` has sent a boot-up message since the last NMT command to it
        (or since the bus was opened).  Raises CanOpenTimeoutError."""
        check_node_id(node)
        self.nmt_master.wait_bootup(node, timeout)

    def wait_state(self, node: int, state, timeout: float = 5.0, guard_interval: float = 0.1) -> None:
        """Wait until ``node`` reports ``state`` ('pre-operational', 'operational', 'stopped').

        Only reports newer than the last NMT command to the node count.  If no heartbeat
        arrives, the node is polled with node-guarding remote frames every ``guard_interval``.
        """
        check_node_id(node)
        self.nmt_master.wait_state(node, state, timeout, guard_interval)

    def guard(self, node: int, timeout: float | None = None) -> NodeState:
        """Node guarding: send a remote frame to 0x700+node and return the reported state.
        The toggle bit is checked; a repeated toggle raises CanOpenError."""
        check_node_id(node)
        return self.nmt_master.guard(node, timeout)

    def start_node_guarding(self, node: int, guard_time: float = 0.1, life_time_factor: int = 3,
                            on_lost: Callable[[int], None] | None = None, configure: bool = True) -> None:
        """Guard ``node`` every ``guard_time`` seconds in a background thread.  If it does not
        answer for ``guard_time * life_time_factor``, ``on_lost(node)`` is called once and
        :meth:`guarding_lost` turns True (until the node answers again).  With ``configure``
        the node's guard time (100Ch) and life time factor (100Dh) are written first, so the
        node can detect a lost master (life guarding)."""
        check_node_id(node)
        self.nmt_master.start_guarding(node, guard_time, life_time_factor, on_lost, configure)

    def stop_node_guarding(self, node: int | None = None) -> None:
        """Stop guarding ``node`` (or every node)."""
        self.nmt_master.stop_guarding(node)

    def guarding_lost(self, node: int) -> bool:
        return self.nmt_master.guarding_lost(node)

    def heartbeat_age(self, node: int) -> float | None:
        """Seconds since ``node`` last reported its state, or None if it never did."""
        return self.nmt_master.heartbeat_age(node)

    def lost_nodes(self, consumer_time: float) -> list[int]:
        """Heartbeat consumer: nodes whose last report is older than ``consumer_time`` seconds."""
        return self.nmt_master.lost_nodes(consumer_time)

    # ------------------------------------------------------------------ SDO
    def sdo_read(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
                 block: bool = False) -> bytes:
        """SDO upload of object ``index:subindex`` from ``node``; expedited or segmented as the
        server chooses (``block=True`` asks for a block upload).  Returns the raw bytes.

        Raises SdoAbortError (code and CiA 301 meaning) or SdoTimeoutError.
        """
        return self.sdo_client.upload(node, index, subindex, timeout, block)

    def sdo_write(self, node: int, index: int, subindex: int, data, timeout: float | None = None,
                  segmented: bool | None = None, block: bool = False) -> None:
        """SDO download of ``data`` (bytes) to ``node``'s object ``index:subindex``.

        Up to 4 bytes go expedited, longer data segmented (``segmented=True`` forces the
        segmented protocol, ``block=True`` uses block download).
        Raises SdoAbortError (code and CiA 301 meaning) or SdoTimeoutError.
        """
        self.sdo_client.download(node, index, subindex, data, timeout, segmented, block)

    def sdo_block_write(self, node: int, index: int, subindex: int, data, timeout: float | None = None) -> None:
        """SDO block download (CiA 301 7.2.4.3.9) with CRC."""
        self.sdo_client.block_download(node, index, subindex, data, timeout)

    def sdo_block_read(self, node: int, index: int, subindex: int = 0, timeout: float | None = None,
                       blksize: int = 127) -> bytes:
        """SDO block upload (CiA 301 7.2.4.3.13) with CRC.  Falls back to a normal upload if
        the server answers the initiate with a normal upload (protocol switch) or refuses it as
        an unknown command (abort 0x05040001: a server without block transfer)."""
        return self.sdo_client.block_upload(node, index, subindex, timeout, blksize)

    def scan(self, nodes: Iterable[int] = range(1, 128), timeout: float = 0.2) -> list[int]:
        """Nodes that answer an SDO read of 1000h (device type), in ascending order.

        The requests go to all ``nodes`` at once (as PyPI canopen's ``NodeScanner.search``)
        and the answers are collected until ``timeout`` seconds after the last request, or
        until every node has answered; an abort counts as an answer.  SDO transfers to the
        scanned nodes wait meanwhile."""
        return self.sdo_client.scan(nodes, timeout)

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
        ``.nmt.state``, ``.emcy.active``, ``.tpdo[n]`` (see :mod:`canopen.remote`); ``od`` as
        :meth:`add_node`."""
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
        self.sync_producer.transmit(counter)

    def start_sync(self, period: float, counter_overflow: int = 0) -> None:
        """Produce SYNC every ``period`` seconds in a background thread until :meth:`stop_sync`."""
        self.sync_producer.start(period, counter_overflow)

    def stop_sync(self) -> None:
        self.sync_producer.stop()

    def send_time(self, when: _dt.datetime | None = None) -> None:
        """Send the TIME object (0x100): milliseconds after midnight and days since 1984-01-01."""
        _sync.send_time(self.network, when)

    # ------------------------------------------------------------------ EMCY
    def on_emergency(self, callback: Callable[[Emergency], None]) -> None:
        self.emcy_consumer.add_callback(callback)

    def wait_emergency(self, node: int | None = None, timeout: float = 1.0) -> Emergency:
        """Return the oldest not yet taken EMCY (from ``node`` or any node), waiting up to
        ``timeout`` for one.  Every received EMCY is also kept in :attr:`emergencies`."""
        return self.emcy_consumer.wait(node, timeout)

    def clear_emergencies(self) -> None:
        self.emcy_consumer.clear()

    # ------------------------------------------------------------------ PDO
    def pdo_write(self, node: int, n: int, data) -> None:
        """Send RPDO ``n`` (1..4) of ``node`` at its default COB-ID (0x200/0x300/0x400/0x500 + node)."""
        self.send(pdo_cob(node, n, True), data)

    def on_pdo(self, callback: Callable[[CanMessage], None]) -> None:
        self.pdo_maps.add_callback(callback)

    def on_tpdo(self, node: int, n: int, callback: Callable[[dict | None, CanMessage], None]) -> None:
        """Call ``callback(values, frame)`` for every TPDO ``n`` of ``node`` (its default
        COB-ID, or the one read/configured); ``values`` are decoded when the mapping is known
        (read_pdo/configure_pdo), else None.  From the receiving thread: keep it short."""
        self.pdo_maps.on_tpdo(node, n, callback)

    def start_pdo(self, node: int, n: int, data, period: float) -> None:
        """Send RPDO ``n`` of ``node`` every ``period`` seconds until :meth:`stop_pdo` (or close).
        ``data``: bytes, a dict of values for the known mapping (as :meth:`send_pdo`), or a
        callable returning either, called before every transmission."""
        self.pdo_maps.start(node, n, data, period)

    def stop_pdo(self, node: int | None = None, n: int | None = None) -> None:
        """Stop the periodic RPDO ``n`` of ``node`` (or all of them)."""
        self.pdo_maps.stop(node, n)

    def last_pdo(self, node: int, n: int) -> bytes | None:
        """Data of the last TPDO ``n`` received from ``node`` (default COB-IDs), or None."""
        return self.pdo_maps.last(node, n)

    def wait_pdo(self, node: int, n: int, timeout: float = 1.0) -> bytes:
        """Wait for the next TPDO ``n`` from ``node``; return its data."""
        cob = pdo_cob(node, n, False)
        return self.wait_frame(lambda f: not f.rtr, timeout, cob=cob).data

    def read_pdo(self, node: int, kind: str, n: int):
        """Read PDO ``n`` ('tpdo' or 'rpdo') of ``node`` over SDO; TPDOs are then decoded on
        reception (see :meth:`pdo_values`; ``pdo.wait_for_reception()``), RPDOs can be sent
        with :meth:`send_pdo`."""
        return self.pdo_maps.read(node, kind, n)

    def read_pdos(self, node: int) -> list:
        """Read all four TPDOs and RPDOs of ``node``."""
        return [self.read_pdo(node, kind, n) for kind in ("tpdo", "rpdo") for n in range(1, 5)]

    def configure_pdo(self, node: int, kind: str, n: int, objects, **kwargs):
        """Map ``objects`` (names from the node's object dictionary, or (index, sub)) into PDO
        ``n``; see :func:`canopen.pdo.configure_pdo` for the keyword arguments."""
        return self.pdo_maps.configure(node, kind, n, objects, **kwargs)

    def pdo_values(self, node: int) -> dict[str, object]:
        """Last values of the objects ``node`` sent in mapped TPDOs (after :meth:`read_pdo`)."""
        return self.pdo_maps.values(node)

    def send_pdo(self, node: int, n: int, values: dict) -> None:
        """Encode ``values`` with RPDO ``n``'s mapping (read it first with read_pdo) and send it."""
        if self.pdo_maps.rpdo(node, n) is None:
            raise CanOpenError(f"RPDO{n} of node {node} has no known mapping: call read_pdo({node}, 'rpdo', {n}) first")
        self.send(*self.pdo_maps.frame_for(node, n, dict(values)))

    # ------------------------------------------------------------------ LSS
    def lss_switch_global(self, mode) -> None:
        """Switch all LSS slaves to 'configuration' or 'waiting' mode (no answer expected)."""
        self.lss_master.switch_global(mode)

    def lss_switch_selective(self, vendor: int, product: int, revision: int, serial: int,
                             timeout: float | None = None) -> None:
        """Switch the one slave with this identity (1018h) to configuration mode."""
        self.lss_master.switch_selective(vendor, product, revision, serial, timeout)

    def lss_set_node_id(self, node_id: int, timeout: float | None = None) -> None:
        """Configure the node-ID of the slave in configuration mode (1..127, or 255 = unconfigured)."""
        self.lss_master.set_node_id(node_id, timeout)

    def lss_set_bit_timing(self, index: int, timeout: float | None = None) -> None:
        """Configure the bit timing (CiA 301 table index: 0 = 1M, 1 = 800k, 2 = 500k, 3 = 250k,
        4 = 125k, 6 = 50k, 7 = 20k, 8 = 10k)."""
        self.lss_master.set_bit_timing(index, timeout)

    def lss_activate_bit_timing(self, delay_ms: int = 100) -> None:
        self.lss_master.activate_bit_timing(delay_ms)

    def lss_store(self, timeout: float | None = None) -> None:
        """Store the configured node-ID and bit timing in the slave's non-volatile memory."""
        self.lss_master.store(timeout)

    def lss_inquire_node_id(self, timeout: float | None = None) -> int:
        return self.lss_master.inquire_node_id(timeout)

    def lss_inquire_identity(self, timeout: float | None = None) -> tuple[int, int, int, int]:
        return self.lss_master.inquire_identity(timeout)

    def lss_fast_scan(self, timeout: float = 0.05) -> tuple[int, int, int, int] | None:
        """CiA 305 fast scan: find one unconfigured slave (node-ID 255, waiting mode) by its
        identity, bit by bit, and leave it in configuration mode; its identity (vendor, product,
        revision, serial), or None when no unconfigured slave answers.

        ``timeout`` is the wait for the answers to one step.  The first step counts the
        slaves taking part (it always waits ``timeout``); a later step is over as soon as all
        slaves still in the race have answered, so only a 1 bit (nobody answers) and a step at
        which the slaves split cost a time-out.  One subscription for the whole scan: an answer
        is never counted for the next step."""
        return self.lss_master.fast_scan(timeout)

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

    def __repr__(self) -> str:
        if not self.is_open:
            return "<CanOpenServer closed>"
        rate = f" {self.bitrate} bit/s" if self.bitrate else ""
        return f"<CanOpenServer {self.interface}:{self.channel}{rate}>"
