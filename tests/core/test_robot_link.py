"""The robot's control unit (``core.robot.server``) and its client on 127.0.0.1 with simulated
CiA 402 drives: a job runs to the end, every way a link or a drive can fail stops the drives
(asserted on the simulated drives themselves, waiting for the condition), and nobody without the
token moves anything.

Keep-alive and heartbeat time-outs are generous (seconds) wherever an answer comes; they are
short only in the tests where the answer never comes (a silent controller, a dead drive)."""
from __future__ import annotations

import copy
import json
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from canopen import cia402
from core.drive.drives import plan_drives
from core.robot import protocol as P
from core.robot.client import LinkError, RobotClient, path_job, run_job, script_job
from core.robot.server import RobotServer
from core.world.project import read_project

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from families import make  # noqa: E402  (generated worlds, seeded)

TOKEN = b"0123456789abcdef-robot-link-test-token"
SLOW = 30.0          # a generous keep-alive / heartbeat time-out where answers come
WAIT = 60.0


def _serve(project, **kw) -> RobotServer:
    kw.setdefault("keepalive_timeout", SLOW)
    kw.setdefault("heartbeat_timeout", SLOW)
    kw.setdefault("time_scale", 20.0)
    kw.setdefault("sdo_timeout", SLOW)     # the simulated drives answer: late only under load
    nodes = [d.node for d in project.robot.drives]
    return RobotServer(project, simulate=nodes, token=TOKEN, **kw).start()


@pytest.fixture(scope="module")
def room():
    return read_project(ROOT / "projects" / "room.mrp")


@pytest.fixture(scope="module")
def room_job(room):
    return path_job(room, seed=1)


@pytest.fixture
def server(room):
    s = _serve(room)
    yield s
    s.close()


def _positions(server) -> list[int]:
    return server.sim.positions()


def _standing(server) -> bool:
    """Every simulated drive is out of Operation enabled (quick stop) and does not turn."""
    return all(d.state != cia402.OPERATION_ENABLED and d.velocity == 0 for d in server.sim)


def _moving(server) -> bool:
    return any(d.velocity != 0 for d in server.sim)


def _client(server, role="controller", token=TOKEN, **kw) -> RobotClient:
    c = RobotClient(server.url, token, role, **kw)
    c.connect()
    return c


def test_a_job_runs_to_the_end_and_the_pose_is_the_plans(server, room, room_job, wait_until):
    with _client(server) as c:
        result = run_job(c, room_job)
        assert result["outcome"] == "reached", result
        goal = room_job["path"][-1]
        fp = result["final_pose"]
        assert abs(fp["x"] - goal[0]) < 0.002 and abs(fp["y"] - goal[1]) < 0.002
        assert abs(fp["theta"] - goal[2]) < 1e-3
        # the drives stand at the counts the plan ends at
        traj = plan_drives(room.robot, P.path_from_json(room_job["path"]))
        assert wait_until(lambda: not _moving(server), WAIT)
        assert _positions(server) == [round(c) for c in traj.final_counts()]
        # telemetry came: a pose and every drive's state, position and velocity, in order
        assert wait_until(lambda: c.telemetry is not None and c.telemetry["seq"] > 5, WAIT)
        t = c.telemetry
        assert set(t["pose"]) == {"x", "y", "theta"}
        assert [d["node"] for d in t["drives"]] == [1, 2, 3]
        assert all({"state", "position", "velocity"} <= set(d) for d in t["drives"])
        status = c.status()
        assert status["job"]["state"] == "reached" and status["controller"] is True


def test_a_path_in_a_generated_world(room):
    """A path planned in a generated world (seeded), on the sample robot's drives."""
    project = make("forest25", 3)
    project.robot.drives = copy.deepcopy(room.robot.drives)
    project.robot.limits = copy.deepcopy(room.robot.limits)
    job = path_job(project, seed=2)
    s = _serve(project)
    try:
        with _client(s) as c:
            result = run_job(c, job)
        assert result["outcome"] == "reached", result
        goal = job["path"][-1]
        assert abs(result["final_pose"]["x"] - goal[0]) < 0.002 and abs(result["final_pose"]["y"] - goal[1]) < 0.002
    finally:
        s.close()


