"""CiA 402 (drives and motion control): the state machine and a master-side helper.

One place for the profile's numbers: state names, how a statusword tells the state, the
controlword commands and bits, the modes of operation.  The simulated drive
(:mod:`canopen.devices.drive`) and :mod:`core.drive.drives` take them from here.

::

    drive = Cia402Master(server, 1)
    drive.enable()                               # from any state to Operation enabled
    drive.op_mode = "profile position"           # or 1; waits until 6061h says so
    drive.move_to(5000, velocity=2000, acceleration=4000)   # waits for target reached
    drive.set_velocity(1000)                     # profile velocity mode
    drive.homing()                               # homing mode, waits for homing attained
    drive.state                                  # 'operation enabled'
"""
from __future__ import annotations

import struct

from .errors import CanOpenError, CanOpenTimeoutError
from . import clock

# states (CiA 402 figure "state machine")
NOT_READY = "not ready to switch on"
SWITCH_ON_DISABLED = "switch on disabled"
READY_TO_SWITCH_ON = "ready to switch on"
SWITCHED_ON = "switched on"
OPERATION_ENABLED = "operation enabled"
QUICK_STOP_ACTIVE = "quick stop active"
FAULT_REACTION_ACTIVE = "fault reaction active"
FAULT = "fault"
STATES = (NOT_READY, SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, SWITCHED_ON, OPERATION_ENABLED,
          QUICK_STOP_ACTIVE, FAULT_REACTION_ACTIVE, FAULT)

# (mask, value) of the statusword per state
_SW_STATES = ((0x4F, 0x00, NOT_READY), (0x4F, 0x40, SWITCH_ON_DISABLED), (0x6F, 0x21, READY_TO_SWITCH_ON),
              (0x6F, 0x23, SWITCHED_ON), (0x6F, 0x27, OPERATION_ENABLED), (0x6F, 0x07, QUICK_STOP_ACTIVE),
              (0x4F, 0x0F, FAULT_REACTION_ACTIVE), (0x4F, 0x08, FAULT))

SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_BIT12 = 1 << 12          # pp: set-point acknowledge; hm: homing attained
SW_BIT13 = 1 << 13          # pp: following error; hm: homing error

# controlword commands (bits 0..3, 7) and the mode-specific bits
CW_DISABLE_VOLTAGE = 0x00
CW_QUICK_STOP = 0x02
CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_DISABLE_OPERATION = 0x07
CW_ENABLE = 0x0F
CW_FAULT_RESET = 0x80
CW_NEW_SET_POINT = 0x10            # pp: new set-point; hm: homing operation start
CW_CHANGE_SET_IMMEDIATELY = 0x20   # pp
CW_RELATIVE = 0x40                 # pp
CW_HALT = 0x100

MODE_PROFILE_POSITION = 1
MODE_PROFILE_VELOCITY = 3
MODE_HOMING = 6
MODE_NAMES = {0: "no mode", 1: "profile position", 3: "profile velocity", 6: "homing"}

# the transition towards Operation enabled from each state
_TOWARDS_ENABLED = {SWITCH_ON_DISABLED: CW_SHUTDOWN, READY_TO_SWITCH_ON: CW_SWITCH_ON, SWITCHED_ON: CW_ENABLE,
                    QUICK_STOP_ACTIVE: CW_ENABLE, NOT_READY: None, FAULT_REACTION_ACTIVE: None}


def state_of(statusword: int) -> str:
    """The CiA 402 state a statusword reports."""
    for mask, value, state in _SW_STATES:
        if statusword & mask == value:
            return state
    return NOT_READY    # pragma: no cover - the table covers every pattern of bits 0..3, 5, 6


def mode_number(mode) -> int:
    if isinstance(mode, int) and not isinstance(mode, bool):
        return mode
    key = str(mode).strip().lower().replace("_", " ")
    for number, name in MODE_NAMES.items():
        if name == key or name.replace("profile ", "") == key:
            return number
    raise CanOpenError(f"mode of operation {mode!r} is unknown (use {', '.join(MODE_NAMES.values())} or a number)")


