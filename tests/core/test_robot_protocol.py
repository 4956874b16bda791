"""The robot link's protocol (``core.robot.protocol``): the token file, the proofs, message
validation (fuzzed) and the rate limit (on the fake clock); and the ``mrs robot`` command line's
exit codes and its one JSON object on every exit."""
from __future__ import annotations

import json
import re
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from core.robot import protocol as P

ROOT = Path(__file__).resolve().parents[2]


def _token_file(tmp_path, data: bytes, mode: int = 0o600, name: str = "token") -> str:
    f = tmp_path / name
    f.write_bytes(data)
    f.chmod(mode)
    return str(f)


def test_token_file_rules(tmp_path):
    good = _token_file(tmp_path, b"  s3cret-s3cret-s3cret\n", name="good")
    assert P.read_token(good) == b"s3cret-s3cret-s3cret"
    with pytest.raises(P.TokenError, match="does not exist"):
        P.read_token(str(tmp_path / "nope"))
    with pytest.raises(P.TokenError, match="empty"):
        P.read_token(_token_file(tmp_path, b" \n"))
    with pytest.raises(P.TokenError, match="readable or writable by everyone"):
        P.read_token(_token_file(tmp_path, b"s3cret-s3cret-s3cret", 0o644))
    with pytest.raises(P.TokenError, match="shorter"):
        P.read_token(_token_file(tmp_path, b"short"))
    with pytest.raises(P.TokenError, match="not a regular file"):
        P.read_token(str(tmp_path))
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo, 0o600)
    with pytest.raises(P.TokenError, match="not a regular file"):   # and it does not block
        P.read_token(str(fifo))
    link = tmp_path / "link"
    link.symlink_to(good)
    assert P.read_token(str(link)) == b"s3cret-s3cret-s3cret"   # a symlink is followed to its target


def test_proofs_bind_the_token_both_nonces_and_the_role():
    t = b"t" * 20
    p = P.client_proof(t, "aa", "bb", "controller")
    assert P.proofs_equal(p, P.client_proof(t, "aa", "bb", "controller"))
    for other in (P.client_proof(b"u" * 20, "aa", "bb", "controller"), P.client_proof(t, "ab", "bb", "controller"),
                  P.client_proof(t, "aa", "bc", "controller"), P.client_proof(t, "aa", "bb", "watcher"),
                  P.server_proof(t, "aa", "bb", "controller")):
        assert not P.proofs_equal(p, other)
    assert P.new_nonce() != P.new_nonce() and len(P.new_nonce()) == 32


def _msg(**kw):
    return json.dumps({"v": 1, **kw})


def test_valid_messages_and_named_errors():
    path = [[0, 0, 0], [1, 0, 0.5]]
    assert P.parse_client_message(_msg(type="job", id="a", kind="path", path=path))["path"] == path
    assert P.parse_client_message(_msg(type="keepalive", seq=3))["seq"] == 3
    assert P.parse_client_message(_msg(type="estop"))["type"] == "estop"
    cases = {
        _msg(type="job", id="a", kind="path"): "needs 'path'",
        _msg(type="job", id="a", kind="path", path=path, script="x"): "either",
        _msg(type="job", id="a", kind="path", path=[[0, 0, 0]]): "2 ... 10000",
        _msg(type="job", id="a", kind="path", path=[[0, 0, "x"], [1, 1, 1]]): "path[0]",
        _msg(type="job", id="a", kind="walk", path=path): "one of path, script",
        _msg(type="keepalive", seq=True): "integer",
        _msg(type="keepalive", extra=1): "unknown field",
        _msg(type="auth", role="god", client_nonce="ab", proof="cd"): "one of controller, watcher",
        _msg(type="auth", role="watcher", client_nonce="XY", proof="cd"): "hexadecimal",
        json.dumps({"v": 2, "type": "status"}): "version 1",
        json.dumps([1]): "JSON object",
        "{": "not JSON",
        "[" * 100000: "not JSON",
    }
    for raw, words in cases.items():
        with pytest.raises(P.ProtocolError, match=re.escape(words)):
            P.parse_client_message(raw)
    with pytest.raises(P.ProtocolError) as e:
        P.parse_client_message("x" * 5000, limit=P.MAX_PREAUTH_BYTES)
    assert e.value.code == "too-large"
    with pytest.raises(P.ProtocolError, match="binary"):
        P.parse_client_message(b"{}")
    bad = json.loads(_msg(type="job", id="a", kind="path", path=path))
    bad["path"][1][0] = float("nan")
    with pytest.raises(P.ProtocolError, match="finite"):
        P.parse_client_message(json.dumps(bad))


