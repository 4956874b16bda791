"""The robot link's latencies, idle and with both cores busy, side by side in one run
(``docs/robot.md``):

- telemetry latency: from the control unit stamping a telemetry message to the client having
  it (one machine, one clock), p50 / p95 over every message of a job;
- stop latency after link loss, over ``--trials`` trials each (p50 / p95 / max): a job runs on
  the simulated drives, the link is cut, and the time is taken until every drive has left
  *Operation enabled* (the quick stop took effect).  Two ways to lose the link: *closed* (the
  client's socket is shut, as when its process dies: the control unit sees it at once) and
  *silent* (the client stops sending keep-alives, as when a radio link drops: the control unit
  stops after the keep-alive time-out, 150 ms), timed from the last keep-alive sent.

The busy machine: two busy-loop processes started here, bounded by a time limit.

    PYTHONPATH=. .venv/bin/python bench/bench_robot_link.py [--trials 20] [--json OUT.json]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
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


def telemetry_latency(server, job, seconds: float = 6.0):
    lat = []

    def on_message(msg):
        if msg.get("type") == "telemetry":
            lat.append(time.time() - msg["t"])

    c = RobotClient(server.url, TOKEN, "watcher", on_message=on_message)
    c.connect()
    ctl = RobotClient(server.url, TOKEN)
    ctl.connect()
    ctl.send("job", **job)
    time.sleep(seconds)
    ctl.estop("bench")
    time.sleep(0.3)
    ctl.close()
    c.close()
    return lat


def _quick_stopped(server) -> bool:
    return all(d.state != cia402.OPERATION_ENABLED for d in server.sim)


def stop_trial(server, job, how: str, limit: float = 30.0):
    """One trial: the job moves, the link is lost; seconds until every drive is quick-stopped
    (None: the job stopped before the link was cut, e.g. a spurious keep-alive loss)."""
    c = RobotClient(server.url, TOKEN)
    c.connect()
    n_stops = len(server.stops)
    c.send("job", **{**job, "id": f"{job['id']}-{time.monotonic_ns()}"})
    end = time.monotonic() + limit
    while time.monotonic() < end and not any(d.velocity != 0 for d in server.sim):
        try:
            refused = c.inbox.get_nowait()["type"] in ("error", "closed")
        except Exception:
            refused = False
        if refused or c.closed.is_set() or len(server.stops) != n_stops:   # refused or stopped before it moved
            c.close()
            return None
        time.sleep(0.002)
    time.sleep(0.2)
    if len(server.stops) != n_stops or _quick_stopped(server):
        c.close()
        return None
    if how == "closed":
        t0 = time.monotonic()
        try:
            c._ws.socket.shutdown(2)   # as when the client's process dies: the kernel closes the socket
        except OSError:                # the link was closed already (a spurious stop)
            c.close()
            return None
    else:
        c.keepalive_paused.set()
        time.sleep(0.06)               # the keep-alive loop may be inside its wait: note the last one sent
        t0 = c.last_keepalive
    while time.monotonic() < end and not _quick_stopped(server):
        time.sleep(0.0005)
    dt = time.monotonic() - t0
    import logging

    logging.getLogger("mrs.robot").info("TRIAL %s %.4f %s", how, dt, [d.state for d in server.sim])
    c.close()
    job_ = server.job
    while job_ is not None and not job_.done.wait(0.05):
        pass
    return dt


def run(trials: int, out_json: str | None):
    room = read_project(os.path.join(ROOT, "projects", "room.mrp"))
    job = path_job(room, seed=1)
    server = RobotServer(room, simulate=[1, 2, 3], token=TOKEN, time_scale=2.0).start()
    results = {}
    try:
        for cond in ("idle", "busy"):
            procs = busy(600) if cond == "busy" else []
            try:
                time.sleep(0.5)
                res = {"telemetry": summary(telemetry_latency(server, job))}
                for how in ("closed", "silent"):
                    times, spurious = [], 0
                    while len(times) < trials and spurious < trials:
                        dt = stop_trial(server, job, how)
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
    a = ap.parse_args()
    if a.log:
        import logging

        logging.basicConfig(level=logging.INFO, filename=a.log, format="%(relativeCreated)d %(threadName)s %(message)s")
    run(a.trials, a.json)


if __name__ == "__main__":
    main()
