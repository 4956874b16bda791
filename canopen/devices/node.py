"""A simulated CiA 301 slave on any python-can bus.

:class:`SimulatedNode` answers NMT, SDO (expedited, segmented and block transfer) over its
object dictionary, produces boot-up and heartbeat, answers node guarding, runs RPDO/TPDO
mapped from its object dictionary (SYNC-triggered or event-driven), produces EMCY and is an
LSS slave: one module per service (``nmt_slave``, ``sdo_server``, ``pdo_slave``,
``emcy_producer``, ``lss_slave``), put together here.
:class:`~canopen.devices.drive.SimulatedDrive` adds the CiA 402 drive on top.
"""
from __future__ import annotations

import logging
import threading

import can

from .. import datatypes as dt
from .. import sdo as _sdo
from .bus import open_bus, shutdown_bus
from ..messages import COB_HEARTBEAT, COB_LSS_MASTER, COB_NMT, COB_TIME, CanMessage
from ..nmt import NodeState
from ..od import ObjectDictionary, Variable
from .emcy_producer import EmcyProducer
from .lss_slave import UNCONFIGURED, LssSlave
from .nmt_slave import NmtSlave
from .pdo_slave import PdoSlave, add_pdo_objects
from .sdo_server import SdoAbort, SdoServer
from .. import clock

log = logging.getLogger(__name__)

__all__ = ["SimulatedNode", "SdoAbort", "SdoServer", "UNCONFIGURED", "add_cia301_objects", "add_pdo_objects"]


def add_cia301_objects(od: ObjectDictionary, *, device_type: int, name: str, vendor: int, product: int,
                       revision: int, serial: int, heartbeat_ms: int) -> None:
    """The communication profile area every simulated node has."""
    U8, U16, U32 = dt.UNSIGNED8, dt.UNSIGNED16, dt.UNSIGNED32
    od.add_var(0x1000, "Device type", U32, "ro", device_type)
    od.add_var(0x1001, "Error register", U8, "ro", 0, pdo=True)
    od.add_record(0x1003, "Pre-defined error field",
                  [(0, "Number of errors", U8, "rw", 0)] + [(i, f"Standard error field {i}", U32, "ro", 0)
                                                            for i in range(1, 9)], object_type=8)
    od.add_var(0x1005, "COB-ID SYNC", U32, "rw", 0x80)
    od.add_var(0x1006, "Communication cycle period", U32, "rw", 10_000)
    od.add_var(0x1008, "Manufacturer device name", dt.VISIBLE_STRING, "const", name)
    od.add_var(0x1009, "Manufacturer hardware version", dt.VISIBLE_STRING, "const", "1.0")
    od.add_var(0x100A, "Manufacturer software version", dt.VISIBLE_STRING, "const", "mrs-sim 1.0")
    od.add_var(0x100C, "Guard time", U16, "rw", 0)
    od.add_var(0x100D, "Life time factor", U8, "rw", 0)
    v = od.add_var(0x1014, "COB-ID EMCY", U32, "rw", 0x80)
    v.node_relative = True
    od.add_var(0x1017, "Producer heartbeat time", U16, "rw", heartbeat_ms)
    od.add_record(0x1018, "Identity object", [
        (1, "Vendor-ID", U32, "ro", vendor), (2, "Product code", U32, "ro", product),
        (3, "Revision number", U32, "ro", revision), (4, "Serial number", U32, "ro", serial)])
    rec = od.add_record(0x1200, "SDO server parameter", [
        (1, "COB-ID client to server", U32, "ro", 0x600), (2, "COB-ID server to client", U32, "ro", 0x580)])
    rec.subs[1].node_relative = rec.subs[2].node_relative = True


