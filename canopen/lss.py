"""CiA 305 layer setting services (LSS; the thesis's "LMT").

The master sends on COB-ID 0x7E5, slaves answer on 0x7E4.  Frames are 8 bytes; byte 0 is the
command specifier.
"""
from __future__ import annotations

import struct
import threading

from .errors import CanOpenError, CanOpenTimeoutError, LssError
from .messages import COB_LSS_MASTER, COB_LSS_SLAVE, check_node_id
from . import clock

CS_SWITCH_GLOBAL = 0x04
CS_SWITCH_SELECTIVE_VENDOR = 0x40
CS_SWITCH_SELECTIVE_PRODUCT = 0x41
CS_SWITCH_SELECTIVE_REVISION = 0x42
CS_SWITCH_SELECTIVE_SERIAL = 0x43
CS_SWITCH_SELECTIVE_RESPONSE = 0x44
CS_CONFIGURE_NODE_ID = 0x11
CS_CONFIGURE_BIT_TIMING = 0x13
CS_ACTIVATE_BIT_TIMING = 0x15
CS_STORE_CONFIGURATION = 0x17
CS_INQUIRE_VENDOR = 0x5A
CS_INQUIRE_PRODUCT = 0x5B
CS_INQUIRE_REVISION = 0x5C
CS_INQUIRE_SERIAL = 0x5D
CS_INQUIRE_NODE_ID = 0x5E
CS_IDENTIFY_NON_CONFIGURED = 0x4C
CS_IDENTIFY_NON_CONFIGURED_RESPONSE = 0x50
CS_IDENTIFY_SLAVE = 0x4F          # the answer to a fast-scan step
CS_FAST_SCAN = 0x51
FAST_SCAN_RESET = 0x80            # BitChecked of the first fast-scan frame

MODE_WAITING = 0
MODE_CONFIGURATION = 1

# CiA 301 / 305 bit timing table (table selector 0)
BIT_TIMING_TABLE = {0: 1_000_000, 1: 800_000, 2: 500_000, 3: 250_000, 4: 125_000,
                    5: 100_000, 6: 50_000, 7: 20_000, 8: 10_000}
BITRATE_TO_INDEX = {v: k for k, v in BIT_TIMING_TABLE.items()}

COMMAND_NAMES = {
    CS_SWITCH_GLOBAL: "switch state global",
    CS_SWITCH_SELECTIVE_VENDOR: "switch selective vendor",
    CS_SWITCH_SELECTIVE_PRODUCT: "switch selective product",
    CS_SWITCH_SELECTIVE_REVISION: "switch selective revision",
    CS_SWITCH_SELECTIVE_SERIAL: "switch selective serial",
    CS_SWITCH_SELECTIVE_RESPONSE: "switch selective response",
    CS_CONFIGURE_NODE_ID: "configure node-ID",
    CS_CONFIGURE_BIT_TIMING: "configure bit timing",
    CS_ACTIVATE_BIT_TIMING: "activate bit timing",
    CS_STORE_CONFIGURATION: "store configuration",
    CS_INQUIRE_VENDOR: "inquire vendor-ID",
    CS_INQUIRE_PRODUCT: "inquire product code",
    CS_INQUIRE_REVISION: "inquire revision number",
    CS_INQUIRE_SERIAL: "inquire serial number",
    CS_INQUIRE_NODE_ID: "inquire node-ID",
    CS_IDENTIFY_NON_CONFIGURED: "identify non-configured slave",
    CS_IDENTIFY_NON_CONFIGURED_RESPONSE: "non-configured slave",
    CS_IDENTIFY_SLAVE: "identify slave",
    CS_FAST_SCAN: "fast scan",
}

CONFIG_ERRORS = {
    CS_CONFIGURE_NODE_ID: {0: "success", 1: "node-ID out of range"},
    CS_CONFIGURE_BIT_TIMING: {0: "success", 1: "bit timing not supported"},
    CS_STORE_CONFIGURATION: {0: "success", 1: "store configuration not supported",
                             2: "storage media access error"},
}


def fast_scan(id_number: int, bit_checked: int, lss_sub: int, lss_next: int) -> bytes:
    """One LSS fast-scan step (CiA 305): the slaves whose identity entry ``lss_sub`` matches
    ``id_number`` in bits ``bit_checked`` ... 31 answer with CS_IDENTIFY_SLAVE."""
    return frame(CS_FAST_SCAN, struct.pack("<IBBB", id_number, bit_checked, lss_sub, lss_next))


