"""CANopen scripts: compile speed, run speed through the CommandParser, path -> script export.

Reported: lines compiled per second (a 20 000-line script), script steps per second run against
one SimulatedDrive on python-can's virtual bus (SdoWrite/SdoRead, i.e. one SDO round trip each),
and the time to time-parametrise and export a long omnidirectional path.

    .venv/bin/python bench/bench_script.py
    .venv/bin/python bench/bench_script.py --json bench/results/script.json
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from canopen import CanOpenServer  # noqa: E402
from canopen.devices import SimulatedDrive  # noqa: E402
from canopen.script import CommandParser  # noqa: E402
from core.drive.drives import export_script, plan_drives  # noqa: E402
from core.world.model import Path, Pose  # noqa: E402
from core.world.project import read_project  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=20000, help="lines of the compile benchmark")
    ap.add_argument("--steps", type=int, default=2000, help="steps of the run benchmark")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    out = {"python": platform.python_version(), "machine": platform.machine()}

    block = ["SdoWrite 1 0x6040 0 u16 0x0F   // enable", "SdoRead 1 0x6041 0 u16 expect 0x0237",
             "# comment", "PdoWrite 1 1 0x1F 0x00", "Sync", "Sleep 0", "WaitState 1 operational 100",
             "Send 0x201 1 2 3 4"]
    text = "\n".join(block[i % len(block)] for i in range(args.lines))
    p = CommandParser(None)
    t = time.perf_counter()
    p.set_source(text)
    errors = p.compile()
    dt = time.perf_counter() - t
    assert not errors
    out["compile_lines_per_s"] = round(args.lines / dt)
    print(f"compile: {args.lines} lines in {dt * 1000:.1f} ms = {out['compile_lines_per_s']:,} lines/s")

    channel = f"bench-script-{os.getpid()}"
    drive = SimulatedDrive(1, "virtual", channel, time_mode="manual", heartbeat_ms=0)
    drive.start()
    server = CanOpenServer(sdo_timeout=2.0)
    try:
        steps = [f"Open virtual:{channel}"] + [
            "SdoWrite 1 0x607A 0 i32 1234" if i % 2 else "SdoRead 1 0x607A 0 i32" for i in range(args.steps)]
        p = CommandParser(server)
        p.set_source("\n".join(steps))
        p.compile()
        t = time.perf_counter()
        run = p.execute()
        dt = time.perf_counter() - t
        assert run.completed
        out["run_sdo_steps_per_s"] = round(args.steps / dt)
        print(f"run: {args.steps} SDO steps in {dt:.2f} s = {out['run_sdo_steps_per_s']:,} steps/s "
              f"({dt / args.steps * 1000:.2f} ms per step)")
    finally:
        server.close()
        drive.stop()

    project = read_project(os.path.join(ROOT, "projects", "maze.mrp"))
    r = project.robot
    configs = [r.start] + [Pose(1 + (i % 17), 1 + (i * 7 % 17), (i % 8) * 0.4) for i in range(1, 99)] + [r.goal]
    path = Path(configs)
    t = time.perf_counter()
    traj = plan_drives(r, path)
    t1 = time.perf_counter() - t
    t = time.perf_counter()
    script = export_script(project, path)
    t2 = time.perf_counter() - t
    out.update(export_configurations=len(configs), export_motions=len(traj.motions),
               plan_drives_ms=round(t1 * 1000, 1), export_script_ms=round(t2 * 1000, 1),
               export_lines=script.count("\n"))
    print(f"export: {len(configs)} configurations -> {len(traj.motions)} motions, plan_drives {t1 * 1000:.1f} ms, "
          f"export_script {t2 * 1000:.1f} ms ({out['export_lines']} lines)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