json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20),
                           lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                                                     max_size=4), max_leaves=20)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=200), st.binary(max_size=64),
                 json_values.map(json.dumps),
                 st.dictionaries(st.sampled_from(["v", "type", "id", "kind", "path", "script", "role", "seq",
                                                  "client_nonce", "proof", "reason"]), json_values,
                                 max_size=6).map(json.dumps)))
def test_fuzzed_messages_are_accepted_or_refused_by_name(raw):
    """Whatever arrives, the parser returns a checked message or raises ProtocolError: never
    another exception."""
    try:
        msg = P.parse_client_message(raw)
    except P.ProtocolError as e:
        assert e.code in ("invalid", "version", "too-large") and e.message
    else:
        assert msg["v"] == 1 and msg["type"] in P.CLIENT_MESSAGES


def test_rate_limit_on_the_fake_clock(fake_clock):
    fake_clock.tick = 0.0
    r = P.RateLimit(rate=100, burst=10)
    assert sum(r.allow() for _ in range(50)) == 10        # a burst, then nothing without time passing
    fake_clock.tick = 0.01                                # 100 per second: one message every reading
    assert all(r.allow() for _ in range(50))
    fake_clock.tick = 0.001                               # 1000 per second: one in ten gets through
    allowed = sum(r.allow() for _ in range(1000))
    assert 95 <= allowed <= 115


# ------------------------------------------------------------------------------- the command line
def _mrs(*args, timeout=300):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "core.cli", *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def test_cli_bad_input_exits_2_with_a_clear_message_and_json(tmp_path):
    room = str(ROOT / "projects" / "room.mrp")
    r = _mrs("robot", "send", room, "--to", "ws://127.0.0.1:9", "--token-file", str(tmp_path / "none"), "--json")
    assert r.returncode == 2
    out = json.loads(r.stdout)
    assert out["outcome"] == "invalid" and "does not exist" in out["message"]
    tok = _token_file(tmp_path, b"0123456789abcdef0123", 0o604)
    r = _mrs("robot", "status", "--to", "ws://127.0.0.1:9", "--token-file", tok, "--json")
    assert r.returncode == 2 and "readable or writable by everyone" in json.loads(r.stdout)["message"]
    os.chmod(tok, 0o600)
    r = _mrs("robot", "status", "--to", "http://x", "--token-file", tok, "--json")
    assert r.returncode == 2 and "ws://HOST:PORT" in json.loads(r.stdout)["message"]
    # nobody listens: refused, exit 2, one JSON object
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = _mrs("robot", "send", room, "--to", f"ws://127.0.0.1:{port}", "--token-file", tok, "--json")
    assert r.returncode == 2 and json.loads(r.stdout)["outcome"] == "refused"
    r = _mrs("robot", "serve", room, "--simulate-drives", "1,2", "--token-file", tok, "--listen", "127.0.0.1:0")
    assert r.returncode == 2 and "drives [3] are not simulated" in r.stderr and "Traceback" not in r.stderr
    r = _mrs("robot", "serve", room, "--token-file", tok)
    assert r.returncode == 2 and "--bus" in r.stderr
    r = _mrs("robot", "serve", room, "--simulate-drives", "1,2,3", "--token-file", tok, "--listen", "nowhere")
    assert r.returncode == 2 and "HOST:PORT" in r.stderr
    r = _mrs("robot", "serve", room, "--simulate-drives", "1,2,3", "--token-file", tok, "--cert", "c.pem")
    assert r.returncode == 2 and "go together" in r.stderr
