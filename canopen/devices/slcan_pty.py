"""An slcan (Lawicel ASCII) USB–CAN adapter emulated on a pseudo-terminal.

The thesis drove its drive through an FTDI USB–CAN converter; adapters of that kind (CANable,
CANUSB, USBtin, ...) speak the Lawicel/slcan protocol over a serial line, which python-can's
``slcan`` interface implements.  :class:`SlcanPty` opens a pseudo-terminal (``os.openpty``):
the *slave* side (``/dev/pts/N``) is the adapter's serial port a master opens with
``Open slcan:/dev/pts/N``; behind the *master* side this emulator stands for the adapter and
puts the frames on a python-can bus (a virtual channel on which simulated drives answer) and
back::

    with SlcanPty("virtual", "robot", bitrate=500_000) as pty:     # the CAN bus behind the adapter
        print(pty.path)                                            # e.g. /dev/pts/5

Commands (each ends with ``\\r``; the answer is ``\\r`` for OK, ``\\a`` (BEL) for an error):
``S0``–``S8`` bit rate (only while closed), ``O`` open, ``L`` listen only, ``C`` close,
``tIIIL<data>`` / ``rIIIL`` standard data / remote frame (answered ``z\\r``), ``TIIIIIIIIL``
/ ``RIIIIIIIIL`` extended ones (``Z\\r``), ``V`` version, ``N`` serial number, ``F`` status flags.
Received frames go to the serial line as ``tIIIL<data>\\r`` while the channel is open.

Like a real adapter on a bus of another bit rate, an adapter opened at a bit rate other than
``bitrate`` passes no frame either way (status flag 0x20, bus error, after the first attempt).
:meth:`inject` writes bytes to the serial line (line noise, garbage); :meth:`close` is the
adapter unplugged: the master's next read of the port fails.
"""
from __future__ import annotations

import logging
import os
import select
import threading
import tty

import can

from .bus import open_bus, shutdown_bus

log = logging.getLogger(__name__)

#: slcan's bit-rate commands
BITRATES = {"S0": 10_000, "S1": 20_000, "S2": 50_000, "S3": 100_000, "S4": 125_000, "S5": 250_000,
            "S6": 500_000, "S7": 800_000, "S8": 1_000_000}
OK, ERROR = b"\r", b"\a"
#: the longest command line the emulator keeps (an extended frame with 8 bytes is 26 characters)
MAX_LINE = 64


