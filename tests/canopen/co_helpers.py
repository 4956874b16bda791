"""Helpers shared by the canopen tests (imported as a top-level module by pytest's path setup)."""


def enable(server, node=1, mode=3):
    """CiA 402 enable sequence over SDO: mode, shutdown, switch on, enable operation."""
    server.sdo_write(node, 0x6060, 0, bytes([mode]))
    for cw in (0x06, 0x07, 0x0F):
        server.sdo_write(node, 0x6040, 0, cw.to_bytes(2, "little"))


def u16(b):
    return int.from_bytes(b, "little")


def i32(b):
    return int.from_bytes(b, "little", signed=True)