def fast_scan_matches(identity: tuple[int, int, int, int], id_number: int, bit_checked: int, lss_sub: int) -> bool:
    """Whether a slave with ``identity`` answers a fast-scan step (one rule, used by the
    simulated slave; the master's search follows from it)."""
    return ((identity[lss_sub] ^ id_number) >> bit_checked) == 0


def frame(cs: int, payload: bytes = b"") -> bytes:
    return (bytes([cs]) + bytes(payload)).ljust(8, b"\x00")


def switch_global(mode: int) -> bytes:
    return frame(CS_SWITCH_GLOBAL, bytes([mode]))


def switch_selective(cs: int, value: int) -> bytes:
    return frame(cs, struct.pack("<I", value))


def configure_node_id(node_id: int) -> bytes:
    return frame(CS_CONFIGURE_NODE_ID, bytes([node_id]))


def configure_bit_timing(index: int, table: int = 0) -> bytes:
    return frame(CS_CONFIGURE_BIT_TIMING, bytes([table, index]))


def activate_bit_timing(delay_ms: int) -> bytes:
    return frame(CS_ACTIVATE_BIT_TIMING, struct.pack("<H", delay_ms))


def store_configuration() -> bytes:
    return frame(CS_STORE_CONFIGURATION)


def inquire(cs: int) -> bytes:
    return frame(cs)


def config_response(cs: int, error: int = 0, spec_error: int = 0) -> bytes:
    return frame(cs, bytes([error, spec_error]))


def inquire_response(cs: int, value: int) -> bytes:
    if cs == CS_INQUIRE_NODE_ID:
        return frame(cs, bytes([value]))
    return frame(cs, struct.pack("<I", value))


def parse_mode(value) -> int:
    if isinstance(value, int) and not isinstance(value, bool) and value in (0, 1):
        return value
    key = str(value).strip().lower()
    if key in ("configuration", "config", "1"):
        return MODE_CONFIGURATION
    if key in ("waiting", "operation", "0"):
        return MODE_WAITING
    raise CanOpenError(f"unknown LSS mode {value!r}: use 'configuration' or 'waiting'")


def describe(data: bytes, from_slave: bool) -> str:
    data = bytes(data).ljust(8, b"\x00")
    cs = data[0]
    name = COMMAND_NAMES.get(cs, f"command 0x{cs:02X}")
    if cs == CS_SWITCH_GLOBAL:
        return f"{name} {'configuration' if data[1] == 1 else 'waiting'}"
    if cs == CS_CONFIGURE_NODE_ID and not from_slave:
        return f"{name} {data[1]}"
    if cs == CS_CONFIGURE_BIT_TIMING and not from_slave:
        rate = BIT_TIMING_TABLE.get(data[2])
        return f"{name} index {data[2]}" + (f" ({rate // 1000} kbit/s)" if rate else "")
    if cs in CONFIG_ERRORS and from_slave:
        return f"{name}: {CONFIG_ERRORS[cs].get(data[1], f'error {data[1]}')}"
    if cs == CS_INQUIRE_NODE_ID and from_slave:
        return f"{name}: {data[1]}"
    if from_slave and cs in (CS_INQUIRE_VENDOR, CS_INQUIRE_PRODUCT, CS_INQUIRE_REVISION, CS_INQUIRE_SERIAL):
        return f"{name}: 0x{struct.unpack_from('<I', data, 1)[0]:08X}"
    if cs in (CS_SWITCH_SELECTIVE_VENDOR, CS_SWITCH_SELECTIVE_PRODUCT, CS_SWITCH_SELECTIVE_REVISION,
              CS_SWITCH_SELECTIVE_SERIAL):
        return f"{name} 0x{struct.unpack_from('<I', data, 1)[0]:08X}"
    if cs == CS_ACTIVATE_BIT_TIMING:
        return f"{name} delay {struct.unpack_from('<H', data, 1)[0]} ms"
    return name


