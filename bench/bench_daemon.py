"""Daemon timing against the built-in vehicle over loopback (two real processes).

Run: .venv/bin/python bench/bench_daemon.py [--rates 50 200] [--autopilot px4] [--repeats 1]

Each run: `genex-sitl` (PX4 flavor, UDP) and `genex-companion run --engage auto` on the
paper-2d-two map at 3 m altitude, at the given tick rate (LOCAL_POSITION_NED requested at the
same rate; the built-in vehicle streams at most 100 Hz). The daemon measures while it commands
the vehicle (arming to complete) and reports in its --summary:
- tick jitter: |t_k - t_{k-1} - period| (period error) and t_k - deadline_k (lateness), p50/p99;
- latency: LOCAL_POSITION_NED datagram arrival -> SET_POSITION_TARGET_LOCAL_NED handed to the
  socket, p50/p99: with tick.receive: tick (the default) from the kernel's receive time to the
  setpoint of the tick that read it; with tick.receive: arrival from the datagram's callback
  (the setpoint is computed the moment the telemetry is read);
- CPU: thread CPU time of one tick's work, and the whole process's CPU time per tick while
  commanding (receive, compute, send, heartbeat, logs, the wait before each deadline).
Targets: p99 jitter < 1 ms and < 2 % of a core at 50 Hz (the p99 latency < 2 ms was set for
reading on arrival; drained at the tick, a sample waits up to a tick period by design).

`--breakdown`: the daemon runs under bench/daemon_breakdown.py, which sums the thread CPU of
each part of the per-tick path (event loop passes, the selector's wake-up, the socket reader,
decode, the core, the controller, encode, send, the tick) while commanding, and prints it.

`--floor`: what waking up costs a Python process on this machine, before any MAVLink: a child
process sends datagrams at the PX4-flavored vehicle's rate (~155/s) to (a) a bare blocking
recvfrom loop, (b) the daemon's event loop (its UDP link and a timerfd tick doing nothing) and
(c) the same loop with the link polled at each tick (tick.receive: tick: one wake-up per tick).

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
    rate_hz: float,
    autopilot: str,
    workdir: Path,
    config: str | None = None,
    prefix: str = "",
    breakdown: Path | None = None,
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
        args = daemon_args(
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
        )
        if breakdown is not None:  # python -m genex_companion run ... under the accumulators
            wrapper = str(Path(__file__).with_name("daemon_breakdown.py"))
            args = [args[0], wrapper, str(breakdown), *args[3:]]
        d = procs.start(
            "daemon", prefix.split() + args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        code = d.wait(180)
    s = json.loads(summary.read_text())
    s["exit"] = code
    return s


def _floor_sender(port: int, rate_hz: float, seconds: float) -> None:
    """Send `rate_hz` 60-byte datagrams per second to loopback `port` for `seconds`."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    for k in range(int(rate_hz * seconds)):
        delay = t0 + k / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        s.sendto(b"x" * 60, ("127.0.0.1", port))
    s.close()


