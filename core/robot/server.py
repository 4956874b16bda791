"""The robot's control unit (``mrs robot serve``, ``docs/robot.md``): it accepts a job over the
robot link (:mod:`core.robot.protocol`), runs it on the drives with the script runner that
``mrs script run`` uses (:class:`canopen.script_runner.CommandParser`; a path is turned into a
script by :func:`core.drive.drives.export_script`, as ``mrs export-script`` does), streams
telemetry and stops every drive when anything goes wrong.

Threads: the WebSocket server (``websockets.sync``: one thread per connection, and one sender
thread per connection with a bounded queue so a slow watcher never holds anyone up), the job's
runner, the telemetry publisher and the watchdog.  The watchdog (every 10 ms) quick-stops the
drives when the controller's keep-alive is late, a drive's heartbeat is lost or a drive is in
fault.

The stop (:meth:`RobotServer.emergency_stop`): first the job's *gate* closes -- from then on
every frame the runner tries to send is refused, so no stale command can follow the stop --
then every drive gets the CiA 402 quick-stop controlword by RPDO1 and a SYNC (one frame per
drive, taken at once, whatever the runner was waiting for) and, as a confirmation, the quick
stop by SDO (:func:`canopen.script_runner.quick_stop_drives`).
"""
from __future__ import annotations

import collections
import logging
import math
import queue
import struct
import threading
import time
import uuid
from dataclasses import dataclass, field

from canopen import cia402, clock
from canopen.errors import CanOpenError
from canopen.script_runner import quick_stop_drives
from core.robot import protocol as P
from core.world.model import Path, Pose, Project
from core.world.text import clean

log = logging.getLogger("mrs.robot")

HEARTBEAT_PRODUCER_MS = 100
HEARTBEAT_TIMEOUT_S = 0.35       # 3.5 producer periods
TELEMETRY_PDO_MS = 20            # TPDO2 (statusword, position) and TPDO3 (statusword, velocity)
WATCHDOG_PERIOD_S = 0.01
GOAL_TOLERANCE_M = 0.02
GOAL_TOLERANCE_RAD = math.radians(1.0)


class ServerSetupError(ValueError):
    """The control unit cannot start (bad option, bus, drives): the message says why."""


# ------------------------------------------------------------------------------ the runner's gate
class Gate:
    """Closes once: afterwards every frame sent through a gated bus is refused."""

    def __init__(self):
        self.lock = threading.Lock()
        self.closed = False

    def close(self) -> None:
        with self.lock:        # waits for a frame being sent right now: it goes out BEFORE the stop
            self.closed = True


def _gated_server(gate: Gate, sdo_timeout: float = 2.0):
    """A CanOpenServer whose buses refuse to send once ``gate`` is closed (the job's runner)."""
    from canopen.server import CanOpenServer

    class GatedServer(CanOpenServer):
        def open(self, interface, channel=None, bitrate=None, **kwargs):
            net = self.network
            with net.lock:
                self.close()
                if bitrate is None:
                    bitrate = net.bitrate
                bus = net.make_bus(interface.strip(), channel, bitrate, kwargs)
                send = bus.send

                def gated_send(msg, timeout=None):
                    with gate.lock:
                        if gate.closed:
                            raise CanOpenError("the control unit stopped the drives: the job may send nothing more")
                        return send(msg, timeout)

                bus.send = gated_send
                net.interface, net.channel, net.bus_kwargs = interface.strip(), channel, dict(kwargs)
                if bitrate is not None:
                    net.bitrate = bitrate
                net.start(bus, owns=True)

    return GatedServer(sdo_timeout=sdo_timeout, timeout=sdo_timeout)


# ------------------------------------------------------------------------------ state
@dataclass
class DriveState:
    node: int
    statusword: int | None = None
    position: int | None = None
    velocity: int | None = None
    t: float = 0.0                # monotonic time of the last report

    @property
    def state(self) -> str:
        return "unknown" if self.statusword is None else cia402.state_of(self.statusword)

    def as_json(self) -> dict:
        return {"node": self.node, "state": self.state, "position": self.position, "velocity": self.velocity}


@dataclass
class Job:
    id: str
    kind: str
    name: str
    script: str
    start: Pose
    goal: Pose | None
    commands: list = field(default_factory=list)
    state: str = "running"        # running, reached, stopped, failed
    message: str = ""
    line: int | None = None
    started: float = field(default_factory=time.time)
    cancel: threading.Event = field(default_factory=threading.Event)
    gate: Gate = field(default_factory=Gate)
    thread: threading.Thread | None = None
    done: threading.Event = field(default_factory=threading.Event)
    final_pose: Pose | None = None
    seed: int = 1
    session: object = None        # the ScriptSession running it

    def as_json(self) -> dict:
        return {"id": self.id, "kind": self.kind, "name": self.name, "state": self.state, "line": self.line,
                "message": self.message, "started": round(self.started, 3),
                "goal": None if self.goal is None else P.pose_json(self.goal)}


