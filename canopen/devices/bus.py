"""The CAN bus a simulated device owns: opened by name unless the caller gave one, shut down on
close only if the device opened it.  One owner for the simulated nodes (:mod:`.node`) and the
slcan adapter emulator (:mod:`.slcan_pty`)."""
from __future__ import annotations

import can

from ..errors import BusError
from ..network import shutdown_bus as _shutdown


def open_bus(who: str, interface: str, channel, **kwargs) -> can.BusABC:
    """``can.Bus(interface, channel, **kwargs)``, or :class:`BusError` naming ``who`` and the bus."""
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except Exception as exc:
        raise BusError(f"{who}: cannot open CAN bus {interface}:{channel}: {exc}") from None


def shutdown_bus(bus: can.BusABC | None) -> None:
    """Shut ``bus`` down; a device closing never fails on it (``canopen.network.shutdown_bus``:
    a failed shutdown still marks the bus shut down, so python-can does not retry at exit)."""
    _shutdown(bus)