class SimulatedNode(NmtSlave, PdoSlave, EmcyProducer, LssSlave):
    """A CiA 301 slave that lives on a python-can bus in its own thread.

    One mixin per service, like the master side has one module per service:
    :class:`~.nmt_slave.NmtSlave`, :class:`~.pdo_slave.PdoSlave` (PDO and SYNC),
    :class:`~.emcy_producer.EmcyProducer`, :class:`~.lss_slave.LssSlave`; the SDO server is
    :class:`~.sdo_server.SdoServer`.  This class owns the bus, the thread, the frame dispatch
    and the object access (with its hooks).

    ``od`` is the object dictionary (copied); the node binds ``$NODEID`` values to
    ``node_id``.  Pass ``bus=`` to use an existing python-can bus instead of opening one.
    """

    def __init__(self, node_id: int, interface: str = "virtual", channel="robot", *, od: ObjectDictionary,
                 bitrate: int | None = None, bus: can.BusABC | None = None, tick: float = 0.01, **bus_kwargs):
        if not (1 <= node_id <= 127 or node_id == UNCONFIGURED):
            raise ValueError(f"node id must be 1 to 127 (or 255 = LSS unconfigured), got {node_id}")
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self._bus_kwargs = bus_kwargs
        self._bus = bus
        self._owns_bus = bus is None
        self.tick = tick
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.od = od.copy()
        self.node_id = node_id
        self._nmt_init()
        self._sdo = SdoServer(self)
        self._lss_init(node_id)
        self._pdo_init()
        self.time_of_day = None
        self.frames_in = 0
        self.frames_out = 0
        self.od.bind_node_id(node_id if node_id != UNCONFIGURED else 0)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "SimulatedNode":
        """Open the bus (unless one was given), start the thread and boot (boot-up message)."""
        if self._thread is not None:
            return self
        if self._bus is None:
            args = dict(self._bus_kwargs)
            if self.bitrate is not None:
                args["bitrate"] = self.bitrate
            self._bus = open_bus(f"simulated node {self.node_id}", self.interface, self.channel, **args)
        self._stop.clear()
        with self._lock:
            self._boot()
        self._thread = threading.Thread(target=self._run, name=f"sim-node-{self.node_id}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self._bus is not None and self._owns_bus:
            shutdown_bus(self._bus)
            self._bus = None
        self.nmt_state = None

    @property
    def running(self) -> bool:
        return self._thread is not None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ------------------------------------------------------------------ bus I/O
    def _send(self, cob_id: int, data: bytes = b"", rtr: bool = False) -> None:
        bus = self._bus
        if bus is None:
            return
        try:
            bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))
            self.frames_out += 1
        except Exception as exc:  # a simulated node never dies of a send error
            log.warning("simulated node %s: send failed: %s", self.node_id, exc)

    def _run(self):
        bus = self._bus
        next_tick = clock.monotonic()
        while not self._stop.is_set():
            timeout = max(0.0, next_tick - clock.monotonic())
            try:
                msg = bus.recv(timeout=timeout)
            except Exception:
                if self._stop.wait(0.05):
                    break
                continue
            if msg is not None and not msg.is_error_frame and not msg.is_extended_id:
                try:
                    frame = CanMessage.from_can(msg, "rx")
                except Exception:
                    frame = None
                if frame is not None:
                    self.frames_in += 1
                    with self._lock:
                        try:
                            self._handle(frame)
                        except Exception:
                            log.exception("simulated node %s failed on %s", self.node_id, frame)
            now = clock.monotonic()
            if now >= next_tick:
                next_tick = now + self.tick
                with self._lock:
                    try:
                        self._periodic(now)
                    except Exception:
                        log.exception("simulated node %s: periodic task failed", self.node_id)

    # ------------------------------------------------------------------ frame handling
    def _handle(self, frame: CanMessage):
        cob = frame.can_id
        if cob == COB_NMT:
            if len(frame.data) == 2:
                self._on_nmt(frame.data[0], frame.data[1])
            return
        if cob == COB_LSS_MASTER:
            if len(frame.data) == 8:
                self._on_lss(frame.data)
            return
        if self.node_id == UNCONFIGURED or self.nmt_state is None:
            return
        nid = self.node_id
        if cob == self.od_value(0x1005, default=0x80) & 0x7FF and not frame.rtr:
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL):
                self._on_sync(frame.data)
            return
        if cob == COB_HEARTBEAT + nid and frame.rtr:
            self._on_guard_request()
            return
        if cob == 0x600 + nid and not frame.rtr:
            if self.nmt_state in (NodeState.OPERATIONAL, NodeState.PRE_OPERATIONAL) and len(frame.data) == 8:
                for resp in self._sdo.handle(frame.data):
                    self._send(0x580 + nid, resp)
            return
        if cob == COB_TIME and len(frame.data) == 6:
            from ..timeobj import decode_time
            self.time_of_day = decode_time(frame.data)
            return
        if self.nmt_state == NodeState.OPERATIONAL and not frame.rtr:
            for n in range(4):
                cobid = self.od_value(0x1400 + n, 1, 0x80000000)
                if not cobid & 0x80000000 and cobid & 0x7FF == cob:
                    self._on_rpdo(n, frame.data)
                    return

    # ------------------------------------------------------------------ periodic work
    def _periodic(self, now: float):
        for resp in self._sdo.check_timeout(now):
            self._send(0x580 + self.node_id, resp)
        if self.nmt_state is None:
            return
        self._nmt_periodic(now)
        self.on_tick(now)
        if self.nmt_state == NodeState.OPERATIONAL:
            self._send_event_tpdos(now)

    def on_tick(self, now: float):
        """Hook: called every ``tick`` seconds from the node's thread (with the lock held)."""

    # ------------------------------------------------------------------ object access
    def od_value(self, index: int, sub: int = 0, default=0):
        """The value of an object, or ``default`` when the object dictionary has none: a node
        built from a real EDS need not have the optional communication objects (100Ch/100Dh
        guarding, 1017h heartbeat, PDO parameters, ...)."""
        var = self.od.get(index, sub)
        return default if var is None or var.value is None else var.value

    def read_object(self, var: Variable) -> bytes:
        """Raw bytes of an object for an SDO upload (hook for computed values)."""
        if not var.readable:
            raise SdoAbort(_sdo.ABORT_WRITE_ONLY)
        self.before_read(var)
        return var.encode(var.value)

    def before_read(self, var: Variable):
        """Hook: refresh a computed value before it is read."""

    def write_object(self, var: Variable, raw: bytes, *, from_pdo: bool = False) -> None:
        """Store raw bytes into an object (SDO download or RPDO)."""
        if not var.writable:
            raise SdoAbort(_sdo.ABORT_READ_ONLY)
        size = var.size
        if size is not None:
            if len(raw) > size:
                raise SdoAbort(_sdo.ABORT_LENGTH_HIGH)
            if len(raw) < size:
                raise SdoAbort(_sdo.ABORT_LENGTH_LOW)
        value = dt.decode(var.data_type, raw)
        code = var.check_range(value)
        if code is not None:
            raise SdoAbort(code)
        self.validate_write(var, value)
        old = var.value
        var.value = value
        try:
            self.after_write(var, value, old)
        except SdoAbort:
            var.value = old
            raise

    def validate_write(self, var: Variable, value):
        """Hook: raise SdoAbort to refuse a value.  The base checks PDO parameters."""
        idx, sub = var.index, var.subindex
        self._validate_pdo_mapping(var, value)
        if idx == 0x1003 and sub == 0 and value != 0:
            raise SdoAbort(_sdo.ABORT_VALUE_RANGE)

    def after_write(self, var: Variable, value, old):
        """Hook: react to a written value.  The base clears the error history on 1003h:0 = 0."""
        if var.index == 0x1003 and var.subindex == 0:
            for i in range(1, 9):
                var = self.od.get(0x1003, i)
                if var is not None:
                    var.value = 0