class LssMaster:
    """CiA 305 LSS master on a :class:`~canopen.network.Network`: requests on 0x7E5, answers
    waited for on 0x7E4 (one request at a time)."""

    def __init__(self, network):
        self.network = network
        self._lock = threading.Lock()

    def request(self, payload: bytes, expect_cs: int | None, timeout: float | None):
        """Send ``payload``; with ``expect_cs`` wait for the slave's answer with that command
        specifier and return its data."""
        timeout = self.network.timeout if timeout is None else timeout
        if expect_cs is None:
            self.network.send(COB_LSS_MASTER, payload)
            return None
        with self._lock:
            try:
                frame = self.network.wait_frame(lambda f: f.data[:1] == bytes([expect_cs]), timeout,
                                                send=lambda: self.network.send(COB_LSS_MASTER, payload),
                                                cob=COB_LSS_SLAVE)
            except CanOpenTimeoutError:
                name = COMMAND_NAMES.get(expect_cs, f"0x{expect_cs:02X}")
                raise CanOpenTimeoutError(f"no LSS slave answered '{name}' within {timeout * 1000:.0f} ms "
                                          f"(is a slave in configuration state?)") from None
            return frame.data

    def _config(self, payload, cs, timeout):
        data = self.request(payload, cs, timeout)
        if data[1] != 0:
            meaning = CONFIG_ERRORS.get(cs, {}).get(data[1], f"error code {data[1]}")
            raise LssError(f"LSS {COMMAND_NAMES[cs]} failed: {meaning}")

    def switch_global(self, mode) -> None:
        self.request(switch_global(parse_mode(mode)), None, None)

    def switch_selective(self, vendor: int, product: int, revision: int, serial: int,
                         timeout: float | None = None) -> None:
        with self._lock:
            self.network.send(COB_LSS_MASTER, switch_selective(CS_SWITCH_SELECTIVE_VENDOR, vendor))
            self.network.send(COB_LSS_MASTER, switch_selective(CS_SWITCH_SELECTIVE_PRODUCT, product))
            self.network.send(COB_LSS_MASTER, switch_selective(CS_SWITCH_SELECTIVE_REVISION, revision))
        self.request(switch_selective(CS_SWITCH_SELECTIVE_SERIAL, serial), CS_SWITCH_SELECTIVE_RESPONSE, timeout)

    def set_node_id(self, node_id: int, timeout: float | None = None) -> None:
        if node_id != 0xFF:
            check_node_id(node_id)
        self._config(configure_node_id(node_id), CS_CONFIGURE_NODE_ID, timeout)

    def set_bit_timing(self, index: int, timeout: float | None = None) -> None:
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index <= 255:
            raise CanOpenError(f"LSS bit timing index must be 0 to 8, got {index!r}")
        self._config(configure_bit_timing(index), CS_CONFIGURE_BIT_TIMING, timeout)

    def activate_bit_timing(self, delay_ms: int = 100) -> None:
        self.request(activate_bit_timing(delay_ms), None, None)

    def store(self, timeout: float | None = None) -> None:
        self._config(store_configuration(), CS_STORE_CONFIGURATION, timeout)

    def inquire_node_id(self, timeout: float | None = None) -> int:
        return self.request(inquire(CS_INQUIRE_NODE_ID), CS_INQUIRE_NODE_ID, timeout)[1]

    def inquire_identity(self, timeout: float | None = None) -> tuple[int, int, int, int]:
        out = []
        for cs in (CS_INQUIRE_VENDOR, CS_INQUIRE_PRODUCT, CS_INQUIRE_REVISION, CS_INQUIRE_SERIAL):
            out.append(struct.unpack_from("<I", self.request(inquire(cs), cs, timeout), 1)[0])
        return tuple(out)

    def fast_scan(self, timeout: float = 0.05) -> tuple[int, int, int, int] | None:
        """CiA 305 fast scan (see CanOpenServer.lss_fast_scan)."""
        match = lambda f: f.data[:1] == bytes([CS_IDENTIFY_SLAVE])  # noqa: E731
        net = self.network
        with self._lock, net.waiter(match, (COB_LSS_SLAVE,)) as w:
            def step(id_number, bit, sub, nxt, expect: int | None) -> int:
                net.send(COB_LSS_MASTER, fast_scan(id_number, bit, sub, nxt))
                deadline = clock.monotonic() + timeout
                got = 0
                while expect is None or got < expect:
                    if net.get(w, deadline - clock.monotonic()) is None:
                        break
                    got += 1
                return got

            racing = step(0, FAST_SCAN_RESET, 0, 0, None)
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