def test_killing_the_client_mid_run_stops_every_drive(server, room, tmp_path, wait_until):
    token = tmp_path / "token"
    token.write_bytes(TOKEN)
    token.chmod(0o600)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "core.cli", "robot", "send", str(ROOT / "projects" / "room.mrp"),
                             "--to", server.url, "--token-file", str(token), "--json"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert wait_until(lambda: server.job is not None and _moving(server), WAIT), proc.stderr.read1()
    finally:
        proc.kill()
        proc.wait()
    assert wait_until(lambda: _standing(server), WAIT)
    assert any(stop["reason"] == "the controller's link was lost" for stop in server.stops)
    assert wait_until(lambda: server.job.done.is_set(), WAIT) and server.job.state == "stopped"
    # the server survives and accepts the next controller
    with _client(server) as c:
        assert c.status()["controller"] is True


def test_a_silent_controller_stops_the_drives(room, room_job, wait_until):
    s = _serve(room, keepalive_timeout=0.3)     # short: here no keep-alive comes
    try:
        c = _client(s)
        c.send("job", **room_job)
        assert wait_until(lambda: _moving(s), WAIT)
        c.keepalive_paused.set()                 # the link stays open, the controller goes quiet
        assert wait_until(lambda: _standing(s), WAIT)
        assert any(stop["reason"] == "the controller's keep-alive was lost" for stop in s.stops)
        assert wait_until(lambda: c.closed.is_set(), WAIT)
        c.close()
    finally:
        s.close()


def test_estop_from_a_watcher_stops_a_job_and_works_without_one(server, room_job, wait_until):
    ctl = _client(server)
    watcher = _client(server, "watcher")
    try:
        watcher.estop()                                      # no job: still a quick stop
        assert wait_until(lambda: server.last_stop is not None, WAIT)
        assert server.last_stop["reason"].startswith("E-stop from the watcher")
        ctl.send("job", **room_job)
        assert wait_until(lambda: _moving(server), WAIT)
        n = len(server.stops)
        watcher.estop("test")
        assert wait_until(lambda: _standing(server), WAIT)
        assert len(server.stops) > n
        done = ctl.wait_for("done", WAIT)
        assert done["outcome"] == "stopped"
        # the watcher may not start a job
        watcher.send("job", **{**room_job, "id": "w"})
        err = watcher.wait_for("error", WAIT)
        assert err["code"] == "not-controller"
    finally:
        ctl.close()
        watcher.close()


def test_a_drive_fault_stops_the_others(server, room_job, wait_until):
    with _client(server) as c:
        c.send("job", **room_job)
        assert wait_until(lambda: _moving(server), WAIT)
        server.sim[2].inject_fault()
        assert wait_until(lambda: all(d.velocity == 0 and d.state != cia402.OPERATION_ENABLED for d in server.sim),
                          WAIT)
        assert any("drive 2" in stop["reason"] for stop in server.stops)
        assert c.wait_for("done", WAIT)["outcome"] == "stopped"


def test_a_lost_heartbeat_stops_the_drives(room, room_job, wait_until):
    s = _serve(room, heartbeat_timeout=0.35)      # short: here the heartbeat never comes
    try:
        with _client(s) as c:
            c.send("job", **room_job)
            assert wait_until(lambda: _moving(s) and s.job.line and s.job.line > 60, WAIT)
            s.sim[3].od.get(0x1017).value = 0       # drive 3 goes silent (its heartbeat producer off)
            assert wait_until(lambda: all(s.sim[n].velocity == 0 and s.sim[n].state != cia402.OPERATION_ENABLED
                                          for n in (1, 2)), WAIT)
            assert any(stop["reason"] == "drive 3's heartbeat was lost" for stop in s.stops)
    finally:
        s.close()


def test_a_failing_job_stops_the_drives(server, wait_until):
    script = "\n".join(["Open virtual:robot", "StartRemoteNode 1", "DriveEnable 1", "DriveMode 1 profile-velocity",
                        "SdoWrite 1 0x60FF 0 i32 20000", "PdoWrite 1 1 0x0F 0x00", "Sync", "Sleep 300",
                        "SdoRead 1 0x6064 0 i32 expect 123456789"])
    with _client(server) as c:
        result = run_job(c, script_job(script, "spin.cos"))
    assert result["outcome"] == "failed" and "line 9" in result["message"]
    assert wait_until(lambda: _standing(server), WAIT)
    # (the client leaving while the drive still brakes may add a stop of its own after this one)
    assert any("failed at line 9" in stop["reason"] for stop in server.stops)


