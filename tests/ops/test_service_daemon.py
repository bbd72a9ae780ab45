"""The real daemon under a stand-in for systemd: READY, watchdog pings from the loop, a hung loop
goes silent, STOPPING on SIGTERM, and the Docker heartbeat file. Real processes, real sockets:
`genex-companion run` against `genex-sitl` over loopback UDP, notify socket owned by the test."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from genex_companion.runtime.sdnotify import check_health

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _receive(sock: socket.socket, seconds: float) -> list[tuple[float, str]]:
    got, end = [], time.monotonic() + seconds
    while (left := end - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            got.append((time.monotonic(), sock.recv(4096).decode()))
        except TimeoutError:
            break
    return got


def _drain(sock: socket.socket) -> None:
    sock.setblocking(False)
    try:
        while True:
            sock.recv(4096)
    except BlockingIOError:
        pass
    finally:
        sock.setblocking(True)


def _wait_stopped(pid: int, timeout_s: float = 5.0) -> None:
    """Until the kernel shows the process stopped (state T), so nothing more can leave it."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        with open(f"/proc/{pid}/stat") as f:
            if f.read().rsplit(")", 1)[1].split()[0] == "T":
                return
        time.sleep(0.01)
    raise AssertionError(f"process {pid} did not stop")


@pytest.mark.loopback
def test_daemon_speaks_the_notify_protocol_and_a_hang_goes_silent():
    # GIVEN systemd's side: a notify socket, WatchdogSec=1 (WATCHDOG_USEC), a heartbeat file
    directory = tempfile.mkdtemp(prefix="sdd-")
    notify_path, health = os.path.join(directory, "notify"), os.path.join(directory, "health")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(notify_path)
    port = _free_udp_port()
    env = {**os.environ, "NOTIFY_SOCKET": notify_path, "WATCHDOG_USEC": "1000000",
           "GENEX_HEALTH_FILE": health}  # fmt: skip
    env.pop("WATCHDOG_PID", None)
    daemon = subprocess.Popen(
        [BIN / "genex-companion", "run", "--mission", ROOT / "config/missions/paper-2d-two.yaml",
         "--connect", f"udpin:127.0.0.1:{port}", "--log-format", "json"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=directory,
    )  # fmt: skip
    sitl = subprocess.Popen(
        [BIN / "genex-sitl", "--autopilot", "px4", "--connect", f"udpout:127.0.0.1:{port}",
         "--local-port", "0", "--quiet", "--duration", "120"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=directory,
    )  # fmt: skip
    try:
        # WHEN the daemon connects to the vehicle and plans (engage operator: it then waits)
        early = []
        deadline = time.monotonic() + 60
        while not any(m == "READY=1" for _, m in early) and time.monotonic() < deadline:
            early += _receive(sock, 1.0)
        # THEN it reports READY once link, telemetry and plan are up, with a STATUS line ...
        assert any(m == "READY=1" for _, m in early), early
        assert any(m.startswith("STATUS=waiting_engage") for _, m in early)
        # ... and the loop keeps pinging the watchdog, rate-limited to one per half interval
        # (0.5 s by the daemon's clock): in 3 s at most 3 / 0.5 + 1 = 7 pings (not one per
        # 50 Hz tick), and at least 4 (the loop is alive); counts, not the receive times, so a
        # loaded machine delaying this test's reads cannot fail it
        steady = _receive(sock, 3.0)
        pings = [t for t, m in steady if m == "WATCHDOG=1"]
        assert 4 <= len(pings) <= 7, pings
        assert check_health(health, max_age_s=2.0)[0]

        # WHEN the process hangs (SIGSTOP: its loop cannot run)
        daemon.send_signal(signal.SIGSTOP)
        _wait_stopped(daemon.pid)
        _drain(sock)  # a ping sent before the stop took effect is not the hang's
        hung = _receive(sock, 2.5)
        # THEN nothing reaches systemd (it would kill and restart it) and the file goes stale
        assert hung == []
        assert not check_health(health, max_age_s=2.0)[0]

        # WHEN it runs again and systemd stops it (SIGTERM)
        daemon.send_signal(signal.SIGCONT)
        daemon.send_signal(signal.SIGTERM)
        assert daemon.wait(timeout=30) == 0
        final = _receive(sock, 1.0)
        # THEN it says STOPPING with the reason, and the heartbeat file is gone
        assert any(m.startswith("STOPPING=1\nSTATUS=SIGTERM received") for _, m in final), final
        assert not os.path.exists(health)
    finally:
        for proc in (daemon, sitl):
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.terminate()
                proc.wait(timeout=30)
        sock.close()
        os.unlink(notify_path)