class Cia402Master:
    """Drive ``node`` through ``server`` (a :class:`~canopen.server.CanOpenServer`) over SDO.
    Every wait polls the statusword every ``poll`` seconds and ends with CanOpenTimeoutError
    after ``timeout`` seconds, naming what was awaited and the last state."""

    def __init__(self, server, node: int, timeout: float = 5.0, poll: float = 0.01):
        self.server, self.node, self.timeout, self.poll = server, node, float(timeout), float(poll)

    # -- objects ----------------------------------------------------------------------------
    def _u(self, index, fmt, sub=0):
        return struct.unpack(fmt, self.server.sdo_read(self.node, index, sub))[0]

    def _w(self, index, fmt, value, sub=0):
        self.server.sdo_write(self.node, index, sub, struct.pack(fmt, value))

    @property
    def statusword(self) -> int:
        return self._u(0x6041, "<H")

    @property
    def controlword(self) -> int:
        return self._u(0x6040, "<H")

    @controlword.setter
    def controlword(self, value: int) -> None:
        self._w(0x6040, "<H", value)

    @property
    def state(self) -> str:
        return state_of(self.statusword)

    @property
    def op_mode(self) -> int:
        """Modes of operation display (6061h); setting writes 6060h and waits until 6061h agrees."""
        return self._u(0x6061, "<b")

    @op_mode.setter
    def op_mode(self, mode) -> None:
        number = mode_number(mode)
        self._w(0x6060, "<b", number)
        self._wait(lambda: self.op_mode == number, f"mode of operation {MODE_NAMES.get(number, number)}")

    @property
    def position(self) -> int:
        return self._u(0x6064, "<i")

    @property
    def velocity(self) -> int:
        return self._u(0x606C, "<i")

    def target_reached(self) -> bool:
        return bool(self.statusword & SW_TARGET_REACHED)

    # -- waiting ----------------------------------------------------------------------------
    def _wait(self, condition, what: str, timeout: float | None = None):
        deadline = clock.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            result = condition()
            if result:
                return result
            if clock.monotonic() >= deadline:
                raise CanOpenTimeoutError(f"drive {self.node}: no {what} within "
                                          f"{(self.timeout if timeout is None else timeout) * 1000:.0f} ms "
                                          f"(state: {self.state})")
            clock.sleep(self.poll)

    def wait_for_state(self, state: str, timeout: float | None = None) -> None:
        if state not in STATES:
            raise CanOpenError(f"CiA 402 state {state!r} is unknown (use {', '.join(STATES)})")
        self._wait(lambda: self.state == state, f"state {state!r}", timeout)

    # -- the state machine --------------------------------------------------------------------
    def fault_reset(self) -> None:
        """A rising edge of controlword bit 7; waits for Switch on disabled."""
        self.controlword = CW_DISABLE_VOLTAGE
        self.controlword = CW_FAULT_RESET
        self.wait_for_state(SWITCH_ON_DISABLED)
        self.controlword = CW_DISABLE_VOLTAGE

    def enable(self) -> None:
        """From any state to Operation enabled (a fault is reset first)."""
        for _ in range(len(STATES) + 2):
            state = self.state
            if state == OPERATION_ENABLED:
                return
            if state == FAULT:
                self.fault_reset()
                continue
            cw = _TOWARDS_ENABLED.get(state)
            if cw is None:          # not ready / fault reaction: the drive moves on by itself
                self._wait(lambda: self.state not in (NOT_READY, FAULT_REACTION_ACTIVE), "end of initialisation")
                continue
            self.controlword = cw
            self._wait(lambda: self.state != state, f"transition from {state!r}")
        self.wait_for_state(OPERATION_ENABLED)

    def disable(self) -> None:
        """Shutdown: to Ready to switch on (the power stage off)."""
        self.controlword = CW_SHUTDOWN
        self.wait_for_state(READY_TO_SWITCH_ON)

    def quick_stop(self) -> None:
        self.controlword = CW_QUICK_STOP

    # -- motion -----------------------------------------------------------------------------
    def move_to(self, position: int, velocity: int | None = None, acceleration: int | None = None,
                deceleration: int | None = None, *, relative: bool = False, immediate: bool = True,
                wait: bool = True, timeout: float | None = None) -> None:
        """Profile position move: target (607Ah), profile velocity/acceleration/deceleration
        (6081h/6083h/6084h) if given, then a new set-point (bit 4; bit 5 = ``immediate``, bit 6
        = ``relative``), acknowledged by statusword bit 12.  ``wait``: until target reached."""
        if self.op_mode != MODE_PROFILE_POSITION:
            self.op_mode = MODE_PROFILE_POSITION
        self._w(0x607A, "<i", int(position))
        if velocity is not None:
            self._w(0x6081, "<I", int(velocity))
        if acceleration is not None:
            self._w(0x6083, "<I", int(acceleration))
        if deceleration is not None or acceleration is not None:
            self._w(0x6084, "<I", int(deceleration if deceleration is not None else acceleration))
        bits = CW_ENABLE | (CW_CHANGE_SET_IMMEDIATELY if immediate else 0) | (CW_RELATIVE if relative else 0)
        self.controlword = bits | CW_NEW_SET_POINT
        self._wait(lambda: self.statusword & SW_BIT12, "set-point acknowledge")
        self.controlword = bits
        if wait:
            self._wait(lambda: self.statusword & SW_TARGET_REACHED, f"target {position} reached", timeout)

    def set_velocity(self, velocity: int) -> None:
        """Profile velocity mode with target velocity ``velocity`` (60FFh)."""
        if self.op_mode != MODE_PROFILE_VELOCITY:
            self.op_mode = MODE_PROFILE_VELOCITY
        self._w(0x60FF, "<i", int(velocity))
        self.controlword = CW_ENABLE

    def homing(self, method: int | None = None, timeout: float | None = None) -> None:
        """Homing mode (method 6098h if given); waits for homing attained (statusword bit 12
        with target reached); a homing error (bit 13) raises CanOpenError."""
        if self.op_mode != MODE_HOMING:
            self.op_mode = MODE_HOMING
        if method is not None:
            self._w(0x6098, "<b", int(method))
        self.controlword = CW_ENABLE
        self.controlword = CW_ENABLE | CW_NEW_SET_POINT

        def done():
            sw = self.statusword
            if sw & SW_BIT13:
                raise CanOpenError(f"drive {self.node}: homing error (statusword 0x{sw:04X})")
            return sw & SW_BIT12 and sw & SW_TARGET_REACHED
        self._wait(done, "homing attained", timeout)
        self.controlword = CW_ENABLE