def test_wrong_token_no_token_and_a_replayed_challenge_move_nothing(server, room_job, wait_until):
    before = _positions(server)
    with pytest.raises(LinkError) as e:
        _client(server, token=b"not-the-token-but-long-enough")
    assert e.value.code == "auth-failed"
    # no token: a job before authenticating
    from websockets.sync.client import connect

    with connect(server.url, subprotocols=[P.SUBPROTOCOL]) as ws:
        json.loads(ws.recv(timeout=WAIT))                    # hello
        ws.send(P.message("job", **room_job))
        reply = json.loads(ws.recv(timeout=WAIT))
        assert reply["type"] == "error" and reply["code"] == "unauthenticated"
    # a replayed challenge: record a good authentication, replay it on a new connection
    with connect(server.url, subprotocols=[P.SUBPROTOCOL]) as ws:
        hello = json.loads(ws.recv(timeout=WAIT))
        cn = P.new_nonce()
        auth = P.message("auth", role="watcher", client_nonce=cn, proof=P.client_proof(TOKEN, hello["nonce"], cn, "watcher"))
        ws.send(auth)
        assert json.loads(ws.recv(timeout=WAIT))["type"] == "welcome"
    with connect(server.url, subprotocols=[P.SUBPROTOCOL]) as ws:
        hello2 = json.loads(ws.recv(timeout=WAIT))
        assert hello2["nonce"] != hello["nonce"]                # a fresh challenge per connection
        ws.send(auth)
        reply = json.loads(ws.recv(timeout=WAIT))
        assert reply["type"] == "error" and reply["code"] == "auth-failed"
    # the same client nonce answered correctly for a new challenge is refused as well
    with connect(server.url, subprotocols=[P.SUBPROTOCOL]) as ws:
        hello3 = json.loads(ws.recv(timeout=WAIT))
        ws.send(P.message("auth", role="watcher", client_nonce=cn, proof=P.client_proof(TOKEN, hello3["nonce"], cn,
                                                                                         "watcher")))
        reply = json.loads(ws.recv(timeout=WAIT))
        assert reply["type"] == "error" and reply["code"] == "replay"
    # a client that does not speak the protocol's version is refused at the handshake
    from websockets.exceptions import InvalidStatus

    with pytest.raises(InvalidStatus):
        with connect(server.url, subprotocols=["mrs-robot-link.v0"]):
            pass
    assert server.job is None and _positions(server) == before and server.stops == []
    with _client(server, "watcher") as c:                    # alive
        assert c.status()["job"] is None


def _fuzz_messages(rng: random.Random, n: int, job: dict):
    """Malformed messages: random bytes and text, JSON of the wrong shape, and valid messages
    with one field broken (never a whole valid job: the point is what invalid input does)."""
    kinds = ["keepalive", "job", "status", "auth", "estop-bad", "nope"]
    for i in range(n):
        r = rng.random()
        if r < 0.15:
            yield bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        elif r < 0.3:
            yield "".join(chr(rng.randrange(1, 0x2FFF)) for _ in range(rng.randrange(0, 80)))
        elif r < 0.4:
            yield json.dumps(rng.choice([[], 1, None, "job", {"v": 2, "type": "job"}, {"type": "job"}]))
        elif r < 0.45:
            yield "[" * rng.randrange(500, 5000)
        else:
            msg = {"v": 1, "type": rng.choice(kinds)}
            if msg["type"] == "job":
                msg.update(copy.deepcopy(job))
                broken = rng.choice(["path", "kind", "id", "robot", "extra", "script"])
                if broken == "path":
                    p = msg["path"]
                    p[rng.randrange(len(p))][rng.randrange(3)] = rng.choice(["x", None, float("nan"), 1e300, [1]])
                elif broken == "kind":
                    msg["kind"] = rng.choice(["PATH", 3, "", "drive"])
                elif broken == "id":
                    msg["id"] = rng.choice([None, 5, "x" * 100])
                elif broken == "robot":
                    msg["robot"] = rng.choice(["zz", "0" * 32, 7])
                elif broken == "extra":
                    msg[rng.choice(["cmd", "__proto__", "Path"])] = 1
                else:
                    msg["script"] = "SdoWrite 1 0x6040 0 u16 15"   # both a path and a script
            elif msg["type"] == "estop-bad":
                msg = {"v": 1, "type": "estop", "reason": rng.choice([5, None, [], "x" * 300])}
            else:
                msg[rng.choice(["seq", "x", "role", "v"])] = rng.choice([-1, "a", 1.5, None, {}, 2 ** 60])
            try:
                yield json.dumps(msg)
            except ValueError:
                yield json.dumps({k: v for k, v in msg.items() if k != "path"})


