"""A simulated CiA 402 drive and a robot of three of them.

The axis moves in *simulated* time.  How that time passes is chosen with ``time_mode``:

``"realtime"`` (default)
    the drive's thread advances the axis by the elapsed wall-clock time every ``tick``;
``"sync"``
    every SYNC advances the axis by the communication cycle period (1006h, µs), so a script
    that sends SYNCs moves the axis deterministically;
``"manual"``
    the axis moves only when a test calls :meth:`SimulatedDrive.advance`.

:meth:`SimulatedDrive.advance` works in every mode.  Positions are in increments, velocities
in increments/s, accelerations in increments/s².
"""
from __future__ import annotations

import math
import threading

from .. import datatypes as dt
from .. import sdo as _sdo
from ..od import ObjectDictionary, Variable
from .node import SdoAbort, SimulatedNode, add_cia301_objects, add_pdo_objects

# CiA 402 states, statusword bits and modes: one place, canopen.cia402
from ..cia402 import (FAULT, FAULT_REACTION_ACTIVE, MODE_HOMING, MODE_NAMES, MODE_PROFILE_POSITION,  # noqa: F401
                      MODE_PROFILE_VELOCITY, NOT_READY, OPERATION_ENABLED, QUICK_STOP_ACTIVE, READY_TO_SWITCH_ON,
                      STATES, SW_BIT12, SW_BIT13, SW_INTERNAL_LIMIT, SW_REMOTE, SW_TARGET_REACHED, SWITCH_ON_DISABLED,
                      SWITCHED_ON)
from .. import clock

# statusword bits 0..6 the simulated drive shows per state (bit 4 voltage enabled in every
# state but "not ready"); canopen.cia402.state_of reads them back
_STATE_BITS = {
    NOT_READY: 0x0000,
    SWITCH_ON_DISABLED: 0x0050,
    READY_TO_SWITCH_ON: 0x0031,
    SWITCHED_ON: 0x0033,
    OPERATION_ENABLED: 0x0037,
    QUICK_STOP_ACTIVE: 0x0017,
    FAULT_REACTION_ACTIVE: 0x001F,
    FAULT: 0x0018,
}
SUPPORTED_MODES = (MODE_PROFILE_POSITION, MODE_PROFILE_VELOCITY, MODE_HOMING)

DEVICE_TYPE_402 = 0x00020192   # CiA 402 profile, servo drive
VENDOR_ID = 0x004D5253         # "MRS"
PRODUCT_CODE = 0x00000402

_MAX_STEP = 0.001              # integration step of the axis, seconds


