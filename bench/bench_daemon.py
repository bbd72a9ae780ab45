"""Daemon timing against the built-in vehicle over loopback (two real processes).

Run: .venv/bin/python bench/bench_daemon.py [--rates 50 200] [--autopilot px4] [--repeats 1]

Each run: `genex-sitl` (PX4 flavor, UDP) and `genex-companion run --engage auto` on the
paper-2d-two map at 3 m altitude, at the given tick rate (LOCAL_POSITION_NED requested at the
same rate; the built-in vehicle streams at most 100 Hz). The daemon measures while it commands
the vehicle (arming to complete) and reports in its --summary:
- tick jitter: |t_k - t_{k-1} - period| (period error) and t_k - deadline_k (lateness), p50/p99;
- latency: LOCAL_POSITION_NED datagram arrival -> SET_POSITION_TARGET_LOCAL_NED handed to the
  socket, p50/p99 (the setpoint is computed the moment fresh telemetry arrives);
- CPU: thread CPU time of one tick's work, and the whole process's CPU time per tick while
  commanding (receive, compute, send, heartbeat, logs, the wait before each deadline).
Targets: p99 jitter < 1 ms, p99 latency < 2 ms and < 2 % of a core at 50 Hz.

`--step`: instead, the per-tick cost of FlightController.step alone (the logic the daemon runs
for each LOCAL_POSITION_NED and the campaign for each of its 50 Hz ticks), in memory against
the built-in vehicle's PX4 model (tools/track_compare.fly, reference setpoints, take-off to
rest), on the shipped missions: thread CPU time of each call, so another process taking the
core does not count.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tools.loopback import (
    LOW_MISSION,
    Procs,
    daemon_args,
    daemon_url,
    free_port,
    sitl_args,
)


def run_once(
    rate_hz: float, autopilot: str, workdir: Path, config: str | None = None, prefix: str = ""
) -> dict:
    import socket

    mission = workdir / "mission.yaml"
    mission.write_text(LOW_MISSION)
    port = free_port(socket.SOCK_DGRAM if autopilot == "px4" else socket.SOCK_STREAM)
    summary = workdir / f"summary-{autopilot}-{int(rate_hz)}.json"
    with Procs() as procs:
        procs.start(
            "sitl", sitl_args(autopilot, port), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        time.sleep(0.3)
        d = procs.start(
            "daemon",
            prefix.split()
            + daemon_args(
                mission,
                daemon_url(autopilot, port),
                extra=[
                    "--rate-hz",
                    str(rate_hz),
                    "--summary",
                    str(summary),
                    "--log-format",
                    "json",
                    *(["--config", config] if config else []),
                ],
            ),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        code = d.wait(180)
    s = json.loads(summary.read_text())
    s["exit"] = code
    return s


STEP_MISSIONS = ("paper-2d-two.yaml", "paper-2d-five.yaml", "paper-3d-eight.yaml")


def bench_step(missions: tuple[str, ...] = STEP_MISSIONS) -> list[dict]:
    """FlightController.step's thread CPU per call [us] over whole in-memory flights."""
    from genex_companion.mavlink.autopilot import Autopilot
    from genex_companion.runtime import control
    from genex_companion.runtime.config import CompanionConfig
    from tools.track_compare import MISSIONS, fly, vehicle_config

    original = control.FlightController.step
    costs: list[int] = []

    def timed(self, phase, now_s, state):
        t0 = time.thread_time_ns()
        result = original(self, phase, now_s, state)
        costs.append(time.thread_time_ns() - t0)
        return result

    out = []
    control.FlightController.step = timed
    try:
        for name in missions:
            costs.clear()
            vcfg = vehicle_config(None, None, True)
            r = fly(MISSIONS / name, Autopilot.PX4, CompanionConfig(), vcfg)
            c = sorted(costs)
            out.append({
                "mission": name, "end": r["end"], "ticks": len(c),
                "mean_us": round(sum(c) / len(c) / 1e3, 1),
                "p50_us": round(c[len(c) // 2] / 1e3, 1),
                "p99_us": round(c[min(len(c) - 1, int(0.99 * len(c)))] / 1e3, 1),
            })  # fmt: skip
    finally:
        control.FlightController.step = original
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rates", type=float, nargs="+", default=[50.0, 200.0])
    ap.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--json", metavar="FILE", help="write all results as JSON")
    ap.add_argument("--config", metavar="FILE", help="daemon config (default: the shipped one)")
    ap.add_argument(
        "--prefix",
        default="",
        help="run the daemon under this command, e.g. "
        "'chrt -f 10' (real-time scheduling, needs CAP_SYS_NICE)",
    )
    ap.add_argument(
        "--step", action="store_true", help="only FlightController.step's cost per tick"
    )
    args = ap.parse_args(argv)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, {platform.system()} {platform.release()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    if args.step:
        rows = bench_step()
        for r in rows:
            print(
                f"FlightController.step {r['mission']:20s} ({r['end']}, {r['ticks']} ticks): "
                f"mean {r['mean_us']} us  p50 {r['p50_us']} us  p99 {r['p99_us']} us (thread CPU)"
            )
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
        return 0
    results = []
    status = 0
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates:
            s = run_once(rate, args.autopilot, Path(tmp), args.config, args.prefix)
            results.append({"rate_hz": rate, **s})
            pe, la, lat = s["tick_period_error_ms"], s["tick_lateness_ms"], s["latency_ms"]
            wake = s["tick_wake_late_ms"]
            cpu = s["tick_cpu_us"]
            under = f" under {args.prefix}" if args.prefix else ""
            print(
                f"{args.autopilot} {rate:5.0f} Hz{under}: exit {s['exit']} ({s['reason']}), "
                f"ticks {pe.get('n')}, missed {s['missed_deadlines']}, "
                f"tick timer {s.get('tick_timer', 'sleep')}"
            )
            print(
                f"  jitter (period error) p50 {pe.get('p50')} ms  p99 {pe.get('p99')} ms  "
                f"max {pe.get('max')} ms; lateness p50 {la.get('p50')} p99 {la.get('p99')} ms; "
                f"wake-up after the timer's target p50 {wake.get('p50')} p99 {wake.get('p99')} ms"
            )
            print(
                f"  latency LOCAL_POSITION_NED -> setpoint p50 {lat.get('p50')} ms  "
                f"p99 {lat.get('p99')} ms  max {lat.get('max')} ms (n {lat.get('n')})"
            )
            print(
                f"  CPU per tick: tick work p50 {cpu.get('p50')} us p99 {cpu.get('p99')} us; "
                f"whole process while commanding {s['engaged_cpu_per_tick_us']} us/tick "
                f"({s['engaged_cpu_percent']} % of a core)"
            )
            if rate == 50.0 and (pe.get("p99", 99) >= 1.0 or lat.get("p99", 99) >= 2.0):
                status = 1
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    print(
        "targets at 50 Hz (p99 jitter < 1 ms, p99 latency < 2 ms):",
        "met" if status == 0 else "NOT met",
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