def test_a_thousand_fuzzed_messages_move_nothing(server, room_job):
    rng = random.Random(26)
    before = _positions(server)
    messages = list(_fuzz_messages(rng, 1000, room_job))
    # 100 before authenticating (each on its own connection), 900 from the authenticated controller
    from websockets.sync.client import connect

    for raw in messages[:100]:
        with connect(server.url, max_size=None, subprotocols=[P.SUBPROTOCOL]) as ws:
            json.loads(ws.recv(timeout=WAIT))
            ws.send(raw)
            reply = json.loads(ws.recv(timeout=WAIT))
            assert reply["type"] == "error"
    c = _client(server)
    try:
        errors = 0
        for i, raw in enumerate(messages[100:]):
            if i and i % 150 == 0:        # stay under the rate limit: a fresh connection now and then
                c.close()
                c = _client(server)
            assert c.send_raw(raw)
            reply = c.wait_for(("error", "accepted"), WAIT)
            assert reply is not None and reply["type"] == "error", (raw[:200], reply)
            errors += 1
        assert errors == 900
        assert server.job is None and _positions(server) == before
        assert all(d.state != cia402.OPERATION_ENABLED for d in server.sim)
        assert c.status()["job"] is None                  # alive, and still answering
    finally:
        c.close()


def test_a_second_controller_is_refused_and_watchers_may_watch(server):
    with _client(server) as first:
        with pytest.raises(LinkError) as e:
            _client(server)
        assert e.value.code == "controller-busy"
        with _client(server, "watcher") as w:
            assert w.status()["controller"] is True
        assert first.status()["controller"] is True
    with _client(server) as again:           # the first left: the next may control
        assert again.welcome["role"] == "controller"


def test_invalid_jobs_are_refused(server, room, room_job):
    with _client(server) as c:
        bad = copy.deepcopy(room_job)
        bad["robot"] = "0" * 32
        assert run_job(c, bad)["outcome"] == "refused"
        # a path through a block
        blk = room.world.blocks[0].points
        cx = sum(x for x, _ in blk) / len(blk)
        cy = sum(y for _, y in blk) / len(blk)
        through = {**room_job, "path": [room_job["path"][0], [cx, cy, 0.0], room_job["path"][-1]]}
        r = run_job(c, through)
        assert r["outcome"] == "refused" and "not valid" in r["message"]
        r = run_job(c, script_job("Open virtual:robot\nFrobnicate 1\n", "bad.cos"))
        assert r["outcome"] == "refused" and "line 2" in r["message"]
    assert server.stops == [] and all(d.state != cia402.OPERATION_ENABLED for d in server.sim)


def test_tls(room, tmp_path, wait_until):
    import shutil
    import ssl

    openssl = shutil.which("openssl")
    assert openssl, "openssl is needed to make a test certificate"
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run([openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "1", "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1"],
                   check=True, capture_output=True)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.load_cert_chain(cert, key)
    s = _serve(room, ssl_context=ctx)
    try:
        assert s.url.startswith("wss://")
        with _client(s, "watcher", cafile=str(cert)) as c:
            assert c.status()["job"] is None
        with pytest.raises(LinkError):               # a certificate nobody vouches for
            _client(s, "watcher")
    finally:
        s.close()