def drive_object_dictionary(heartbeat_ms: int = 1000, name: str = "MRS simulated CiA 402 drive") -> ObjectDictionary:
    """The object dictionary of :class:`SimulatedDrive` (also shipped as ``drive.eds``)."""
    I8, I16, I32 = dt.INTEGER8, dt.INTEGER16, dt.INTEGER32
    U16, U32 = dt.UNSIGNED16, dt.UNSIGNED32
    od = ObjectDictionary(name)
    od.device_info = {"VendorName": "Mobile Robot Studio", "VendorNumber": f"0x{VENDOR_ID:08X}",
                      "ProductName": name, "ProductNumber": f"0x{PRODUCT_CODE:08X}",
                      "RevisionNumber": "0x00010000", "OrderCode": "MRS-SIM-402"}
    add_cia301_objects(od, device_type=DEVICE_TYPE_402, name=name, vendor=VENDOR_ID, product=PRODUCT_CODE,
                       revision=0x00010000, serial=0, heartbeat_ms=heartbeat_ms)
    add_pdo_objects(
        od,
        rpdo_maps=[[(0x6040, 0, 16)], [(0x6040, 0, 16), (0x607A, 0, 32)], [(0x6040, 0, 16), (0x60FF, 0, 32)],
                   [(0x6060, 0, 8)]],
        tpdo_maps=[[(0x6041, 0, 16)], [(0x6041, 0, 16), (0x6064, 0, 32)], [(0x6041, 0, 16), (0x606C, 0, 32)],
                   [(0x6061, 0, 8)]],
        tpdo_types=[255, 1, 1, 255])
    od.add_var(0x2000, "User data", dt.DOMAIN, "rw", bytes(range(256)) * 4)
    od.add_var(0x2001, "Simulated time", dt.UNSIGNED32, "ro", 0)
    od.add_var(0x603F, "Error code", U16, "ro", 0, pdo=True)
    od.add_var(0x6040, "Controlword", U16, "rw", 0, pdo=True)
    od.add_var(0x6041, "Statusword", U16, "ro", 0, pdo=True)
    od.add_var(0x605A, "Quick stop option code", I16, "rw", 2, low=0, high=8)
    od.add_var(0x6060, "Modes of operation", I8, "rw", 0, pdo=True)
    od.add_var(0x6061, "Modes of operation display", I8, "ro", 0, pdo=True)
    od.add_var(0x6062, "Position demand value", I32, "ro", 0, pdo=True)
    od.add_var(0x6064, "Position actual value", I32, "ro", 0, pdo=True)
    od.add_var(0x6067, "Position window", U32, "rw", 0)
    od.add_var(0x6068, "Position window time", U16, "rw", 0)
    od.add_var(0x606B, "Velocity demand value", I32, "ro", 0, pdo=True)
    od.add_var(0x606C, "Velocity actual value", I32, "ro", 0, pdo=True)
    od.add_var(0x606D, "Velocity window", U16, "rw", 0)
    od.add_var(0x607A, "Target position", I32, "rw", 0, pdo=True)
    od.add_var(0x607C, "Home offset", I32, "rw", 0)
    od.add_record(0x607D, "Software position limit", [
        (1, "Min position limit", I32, "rw", -(1 << 31)), (2, "Max position limit", I32, "rw", (1 << 31) - 1)])
    od.add_var(0x607F, "Max profile velocity", U32, "rw", 1_000_000)
    od.add_var(0x6081, "Profile velocity", U32, "rw", 10_000, pdo=True)
    od.add_var(0x6083, "Profile acceleration", U32, "rw", 50_000, pdo=True)
    od.add_var(0x6084, "Profile deceleration", U32, "rw", 50_000, pdo=True)
    od.add_var(0x6085, "Quick stop deceleration", U32, "rw", 200_000)
    od.add_var(0x6098, "Homing method", I8, "rw", 35)
    od.add_var(0x60FF, "Target velocity", I32, "rw", 0, pdo=True)
    od.add_var(0x6502, "Supported drive modes", U32, "ro", 0b100101)   # pp, pv, hm
    return od