class SlcanPty:
    """An slcan adapter on a pseudo-terminal in front of a python-can bus (see the module)."""

    def __init__(self, interface: str = "virtual", channel="robot", *, bitrate: int = 500_000,
                 bus: can.BusABC | None = None):
        self.bitrate = int(bitrate)
        self.interface, self.channel = interface, channel
        self._bus = bus
        self._owns_bus = bus is None
        self.master_fd: int | None = None
        self.slave_fd: int | None = None
        self.path: str | None = None
        self.is_open = False          # the adapter's CAN channel (O / L), not the serial port
        self.listen_only = False
        self.adapter_bitrate: int | None = None
        self.status = 0
        self.frames_to_bus = 0
        self.frames_from_bus = 0
        self.errors = 0               # command lines answered with BEL
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._write_lock = threading.Lock()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> "SlcanPty":
        if self._bus is None:
            self._bus = open_bus("slcan emulator", self.interface, self.channel)
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)      # a serial line: no echo, no line editing, no CR/NL translation
        self.path = os.ttyname(self.slave_fd)
        self._stop.clear()
        for target, name in ((self._serial_loop, "slcan-serial"), (self._bus_loop, "slcan-bus")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def close(self) -> None:
        """The adapter unplugged: the pseudo-terminal goes away (the master's reads fail)."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads = []
        for name in ("master_fd", "slave_fd"):
            fd = getattr(self, name)
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:  # pragma: no cover
                    pass
                setattr(self, name, None)
        if self._bus is not None and self._owns_bus:
            shutdown_bus(self._bus)
            self._bus = None
        self.is_open = False

    stop = close

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ serial side
    def _write(self, data: bytes) -> None:
        fd = self.master_fd
        if fd is None:
            return
        with self._write_lock:
            try:
                os.write(fd, data)
            except OSError as exc:  # the pty went away
                log.info("slcan emulator: write failed: %s", exc)

    def inject(self, data: bytes) -> None:
        """Bytes on the serial line to the master, as if from the adapter (noise, garbage)."""
        self._write(bytes(data))

    def _serial_loop(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            fd = self.master_fd
            try:
                ready, _, _ = select.select([fd], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                chunk = os.read(fd, 4096)
            except OSError:          # EIO: nobody has the port open right now; wait for the next
                if self._stop.wait(0.02):
                    return
                continue
            for byte in chunk:
                if byte == 0x0D:
                    line, buf = bytes(buf), bytearray()
                    self._write(self._command(line))
                elif len(buf) < MAX_LINE:
                    buf.append(byte)

    def _command(self, line: bytes) -> bytes:
        try:
            text = line.decode("ascii").strip("\n")
        except UnicodeDecodeError:
            text = None
        if not text:
            if text is None:
                self.errors += 1
            return ERROR if text is None else OK
        c = text[0]
        if text in BITRATES:
            if self.is_open:
                self.errors += 1
                return ERROR
            self.adapter_bitrate = BITRATES[text]
            return OK
        if text in ("O", "L"):
            if self.is_open:
                self.errors += 1
                return ERROR
            self.is_open, self.listen_only, self.status = True, text == "L", 0
            return OK
        if text == "C":
            self.is_open = False
            return OK
        if text == "V":
            return b"V1013\r"
        if text == "N":
            return b"NMRS1\r"
        if text == "F":
            return b"F%02X\r" % self.status
        if c in "tTrR":
            return self._frame(text)
        self.errors += 1
        return ERROR

    def _frame(self, text: str) -> bytes:
        c = text[0]
        extended, remote = c in "TR", c in "rR"
        n = 8 if extended else 3
        try:
            can_id = int(text[1:1 + n], 16)
            dlc = int(text[1 + n])
            data = bytes.fromhex(text[2 + n:]) if not remote else b""
        except (ValueError, IndexError):
            self.errors += 1
            return ERROR
        if len(text[1:1 + n]) != n or dlc > 8 or (not remote and len(data) != dlc) \
                or can_id > (0x1FFFFFFF if extended else 0x7FF):
            self.errors += 1
            return ERROR
        if not self.is_open or self.listen_only:
            self.errors += 1
            return ERROR
        if not self._bitrate_matches():
            self.status |= 0x20      # bus error: nobody acknowledges the frame
            return b"Z\r" if extended else b"z\r"
        try:
            self._bus.send(can.Message(arbitration_id=can_id, is_extended_id=extended, is_remote_frame=remote,
                                       dlc=dlc, data=data))
            self.frames_to_bus += 1
        except Exception as exc:
            log.warning("slcan emulator: send to the bus failed: %s", exc)
            self.errors += 1
            return ERROR
        return b"Z\r" if extended else b"z\r"

    def _bitrate_matches(self) -> bool:
        return self.adapter_bitrate is None or self.adapter_bitrate == self.bitrate

    # ------------------------------------------------------------------ CAN side
    def _bus_loop(self) -> None:
        while not self._stop.is_set():
            bus = self._bus
            if bus is None:
                return
            try:
                msg = bus.recv(timeout=0.05)
            except Exception:
                if self._stop.wait(0.05):
                    return
                continue
            if msg is None or msg.is_error_frame or not self.is_open or not self._bitrate_matches():
                continue
            if msg.is_extended_id:
                head = ("R" if msg.is_remote_frame else "T") + f"{msg.arbitration_id:08X}{msg.dlc:d}"
            else:
                head = ("r" if msg.is_remote_frame else "t") + f"{msg.arbitration_id:03X}{msg.dlc:d}"
            body = "" if msg.is_remote_frame else bytes(msg.data).hex().upper()
            self.frames_from_bus += 1
            self._write((head + body).encode("ascii") + b"\r")
