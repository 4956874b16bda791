"""The simulated robot's drives in a child process (Qt-free): :class:`DrivesProcess`.

In the studio the simulated CiA 402 drives (a thread per node and a 200 Hz clock thread,
``canopen.devices``) took more of the GUI process's interpreter than the GUI thread itself.
Here they run in a ``spawn``-ed child (``core.session.processes``): the child serves their
private virtual bus with python-can-remote on loopback (``remote:ws://127.0.0.1:PORT/``, the
front of ``python -m canopen.devices --remote``), and the parent's CanOpenServer opens that
bus as any other.  A pipe carries small requests (a drive's attribute, the drives' positions
for the live pose, the *Simulated drives* panel's rows, the telemetry's demand and actual).

The drives stop (the child stops its simulation and exits) when the parent says so
(:meth:`DrivesProcess.stop`), when the pipe breaks, and when the parent is gone however it
died (its ``getppid`` changes, as in ``core.drive.worker``).  A child that dies makes the
parent's requests fail with :class:`DrivesGone` and the script's bus go quiet (its steps
then time out and the run fails).
"""
from __future__ import annotations

import os
import threading
import uuid

__all__ = ["DrivesGone", "DrivesProcess", "drive_rows"]

#: how often the child looks whether its parent is still there [s]
PARENT_CHECK = 0.25


class DrivesGone(RuntimeError):
    """The drives' child process is not there (any more)."""


def drive_rows(robot) -> list[tuple]:
    """The *Simulated drives* panel's rows of a SimulatedRobot: node, NMT, CiA 402 state, mode,
    position, velocity, statusword (one rule for the panel in and out of process)."""
    from canopen.devices.drive import MODE_NAMES

    out = []
    for d in robot:
        nmt = d.nmt_state.label if d.nmt_state is not None else "off"
        out.append((d.node_id, nmt, d.state, MODE_NAMES.get(d.mode, str(d.mode)), d.position,
                    round(d.velocity), f"0x{d.statusword:04X}"))
    return out


# ============================================================================== the child
def _child(conn, nodes, speed) -> None:  # runs in the child process
    from canopen.devices import SimulatedRobot
    from canopen.devices.__main__ import _RemoteFront

    from .processes import parent_watch

    parent_alive = parent_watch()
    channel = f"mrs-drives-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    robot = front = None
    try:
        robot = SimulatedRobot(tuple(nodes), interface="virtual", channel=channel, speed=speed).start()
        front = _RemoteFront("127.0.0.1", 0, "virtual", channel).start()
        conn.send((None, "ready", front.url))
        while parent_alive():
            if not conn.poll(PARENT_CHECK):
                continue
            seq, *msg = conn.recv()
            if msg[0] == "stop":
                break
            try:
                conn.send((seq, "ok", _answer(robot, msg)))
            except Exception as e:  # noqa: BLE001 - the parent's request failed, not the drives
                conn.send((seq, "error", f"{type(e).__name__}: {e}"))
    except (EOFError, OSError, KeyboardInterrupt):
        pass                       # the parent is gone (or ended us): stop the drives
    except BaseException as e:  # noqa: BLE001 - say why, then stop the drives
        try:
            conn.send((None, "failed", f"{type(e).__name__}: {e}"))
        except Exception:  # noqa: BLE001
            pass
    finally:
        if front is not None:
            front.close()
        if robot is not None:
            robot.stop()


def _answer(robot, msg):
    kind = msg[0]
    if kind == "positions":
        return robot.positions(msg[1])
    if kind == "rows":
        return drive_rows(robot)
    if kind == "telemetry":
        return {n: robot[n].telemetry() for n in msg[1]}
    if kind == "get":
        value = getattr(robot[msg[1]], msg[2])
        if callable(value):
            raise AttributeError(f"{msg[2]} is a method")
        return value
    if kind == "call":
        if msg[2] not in _CALLS:
            raise AttributeError(f"{msg[2]} cannot be called from the parent")
        return getattr(robot[msg[1]], msg[2])(*msg[3])
    raise ValueError(f"unknown request {kind!r}")


_CALLS = frozenset({"telemetry", "describe"})


# ============================================================================== the parent
class RemoteNodes:
    """Drives in a child, used like a SimulatedRobot: ``robot[n]`` (a drive whose attributes are
    read from the child on access), iteration, ``len``, ``positions()``.  The class using it has
    ``nodes`` and ``_ask(*msg, timeout=...)`` (``DrivesProcess``, ``script_worker.WorkerDrives``)."""

    nodes: tuple[int, ...]

    def positions(self, node_ids=None) -> list[int]:
        return self._ask("positions", list(self.nodes if node_ids is None else node_ids))

    def __getitem__(self, node_id: int) -> "_RemoteDrive":
        if node_id not in self.nodes:
            raise KeyError(node_id)
        return _RemoteDrive(self, int(node_id))

    def __iter__(self):
        return (_RemoteDrive(self, n) for n in self.nodes)

    def __len__(self) -> int:
        return len(self.nodes)