class SimulatedDrive(SimulatedNode):
    """A CiA 402 servo drive with one simulated axis, on any python-can bus.

    >>> drive = SimulatedDrive(node_id=1, interface="virtual", channel="robot")   # doctest: +SKIP
    >>> drive.start(); ...; drive.stop()                                          # doctest: +SKIP
    """

    def __init__(self, node_id: int = 1, interface: str = "virtual", channel="robot", *,
                 time_mode: str = "realtime", heartbeat_ms: int = 1000, serial: int | None = None,
                 od: ObjectDictionary | None = None, speed: float = 1.0, **kwargs):
        if time_mode not in ("realtime", "sync", "manual"):
            raise ValueError(f"time_mode must be 'realtime', 'sync' or 'manual', got {time_mode!r}")
        if not 0 < speed <= 10:
            raise ValueError(f"speed must be more than 0 and at most 10, got {speed!r}")
        #: the drive reaches only this part of the demanded profile velocity (and target velocity):
        #: a real drive limited by its current limit or following error arrives later than the profile says
        self.speed = float(speed)
        super().__init__(node_id, interface, channel, od=od or drive_object_dictionary(heartbeat_ms), **kwargs)
        self.time_mode = time_mode
        serial_var = self.od.get(0x1018, 4)     # the identity is the device's: a reset keeps it
        serial_var.default = serial_var.value = serial if serial is not None else 0x1000 + (node_id & 0xFF)
        self._last_tick: float | None = None
        self._reset_axis()

    # ------------------------------------------------------------------ state
    def _reset_axis(self):
        self.state = SWITCH_ON_DISABLED
        self._pos = 0.0
        self._vel = 0.0
        self._target = 0.0          # active position set-point
        self._target_set = False    # a set-point / target velocity was commanded since enabling
        self._moving = False
        self._pending = None        # pp: the next set-point (controlword bit 5 = 0 during a move)
        self._last_cw = 0
        self._homed = False
        self._limited = False       # a software position limit (607Dh) stopped the axis
        self.sim_time = 0.0
        self.fault_code = 0
        self._fault_reaction_left = 0.0
        self._update_objects()

    def on_reset_application(self):
        self._reset_axis()

    @property
    def position(self) -> int:
        with self._lock:
            return int(round(self._pos))

    @property
    def velocity(self) -> float:
        with self._lock:
            return self._vel

    @property
    def statusword(self) -> int:
        with self._lock:
            return self.od.get(0x6041).value

    @property
    def controlword(self) -> int:
        with self._lock:
            return self.od.get(0x6040).value

    @property
    def mode(self) -> int:
        with self._lock:
            return self.od.get(0x6061).value

    @property
    def target_position(self) -> int:
        with self._lock:
            return self.od.get(0x607A).value

    @property
    def target_velocity(self) -> int:
        with self._lock:
            return self.od.get(0x60FF).value

    @property
    def target_reached(self) -> bool:
        return bool(self.statusword & SW_TARGET_REACHED)

    @property
    def is_enabled(self) -> bool:
        return self.state == OPERATION_ENABLED

    def __getitem__(self, key):
        """Current value of an object, by index or name (``drive[0x6064]``, ``drive['Statusword']``)."""
        with self._lock:
            var = self.od.find(*key) if isinstance(key, tuple) else self.od.find(key)
            self.before_read(var)
            return var.value

    # ------------------------------------------------------------------ faults
    def inject_fault(self, error_code: int = 0x2310, register_bits: int = 0x02) -> None:
        """Simulate a drive fault: fault reaction (ramp down), EMCY, then state *fault*."""
        with self._lock:
            self.fault_code = error_code
            self.od.get(0x603F).value = error_code
            self.state = FAULT_REACTION_ACTIVE
            self._fault_reaction_left = 0.0
            self.emergency(error_code, register_bits)
            self._vel = 0.0
            self._moving = False
            self._pending = None
            self.state = FAULT
            self._update_objects()

    # ------------------------------------------------------------------ CiA 402 state machine
    def _on_controlword(self, cw: int):
        old = self._last_cw
        self._last_cw = cw
        s = self.state
        if s == FAULT:
            if cw & 0x80 and not old & 0x80:     # fault reset on the rising edge
                self.state = SWITCH_ON_DISABLED
                self.fault_code = 0
                self.od.get(0x603F).value = 0
                self.emergency(0x0000, 0)        # error reset EMCY
            return
        if s in (FAULT_REACTION_ACTIVE, NOT_READY):
            return
        disable_voltage = (cw & 0x02) == 0
        quick_stop = (cw & 0x06) == 0x02
        shutdown = (cw & 0x87) == 0x06
        switch_on = (cw & 0x8F) == 0x07
        enable = (cw & 0x8F) == 0x0F
        new = s
        if disable_voltage:
            new = SWITCH_ON_DISABLED
        elif quick_stop:
            if s == OPERATION_ENABLED:
                new = QUICK_STOP_ACTIVE
            elif s in (READY_TO_SWITCH_ON, SWITCHED_ON):
                new = SWITCH_ON_DISABLED
        elif s == SWITCH_ON_DISABLED:
            if shutdown:
                new = READY_TO_SWITCH_ON
        elif s == READY_TO_SWITCH_ON:
            if switch_on:
                new = SWITCHED_ON
            elif enable:
                new = OPERATION_ENABLED            # transitions 3 + 4 at once
        elif s == SWITCHED_ON:
            if shutdown:
                new = READY_TO_SWITCH_ON
            elif enable:
                new = OPERATION_ENABLED
        elif s == OPERATION_ENABLED:
            if shutdown:
                new = READY_TO_SWITCH_ON
            elif switch_on:
                new = SWITCHED_ON
        elif s == QUICK_STOP_ACTIVE:
            if enable and self.od.get(0x605A).value in (5, 6, 7, 8):
                new = OPERATION_ENABLED            # transition 16
        if new != s:
            self.state = new
            if new == OPERATION_ENABLED:
                self._target = self._pos
                self._target_set = False
                self._moving = False
                self._pending = None
            elif new not in (QUICK_STOP_ACTIVE,):
                self._vel = 0.0                   # power stage off: the axis stops
                self._moving = False
                self._pending = None
        # mode specific bits, only in operation enabled
        if self.state == OPERATION_ENABLED:
            mode = self.od.get(0x6061).value
            if mode == MODE_PROFILE_POSITION and cw & 0x10 and not old & 0x10:
                self._new_set_point(cw)
            elif mode == MODE_HOMING and cw & 0x10 and not old & 0x10:
                self._home()

    #: CiA 402 controlword bit 5 "change set immediately": 1 replaces the target of a move at
    #: once, 0 finishes the move first and then starts the new set-point.  True: every new
    #: set-point replaces the target at once, whatever bit 5 says (the earlier behaviour).
    ignore_change_set_immediately = False

    def _new_set_point(self, cw: int):
        if self._moving and not cw & 0x20 and not self.ignore_change_set_immediately:
            self._pending = (self.od.get(0x607A).value, cw)    # after the move (one buffered set-point)
            return
        self._start_set_point(self.od.get(0x607A).value, cw)

    def _start_set_point(self, target, cw: int):
        self._pending = None
        if cw & 0x40:   # relative
            target = self._target + target
        lo, hi = self.od.get(0x607D, 1).value, self.od.get(0x607D, 2).value
        self._limited = not lo <= target <= hi
        self._target = float(min(max(target, lo), hi))
        self._target_set = True
        self._moving = True

    def _home(self):
        self._pos = float(self.od.get(0x607C).value)
        self._target = self._pos
        self._vel = 0.0
        self._homed = True
        self._target_set = True
        self._moving = False
        self._pending = None

    # ------------------------------------------------------------------ object hooks
    def validate_write(self, var: Variable, value):
        super().validate_write(var, value)
        if var.index == 0x6060 and value not in SUPPORTED_MODES and value != 0:
            raise SdoAbort(_sdo.ABORT_VALUE_RANGE)
        if var.index == 0x6081 and value > self.od.get(0x607F).value:
            raise SdoAbort(_sdo.ABORT_VALUE_HIGH)

    def after_write(self, var: Variable, value, old):
        super().after_write(var, value, old)
        idx = var.index
        if idx == 0x6040:
            self._on_controlword(value)
        elif idx == 0x6060:
            if value != self.od.get(0x6061).value:
                self.od.get(0x6061).value = value
                self._target = self._pos
                self._target_set = False
                self._moving = False
                self._pending = None
        elif idx == 0x60FF:
            if self.od.get(0x6061).value == MODE_PROFILE_VELOCITY:
                self._target_set = True
        elif idx == 0x1017:
            self._last_heartbeat = 0.0
        self._update_objects()

    def before_read(self, var: Variable):
        if 0x6000 <= var.index <= 0x60FF or var.index == 0x2001:
            self._update_objects()

    def on_nmt_state(self, state):
        self._update_objects()

    # ------------------------------------------------------------------ time
    def advance(self, dt_s: float) -> None:
        """Move the simulated axis forward by ``dt_s`` seconds of simulated time."""
        if dt_s < 0:
            raise ValueError("time cannot run backwards")
        with self._lock:
            remaining = float(dt_s)
            while remaining > 1e-12:
                step = min(_MAX_STEP, remaining)
                self._step(step)
                remaining -= step
            self.sim_time += dt_s
            self._update_objects()

    def run_until(self, predicate, max_time: float = 60.0, step: float = 0.01) -> float:
        """Advance simulated time in ``step``s until ``predicate(drive)`` holds; returns the
        simulated time used.  Raises TimeoutError after ``max_time`` simulated seconds."""
        used = 0.0
        while not predicate(self):
            if used >= max_time:
                raise TimeoutError(f"drive {self.node_id}: condition not met within {max_time} s of simulated time")
            self.advance(step)
            used += step
        return used

    def on_tick(self, now: float):
        last, self._last_tick = self._last_tick, now
        if self.time_mode == "realtime" and last is not None:
            self.advance(min(now - last, 0.5))

    def on_sync(self):
        if self.time_mode == "sync":
            self.advance(self.od.get(0x1006).value / 1e6)

    def _step(self, h: float):
        s = self.state
        mode = self.od.get(0x6061).value
        halt = bool(self._last_cw & 0x100)
        if s == QUICK_STOP_ACTIVE:
            self._ramp_to(0.0, self.od.get(0x6085).value, h)
            if self._vel == 0.0 and self.od.get(0x605A).value in (1, 2, 3, 4):
                self.state = SWITCH_ON_DISABLED
            return
        if s != OPERATION_ENABLED:
            self._vel = 0.0
            return
        acc = float(self.od.get(0x6083).value) or 1.0
        dec = float(self.od.get(0x6084).value) or acc
        if halt:
            self._ramp_to(0.0, dec, h)
            return
        if mode == MODE_PROFILE_VELOCITY:
            target = float(self.od.get(0x60FF).value) * self.speed
            vmax = float(self.od.get(0x607F).value)
            target = max(-vmax, min(vmax, target))
            self._ramp_to(target, acc if abs(target) > abs(self._vel) else dec, h)
            lo, hi = self.od.get(0x607D, 1).value, self.od.get(0x607D, 2).value
            if not lo <= self._pos <= hi:          # software position limit: stop at the limit
                self._pos = float(min(max(self._pos, lo), hi))
                self._vel = 0.0
                self._limited = True
            elif lo < self._pos < hi:
                self._limited = False              # moved back inside the limits
        elif mode == MODE_PROFILE_POSITION and self._moving:
            self._profile_step(h, acc, dec)
        else:
            self._ramp_to(0.0, dec, h)

    def _ramp_to(self, v_target: float, rate: float, h: float):
        v0 = self._vel
        dv = rate * h
        if abs(v_target - v0) <= dv:
            v1 = v_target
        else:
            v1 = v0 + math.copysign(dv, v_target - v0)
        self._pos += 0.5 * (v0 + v1) * h
        self._vel = v1

    def _profile_step(self, h, acc, dec):
        vmax = min(float(self.od.get(0x6081).value), float(self.od.get(0x607F).value)) * self.speed
        d = self._target - self._pos
        if abs(d) < 1e-9 and abs(self._vel) < 1e-9:
            self._arrive()
            return
        direction = 1.0 if d > 0 else -1.0
        v_brake = math.sqrt(2.0 * dec * abs(d))
        v_des = direction * min(vmax, v_brake)
        moving_towards = self._vel * direction >= 0
        v0 = self._vel
        if moving_towards and abs(v_des) <= abs(v0):
            v1 = v_des          # on the braking curve: follow it (deceleration = dec, up to rounding)
        else:
            rate = acc if moving_towards else dec
            dv = rate * h
            v1 = v_des if abs(v_des - v0) <= dv else v0 + math.copysign(dv, v_des - v0)
        step = 0.5 * (v0 + v1) * h
        if (self._target - (self._pos + step)) * direction <= 0 or (abs(d) <= abs(step) + 1e-9):
            self._arrive()
            return
        self._pos += step
        self._vel = v1
        # creeping: braking curve reached zero before the target (discrete steps)
        if abs(self._vel) < dec * h and abs(self._target - self._pos) < 0.5:
            self._arrive()

    def _arrive(self):
        self._pos = self._target
        self._vel = 0.0
        self._moving = False
        if self._pending is not None:
            self._start_set_point(*self._pending)

    # ------------------------------------------------------------------ statusword etc.
    def _update_objects(self):
        od = self.od
        sw = _STATE_BITS[self.state] | SW_REMOTE
        mode = od.get(0x6061).value
        if self.state == OPERATION_ENABLED:
            halt = bool(self._last_cw & 0x100)
            if mode == MODE_PROFILE_POSITION:
                # target reached: at rest within the position window (6067h) of the target
                if self._target_set and not self._moving and abs(self._vel) < 1e-9 \
                        and abs(self._pos - self._target) <= max(od.get(0x6067).value, 0.5):
                    sw |= SW_TARGET_REACHED
                if halt and abs(self._vel) < 1e-9:
                    sw |= SW_TARGET_REACHED
                if self._last_cw & 0x10:
                    sw |= SW_BIT12        # set-point acknowledge
                if self._limited:
                    sw |= SW_INTERNAL_LIMIT
            elif mode == MODE_PROFILE_VELOCITY:
                if self._limited:
                    sw |= SW_INTERNAL_LIMIT
                target = od.get(0x60FF).value
                window = od.get(0x606D).value
                if halt and abs(self._vel) < 1e-9:
                    sw |= SW_TARGET_REACHED
                elif self._target_set and abs(self._vel - target) <= max(window, 1e-6):
                    sw |= SW_TARGET_REACHED
            elif mode == MODE_HOMING and self._homed:
                sw |= SW_TARGET_REACHED | SW_BIT12
        od.get(0x6041).value = sw
        pos = int(round(self._pos))
        pos = max(-(1 << 31), min((1 << 31) - 1, pos))
        od.get(0x6064).value = pos
        od.get(0x6062).value = max(-(1 << 31), min((1 << 31) - 1, int(round(self._target))))
        vel = max(-(1 << 31), min((1 << 31) - 1, int(round(self._vel))))
        od.get(0x606C).value = vel
        od.get(0x606B).value = vel
        od.get(0x2001).value = int(self.sim_time * 1000) & 0xFFFFFFFF

    def describe(self) -> str:
        with self._lock:
            return (f"drive {self.node_id}: NMT {self.nmt_state.label if self.nmt_state else 'off'}, "
                    f"{self.state}, {MODE_NAMES.get(self.mode, self.mode)}, position {self.position}, "
                    f"velocity {self._vel:.1f}, statusword 0x{self.statusword:04X}")


