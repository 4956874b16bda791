"""The robot link's protocol (``docs/spec/robot-link.md``): versioned JSON messages over a
WebSocket, the challenge-response authentication and the validation of every message.

No network code here: the server (:mod:`core.robot.server`) and the client
(:mod:`core.robot.client`) both take their rules from this module, so a message is checked by
one rule on both sides.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import secrets
import stat

from core.world.model import Path, Pose, Robot
from core.world.text import clean

VERSION = 1
SUBPROTOCOL = "mrs-robot-link.v1"

#: the largest message (a job's script or path) in bytes; the WebSocket refuses larger frames
MAX_MESSAGE_BYTES = 2 * 1024 * 1024
#: the largest message before the connection has authenticated
MAX_PREAUTH_BYTES = 4096
#: a job's script (characters) and path (configurations)
MAX_SCRIPT_CHARS = 1024 * 1024
MAX_PATH_CONFIGURATIONS = 10_000
#: messages a client may send: a sustained rate per second and a burst (token bucket)
RATE_PER_S = 200.0
RATE_BURST = 400
#: the time a connection has to authenticate
AUTH_TIMEOUT_S = 5.0
#: the controlling client sends a keep-alive at this period; the server stops the drives when
#: none came for KEEPALIVE_TIMEOUT_S
KEEPALIVE_PERIOD_S = 0.05
KEEPALIVE_TIMEOUT_S = 0.15
#: telemetry period (>= 20 Hz)
TELEMETRY_PERIOD_S = 0.04
MIN_TOKEN_CHARS = 16

ROLES = ("controller", "watcher")
JOB_KINDS = ("path", "script")
OUTCOMES = ("reached", "stopped", "failed", "refused")


class ProtocolError(ValueError):
    """A message that breaks the protocol: ``code`` (machine-readable) and a message."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message


class TokenError(ValueError):
    """The token file cannot be used (the message names the file and says why)."""


