"""The robot's drives as simulated CiA 402 drives on a private virtual CAN channel, driven by our
``CanOpenServer`` (:class:`CanDrives`), and the quick stop that brakes every wheel together
(:func:`quick_stop_decelerations`)."""
from __future__ import annotations

import math
import struct
import threading
import uuid

from canopen import cia402 as _402
from canopen.errors import CanOpenError
from core.drive.config import _limits
from core.drive.drives import (CW_ENABLE, CW_NEW_SET_POINT, HOMING_CURRENT_POSITION, MODE_PROFILE_POSITION, DriveError,
                               counts_per_metre, forward_kinematics)
from core.world.model import Robot
from canopen import clock

__all__ = ["CanDrives", "quick_stop_decelerations", "CW_QUICK_STOP", "QUICK_STOP_STAY"]

CW_QUICK_STOP = _402.CW_QUICK_STOP  # CiA 402 controlword: quick stop (by RPDO1, at one SYNC for all drives)
QUICK_STOP_STAY = 6                 # 605Ah: slow down on the quick-stop ramp and stay in quick stop active


def _u16(v: int) -> bytes:
    return struct.pack("<H", v)


class CanDrives:
    """The robot's drives as simulated CiA 402 drives on a private virtual CAN channel, driven by
    our CanOpenServer (public API only)."""

    def __init__(self, robot: Robot, *, channel: str | None = None, sdo_timeout: float = 2.0,
                 wait_timeout: float = 5.0):
        from canopen import CanOpenServer
        from canopen.devices import SimulatedRobot

        self.robot = robot
        self.nodes = [d.node for d in robot.drives]
        self.channel = channel or f"mrs-drive-{uuid.uuid4().hex[:12]}"
        self.sim = SimulatedRobot(self.nodes, interface="virtual", channel=self.channel, time_mode="manual")
        self.server = CanOpenServer(sdo_timeout=sdo_timeout, timeout=sdo_timeout)
        self.wait_timeout = wait_timeout
        self._cond = threading.Condition()
        self._rx: dict[int, bytes] = {}
        self._want = {0x280 + n for n in self.nodes} | {0x380 + n for n in self.nodes}
        self.positions = [0] * len(self.nodes)
        self.velocities = [0] * len(self.nodes)
        self.statuswords = [0] * len(self.nodes)
        self._open = False

    # -------------------------------------------------------------- life cycle
    def open(self) -> "CanDrives":
        self.sim.start()
        try:
            self.server.open("virtual", self.channel)
            self.server.add_listener(self._on_frame)
            for n in self.nodes:
                self._setup(n)
            self._open = True
            self.sync()
        except Exception:
            self.close()
            raise
        return self

    def close(self) -> None:
        try:
            self.server.remove_listener(self._on_frame)
            self.server.close()
        finally:
            self.sim.stop()
            self._open = False

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def _w(self, node: int, index: int, sub: int, fmt: str, value: int) -> None:
        self.server.sdo_write(node, index, sub, struct.pack(fmt, value))

    def _r(self, node: int, index: int, sub: int, fmt: str) -> int:
        return struct.unpack(fmt, self.server.sdo_read(node, index, sub))[0]

    def _setup(self, n: int) -> None:
        """NMT start, RPDO1 synchronous, quick stop option; then the CiA 402 master: Operation
        enabled (a fault reset first), homing on the current position (the start pose is
        position 0), profile position mode."""
        s = self.server
        s.nmt_start(n)
        s.wait_state(n, "operational", timeout=self.wait_timeout)
        self._w(n, 0x1400, 2, "<B", 1)                 # RPDO1 (controlword) synchronous: taken at SYNC
        self._w(n, 0x605A, 0, "<h", QUICK_STOP_STAY)   # quick stop: ramp down and hold
        self._w(n, 0x607C, 0, "<i", 0)                 # home offset
        drive = _402.Cia402Master(s, n, timeout=self.wait_timeout)
        try:
            drive.enable()
            drive.homing(HOMING_CURRENT_POSITION)
            drive.op_mode = MODE_PROFILE_POSITION
        except CanOpenError as e:
            raise DriveError(f"drive {n}: {e}") from None

    # -------------------------------------------------------------- SYNC round
    def _on_frame(self, frame) -> None:
        if frame.can_id in self._want and getattr(frame, "direction", "rx") == "rx":
            with self._cond:
                self._rx[frame.can_id] = bytes(frame.data)
                self._cond.notify_all()

    def sync(self) -> None:
        """One SYNC: buffered RPDOs take effect; wait for every drive's TPDO2 and TPDO3."""
        with self._cond:
            self._rx.clear()
        self.server.sync()
        deadline = clock.monotonic() + self.wait_timeout
        with self._cond:
            while len(self._rx) < len(self._want):
                left = deadline - clock.monotonic()
                if left <= 0:
                    missing = sorted(self._want - set(self._rx))
                    raise DriveError(f"no TPDO answer to SYNC from COB-IDs {[hex(c) for c in missing]}")
                self._cond.wait(left)
            rx = dict(self._rx)
        for i, n in enumerate(self.nodes):
            sw, pos = struct.unpack_from("<Hi", rx[0x280 + n])
            _, vel = struct.unpack_from("<Hi", rx[0x380 + n])
            self.statuswords[i], self.positions[i], self.velocities[i] = sw, pos, vel

    def advance(self, dt: float) -> None:
        self.sim.advance(dt)

    def controlword(self, cw: int) -> None:
        """The controlword to every drive by RPDO1 (taken at the next SYNC)."""
        for n in self.nodes:
            self.server.pdo_write(n, 1, _u16(cw))

    # -------------------------------------------------------------- motions
    def set_point(self, targets, velocity, acceleration) -> None:
        """A new absolute set-point for every drive, started together by one SYNC."""
        for i, n in enumerate(self.nodes):
            self._w(n, 0x607A, 0, "<i", int(targets[i]))
            self._w(n, 0x6081, 0, "<I", int(velocity[i]))
            self._w(n, 0x6083, 0, "<I", int(acceleration[i]))
            self._w(n, 0x6084, 0, "<I", int(acceleration[i]))
        self.controlword(CW_NEW_SET_POINT)
        self.sync()
        self.controlword(CW_ENABLE)         # clears the new-set-point bit at the next SYNC

    def all_reached(self) -> bool:
        return all(sw & (1 << 10) for sw in self.statuswords)

    def standing(self) -> bool:
        return all(v == 0 for v in self.velocities)

    def quick_stop(self, decelerations) -> None:
        for i, n in enumerate(self.nodes):
            self._w(n, 0x6085, 0, "<I", max(1, int(math.ceil(decelerations[i]))))
        self.controlword(CW_QUICK_STOP)
        self.sync()

    def resume(self) -> None:
        """Quick stop active -> operation enabled (the drives hold their positions)."""
        self.controlword(CW_ENABLE)
        self.sync()

    @property
    def frames(self) -> tuple[int, int]:
        return self.server.frames_sent, self.server.frames_received


def quick_stop_decelerations(robot: Robot, velocities) -> tuple[float, list[float]]:
    """The common stopping time T and each drive's quick-stop deceleration (counts/s², for 6085h)
    from the drives' velocities (counts/s): ``|v_i| / T`` with ``T = max(v/a_max, w/alpha_max)``
    of the robot's current twist, so every wheel stops at the same moment, along the current arc,
    braking at the robot's limits."""
    lim = _limits(robot)
    vel = [float(v) for v in velocities]
    if not any(vel):
        return 0.0, [1.0] * len(vel)
    wheel = [v / counts_per_metre(d) for v, d in zip(vel, robot.drives)]        # m/s at each wheel
    vx, vy, w = forward_kinematics(robot, wheel)
    t_stop = max(math.hypot(vx, vy) / lim.max_acceleration, abs(w) / lim.max_angular_acceleration, 1e-3)
    return t_stop, [abs(v) / t_stop for v in vel]