class SimulatedRobot:
    """Three (or more) simulated drives on one bus; a context manager.

    In ``"realtime"`` mode (the default) the robot keeps ONE clock for all its drives: a ticker
    thread advances every axis by the same elapsed time under one lock, and :meth:`positions`
    reads them all under that lock, so a reader always sees the wheels at one instant (a real
    robot's drives run together; drives that each ticked on their own thread lagged each other
    on a loaded machine, and odometry from them strayed).  ``"sync"`` and ``"manual"`` are the
    drives' own modes (see :class:`SimulatedDrive`).

    >>> with SimulatedRobot((1, 2, 3), channel="robot") as robot:   # doctest: +SKIP
    ...     robot.positions()
    """

    #: the shared clock's period in realtime mode (seconds)
    TICK = 0.005
    #: at most this much simulated time per tick (a suspended process does not jump the axes)
    MAX_STEP = 0.5

    def __init__(self, node_ids=(1, 2, 3), interface: str = "virtual", channel="robot", *,
                 time_mode: str = "realtime", **drive_kwargs):
        self.time_mode = time_mode
        drive_mode = "manual" if time_mode == "realtime" else time_mode
        self.drives = [SimulatedDrive(n, interface, channel, time_mode=drive_mode, **drive_kwargs)
                       for n in node_ids]
        self._clock_lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None

    def start(self) -> "SimulatedRobot":
        started = []
        try:
            for d in self.drives:
                d.start()
                started.append(d)
        except Exception:
            for d in started:
                d.stop()
            raise
        if self.time_mode == "realtime":
            self._stop.clear()
            self._ticker = threading.Thread(target=self._tick_all, name="sim-robot-clock", daemon=True)
            self._ticker.start()
        return self

    def _tick_all(self) -> None:
        last = clock.monotonic()
        while not self._stop.wait(self.TICK):
            now = clock.monotonic()
            dt, last = min(now - last, self.MAX_STEP), now
            with self._clock_lock:
                for d in self.drives:
                    d.advance(dt)

    def stop(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(timeout=2.0)
            self._ticker = None
        for d in self.drives:
            d.stop()

    def advance(self, dt_s: float) -> None:
        """Move every axis forward by ``dt_s`` seconds of simulated time, together."""
        with self._clock_lock:
            for d in self.drives:
                d.advance(dt_s)

    def sim_times(self) -> list[float]:
        """Every drive's simulated time (seconds), read at one instant: all equal in realtime mode."""
        with self._clock_lock:
            return [d.sim_time for d in self.drives]

    def positions(self, node_ids=None) -> list[int]:
        """The drives' positions (increments) at one instant, in ``node_ids`` order (default: all)."""
        with self._clock_lock:
            if node_ids is None:
                return [d.position for d in self.drives]
            return [self[n].position for n in node_ids]

    def __getitem__(self, node_id: int) -> SimulatedDrive:
        for d in self.drives:
            if d.node_id == node_id:
                return d
        raise KeyError(f"the simulated robot has no drive with node id {node_id}")

    def __iter__(self):
        return iter(self.drives)

    def __len__(self):
        return len(self.drives)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