# ----------------------------------------------------------------------------------- the token
def read_token(name: str) -> bytes:
    """The shared secret in the file ``name``: a regular file (symlinks followed), not readable
    or writable by others, at least MIN_TOKEN_CHARS characters after stripping white space."""
    shown = clean(name)
    try:
        fd = os.open(name, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise TokenError(f"{shown}: the token file does not exist") from None
    except OSError as e:
        raise TokenError(f"{shown}: cannot read the token file: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise TokenError(f"{shown}: the token file is not a regular file")
        if st.st_mode & (stat.S_IROTH | stat.S_IWOTH):
            raise TokenError(f"{shown}: the token file is readable or writable by everyone "
                             f"(mode {stat.S_IMODE(st.st_mode):o}); make it private: chmod 600 {shown}")
        data = os.read(fd, 4097)
    finally:
        os.close(fd)
    if len(data) > 4096:
        raise TokenError(f"{shown}: the token file is larger than 4 KiB; it should hold one token")
    token = data.strip()
    if not token:
        raise TokenError(f"{shown}: the token file is empty; put a secret in it, e.g. "
                         f"python -c 'import secrets; print(secrets.token_hex(32))' > {shown}")
    if len(token) < MIN_TOKEN_CHARS:
        raise TokenError(f"{shown}: the token is shorter than {MIN_TOKEN_CHARS} characters")
    return token


def new_nonce() -> str:
    return secrets.token_hex(16)


def mac(token: bytes, *parts: str) -> str:
    """HMAC-SHA256 over the parts joined by ``|`` (hex)."""
    return hmac.new(token, "|".join(parts).encode("utf-8"), hashlib.sha256).hexdigest()


def client_proof(token: bytes, server_nonce: str, client_nonce: str, role: str) -> str:
    return mac(token, "mrs-robot-link", str(VERSION), "client", server_nonce, client_nonce, role)


def server_proof(token: bytes, server_nonce: str, client_nonce: str, role: str) -> str:
    return mac(token, "mrs-robot-link", str(VERSION), "server", server_nonce, client_nonce, role)


def proofs_equal(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode("ascii", "replace"), b.encode("ascii", "replace"))


# ----------------------------------------------------------------------------------- robots, paths
def robot_fingerprint(robot: Robot) -> str:
    """What must agree between the project a job was made for and the robot the server drives:
    the kinematics and every drive's node, place, wheel and encoder."""
    desc = {"kinematics": robot.kinematics.type,
            "drives": [[d.node, round(d.angle, 9), round(d.distance, 9), round(d.radius, 9), int(d.counts_per_rev)]
                       for d in robot.drives]}
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:32]


def pose_json(pose: Pose) -> dict:
    return {"x": round(pose.x, 6), "y": round(pose.y, 6), "theta": round(pose.theta, 6)}


def path_json(path: Path) -> list[list[float]]:
    return [[p.x, p.y, p.theta] for p in path.configurations]


def path_from_json(configs: list) -> Path:
    return Path([Pose(float(x), float(y), float(t)) for x, y, t in configs])


# ----------------------------------------------------------------------------------- validation
def _fail(field: str, why: str) -> ProtocolError:
    return ProtocolError("invalid", f"field {field!r}: {why}")


def _str(max_len: int, choices=None, pattern=None):
    def check(field, v):
        if not isinstance(v, str):
            raise _fail(field, "must be a string")
        if len(v) > max_len:
            raise _fail(field, f"longer than {max_len} characters")
        if choices is not None and v not in choices:
            raise _fail(field, f"must be one of {', '.join(choices)}")
        if pattern == "hex" and (not v or any(c not in "0123456789abcdef" for c in v)):
            raise _fail(field, "must be lower-case hexadecimal")
        return v
    return check


def _int(lo: int, hi: int):
    def check(field, v):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise _fail(field, f"must be an integer {lo} ... {hi}")
        return v
    return check


def _configs(field, v):
    if not isinstance(v, list) or not 2 <= len(v) <= MAX_PATH_CONFIGURATIONS:
        raise _fail(field, f"must be a list of 2 ... {MAX_PATH_CONFIGURATIONS} configurations")
    for i, c in enumerate(v):
        if (not isinstance(c, list) or len(c) != 3
                or not all(isinstance(a, (int, float)) and not isinstance(a, bool) and math.isfinite(a)
                           and abs(a) < 1e6 for a in c)):
            raise _fail(f"{field}[{i}]", "must be [x, y, theta] of finite numbers")
    return v


#: every message a client may send: its fields (required unless marked optional by a "?")
CLIENT_MESSAGES = {
    "auth": {"role": _str(16, ROLES), "client_nonce": _str(64, pattern="hex"), "proof": _str(64, pattern="hex")},
    "keepalive": {"seq?": _int(0, 2 ** 53)},
    "job": {"id": _str(64), "kind": _str(16, JOB_KINDS), "robot?": _str(64, pattern="hex"),
            "path?": _configs, "script?": _str(MAX_SCRIPT_CHARS), "name?": _str(200)},
    "estop": {"reason?": _str(200)},
    "status": {},
}


def parse_client_message(raw, *, limit: int = MAX_MESSAGE_BYTES) -> dict:
    """Decode and validate one message from a client; ProtocolError says what is wrong."""
    if isinstance(raw, (bytes, bytearray, memoryview)):
        raise ProtocolError("invalid", "binary messages are not part of the protocol; send JSON text")
    if not isinstance(raw, str):
        raise ProtocolError("invalid", "not a text message")
    if len(raw) > limit:
        raise ProtocolError("too-large", f"message larger than {limit} bytes")
    try:
        msg = json.loads(raw)
    except (ValueError, RecursionError) as e:
        raise ProtocolError("invalid", f"not JSON: {clean(e, 120)}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("invalid", "a message must be a JSON object")
    if msg.get("v") != VERSION:
        raise ProtocolError("version", f"field 'v' must be {VERSION} (this server speaks version {VERSION})")
    kind = msg.get("type")
    if not isinstance(kind, str) or kind not in CLIENT_MESSAGES:
        raise ProtocolError("invalid", f"field 'type' must be one of {', '.join(CLIENT_MESSAGES)}")
    schema = CLIENT_MESSAGES[kind]
    names = {k.rstrip("?") for k in schema}
    for k in msg:
        if k not in names and k not in ("v", "type"):
            raise ProtocolError("invalid", f"{kind}: unknown field {clean(k, 40)!r}")
    for k, check in schema.items():
        name = k.rstrip("?")
        if name in msg:
            check(name, msg[name])
        elif not k.endswith("?"):
            raise ProtocolError("invalid", f"{kind}: field {name!r} is missing")
    if kind == "job":
        if msg["kind"] == "path" and "path" not in msg:
            raise ProtocolError("invalid", "job: a path job needs 'path'")
        if msg["kind"] == "script" and "script" not in msg:
            raise ProtocolError("invalid", "job: a script job needs 'script'")
        if ("path" in msg) == ("script" in msg):
            raise ProtocolError("invalid", "job: give either 'path' or 'script'")
    return msg


def message(_type: str, **fields) -> str:
    """One message as JSON text."""
    return json.dumps({"v": VERSION, "type": _type, **fields}, separators=(",", ":"), allow_nan=False)


def parse_server_message(raw, *, limit: int = MAX_MESSAGE_BYTES) -> dict:
    """Decode a message from the server (the client's side: JSON object, version, a type)."""
    if not isinstance(raw, str) or len(raw) > limit:
        raise ProtocolError("invalid", "the server sent a message that is not JSON text of a bounded size")
    try:
        msg = json.loads(raw)
    except (ValueError, RecursionError):
        raise ProtocolError("invalid", "the server sent a message that is not JSON") from None
    if not isinstance(msg, dict) or msg.get("v") != VERSION or not isinstance(msg.get("type"), str):
        raise ProtocolError("version", f"the server does not speak version {VERSION} of the robot link")
    return msg


class RateLimit:
    """A token bucket: ``allow()`` is False once a client sends faster than ``rate`` per second
    for longer than ``burst`` messages."""

    def __init__(self, rate: float = RATE_PER_S, burst: int = RATE_BURST, clock=None):
        import time

        self.rate, self.burst = float(rate), float(burst)
        self.clock = clock or time.monotonic
        self.tokens, self.last = self.burst, self.clock()

    def allow(self) -> bool:
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens < 1.0 - 1e-9:
            return False
        self.tokens -= 1.0
        return True
