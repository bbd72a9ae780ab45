"""Memory of the built-in vehicle against many source addresses (hostile-link case: per-source
state must be bounded).

python -m bench.bench_sources [--sources 20000] [--python PYTHON] [--cwd DIR]

Starts `genex-sitl --autopilot px4` with a udpin GCS port and sends, from N distinct local UDP
ports, half a LOCAL_POSITION_NED frame each (the case that used to leave one parser per source
for ever); then the same with N/4 TCP clients of `genex-sitl --autopilot ardupilot`, each
connecting, sending half a frame and closing. Reads the process's VmRSS before and after.
`--python/--cwd` run another checkout's vehicle for a before/after comparison.
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

from genex_companion.mavlink.codec import MavCodec

ROOT = Path(__file__).resolve().parents[1]


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sources_rss(
    n: int, python: str = sys.executable, cwd: Path = ROOT, tcp: bool = False
) -> tuple[int, int, float]:
    """(RSS before, RSS after in KiB, seconds to send) for n distinct source ports."""
    port, sink = _free_udp_port(), _free_udp_port()
    links = (["--autopilot", "ardupilot", "--listen", f"tcpin:127.0.0.1:{port}"] if tcp else
             ["--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{sink}", "--local-port", "0",
              "--listen", f"udpin:127.0.0.1:{port}"])  # fmt: skip
    proc = subprocess.Popen(
        [python, "-m", "genex_sitl.cli", "--quiet", *links],
        cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        time.sleep(2.0)
        before = _rss_kib(proc.pid)
        codec = MavCodec(255, 190)
        half = codec.encode(codec.local_position_ned_encode(0, 1, 2, 3, 4, 5, 6))[:20]
        t0 = time.perf_counter()
        for k in range(n):
            if tcp:
                with socket.create_connection(("127.0.0.1", port)) as s:
                    s.sendall(half)
                    time.sleep(0.001)
            else:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                    s.bind(("127.0.0.1", 0))
                    s.sendto(half, ("127.0.0.1", port))
            if k % 500 == 0:
                time.sleep(0.01)  # let the vehicle keep up (the socket buffer is finite)
        sent_s = time.perf_counter() - t0
        time.sleep(2.0)
        after = _rss_kib(proc.pid)
    finally:
        proc.terminate()
        proc.wait(5.0)
    return before, after, sent_s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sources", type=int, default=20000)
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--cwd", type=Path, default=ROOT)
    args = ap.parse_args(argv)
    for tcp, n in ((False, args.sources), (True, args.sources // 4)):
        before, after, sent_s = sources_rss(n, args.python, args.cwd, tcp)
        print(
            f"vehicle RSS, {n} {'TCP clients' if tcp else 'UDP source ports'}: "
            f"{before / 1024:.1f} MiB before, {after / 1024:.1f} MiB after "
            f"(+{(after - before) / 1024:.1f} MiB, {(after - before) * 1024 / n:.0f} B/source); "
            f"sent in {sent_s:.1f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