class DrivesProcess(RemoteNodes):
    """Simulated drives ``nodes`` in a child process, used like a SimulatedRobot: ``robot[n]``
    (a drive whose attributes are read from the child on access), iteration, ``positions()``,
    ``rows()`` and ``stop()``.  ``bus``: the ``(interface, channel)`` to open them on."""

    #: how often the telemetry dock asks for the drives' demand and actual [s]: every request
    #: wakes a thread in the GUI's process, which then takes the GIL from the GUI thread
    telemetry_period = 0.05

    def __init__(self, nodes, speed: float = 1.0, *, start_timeout: float = 120.0):
        self.nodes = tuple(int(n) for n in nodes)
        self.speed = float(speed)
        self.start_timeout = float(start_timeout)
        self.url: str | None = None
        self._proc = None
        self._conn = None
        self._lock = threading.Lock()
        self._seq = 0

    @property
    def bus(self) -> tuple[str, str]:
        return ("remote", self.url)

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def is_alive(self) -> bool:
        return self._proc is not None and self._proc.is_alive()

    def start(self) -> "DrivesProcess":
        from .processes import spawn_context, start_without_main

        ctx = spawn_context()
        mine, theirs = ctx.Pipe()
        proc = ctx.Process(target=_child, args=(theirs, self.nodes, self.speed), name="mrs-simulated-drives",
                           daemon=True)
        start_without_main(proc)
        theirs.close()
        self._proc, self._conn = proc, mine
        # a fresh interpreter: generous, bounded, and over at once when the child dies
        waited = 0.0
        while not mine.poll(0.2):
            waited += 0.2
            if not proc.is_alive() or waited >= self.start_timeout:
                self.stop()
                raise DrivesGone("the simulated drives' process did not start")
        try:
            _, kind, value = mine.recv()
        except (EOFError, OSError):
            kind, value = "failed", "it ended"
        if kind != "ready":
            self.stop()
            raise DrivesGone(f"the simulated drives could not start: {value}")
        self.url = value
        return self

    def _ask(self, *msg, timeout: float = 30.0):
        """One request, its answer within ``timeout`` seconds (else :class:`DrivesGone`; a late
        answer is dropped by the next request: every request has its number)."""
        if not self._lock.acquire(timeout=timeout):
            raise DrivesGone("the simulated drives' process does not answer")
        try:
            conn = self._conn
            if conn is None or not self.is_alive():
                raise DrivesGone("the simulated drives' process has ended")
            self._seq += 1
            seq = self._seq
            try:
                conn.send((seq, *msg))
                while True:
                    if not conn.poll(timeout):
                        raise DrivesGone("the simulated drives' process does not answer")
                    got, kind, value = conn.recv()
                    if got == seq or got is None:
                        break           # (an older request's late answer is dropped)
            except (EOFError, OSError):
                raise DrivesGone("the simulated drives' process has ended") from None
        finally:
            self._lock.release()
        if kind == "ok":
            return value
        if kind == "error":
            raise AttributeError(value)
        raise DrivesGone(f"the simulated drives failed: {value}")

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the drives and end the child (killed if it does not end within ``timeout``)."""
        proc, conn = self._proc, self._conn
        if proc is None:
            return
        got = self._lock.acquire(timeout=timeout)
        try:
            if conn is not None:
                try:
                    conn.send((0, "stop"))
                except (OSError, ValueError):
                    pass
        finally:
            if got:
                self._lock.release()
        proc.join(timeout)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout)
        with self._lock:
            if conn is not None:
                conn.close()
            self._conn = None

    # -------------------------------------------------------------- as a SimulatedRobot

    def rows(self, timeout: float = 1.0) -> list[tuple]:
        """The panel's rows (asked from the GUI thread: never waits long)."""
        return self._ask("rows", timeout=timeout)

    def telemetries(self, node_ids) -> dict:
        return self._ask("telemetry", list(node_ids))


class _RemoteDrive:
    """One drive in the child: every attribute read asks the child (so it is current)."""

    def __init__(self, owner: DrivesProcess, node: int):
        self._owner, self.node_id = owner, node

    @property
    def node(self) -> int:
        return self.node_id

    def telemetry(self):
        return self._owner._ask("call", self.node_id, "telemetry", ())

    def describe(self) -> str:
        return self._owner._ask("call", self.node_id, "describe", ())

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        return self._owner._ask("get", self.node_id, name)