def bench_floor(rate_hz: float = 155.0, tick_hz: float = 50.0, seconds: float = 10.0) -> dict:
    """What waking up costs a Python process here, before any MAVLink: a child sends datagrams
    at the rate the PX4-flavored vehicle sends the daemon (~155/s); the receiver is (a) a bare
    blocking recvfrom loop, (b) the daemon's event loop: the transport's UDP link and a
    timerfd tick at tick_hz that do nothing. Process CPU per datagram and % of a core."""
    import asyncio
    import multiprocessing
    import socket

    from genex_companion.mavlink.transport import open_link
    from genex_companion.runtime.timerfd import TimerFd
    from tools.loopback import free_port

    out = {}
    ctx = multiprocessing.get_context("fork")
    # (a) bare
    port = free_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", port))
    rx.settimeout(0.5)
    child = ctx.Process(target=_floor_sender, args=(port, rate_hz, seconds))
    child.start()
    n, cpu0, wall0 = 0, time.process_time(), time.monotonic()
    while True:
        try:
            rx.recvfrom(65536)
        except TimeoutError:
            break
        n += 1
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0 - 0.5
    child.join()
    rx.close()
    out["bare"] = {"datagrams": n, "us_per_datagram": round(cpu / max(n, 1) * 1e6, 1),
                   "percent": round(100 * cpu / wall, 2)}  # fmt: skip

    # (b) the daemon's loop: its UDP link and a timerfd tick, no work; (c) the same link
    # polled, drained at each tick (tick.receive: tick)
    async def loop_floor(polled: bool) -> dict:
        loop = asyncio.get_running_loop()
        got = [0]
        link = await open_link(
            "udpin:127.0.0.1:0", lambda d, s: got.__setitem__(0, got[0] + 1), polled=polled
        )
        timer = TimerFd(loop)
        period = 1.0 / tick_hz
        ticks = [0, time.monotonic() + period]

        def fired(t: TimerFd) -> None:
            ticks[0] += 1
            ticks[1] += period
            t.arm(ticks[1])
            if polled:
                link.poll()

        child = ctx.Process(target=_floor_sender, args=(link.local_port, rate_hz, seconds))
        child.start()
        timer.start(ticks[1], fired)
        cpu0, wall0 = time.process_time(), time.monotonic()
        await asyncio.sleep(seconds)
        cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
        timer.close()
        link.close()
        child.join()
        wakes = ticks[0] if polled else got[0] + ticks[0]
        return {"datagrams": got[0], "ticks": ticks[0],
                "us_per_wakeup": round(cpu / max(wakes, 1) * 1e6, 1),
                "percent": round(100 * cpu / wall, 2)}  # fmt: skip

    out["event_loop"] = asyncio.run(loop_floor(False))
    out["event_loop_polled"] = asyncio.run(loop_floor(True))
    return out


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
    ap.add_argument(
        "--breakdown",
        action="store_true",
        help="run the daemon under bench/daemon_breakdown.py: thread CPU per part of the "
        "per-tick path (event loop, receive, codec, core, send, tick) while commanding",
    )
    ap.add_argument(
        "--floor",
        action="store_true",
        help="only the cost of waking up for the vehicle's datagram rate (no MAVLink)",
    )
    args = ap.parse_args(argv)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, {platform.system()} {platform.release()}, "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    if args.floor:
        f = bench_floor()
        b, e, q = f["bare"], f["event_loop"], f["event_loop_polled"]
        print(
            f"floor, bare recvfrom loop: {b['datagrams']} datagrams, {b['us_per_datagram']} us "
            f"of process CPU each, {b['percent']} % of a core"
        )
        print(
            f"floor, the daemon's event loop (UDP link + timerfd tick, no work): "
            f"{e['datagrams']} datagrams + {e['ticks']} ticks, {e['us_per_wakeup']} us each, "
            f"{e['percent']} % of a core"
        )
        print(
            f"floor, the same link polled at each tick (tick.receive: tick, no work): "
            f"{q['datagrams']} datagrams in {q['ticks']} ticks, {q['us_per_wakeup']} us per "
            f"tick, {q['percent']} % of a core"
        )
        if args.json:
            Path(args.json).write_text(json.dumps(f, indent=2) + "\n")
        return 0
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
            parts = Path(tmp) / f"breakdown-{int(rate)}.json" if args.breakdown else None
            s = run_once(rate, args.autopilot, Path(tmp), args.config, args.prefix, parts)
            if parts is not None and parts.exists():
                s["breakdown"] = json.loads(parts.read_text())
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
            if "breakdown" in s:
                b = s["breakdown"]
                print(
                    f"  breakdown (thread CPU, take-off to braking, {b['window_s']} s; "
                    f"process {b['process_cpu_us_per_tick']} us/tick, "
                    f"{b['process_cpu_percent']} % with the accumulators):"
                )
                for name, r in b["rows"].items():
                    print(
                        f"    {'  ' * r['depth']}{name:{58 - 2 * r['depth']}s} "
                        f"{r['per_s']:7.1f}/s {r['us_per_call']:7.1f} us/call "
                        f"{r['us_per_tick']:7.1f} us/tick"
                    )
            if rate == 50.0 and (
                pe.get("p99", 99) >= 1.0 or s["engaged_cpu_percent"] >= 2.0
            ):
                status = 1
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    print(
        "targets at 50 Hz (p99 jitter < 1 ms, < 2 % of a core):",
        "met" if status == 0 else "NOT met",
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
