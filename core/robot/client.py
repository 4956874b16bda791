"""The robot link's client (``mrs robot send``/``status``, the studio's *Send to robot…*):
connects, authenticates (challenge-response, :mod:`core.robot.protocol`), keeps the link alive
while it controls the robot and hands every message from the control unit to its reader.
"""
from __future__ import annotations

import queue
import ssl as _ssl
import threading
from typing import Callable
from urllib.parse import urlparse

from canopen import clock
from core.robot import protocol as P
from core.world.text import clean


class LinkError(Exception):
    """The link could not be made or was refused: ``code`` says how (``refused``, ``auth-failed``,
    ``controller-busy``, ``unreachable``, ...)."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code, self.message = code, message


def check_url(url: str) -> str:
    u = urlparse(url)
    if u.scheme not in ("ws", "wss") or not u.hostname or u.port is None:
        raise LinkError("invalid", f"--to: {clean(url, 200)} is not ws://HOST:PORT or wss://HOST:PORT")
    return url


def client_ssl(url: str, cafile: str | None):
    if urlparse(url).scheme != "wss":
        return None
    ctx = _ssl.create_default_context(cafile=cafile)
    return ctx


class RobotClient:
    """One connection to a control unit.  ``on_message(msg)`` is called from the reader thread
    for every message (telemetry included); other messages also go to :attr:`inbox`."""

    def __init__(self, url: str, token: bytes, role: str = "controller", *, cafile: str | None = None,
                 open_timeout: float = 10.0, on_message: Callable[[dict], None] | None = None,
                 keepalive_period: float = P.KEEPALIVE_PERIOD_S):
        self.url = check_url(url)
        self.token, self.role = token, role
        self.cafile = cafile
        self.open_timeout = open_timeout
        self.on_message = on_message
        self.keepalive_period = keepalive_period
        self.inbox: queue.Queue = queue.Queue(maxsize=10_000)
        self.telemetry: dict | None = None
        self.telemetry_count = 0
        self.welcome: dict | None = None
        self.closed = threading.Event()
        self.close_reason = ""
        self.keepalive_paused = threading.Event()   # tests: a client that goes silent
        self._ws = None
        self._send_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._seq = 0
        self.last_keepalive: float | None = None    # monotonic time of the last keep-alive sent

    # ----------------------------------------------------------------------- connect
    def connect(self) -> dict:
        from websockets.exceptions import InvalidHandshake, InvalidURI
        from websockets.sync.client import connect

        try:
            self._ws = connect(self.url, ssl=client_ssl(self.url, self.cafile), open_timeout=self.open_timeout,
                               max_size=P.MAX_MESSAGE_BYTES, compression=None, subprotocols=[P.SUBPROTOCOL],
                               ping_interval=None, close_timeout=2.0).__enter__()
        except (OSError, TimeoutError, InvalidHandshake, InvalidURI) as e:
            raise LinkError("unreachable", f"cannot connect to {clean(self.url, 200)}: "
                                           f"{clean(getattr(e, 'strerror', None) or e, 200)}") from None
        try:
            hello = self._recv_one("hello")
            cnonce = P.new_nonce()
            self._ws.send(P.message("auth", role=self.role, client_nonce=cnonce,
                                    proof=P.client_proof(self.token, hello["nonce"], cnonce, self.role)))
            welcome = self._recv_one("welcome")
            if not P.proofs_equal(str(welcome.get("proof", "")),
                                  P.server_proof(self.token, hello["nonce"], cnonce, self.role)):
                raise LinkError("auth-failed", "the control unit did not prove that it knows the token")
        except BaseException:
            self._ws.close()
            raise
        self.hello, self.welcome = hello, welcome
        t = threading.Thread(target=self._read_loop, name="robot-link-read", daemon=True)
        t.start()
        self._threads.append(t)
        if self.role == "controller":
            t = threading.Thread(target=self._keepalive_loop, name="robot-link-keepalive", daemon=True)
            t.start()
            self._threads.append(t)
        return welcome

    def _recv_one(self, expected: str) -> dict:
        from websockets.exceptions import ConnectionClosed

        try:
            raw = self._ws.recv(timeout=self.open_timeout)
        except TimeoutError:
            raise LinkError("unreachable", f"the control unit did not answer within {self.open_timeout:g} s") from None
        except ConnectionClosed as e:
            raise LinkError("refused", f"the control unit closed the link ({clean(e, 200)})") from None
        try:
            msg = P.parse_server_message(raw)
        except P.ProtocolError as e:
            raise LinkError("invalid", e.message) from None
        if msg["type"] == "error":
            raise LinkError(clean(msg.get("code", "refused"), 40), clean(msg.get("message", ""), 500))
        if msg["type"] != expected:
            raise LinkError("invalid", f"the control unit sent {clean(msg['type'], 40)!r}, not {expected!r}")
        return msg

    # ----------------------------------------------------------------------- threads
    def _read_loop(self) -> None:
        try:
            for raw in self._ws:
                try:
                    msg = P.parse_server_message(raw)
                except P.ProtocolError:
                    continue
                if msg["type"] == "telemetry":
                    self.telemetry = msg
                    self.telemetry_count += 1
                else:
                    try:
                        self.inbox.put_nowait(msg)
                    except queue.Full:
                        pass
                if self.on_message is not None:
                    self.on_message(msg)
        except Exception as e:
            self.close_reason = clean(e, 200)
        finally:
            self.close_reason = self.close_reason or str(getattr(self._ws, "close_reason", "") or "closed")
            self.closed.set()
            try:
                self.inbox.put_nowait({"type": "closed", "message": self.close_reason})
            except queue.Full:
                pass
            if self.on_message is not None:
                self.on_message({"type": "closed", "message": self.close_reason})

    def _keepalive_loop(self) -> None:
        while not self.closed.wait(self.keepalive_period):
            if self.keepalive_paused.is_set():
                continue
            self._seq += 1
            if not self.send("keepalive", seq=self._seq):
                break
            self.last_keepalive = clock.monotonic()

    # ----------------------------------------------------------------------- API
    def send(self, _type: str, **fields) -> bool:
        if self._ws is None or self.closed.is_set():
            return False
        try:
            with self._send_lock:
                self._ws.send(P.message(_type, **fields))
            return True
        except Exception:
            return False

    def send_raw(self, text) -> bool:
        """Send anything (tests: malformed messages)."""
        try:
            with self._send_lock:
                self._ws.send(text)
            return True
        except Exception:
            return False

    def estop(self, reason: str = "") -> bool:
        return self.send("estop", **({"reason": reason[:200]} if reason else {}))

    def wait_for(self, types, timeout: float) -> dict | None:
        """The next message of one of ``types`` from the inbox (others are dropped), or None."""
        types = (types,) if isinstance(types, str) else tuple(types)
        deadline = clock.monotonic() + timeout
        while True:
            left = deadline - clock.monotonic()
            if left <= 0:
                return None
            try:
                msg = self.inbox.get(timeout=left)
            except queue.Empty:
                return None
            if msg["type"] in types or msg["type"] == "closed":
                return msg

    def status(self, timeout: float = 10.0) -> dict:
        if not self.send("status"):
            raise LinkError("unreachable", "the link is closed")
        msg = self.wait_for("status", timeout)
        if msg is None or msg["type"] != "status":
            raise LinkError("unreachable", "the control unit did not answer the status request")
        return msg

    def close(self) -> None:
        self.closed.set()
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:
                pass
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)

    def __enter__(self):
        if self._ws is None:
            self.connect()
        return self

    def __exit__(self, *exc):
        self.close()


def run_job(client: RobotClient, job: dict, *, on_event: Callable[[dict], None] | None = None,
            cancel: threading.Event | None = None, accept_timeout: float = 30.0) -> dict:
    """Send ``job`` (fields of a ``job`` message) and wait for its ``done``: returns
    ``{"outcome", "message", ...}``; ``outcome`` is ``refused`` when the control unit did not
    accept it and ``stopped`` when the link was lost or ``cancel`` was set (an E-stop is sent)."""
    if not client.send("job", **job):
        return {"outcome": "stopped", "message": "the link is closed"}
    msg = client.wait_for(("accepted", "error"), accept_timeout)
    if msg is None:
        return {"outcome": "refused", "message": "the control unit did not accept the job in time"}
    if msg["type"] == "error":
        return {"outcome": "refused", "code": msg.get("code"), "message": clean(msg.get("message", ""), 500)}
    if msg["type"] == "closed":
        return {"outcome": "stopped", "message": f"the link was closed: {msg['message']}"}
    accepted = msg
    while True:
        if cancel is not None and cancel.is_set():
            client.estop("cancelled by the client")
            done = client.wait_for("done", 10.0)
            return {"outcome": "stopped", "message": "cancelled: E-stop sent",
                    **({"final_pose": done.get("final_pose")} if done and done["type"] == "done" else {})}
        msg = client.wait_for(("done", "event", "error"), 0.2)
        if msg is None:
            continue
        if msg["type"] == "closed":
            return {"outcome": "stopped", "message": f"the link was lost: {msg['message']}"}
        if msg["type"] in ("event", "error") and on_event is not None:
            on_event(msg)
        if msg["type"] == "done" and msg.get("id") == accepted["id"]:
            return {k: v for k, v in msg.items() if k not in ("v", "type")}


def path_job(project, *, seed: int = 1, path_file: str | None = None, job_id: str | None = None) -> dict:
    """The ``job`` fields for ``project``'s planned path (planned first, as ``mrs export-script``
    does, when the project has none).  LinkError("invalid") when there is no path to send."""
    import uuid

    from core.session.path_source import path_to_export

    path, problem = path_to_export(project, path_file=path_file, seed=seed,
                                   project_name=project.source or project.name)
    if path is None:
        raise LinkError("invalid", problem)
    return {"id": job_id or uuid.uuid4().hex[:12], "kind": "path", "name": project.name,
            "robot": P.robot_fingerprint(project.robot), "path": P.path_json(path)}


def script_job(text: str, name: str, *, robot=None, job_id: str | None = None) -> dict:
    import uuid

    job = {"id": job_id or uuid.uuid4().hex[:12], "kind": "script", "name": name[:200], "script": text}
    if robot is not None:
        job["robot"] = P.robot_fingerprint(robot)
    return job


def drive_job(project, *, seed: int = 1, job_id: str | None = None) -> dict:
    """The ``job`` fields for the sense-plan drive loop (``mrs drive``) on a simulating control unit."""
    import uuid

    return {"id": job_id or uuid.uuid4().hex[:12], "kind": "drive", "name": project.name,
            "robot": P.robot_fingerprint(project.robot), "seed": seed}
