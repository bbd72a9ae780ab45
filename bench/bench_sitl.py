"""Measure the built-in vehicle: COMMAND_ACK round trip over loopback UDP, CPU, replay speed.

python -m bench.bench_sitl            # prints one line per measurement (docs/benchmarks.md)
"""

from __future__ import annotations

import os
import resource
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle

ROOT = Path(__file__).resolve().parents[1]


def ack_round_trip(n: int = 200) -> tuple[float, float, float]:
    """Median, p95 and max (ms) of REQUEST_MESSAGE -> COMMAND_ACK against the real process."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "genex_sitl.cli", "--autopilot", "px4", "--quiet",
         "--connect", f"udpout:127.0.0.1:{port}", "--local-port", "0"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    codec = MavCodec(255, 190)
    times: list[float] = []
    try:
        sock.settimeout(10.0)
        _, peer = sock.recvfrom(65536)  # the vehicle's first datagram tells us its port
        sock.settimeout(1.0)
        for _ in range(n):
            msg = codec.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)
            t0 = time.perf_counter()
            sock.sendto(codec.encode(msg), peer)
            while True:
                data = sock.recv(65536)
                if any(m.get_type() == "COMMAND_ACK" for m in codec.decode(data)):
                    times.append((time.perf_counter() - t0) * 1000.0)
                    break
            time.sleep(0.01)
    finally:
        proc.terminate()
        proc.wait(5.0)
        sock.close()
    times.sort()
    return statistics.median(times), times[int(0.95 * len(times))], times[-1]


def cpu_per_second(seconds: float = 10.0) -> float:
    """CPU seconds per wall second of a PX4-flavored vehicle with its default streams."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(
        [sys.executable, "-m", "genex_sitl.cli", "--autopilot", "px4", "--quiet", "--duration",
         str(seconds), "--connect", "udpout:127.0.0.1:9", "--local-port", "0"],
        cwd=ROOT, check=True,
    )  # fmt: skip
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu / seconds


def sim_speed(sim_seconds: float = 120.0) -> float:
    """Simulated seconds per wall second of the pure vehicle (hovering, 200 Hz physics)."""
    v = Vehicle(Autopilot.PX4, VehicleConfig(), now_s=0.0)
    v.add_link(0)
    t0 = time.perf_counter()
    t = 0.0
    while t < sim_seconds:
        t += 0.01
        v.tick(t)
    return sim_seconds / (time.perf_counter() - t0)


def main() -> int:
    med, p95, worst = ack_round_trip()
    print(f"ACK round trip over loopback UDP (200 x REQUEST_MESSAGE): median {med:.2f} ms, "
          f"p95 {p95:.2f} ms, max {worst:.2f} ms")  # fmt: skip
    print(
        f"CPU of a PX4-flavored vehicle, default streams, 10 s: {cpu_per_second():.1%} of one core"
    )
    print(f"Pure vehicle speed (hover, 200 Hz physics, all streams built): "
          f"{sim_speed():.0f}x real time")  # fmt: skip
    print(f"(machine: {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
