"""Loopback test harness: the daemon and the built-in vehicle as real processes on free ports,
a UDP relay between them that can drop or forge telemetry, and a second MAVLink client (a GCS).
"""

from __future__ import annotations

import contextlib
import json
import math
import select
import socket
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from genex_companion import flightlog
from genex_companion.mavlink.codec import MavCodec
from tools.loopback import (
    Procs,
    daemon_args,
    daemon_url,
    free_port,
    sitl_args,
    wait_for,
)

MSG_LOCAL_POSITION_NED = 32



def read_log(path: Path) -> list[dict]:
    """The daemon's JSON log lines so far (non-JSON lines skipped)."""
    out = []
    try:
        text = path.read_text()
    except OSError:
        return out
    for line in text.splitlines():
        with contextlib.suppress(ValueError):
            rec = json.loads(line)
            if isinstance(rec, dict):
                out.append(rec)
    return out


def states(path: Path) -> list[str]:
    return [r["target"] for r in read_log(path) if r.get("event") == "state"]


class Relay(threading.Thread):
    """UDP relay vehicle <-> daemon. `drop_position` drops LOCAL_POSITION_NED towards the
    daemon; `inject(bytes)` sends forged datagrams to the daemon. Runs in the test process."""

    def __init__(self, daemon_port: int) -> None:
        super().__init__(daemon=True)
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        self.port = self.vehicle_side.getsockname()[1]  # the vehicle sends here
        self.daemon_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.daemon_side.bind(("127.0.0.1", 0))
        self.daemon_addr = ("127.0.0.1", daemon_port)
        self.vehicle_addr: tuple | None = None
        self.drop_position = False
        self.dropped = 0
        self.last_position: bytes | None = None
        self.daemon_heard = threading.Event()  # a datagram came from the daemon: it is up
        self._halt = threading.Event()
        self._lock = threading.Lock()

    def run(self) -> None:
        socks = [self.vehicle_side, self.daemon_side]
        while not self._halt.is_set():
            ready, _, _ = select.select(socks, [], [], 0.05)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.vehicle_side:
                    self.vehicle_addr = addr
                    if _msgid(data) == MSG_LOCAL_POSITION_NED:
                        self.last_position = data
                        if self.drop_position:
                            self.dropped += 1
                            continue
                    self._to_daemon(data)
                else:
                    self.daemon_heard.set()
                    if self.vehicle_addr is not None:
                        with contextlib.suppress(OSError):
                            self.vehicle_side.sendto(data, self.vehicle_addr)

    def _to_daemon(self, data: bytes) -> None:
        with self._lock, contextlib.suppress(OSError):
            self.daemon_side.sendto(data, self.daemon_addr)

    def inject(self, data: bytes) -> None:
        self._to_daemon(data)

    def stop(self) -> None:
        self._halt.set()
        self.join(1.0)
        self.vehicle_side.close()
        self.daemon_side.close()


def _msgid(data: bytes) -> int | None:
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | (data[8] << 8) | (data[9] << 16)
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


class Gcs:
    """A second MAVLink client (sysid 255 / compid 190) on its own link to the vehicle."""

    def __init__(self, autopilot: str, port: int) -> None:
        self.codec = MavCodec(255, 190)
        self.rx = MavCodec(255, 190)
        self.autopilot = autopilot
        if autopilot == "px4":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
            self.addr = ("127.0.0.1", port)
        else:
            self.sock = socket.create_connection(("127.0.0.1", port), timeout=5)
            self.addr = None
        self.sock.setblocking(False)

    def send(self, msg) -> None:
        data = self.codec.encode(msg)
        if self.addr is not None:
            self.sock.sendto(data, self.addr)
        else:
            self.sock.sendall(data)

    def command(self, command: int, *params: float) -> int | None:
        """COMMAND_LONG to 1/1; the ACK result (None when none came within 2 s)."""
        fill = math.nan if self.autopilot == "px4" else 0.0
        p = tuple(params) + (fill,) * (7 - len(params))
        deadline = time.monotonic() + 2.0
        self.send(self.codec.command_long_encode(1, 1, command, 0, *p))
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.sock], [], [], 0.05)
            if not ready:
                continue
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                continue
            for m in self.rx.decode(data):
                if m.get_type() == "COMMAND_ACK" and m.command == command and \
                        m.target_system == 255:  # fmt: skip
                    return int(m.result)
        return None

    def close(self) -> None:
        self.sock.close()


@dataclass
class Flight:
    """One loopback flight's processes and files."""

    tmp: Path
    autopilot: str
    mission: Path
    procs: Procs = field(default_factory=Procs)
    port: int = 0
    gcs_port: int = 0
    relay: Relay | None = None
    extra_sitl: list[str] = field(default_factory=list)

    @property
    def truth(self) -> Path:
        return self.tmp / "truth.csv"

    @property
    def log(self) -> Path:
        return self.tmp / "daemon.log"

    @property
    def tlog(self) -> Path:
        return self.tmp / "daemon.tlog"

    @property
    def summary_path(self) -> Path:
        return self.tmp / "summary.json"

    def start_vehicle(self, relay: bool = False, gcs: bool = False, truth_name: str = "truth.csv"):
        kind = socket.SOCK_DGRAM if self.autopilot == "px4" else socket.SOCK_STREAM
        if not self.port:
            self.port = free_port(kind)
        target = self.port
        if relay and self.relay is None:
            self.relay = Relay(self.port)
            self.relay.start()
        if self.relay is not None:
            target = self.relay.port
        extra = list(self.extra_sitl)
        if gcs and self.autopilot == "px4":
            self.gcs_port = free_port()
            extra += ["--listen", f"udpin:127.0.0.1:{self.gcs_port}"]
        elif gcs:
            self.gcs_port = self.port  # a second TCP client on the same server
        slog = open(self.tmp / "sitl.log", "a")  # noqa: SIM115 - closed with the process
        self.procs.start("sitl", sitl_args(self.autopilot, target, self.tmp / truth_name, extra),
                         stdout=slog, stderr=subprocess.STDOUT)  # fmt: skip
        if self.autopilot == "ardupilot":
            wait_for(lambda: _tcp_open(self.port), 10.0)

    def start_daemon(self, engage: str = "auto", extra: tuple[str, ...] = ()):
        args = daemon_args(self.mission, daemon_url(self.autopilot, self.port), engage=engage,
                           extra=["--tlog", str(self.tlog), "--summary", str(self.summary_path),
                                  "--log-format", "json", *extra])  # fmt: skip
        out = open(self.log, "w")  # noqa: SIM115 - closed with the process
        return self.procs.start("daemon", args, stdout=out, stderr=subprocess.STDOUT)

    def wait_state(self, state: str, timeout_s: float) -> bool:
        return wait_for(lambda: state in states(self.log), timeout_s, 0.1)

    def wait_exit(self, timeout_s: float) -> int:
        return self.procs.procs["daemon"].wait(timeout_s)

    def summary(self) -> dict:
        return json.loads(self.summary_path.read_text())

    def truth_log(self) -> flightlog.FlightLog:
        return flightlog.read_truth_csv(self.truth)

    def close(self) -> None:
        self.procs.stop_all()
        if self.relay is not None:
            self.relay.stop()


def _tcp_open(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def tlog_messages(path: Path) -> list:
    """All messages of a tlog in order, each with ._timestamp."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    out = []
    while (m := conn.recv_match()) is not None:
        out.append(m)
    conn.close()
    return out
