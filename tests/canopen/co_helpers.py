"""Helpers shared by the canopen tests (imported as a top-level module by pytest's path setup)."""


#: good CiA 402 script lines (the fuzz tests of test_script_lexer and test_script_cia402 mutate them)
GOOD_CIA402 = ["DriveEnable 1", "DriveEnable 2 250", "DriveDisable 3", "DriveQuickStop 127", "DriveFaultReset 1 100",
               "DriveMode 1 profile-position", "DriveMode 1 pv 200", "DriveMode 1 -1", "DriveMove 1 5000",
               "DriveMove 1 -0x10 velocity 2000 acceleration 4000",
               "DriveMove 2 100 nowait relative deceleration 9 timeout 60000 queued velocity 0xFFFFFFFF",
               "DriveVelocity 1 -1000", "DriveHoming 1 method 35 timeout 20000", "DriveWaitTarget 1 30000",
               "DriveWaitState 1 operation-enabled", "DriveState 1 expect fault", "DriveState 4"]


def enable(server, node=1, mode=3):
    """CiA 402 enable sequence over SDO: mode, shutdown, switch on, enable operation."""
    server.sdo_write(node, 0x6060, 0, bytes([mode]))
    for cw in (0x06, 0x07, 0x0F):
        server.sdo_write(node, 0x6040, 0, cw.to_bytes(2, "little"))


def u16(b):
    return int.from_bytes(b, "little")


def i32(b):
    return int.from_bytes(b, "little", signed=True)


def cancel_at_line(parser, line, timeout=60, events=None):
    """Run ``parser.execute`` in a thread, cancel it as soon as the step on ``line`` has started,
    and return the run (asserting that it ended within ``timeout`` seconds of the cancel).
    ``events``: a list that gets every progress event."""
    import threading

    cancel, started, out = threading.Event(), threading.Event(), {}

    def progress(ev):
        if events is not None:
            events.append(ev)
        if ev.kind == "start" and ev.line == line:
            started.set()

    t = threading.Thread(target=lambda: out.update(run=parser.execute(progress=progress, cancel=cancel)))
    t.start()
    assert started.wait(timeout), f"line {line} never started"
    cancel.set()
    t.join(timeout)
    assert not t.is_alive(), "the run did not end after the cancel"
    return out["run"]


def mutate(rng, items, pool, edits):
    """``items`` (a list: characters or words) after ``edits`` random edits, each replacing,
    deleting or inserting one item (inserted and replacing items drawn from ``pool``)."""
    items = list(items)
    for _ in range(edits):
        if not items:
            break
        i = rng.randrange(len(items))
        op = rng.random()
        if op < 0.4:
            items[i] = rng.choice(pool)
        elif op < 0.7:
            del items[i]
        else:
            items.insert(i, rng.choice(pool))
    return items