class _Conn:
    """One authenticated connection: its role and its sender thread."""

    def __init__(self, ws, role: str, peer: str):
        self.ws, self.role, self.peer = ws, role, peer
        self.last_rx = clock.monotonic()
        self.busy = False          # the server is handling one of its messages (not its silence)
        self.out: queue.Queue = queue.Queue(maxsize=256)
        self.closed = threading.Event()
        self.thread = threading.Thread(target=self._send_loop, name=f"robot-link-send-{peer}", daemon=True)

    def start(self):
        self.thread.start()

    def send(self, text: str, droppable: bool = False) -> None:
        if self.closed.is_set():
            return
        try:
            self.out.put_nowait(text)
        except queue.Full:
            if droppable:
                return       # a slow reader loses telemetry frames, never the link's events
            log.warning("robot link: %s does not read its messages; closing it", self.peer)
            self.closed.set()
            threading.Thread(target=self.close, args=(1008, "too slow"), daemon=True).start()

    def _send_loop(self):
        while not self.closed.is_set():
            try:
                text = self.out.get(timeout=0.5)
            except queue.Empty:
                continue
            if text is None:
                break
            try:
                self.ws.send(text)
            except Exception:
                self.closed.set()
                break

    def finish(self, code: int = 1000, reason: str = "", timeout: float = 1.0) -> None:
        """Send what is queued (bounded: ``timeout`` seconds), then close."""
        try:
            self.out.put(None, timeout=timeout)
        except queue.Full:
            pass
        if self.thread.is_alive():
            self.thread.join(timeout=timeout)
        self.close(code, reason)

    def close(self, code: int = 1000, reason: str = "") -> None:
        self.closed.set()
        try:
            self.ws.close(code, reason)
        except Exception:
            pass


