"""Run `genex-companion` with thread-CPU accumulators around the daemon's per-tick path.

Usage (bench_daemon.py --breakdown starts it): python bench/daemon_breakdown.py OUT.json ARGS...
where ARGS are `genex-companion`'s. While the vehicle is commanded (take-off to braking) it
sums the thread CPU time and the calls of the event loop's passes, the selector wait, the
socket reader, the codec, the core and the tick, and writes them to OUT.json at exit:
per function calls per second, microseconds per call and microseconds per 50 Hz tick. The
accumulators nest (a caller's time includes its callees') and cost ~1 us per call themselves.
"""

from __future__ import annotations

import asyncio
import atexit
import gc
import json
import selectors
import sys
import time
from collections import defaultdict
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from genex_companion.mavlink import codec, transport
from genex_companion.runtime import companion, control, daemon, telemetry

_acc: dict[str, list] = defaultdict(lambda: [0, 0.0])
_window: dict[str, object] = {}


def _wrap(owner, name: str, label: str) -> None:
    inner = getattr(owner, name)
    clock = time.thread_time

    def timed(*args, **kwargs):
        t0 = clock()
        try:
            return inner(*args, **kwargs)
        finally:
            entry = _acc[label]
            entry[0] += 1
            entry[1] += clock() - t0

    setattr(owner, name, timed)


# Indented as they nest with tick.receive: tick (the default); with tick.receive: arrival the
# receive rows run under the UDP reader callback instead.
TIMED = [
    (asyncio.base_events.BaseEventLoop, "_run_once", "event loop pass (all below)"),
    (selectors.EpollSelector, "select", "  selector wait (epoll_wait, the wake-up)"),
    (transport._Udp, "_readable", "  UDP reader callback (tick.receive: arrival)"),
    (daemon.Daemon, "_timer_fired", "  timerfd tick callback"),
    (daemon.Daemon, "_sleep_until", "  sleep-scheme wait (its CPU)"),
    (daemon.Daemon, "_tick", "    daemon tick"),
    (daemon.Daemon, "_drain", "      drain of the link (tick.receive: tick)"),
    (transport._Udp, "poll", "        UDP poll (recvmsg, every datagram queued)"),
    (daemon.Daemon, "_receive", "          daemon receive (per datagram)"),
    (codec.MavCodec, "decode", "            codec decode"),
    (companion.Companion, "handle", "            core handle"),
    (telemetry.TelemetryFilter, "offer", "              telemetry filter"),
    (control.FlightController, "step", "              FlightController.step"),
    (companion.Companion, "_send_setpoint", "              setpoint message + encode"),
    (transport.Link, "send", "            link send (sendto)"),
    (companion.Companion, "tick", "      core tick"),
]


def _snapshot() -> tuple[float, float, dict]:
    return time.process_time(), time.monotonic(), {k: list(v) for k, v in _acc.items()}


_GC_LABEL = "  garbage collections (inside the rows above)"


def _gc_timer(phase: str, info: dict) -> None:
    if phase == "start":
        _window["gc_t0"] = time.thread_time()
    elif "gc_t0" in _window:
        entry = _acc[_GC_LABEL]
        entry[0] += 1
        entry[1] += time.thread_time() - _window.pop("gc_t0")


def _install() -> None:
    for owner, name, label in TIMED:
        _wrap(owner, name, label)
    gc.callbacks.append(_gc_timer)
    entered = daemon.Daemon._entered

    def watch(self, o):
        entered(self, o)
        target = o.transition.target.value
        if target == "taking_off" and "start" not in _window:
            _window["start"] = _snapshot()
        elif target in ("braking", "aborted", "stopped") and "end" not in _window:
            _window["end"] = _snapshot()

    daemon.Daemon._entered = watch


def _report(path: Path, rate_hz: float) -> None:
    if "start" not in _window or "end" not in _window:
        return
    (cpu0, wall0, acc0), (cpu1, wall1, acc1) = _window["start"], _window["end"]
    wall = wall1 - wall0
    ticks = wall * rate_hz
    rows = {}
    for label in [t[2] for t in TIMED] + [_GC_LABEL]:
        n1, s1 = acc1.get(label, [0, 0.0])
        n0, s0 = acc0.get(label, [0, 0.0])
        if n1 > n0:
            rows[label.strip()] = {
                "per_s": round((n1 - n0) / wall, 1),
                "us_per_call": round((s1 - s0) / (n1 - n0) * 1e6, 1),
                "us_per_tick": round((s1 - s0) / ticks * 1e6, 1),
                "depth": (len(label) - len(label.lstrip())) // 2,
            }
    out = {
        "window_s": round(wall, 2),
        "process_cpu_percent": round(100.0 * (cpu1 - cpu0) / wall, 2),
        "process_cpu_us_per_tick": round((cpu1 - cpu0) / ticks * 1e6, 1),
        "rows": rows,
    }
    path.write_text(json.dumps(out, indent=1) + "\n")


def main() -> int:
    out, args = Path(sys.argv[1]), sys.argv[2:]
    rate = float(args[args.index("--rate-hz") + 1]) if "--rate-hz" in args else 50.0
    _install()
    atexit.register(_report, out, rate)
    from genex_companion.cli import main as cli_main

    return cli_main(args)


if __name__ == "__main__":
    sys.exit(main())