def test_sigterm_of_the_server_stops_the_drives(tmp_path, wait_until):
    token = tmp_path / "token"
    token.write_bytes(TOKEN)
    token.chmod(0o600)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "core.cli", "robot", "serve", str(ROOT / "projects" / "room.mrp"),
                             "--simulate-drives", "1,2,3", "--listen", "127.0.0.1:0", "--token-file", str(token),
                             "--time-scale", "5", "--keepalive-timeout", "10"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "serving" in line, proc.stderr.read()
        url = line.rsplit(" ", 1)[1].strip()
        room = read_project(ROOT / "projects" / "room.mrp")
        ctl = RobotClient(url, TOKEN)
        ctl.connect()
        watcher = RobotClient(url, TOKEN, "watcher")
        watcher.connect()
        ctl.send("job", **path_job(room))
        moving = lambda: watcher.telemetry and any(d["velocity"] for d in watcher.telemetry["drives"])  # noqa: E731
        assert wait_until(moving, WAIT)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(WAIT) == 0
        # the last telemetry the control unit sent before it exited: every drive stopped
        assert wait_until(lambda: watcher.closed.is_set(), WAIT)
        last = watcher.telemetry["drives"]
        assert all(d["velocity"] == 0 and d["state"] != cia402.OPERATION_ENABLED for d in last), last
        err = proc.stderr.read()
        assert "quick stop sent to drives [1, 2, 3]" in err and "SIGTERM" in err
        ctl.close()
        watcher.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_no_telemetry_frame_made_before_the_close_arrives_after_its_last_one(room, wait_until):
    """close() sends a last telemetry frame once the drives stand; a frame the telemetry thread
    made before (and was preempted before sending, as on a loaded machine) must not arrive after
    it: the watchers' last frame is the one that shows the drives stopped."""
    import threading

    s = _serve(room, telemetry_period=0.02)
    seqs = []
    w = RobotClient(s.url, TOKEN, "watcher",
                    on_message=lambda m: seqs.append(m["seq"]) if m["type"] == "telemetry" else None)
    w.connect()
    try:
        assert wait_until(lambda: len(seqs) >= 3, WAIT)
        make, send = s.telemetry, s.broadcast
        held, release, stale_sent = threading.Event(), threading.Event(), threading.Event()

        def telemetry():
            frame = make()
            if threading.current_thread().name == "robot-telemetry" and not held.is_set():
                held.set()
                release.wait(5.0)      # made, not yet sent (the lock now holds close() back meanwhile)
            return frame

        def broadcast(text, droppable=False):
            send(text, droppable)
            if droppable and held.is_set():
                stale_sent.set()
            elif not droppable and '"type":"telemetry"' in text:   # close()'s last frame
                release.set()
                stale_sent.wait(WAIT)  # the held frame goes out now, if it still can

        s.telemetry, s.broadcast = telemetry, broadcast
        assert held.wait(WAIT)
        s.close()
        assert wait_until(lambda: w.closed.is_set(), WAIT)
        assert len(seqs) >= 4 and seqs == sorted(seqs), (seqs[-5:], w.close_reason, s.telemetry_seq, stale_sent.is_set())
    finally:
        w.close()
        s.close()


def test_the_sensing_loop_as_a_job_streams_scans(wait_until):
    from core.robot.client import drive_job

    project = read_project(ROOT / "projects" / "corridor-detour.mrp")
    s = _serve(project, time_scale=50.0)
    scans = []
    try:
        c = RobotClient(s.url, TOKEN, on_message=lambda m: scans.append(m) if m["type"] == "scan" else None)
        c.connect()
        result = run_job(c, drive_job(project, seed=1))
        assert result["outcome"] == "reached", result
        assert scans and all(len(m["ranges"]) == len(m["angles"]) > 0 for m in scans)
        goal = project.robot.goal
        assert abs(result["final_pose"]["x"] - goal.x) < 0.02 and abs(result["final_pose"]["y"] - goal.y) < 0.02
        # an E-stop aborts the loop
        c.send("job", **drive_job(project, seed=2))
        assert wait_until(lambda: s.job.state == "running" and len(scans) > 5, WAIT)
        c.estop()
        assert c.wait_for("done", WAIT)["outcome"] == "stopped"
        c.close()
        # a control unit on real drives refuses it (here: checked before anything runs)
        s.simulate = None
        with _client(s) as c2:
            r = run_job(c2, drive_job(project))
        assert r["outcome"] == "refused" and "simulated drives only" in r["message"]
    finally:
        s.close()
