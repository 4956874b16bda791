"""The robot link's latencies, idle and with both cores busy, side by side in one run
(``docs/robot.md``):

- telemetry latency: from the control unit stamping a telemetry message to a watcher (its own
  process) having it (one machine, one clock), p50 / p95 over 6 s of a running job;
- stop latency after link loss, over ``--trials`` trials each (p50 / p95 / max): ``mrs robot
  send`` (its own process) runs the room's path on the simulated drives, the client is cut off,
  and the time is taken until every drive has left *Operation enabled* (the quick stop took
  effect).  Two ways to lose the link: *closed* (SIGKILL: the kernel closes the client's socket,
  the control unit sees it at once) and *silent* (SIGSTOP: the socket stays open and nothing
  more comes, as when a radio link drops: the control unit stops after the keep-alive time-out,
  150 ms; the time counts from the signal, up to one keep-alive period after the last one).

The busy machine: two busy-loop processes started here, bounded by a time limit.

    PYTHONPATH=. .venv/bin/python bench/bench_robot_link.py [--trials 20] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from canopen import cia402  # noqa: E402
from core.robot.client import RobotClient, path_job  # noqa: E402
from core.robot.server import RobotServer  # noqa: E402
from core.world.project import read_project  # noqa: E402

TOKEN = b"bench-robot-link-token-0123456789"


def pct(values, p):
    v = sorted(values)
    if not v:
        return float("nan")
    k = min(len(v) - 1, max(0, int(round(p / 100 * (len(v) - 1)))))
    return v[k]


def summary(values):
    return {"n": len(values), "p50_ms": round(pct(values, 50) * 1000, 1), "p95_ms": round(pct(values, 95) * 1000, 1),
            "max_ms": round(max(values) * 1000, 1) if values else None}


def busy(seconds: float):
    code = f"import time\nend = time.time() + {seconds}\nwhile time.time() < end: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]


def _client_cmd(*args):
    return [sys.executable, os.path.abspath(__file__), *args]


def watch(url: str, token_file: str, seconds: float) -> None:
    """(A separate process, as a real client is) print the telemetry latencies as JSON."""
    from core.robot import protocol as P

    lat = []
    c = RobotClient(url, P.read_token(token_file), "watcher",
                    on_message=lambda m: lat.append(time.time() - m["t"]) if m.get("type") == "telemetry" else None)
    c.connect()
    time.sleep(seconds)
    c.close()
    print(json.dumps(lat))


def telemetry_latency(server, token_file: str, script_job: dict, seconds: float = 6.0):
    p = subprocess.Popen(_client_cmd("--watch", server.url, "--token-file", token_file, "--seconds", str(seconds)),
                         stdout=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": ROOT})
    time.sleep(1.0)
    ctl = RobotClient(server.url, TOKEN)
    ctl.connect()
    ctl.send("job", **script_job)
    out, _ = p.communicate(timeout=seconds + 120)
    ctl.estop("bench")
    ctl.wait_for("done", 30)
    ctl.close()
    return json.loads(out)


def _quick_stopped(server) -> bool:
    return all(d.state != cia402.OPERATION_ENABLED for d in server.sim)


def stop_trial(server, token_file: str, script_file: str, how: str, limit: float = 60.0):
    """One trial: ``mrs robot send`` (its own process) runs the job; once the drives move the
    client is killed (*closed*: SIGKILL, the kernel closes its socket) or frozen (*silent*:
    SIGSTOP, the socket stays open and nothing more comes).  Seconds from the signal until every
    drive is quick-stopped; None when the job stopped before (a spurious stop)."""
    import signal

    n_stops = len(server.stops)
    p = subprocess.Popen([sys.executable, "-m", "core.cli", "robot", "send", script_file, "--to", server.url,
                          "--token-file", token_file, "--json"], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": ROOT})
    try:
        end = time.monotonic() + limit
        while time.monotonic() < end and not any(d.velocity != 0 for d in server.sim):
            if p.poll() is not None or len(server.stops) != n_stops:
                return None
            time.sleep(0.002)
        time.sleep(0.2)
        if len(server.stops) != n_stops or _quick_stopped(server) or p.poll() is not None:
            return None
        t0 = time.monotonic()
        p.send_signal(signal.SIGKILL if how == "closed" else signal.SIGSTOP)
        while time.monotonic() < end and not _quick_stopped(server):
            time.sleep(0.0005)
        dt = time.monotonic() - t0
        import logging

        logging.getLogger("mrs.robot").info("TRIAL %s %.4f %s", how, dt, [d.state for d in server.sim])
        return dt
    finally:
        p.kill()
        p.wait()
        job_ = server.job
        while job_ is not None and not job_.done.wait(0.05):
            pass


def run(trials: int, out_json: str | None):
    import tempfile

    from core.drive.drives import export_script
    from core.robot import protocol as P
    from core.robot.client import script_job

    room = read_project(os.path.join(ROOT, "projects", "room.mrp"))
    path = P.path_from_json(path_job(room, seed=1)["path"])
    tmp = tempfile.mkdtemp(prefix="mrs-bench-robot-")
    token_file = os.path.join(tmp, "token")
    with open(token_file, "wb") as f:
        f.write(TOKEN)
    os.chmod(token_file, 0o600)
    script_file = os.path.join(tmp, "room.cos")
    text = export_script(room, path, time_scale=2.0)
    with open(script_file, "w") as f:
        f.write(text)
    job = script_job(text, "room.cos")
    server = RobotServer(room, simulate=[1, 2, 3], token=TOKEN).start()
    results = {}
    try:
        for cond in ("idle", "busy"):
            procs = busy(600) if cond == "busy" else []
            try:
                time.sleep(0.5)
                res = {"telemetry": summary(telemetry_latency(server, token_file, job))}
                for how in ("closed", "silent"):
                    times, spurious = [], 0
                    while len(times) < trials and spurious < trials:
                        dt = stop_trial(server, token_file, script_file, how)
                        if dt is None:
                            spurious += 1
                        else:
                            times.append(dt)
                    res[f"stop_{how}"] = {**summary(times), "spurious_stops": spurious}
                results[cond] = res
            finally:
                for p in procs:
                    p.kill()
                    p.wait()
            print(cond, json.dumps(results[cond]), flush=True)
    finally:
        server.close()
    ratios = {k: round(results["busy"][k]["p95_ms"] / results["idle"][k]["p95_ms"], 2)
              for k in results["idle"] if results["idle"][k]["p95_ms"]}
    results["busy_over_idle_p95"] = ratios
    print("busy/idle p95:", json.dumps(ratios))
    if out_json:
        with open(out_json, "w") as f:
            json.dump(results, f, indent=1)
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--json", default=None)
    ap.add_argument("--log", default=None, help="write the control unit's log to this file")
    ap.add_argument("--watch", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--token-file", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, default=6.0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.watch:
        return watch(a.watch, a.token_file, a.seconds)
    if a.log:
        import logging

        logging.basicConfig(level=logging.INFO, filename=a.log, format="%(relativeCreated)d %(threadName)s %(message)s")
    run(a.trials, a.json)


if __name__ == "__main__":
    main()