# ------------------------------------------------------------------------------ the server
class RobotServer:
    """The control unit for ``project``'s robot on the bus ``(interface, channel)``.

    ``simulate``: node ids of simulated CiA 402 drives to start on a private virtual channel
    (``interface`` must then be ``virtual``).  ``time_scale`` (simulation only) runs a path's
    motions K times faster.  ``keepalive_timeout``: no message from the controller for that
    long stops the drives.  ``sdo_timeout``: how long an SDO answer (the set-up of the drives,
    status reads) may take before it counts as lost.
    """

    def __init__(self, project: Project, *, interface: str = "virtual", channel: str | None = None,
                 simulate: list[int] | None = None, host: str = "127.0.0.1", port: int = 0,
                 token: bytes, ssl_context=None, time_scale: float = 1.0,
                 keepalive_timeout: float = P.KEEPALIVE_TIMEOUT_S, heartbeat_timeout: float = HEARTBEAT_TIMEOUT_S,
                 telemetry_period: float = P.TELEMETRY_PERIOD_S, auth_timeout: float = P.AUTH_TIMEOUT_S,
                 sdo_timeout: float = 0.5):
        from core.drive.drives import DriveError, check_robot

        try:
            check_robot(project.robot)
        except DriveError as e:
            raise ServerSetupError(f"the project's robot cannot be driven: {e}") from None
        if simulate is not None:
            if interface != "virtual":
                raise ServerSetupError("--simulate-drives runs on a virtual bus: use --bus virtual[:CHANNEL]")
            missing = sorted({d.node for d in project.robot.drives} - set(simulate))
            if missing:
                raise ServerSetupError(f"--simulate-drives: the robot's drives {missing} are not simulated")
            channel = channel or f"mrs-robot-{uuid.uuid4().hex[:10]}"
        if time_scale != 1.0 and simulate is None:
            raise ServerSetupError("--time-scale is for simulated drives only (--simulate-drives)")
        if not (math.isfinite(time_scale) and 0 < time_scale <= 100):
            raise ServerSetupError("--time-scale must be in (0, 100]")
        self.project = project
        self.robot = project.robot
        self.nodes = [d.node for d in project.robot.drives]
        self.fingerprint = P.robot_fingerprint(project.robot)
        self.interface, self.channel = interface, channel
        self.simulate = simulate
        self.host, self.port = host, port
        self.token = token
        self.ssl_context = ssl_context
        self.time_scale = time_scale
        self.keepalive_timeout = keepalive_timeout
        self.heartbeat_timeout = heartbeat_timeout
        self.telemetry_period = telemetry_period
        self.auth_timeout = auth_timeout
        self.sdo_timeout = sdo_timeout

        self._lock = threading.RLock()
        self._stop_lock = threading.Lock()
        #: held while a telemetry frame is made and queued: frames go out in the order they were
        #: made (a frame the telemetry thread made before a stop, then preempted, must never
        #: arrive after the last frame close() sends)
        self._telemetry_lock = threading.Lock()
        self._closing = threading.Event()
        self.drives = {n: DriveState(n) for n in self.nodes}
        self.conns: set[_Conn] = set()
        self.controller: _Conn | None = None
        self.job: Job | None = None
        self.last_stop: dict | None = None
        self.stops: list[dict] = []            # every stop (tests and the benchmark read it)
        self.events: collections.deque = collections.deque(maxlen=200)
        self._used_client_nonces: collections.OrderedDict = collections.OrderedDict()
        self.rejected = 0                      # messages refused (invalid, unauthenticated, ...)
        self._alarms: set[str] = set()         # heartbeat / fault conditions already acted on
        self._seen_heartbeat: set[int] = set()
        # the pose: odometry from the drives' counts, anchored at rest
        self.pose = project.robot.start
        self._anchor_pose = project.robot.start
        self._anchor_counts: list[int] | None = None
        self.sim = None
        self.can = None
        self._ws = None
        self._threads: list[threading.Thread] = []
        self.telemetry_seq = 0

    # -------------------------------------------------------------------------- life cycle
    def start(self) -> "RobotServer":
        from canopen.server import CanOpenServer

        try:
            if self.simulate is not None:
                from canopen.devices import SimulatedRobot

                self.sim = SimulatedRobot(self.simulate, interface="virtual", channel=self.channel).start()
            self.can = CanOpenServer(sdo_timeout=self.sdo_timeout, timeout=self.sdo_timeout)
            try:
                self.can.open(self.interface, self.channel)
            except CanOpenError as e:
                raise ServerSetupError(str(e)) from None
            self.can.add_listener(self._on_frame)
            self.can.on_emergency(self._on_emergency)
            self._prepare_drives()
            self._start_websocket()
        except BaseException:
            self.close()
            raise
        for target, name in ((self._telemetry_loop, "robot-telemetry"), (self._watchdog_loop, "robot-watchdog")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        self.event("server", f"serving {self.project.name!r} ({len(self.nodes)} drives) on {self.url}")
        return self

    def _prepare_drives(self) -> None:
        """Heartbeat every 100 ms, TPDO2/TPDO3 every 20 ms, NMT operational (nothing moves)."""
        problems = []
        for n in self.nodes:
            try:
                self.can.sdo_write(n, 0x1017, 0, struct.pack("<H", HEARTBEAT_PRODUCER_MS))
                for p in (1, 2):
                    self.can.sdo_write(n, 0x1800 + p, 2, bytes([255]))
                    self.can.sdo_write(n, 0x1800 + p, 5, struct.pack("<H", TELEMETRY_PDO_MS))
                self.can.nmt_start(n)
            except CanOpenError as e:
                problems.append(f"drive {n}: {e}")
        if problems:
            raise ServerSetupError("the drives do not answer: " + "; ".join(problems))

    def _start_websocket(self) -> None:
        from websockets.sync.server import serve

        try:
            self._ws = serve(self._handle, self.host, self.port, ssl=self.ssl_context,
                             max_size=P.MAX_MESSAGE_BYTES, max_queue=16, compression=None,
                             ping_interval=None, close_timeout=1.0, subprotocols=[P.SUBPROTOCOL],
                             logger=logging.getLogger("mrs.robot.websockets"))
        except OSError as e:
            raise ServerSetupError(f"cannot listen on {self.host}:{self.port}: {e.strerror or e}") from None
        self.port = self._ws.socket.getsockname()[1]
        t = threading.Thread(target=self._ws.serve_forever, name="robot-link", daemon=True)
        t.start()
        self._threads.append(t)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'wss' if self.ssl_context else 'ws'}://{host}:{self.port}"

    def close(self, reason: str = "the control unit shut down") -> None:
        """Stop the drives, end the job, close every connection and the bus."""
        if self._closing.is_set():
            return
        if self.can is not None and self.can.is_open:
            self.emergency_stop(reason)
            # the watchers see the drives stand before the link closes (bounded: 10 s, a quick
            # stop takes a fraction of that; on a loaded machine the drives' frames come late)
            deadline = clock.monotonic() + 10.0
            while clock.monotonic() < deadline and not self._all_standing():
                clock.sleep(0.01)
            with self._telemetry_lock:      # the last frame: no older one can follow it
                self.broadcast(self.telemetry())
                self._closing.set()
        self._closing.set()
        job = self.job
        if job is not None and job.thread is not None:
            job.thread.join(timeout=5.0)
        # every connection sends what is queued (the last telemetry above) and closes first: the
        # websocket server's shutdown closes the connections at once, and on a loaded machine the
        # frames still in their queues were lost
        for c in list(self.conns):   # (5 s each: a loaded machine's send threads run late)
            c.finish(1001, "server shutting down", timeout=5.0)
        if self._ws is not None:
            try:
                self._ws.shutdown()
            except Exception:
                pass
        for t in self._threads:
            t.join(timeout=2.0)
        if self.can is not None:
            self.can.close()
        if self.sim is not None:
            self.sim.stop()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # -------------------------------------------------------------------------- events
    def event(self, kind: str, message: str, **data) -> None:
        ev = {"t": round(time.time(), 3), "kind": kind, "message": message, **data}
        self.events.append(ev)
        log.info("%s: %s", kind, clean(message))
        self.broadcast(P.message("event", **ev))

    def broadcast(self, text: str, droppable: bool = False) -> None:
        for c in list(self.conns):
            c.send(text, droppable)

    # -------------------------------------------------------------------------- the stop
    def emergency_stop(self, reason: str) -> dict:
        """Quick-stop every drive now (module doc); returns the stop record."""
        with self._stop_lock:
            t0 = clock.monotonic()
            job = self.job
            if job is not None and job.state == "running":
                job.gate.close()
                job.cancel.set()
                if job.session is not None:
                    job.session.stop()
            # 1. the quick-stop controlword by RPDO1 to every drive, taken at one SYNC
            for n in self.nodes:
                try:
                    self.can.send(0x200 + n, struct.pack("<H", cia402.CW_QUICK_STOP))
                except Exception as e:  # the SDO below tries again
                    log.warning("quick stop by PDO to drive %s failed: %s", n, e)
            try:
                self.can.sync()
            except Exception as e:
                log.warning("SYNC for the quick stop failed: %s", e)
            sent = clock.monotonic()
            record = {"reason": reason, "t": round(time.time(), 3), "stopped": [], "failures": [],
                      "sent_after_s": round(sent - t0, 4)}
            self.last_stop = record
            self.stops.append(record)
            # 2. confirmation by SDO (every drive gets its chance, whatever one of them does)
            stopped, failures = quick_stop_drives(self.can, self.nodes)
            if failures:
                # the job's last SDO transfer to a drive may still have been under way (its answer
                # crossed ours): ask those drives once more
                clock.sleep(0.05)
                again, failures = quick_stop_drives(self.can, [n for n, _ in failures])
                stopped = [n for n in self.nodes if n in stopped or n in again]
            record["stopped"] = stopped
            record["failures"] = [[n, clean(m)] for n, m in failures]
        self.event("stop", f"quick stop: {reason}" + "".join(f"; drive {n} NOT stopped: {m}" for n, m in failures),
                   reason=reason)
        return record

    # -------------------------------------------------------------------------- the bus
    def _on_frame(self, frame) -> None:
        if frame.direction != "rx" or frame.rtr:
            return
        cob, data = frame.can_id, frame.data
        fn, node = cob & 0x780, cob & 0x7F
        d = self.drives.get(node)
        if d is None or len(data) < 6 or fn not in (0x280, 0x380):
            return
        sw, value = struct.unpack_from("<Hi", data)
        with self._lock:
            d.statusword = sw
            if fn == 0x280:
                d.position = value
            else:
                d.velocity = value
            d.t = clock.monotonic()
            if fn == 0x280:
                self._odometry()

    def _odometry(self) -> None:
        """The pose from the counts (lock held): ``pose_from_counts`` from the anchor, the last
        pose at which every wheel stood (exact within one motion: the wheels turn
        proportionally).  During a job the anchor moves where the script reads every drive's
        position at rest (:meth:`_job_progress`); otherwise whenever every wheel stands."""
        from core.drive.drives import pose_from_counts

        counts = [self.drives[n].position for n in self.nodes]
        if any(c is None for c in counts):
            return
        job = self.job
        if job is not None and job.kind == "drive" and job.state == "running":
            return          # the sensing loop reports the pose of its own drives
        if self._anchor_counts is None:
            self._anchor_counts = counts
            return
        self.pose = pose_from_counts(self.robot, self._anchor_pose, self._anchor_counts, counts)
        if (job is None or job.state != "running") and all(self.drives[n].velocity == 0 for n in self.nodes):
            self._anchor_pose, self._anchor_counts = self.pose, counts

    def _reanchor(self, pose: Pose, counts: list[int] | None) -> None:
        with self._lock:
            self.pose = self._anchor_pose = pose
            self._anchor_counts = counts

    def _anchor_at(self, counts: list[int]) -> None:
        """Every wheel stands at ``counts`` (read by the script): move the anchor there."""
        from core.drive.drives import pose_from_counts

        with self._lock:
            if self._anchor_counts is not None:
                self._anchor_pose = pose_from_counts(self.robot, self._anchor_pose, self._anchor_counts, counts)
            self.pose, self._anchor_counts = self._anchor_pose, list(counts)

    def _on_emergency(self, emcy) -> None:
        if emcy.error_code == 0 or emcy.node_id not in self.drives:
            return      # "error reset / no error"
        key = f"emcy-{emcy.node_id}-{emcy.error_code:04X}"
        threading.Thread(target=self._alarm, args=(key, f"drive {emcy.node_id} reported an emergency "
                                                        f"0x{emcy.error_code:04X} ({emcy.meaning})"),
                         daemon=True).start()

    def _alarm(self, key: str, reason: str) -> None:
        with self._lock:
            if key in self._alarms:
                return
            self._alarms.add(key)
        self.emergency_stop(reason)

    # -------------------------------------------------------------------------- threads
    def _watchdog_loop(self) -> None:
        while not self._closing.wait(WATCHDOG_PERIOD_S):
            try:
                self._watch()
            except Exception:  # the watchdog must not die
                log.exception("robot watchdog failed")

    def _watch(self) -> None:
        now = clock.monotonic()
        ctl = self.controller
        if ctl is not None and not ctl.busy and now - ctl.last_rx > self.keepalive_timeout:
            log.warning("robot link: no keep-alive from the controller %s for %.0f ms", ctl.peer,
                        (now - ctl.last_rx) * 1000)
            with self._lock:
                if self.controller is ctl:
                    self.controller = None
            if self._moving():
                self.emergency_stop("the controller's keep-alive was lost")
            threading.Thread(target=ctl.close, args=(1011, "keep-alive lost"), daemon=True).start()
        job = self.job
        if self.controller is None and job is not None and job.state == "running" and not job.gate.closed:
            self.emergency_stop("the job's controller is gone")
        for n in self.nodes:
            age = self.can.heartbeat_age(n)
            key = f"heartbeat-{n}"
            if age is not None and age <= self.heartbeat_timeout:
                self._seen_heartbeat.add(n)
                if key in self._alarms:
                    self._alarms.discard(key)
                    self.event("heartbeat", f"drive {n}'s heartbeat is back")
            elif n in self._seen_heartbeat and key not in self._alarms:
                self._alarm(key, f"drive {n}'s heartbeat was lost")
            d = self.drives[n]
            fkey = f"fault-{n}"
            if d.state in (cia402.FAULT, cia402.FAULT_REACTION_ACTIVE):
                if fkey not in self._alarms:
                    self._alarm(fkey, f"drive {n} is in fault")
            elif fkey in self._alarms:
                self._alarms.discard(fkey)
                self._alarms = {a for a in self._alarms if not a.startswith(f"emcy-{n}-")}

    def _all_standing(self) -> bool:
        with self._lock:
            return all(d.velocity == 0 and d.state != cia402.OPERATION_ENABLED for d in self.drives.values())

    def _moving(self) -> bool:
        job = self.job
        if job is not None and job.state == "running":
            return True
        with self._lock:
            return any(d.velocity not in (0, None) for d in self.drives.values())

    def _telemetry_loop(self) -> None:
        next_t = clock.monotonic()
        while not self._closing.is_set():
            next_t += self.telemetry_period
            delay = next_t - clock.monotonic()
            if delay < -self.telemetry_period:   # fell behind (a loaded machine): no burst to catch up
                next_t = clock.monotonic()
            if self._closing.wait(max(0.0, delay)):
                break
            with self._telemetry_lock:
                if self.conns and not self._closing.is_set():
                    self.broadcast(self.telemetry(), droppable=True)

    def telemetry(self) -> str:
        now = clock.monotonic()
        with self._lock:
            self.telemetry_seq += 1
            drives = [{**d.as_json(), "age": None if not d.t else round(now - d.t, 3),
                       "heartbeat_age": _round(self.can.heartbeat_age(d.node))} for d in self.drives.values()]
            job = self.job
            return P.message("telemetry", seq=self.telemetry_seq, t=time.time(), pose=P.pose_json(self.pose),
                             drives=drives, controller=self.controller is not None,
                             job=None if job is None else {"id": job.id, "state": job.state, "line": job.line})

    def status(self) -> dict:
        with self._lock:
            return {"controller": self.controller is not None,
                    "job": None if self.job is None else self.job.as_json(),
                    "drives": [d.as_json() for d in self.drives.values()],
                    "last_stop": None if self.last_stop is None else
                    {"reason": self.last_stop["reason"], "t": self.last_stop["t"]},
                    "pose": P.pose_json(self.pose), "robot": self.robot.name, "fingerprint": self.fingerprint}

    # -------------------------------------------------------------------------- connections
    def _refuse(self, ws, peer: str, code: str, text: str, close: bool = True) -> None:
        self.rejected += 1
        log.warning("robot link: %s: %s: %s", peer, code, clean(text))
        try:
            ws.send(P.message("error", code=code, message=text))
            if close:
                ws.close(1008, code)
        except Exception:
            pass

    def _handle(self, ws) -> None:
        try:
            peer = "%s:%s" % ws.remote_address[:2]
        except Exception:
            peer = "?"
        conn = None
        try:
            conn = self._authenticate(ws, peer)
            if conn is None:
                return
            self._serve(conn)
        except Exception as e:   # a vanished client or a bug: never the server
            log.info("robot link: %s: connection ended: %s", peer, clean(e, 200))
        finally:
            if conn is not None:
                self._gone(conn)

    def _authenticate(self, ws, peer: str) -> _Conn | None:
        nonce = P.new_nonce()
        ws.send(P.message("hello", server="mrs-robot", nonce=nonce, robot=self.robot.name,
                          fingerprint=self.fingerprint, keepalive_s=P.KEEPALIVE_PERIOD_S,
                          keepalive_timeout_s=self.keepalive_timeout))
        try:
            raw = ws.recv(timeout=self.auth_timeout)
        except TimeoutError:
            self._refuse(ws, peer, "auth-timeout", f"no authentication within {self.auth_timeout:g} s")
            return None
        try:
            msg = P.parse_client_message(raw, limit=P.MAX_PREAUTH_BYTES)
        except P.ProtocolError as e:
            self._refuse(ws, peer, "unauthenticated" if e.code == "invalid" else e.code,
                         f"authenticate first: {e.message}")
            return None
        if msg["type"] != "auth":
            self._refuse(ws, peer, "unauthenticated", f"authenticate first (got {msg['type']!r})")
            return None
        role, cnonce = msg["role"], msg["client_nonce"]
        expected = P.client_proof(self.token, nonce, cnonce, role)
        if not P.proofs_equal(expected, msg["proof"]):
            self._refuse(ws, peer, "auth-failed", "authentication failed")
            return None
        with self._lock:
            if cnonce in self._used_client_nonces:
                self._refuse(ws, peer, "replay", "authentication refused: this client nonce was used before")
                return None
            self._used_client_nonces[cnonce] = None
            while len(self._used_client_nonces) > 100_000:
                self._used_client_nonces.popitem(last=False)
            conn = _Conn(ws, role, peer)
            if role == "controller":
                if self.controller is not None:
                    self._refuse(ws, peer, "controller-busy",
                                 f"another client ({self.controller.peer}) controls the robot; connect as a watcher")
                    return None
                self.controller = conn
            self.conns.add(conn)
        ws.send(P.message("welcome", role=role, proof=P.server_proof(self.token, nonce, cnonce, role),
                          status=self.status()))
        conn.start()
        log.info("robot link: %s authenticated as %s", peer, role)
        return conn

    def _serve(self, conn: _Conn) -> None:
        rate = P.RateLimit()
        ws = conn.ws
        while not conn.closed.is_set() and not self._closing.is_set():
            try:
                raw = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            conn.last_rx = clock.monotonic()
            if not rate.allow():
                self._refuse(ws, conn.peer, "rate", f"more than {P.RATE_PER_S:g} messages a second")
                return
            conn.busy = True
            try:
                msg = P.parse_client_message(raw)
                reply = self._dispatch(conn, msg)
            except P.ProtocolError as e:
                self._refuse(ws, conn.peer, e.code, e.message, close=False)
                continue
            finally:
                # preparing a job takes time; the keep-alives that came meanwhile wait in the
                # socket, so the silence is counted from here
                conn.last_rx = clock.monotonic()
                conn.busy = False
            if reply is not None:
                conn.send(reply)

    def _gone(self, conn: _Conn) -> None:
        with self._lock:
            self.conns.discard(conn)
            was_controller = self.controller is conn
            if was_controller:
                self.controller = None
        conn.close()
        conn.out.put(None) if not conn.out.full() else None
        if was_controller and not self._closing.is_set():
            log.warning("robot link: the controller %s left", conn.peer)
            if self._moving():
                self.emergency_stop("the controller's link was lost")

    # -------------------------------------------------------------------------- messages
    def _dispatch(self, conn: _Conn, msg: dict) -> str | None:
        kind = msg["type"]
        if kind == "keepalive":
            return None
        if kind == "status":
            return P.message("status", **self.status())
        if kind == "estop":
            why = "E-stop from the " + conn.role + (f": {clean(msg['reason'], 200)}" if msg.get("reason") else "")
            threading.Thread(target=self.emergency_stop, args=(why,), daemon=True).start()
            return None
        if kind == "auth":
            raise P.ProtocolError("invalid", "already authenticated")
        if kind == "job":
            if conn is not self.controller:
                raise P.ProtocolError("not-controller", "only the controlling client may start a job")
            job = self._make_job(msg)
            self._start_job(job, conn)
            return P.message("accepted", id=job.id, kind=job.kind, commands=len(job.commands),
                             start=P.pose_json(job.start), goal=None if job.goal is None else P.pose_json(job.goal))
        raise P.ProtocolError("invalid", f"unexpected message {kind!r}")  # pragma: no cover - the schema lists them

    def _make_job(self, msg: dict) -> Job:
        from canopen.script import compile_script
        from core.drive.drives import DriveError, export_script

        with self._lock:
            if self.job is not None and self.job.state == "running":
                raise P.ProtocolError("busy", f"job {self.job.id!r} is still running; E-stop it first")
        if msg.get("robot") is not None and msg["robot"] != self.fingerprint:
            raise P.ProtocolError("wrong-robot", "the job was made for another robot (its drives or kinematics "
                                                 "differ from the robot this control unit drives)")
        name = clean(msg.get("name") or msg["id"], 200)
        if msg["kind"] == "drive":
            return self._make_drive_job(msg, name)
        if msg["kind"] == "path":
            path = P.path_from_json(msg["path"])
            self._check_path(path)
            try:
                script = export_script(self.project, path, bus=f"{self.interface}:{self.channel or 'robot'}",
                                       time_scale=self.time_scale)
            except DriveError as e:
                raise P.ProtocolError("invalid", f"the path cannot be driven: {e}") from None
            start, goal = path.configurations[0], path.configurations[-1]
        else:
            script, start, goal = msg["script"], self.pose, None
        commands, errors = compile_script(script)
        if errors:
            line, text = errors[0]
            raise P.ProtocolError("invalid", f"the script does not compile: line {line}: {clean(text, 300)}"
                                             + (f" (and {len(errors) - 1} more errors)" if len(errors) > 1 else ""))
        return Job(id=clean(msg["id"], 64), kind=msg["kind"], name=name, script=script, start=start, goal=goal,
                   commands=commands)

    def _make_drive_job(self, msg: dict, name: str) -> Job:
        """The sense-plan drive loop of ``mrs drive`` (``core.drive.loop``): it drives its own
        simulated drives in simulated time, so only a control unit that simulates its drives
        runs it; paced to the wall clock (``time_scale`` times faster), its scans streamed."""
        from core.drive.loop import DriveConfig, DriveSetupError, check_setup

        if self.simulate is None:
            raise P.ProtocolError("invalid", "the sensing loop (a drive job) runs on simulated drives only: "
                                             "start the control unit with --simulate-drives")
        try:
            check_setup(self.project, DriveConfig())
        except DriveSetupError as e:
            raise P.ProtocolError("invalid", f"the project cannot be driven with sensing: {clean(e, 300)}") from None
        r = self.robot
        return Job(id=clean(msg["id"], 64), kind="drive", name=name, script="", start=r.start, goal=r.goal,
                   seed=int(msg.get("seed", 1)))

    def _run_drive(self, job: Job) -> tuple[str, str]:
        from core.drive.loop import STOP_ABORTED, DriveConfig, run_drive

        t0 = clock.monotonic()
        last_scan = [0.0]

        def observer(kind, data):
            if kind != "scan":
                ev = data.get("event")
                if ev is not None:
                    self.event("drive", f"{ev.time:.2f} s {ev.kind}: {ev.message}", drive_kind=ev.kind)
                return
            pose, scan = data["pose"], data["scan"]
            with self._lock:
                self.pose = Pose(pose.x, pose.y, pose.theta)
            delay = t0 + data["time"] / self.time_scale - clock.monotonic()
            if delay > 0:
                job.cancel.wait(delay)          # the robot's pace, not the CPU's
            now = clock.monotonic()
            if now - last_scan[0] >= self.telemetry_period:
                last_scan[0] = now
                ranges = [None if not h else round(float(r), 4) for r, h in zip(scan.ranges, scan.hit)]
                self.broadcast(P.message("scan", t=round(data["time"], 3), pose=P.pose_json(scan.pose),
                                         origin=[round(float(v), 5) for v in scan.origin],
                                         angles=[round(float(a), 5) for a in scan.angles], ranges=ranges,
                                         range_max=scan.range_max, seen=len(data.get("seen") or [])),
                               droppable=True)

        result = run_drive(self.project, seed=job.seed, config=DriveConfig(), cancel=job.cancel, observer=observer)
        self._reanchor(result.final_pose, None)
        if result.reached:
            return "reached", f"{result.message}; {result.replans} re-plans, {result.scans} scans"
        if result.stop_reason == STOP_ABORTED or job.gate.closed:
            return "stopped", self.last_stop["reason"] if self.last_stop else result.message
        self.emergency_stop(f"job {job.id!r}: the sensing loop ended: {result.message}")
        return "failed", result.message

    def _check_path(self, path: Path) -> None:
        """The path must be valid in the project's world (the one validity rule)."""
        from core.motion.validator import MotionValidator

        try:
            check = MotionValidator(self.project.world.known_world(), self.robot).check_path(path)
        except Exception as e:
            raise P.ProtocolError("invalid", f"the path cannot be checked: {clean(e, 200)}") from None
        if not check.ok:
            p = check.problems[0]
            raise P.ProtocolError("invalid", f"the path is not valid in the project's world: configuration "
                                             f"{p.index}: {clean(p.message, 300)}")

    # -------------------------------------------------------------------------- the job
    def _start_job(self, job: Job, conn: _Conn) -> None:
        with self._lock:
            # the link may have been lost while the job was prepared: then it never starts
            if self.controller is not conn or conn.closed.is_set():
                raise P.ProtocolError("not-controller", "the link was lost before the job could start")
            if self.job is not None and self.job.state == "running":
                raise P.ProtocolError("busy", f"job {self.job.id!r} is still running; E-stop it first")
            self.job = job
        self._reanchor(job.start, None)
        job.thread = threading.Thread(target=self._run_job, args=(job,), name=f"robot-job-{job.id}", daemon=True)
        job.thread.start()

    def _run_job(self, job: Job) -> None:
        from core.session.script_session import ScriptSession

        self.event("job", f"job {job.id!r} ({job.kind}, {len(job.commands)} commands) started", id=job.id)
        if job.kind == "drive":
            try:
                outcome, message = self._run_drive(job)
            except Exception as e:  # the loop's own failures: never the server
                outcome, message = "failed", f"{type(e).__name__}: {e}"
                self.emergency_stop(f"job {job.id!r} failed: {message}")
            self._job_done(job, outcome, message)
            return
        reads: dict[int, int] = {}

        def on_event(kind, ev):
            if kind != "step":
                return
            job.line = ev.line
            cmd = ev.command
            if cmd is None:
                return
            if ev.kind == "ok" and cmd.name == "DriveHoming":
                reads.clear()
                self._reanchor(job.start, [0 if n == cmd.args[0] else (self.drives[n].position or 0)
                                           for n in self.nodes])
            elif ev.kind == "ok" and cmd.name == "SdoRead" and cmd.args[1] == 0x6064 and isinstance(ev.value, int):
                reads[cmd.args[0]] = ev.value
            elif ev.kind == "start" and cmd.name == "Sync" and all(n in reads for n in self.nodes):
                self._anchor_at([reads[n] for n in self.nodes])     # the wheels stand before a motion starts
                reads.clear()

        # the runner of mrs script run (core.session.ScriptSession), on a server whose frames
        # the gate can cut off; the control unit does the stopping (stop_drives=False)
        session = ScriptSession(self.robot, None, on_event=on_event)
        session.server = _gated_server(job.gate)
        job.session = session
        parser = session.parser(redirect_open=(self.interface, self.channel), stop_drives=False)
        parser.set_compiled(job.script, job.commands)
        outcome, message = "failed", ""
        try:
            session.start(parser, live=False)
            if job.cancel.is_set():          # stopped while it was being prepared (the gate is shut too)
                session.stop()
            session.wait()
            run = session.outcome
            if run is None:                  # pragma: no cover - the session always reports
                outcome, message = "failed", "the run ended without an outcome"
                self.emergency_stop(f"job {job.id!r} failed: {message}")
            elif run.status == "cancelled" or job.gate.closed:
                outcome, message = "stopped", self.last_stop["reason"] if self.last_stop else "cancelled"
            elif run.status == "failed":
                where = f"line {run.line}: " if run.line else ""
                outcome, message = "failed", f"{where}{run.message}"
                self.emergency_stop(f"job {job.id!r} failed at {where}{run.message}")
            else:
                if all(n in reads for n in self.nodes):
                    self._anchor_at([reads[n] for n in self.nodes])
                outcome, message = self._finish(job, run.run)
        finally:
            session.close()
        self._job_done(job, outcome, message)

    def _job_done(self, job: Job, outcome: str, message: str) -> None:
        job.state, job.message = outcome, clean(message, 500)
        job.final_pose = self.pose
        self.event("done", f"job {job.id!r}: {outcome}" + (f": {job.message}" if job.message else ""),
                   id=job.id, outcome=outcome)
        self.broadcast(P.message("done", id=job.id, outcome=outcome, message=job.message,
                                 final_pose=P.pose_json(self.pose),
                                 goal=None if job.goal is None else P.pose_json(job.goal),
                                 drives=[d.as_json() for d in self.drives.values()]))
        job.done.set()

    def _finish(self, job: Job, run) -> tuple[str, str]:
        """A completed script: wait for the wheels to stand and report (bounded: 5 s)."""
        from core.world.geometry import angle_diff

        done_at = clock.monotonic()
        deadline = done_at + 5.0
        while clock.monotonic() < deadline:
            with self._lock:
                fresh = all(d.t > done_at and d.velocity == 0 for d in self.drives.values())
            if fresh:
                break
            clock.sleep(0.01)
        if job.goal is None:
            return "reached", f"{len(run.results)} steps ok in {run.elapsed:.2f} s"
        with self._lock:
            pose = self.pose = self._anchor_pose
        dist, dth = pose.distance(job.goal), abs(angle_diff(pose.theta, job.goal.theta))
        if dist > GOAL_TOLERANCE_M or dth > GOAL_TOLERANCE_RAD:
            self.emergency_stop(f"job {job.id!r} ended {dist:.3f} m / {math.degrees(dth):.2f} deg from the goal")
            return "failed", f"the robot ended {dist:.3f} m and {math.degrees(dth):.2f} deg from the goal"
        return "reached", f"goal reached ({dist * 1000:.1f} mm, {math.degrees(dth):.2f} deg off) in {run.elapsed:.2f} s"


def _round(v):
    return None if v is None else round(v, 3)
