"""Run the daemon against the built-in vehicle over loopback, as two real processes.

Used by `make demo`, the loopback tests and bench/bench_daemon.py. Every process started here
is stopped (SIGTERM, then SIGKILL) when the context exits, whatever happened.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

PYTHON = sys.executable

# A short version of the paper's two-obstacle map: 3 m up, so the climb takes seconds
# (the loopback tests and the daemon benchmark fly it).
LOW_MISSION = """\
name: paper-2d-two-low
frame: enu
altitude_m: 3
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [25, 45], heading_deg: 0}
obstacles:
  - {center_m: [20, 27], radius_m: 5}
  - {center_m: [10, 25], radius_m: 4}
"""


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """An unused loopback port (UDP by default; SOCK_STREAM for TCP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sitl_args(
    autopilot: str, port: int, truth: str | Path | None = None, extra: Sequence[str] = ()
) -> list[str]:
    """genex-sitl command line: PX4 sends to udp `port`, ArduPilot serves tcp `port`."""
    args = [PYTHON, "-m", "genex_sitl.cli", "--autopilot", autopilot, "--quiet"]
    if autopilot == "px4":
        args += ["--connect", f"udpout:127.0.0.1:{port}", "--local-port", "0"]
    else:
        args += ["--listen", f"tcpin:127.0.0.1:{port}"]
    if truth is not None:
        args += ["--truth", str(truth)]
    return args + list(extra)


def daemon_url(autopilot: str, port: int) -> str:
    return f"udpin:127.0.0.1:{port}" if autopilot == "px4" else f"tcp:127.0.0.1:{port}"


def daemon_args(
    mission: str | Path, url: str, *, engage: str = "auto", extra: Sequence[str] = ()
) -> list[str]:
    return [
        PYTHON,
        "-m",
        "genex_companion",
        "run",
        "--mission",
        str(mission),
        "--connect",
        url,
        "--engage",
        engage,
        *extra,
    ]


@dataclass
class Procs:
    """Processes started together; `stop_all()` ends every one of them."""

    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(
        self,
        name: str,
        args: Sequence[str],
        stdout=None,
        stderr=None,
        cwd: str | Path | None = None,
    ) -> subprocess.Popen:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        p = subprocess.Popen(list(args), stdout=stdout, stderr=stderr, cwd=cwd, env=env)
        self.procs[name] = p
        return p

    def stop(self, name: str, timeout_s: float = 5.0) -> int | None:
        p = self.procs.get(name)
        if p is None:
            return None
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        return p.returncode

    def stop_all(self) -> None:
        for name in list(self.procs):
            self.stop(name)

    def __enter__(self) -> Procs:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def wait_for(predicate, timeout_s: float, period_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return bool(predicate())
