"""Hostile link traffic against real processes on loopback: `genex-companion run` against
`genex-sitl` (and the vehicle alone for the replay case), judged by the vehicle's ground truth.

Junk is injected the way the cases were found: through the relay (so it arrives from the
autopilot's own address and port, the worst case for the parser), from a separate local
process on the daemon's udpin port, and between frames of the ArduPilot TCP stream. Every
process and thread is stopped in the fixtures' finally.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import socket
import subprocess
import threading
import time

import pytest

from genex_companion import flightlog
from genex_companion.mavlink.codec import MavCodec, signing_timestamp_now
from tests.runtime.harness import Flight, states
from tools.loopback import LOW_MISSION, Procs, free_port, sitl_args, wait_for

pytestmark = pytest.mark.loopback

KEY = bytes(range(1, 33))
FAR_FUTURE = 10 * 365 * 86400 * 100_000  # ten years, in signing timestamp units (10 us)


@pytest.fixture
def flight(tmp_path):
    made: list[Flight] = []

    def make(autopilot: str) -> Flight:
        (tmp_path / "mission.yaml").write_text(LOW_MISSION)
        f = Flight(tmp_path, autopilot, tmp_path / "mission.yaml")
        made.append(f)
        return f

    try:
        yield make
    finally:
        for f in made:
            f.close()


class Every(threading.Thread):
    """Calls `action()` every `period_s` until stopped (a junk injector); `count` is how many
    calls sent something (an action returns False when it had nothing to send)."""

    def __init__(self, period_s: float, action) -> None:
        super().__init__(daemon=True)
        self.period_s, self.action = period_s, action
        self.halt = threading.Event()
        self.count = 0

    def run(self) -> None:
        next_s = time.monotonic()
        while not self.halt.is_set():
            with contextlib.suppress(OSError):
                if self.action() is not False:
                    self.count += 1
            next_s += self.period_s
            self.halt.wait(max(0.0, next_s - time.monotonic()))

    def stop(self) -> None:
        self.halt.set()
        self.join(1.0)


def _completed(f: Flight) -> None:
    assert f.wait_exit(60) == 0, states(f.log)
    assert states(f.log)[-1] == "complete"
    assert f.summary()["reached"]


def test_six_junk_bytes_every_10_ms_and_half_frames_do_not_end_a_px4_flight(flight):
    # GIVEN a PX4 flight through a relay
    f = flight("px4")
    f.start_vehicle(relay=True)
    f.start_daemon()
    relay = f.relay
    assert relay is not None
    # (both sides up, before the flight: the daemon's socket is open, so every datagram from
    # now on reaches it)
    assert wait_for(lambda: relay.vehicle_addr is not None and relay.daemon_heard.is_set(), 30.0)
    # WHEN, from the vehicle's own address, six bytes (a truncated MAVLink 1 header) arrive
    # every 10 ms and half a LOCAL_POSITION_NED frame every 20 ms, for the whole flight
    v1_header = bytes([0xFE, 0x1C, 0x00, 0x01, 0x01, 0x20])
    junk = Every(0.010, lambda: relay.inject(v1_header))

    def half_position() -> bool:
        if not relay.last_position:
            return False
        relay.inject(relay.last_position[: len(relay.last_position) // 2])
        return True

    halves = Every(0.020, half_position)
    junk.start()
    halves.start()
    try:
        # THEN the flight completes (no link loss, no stale telemetry) ...
        _completed(f)
    finally:
        junk.stop()
        halves.stop()
    # ... and the junk was counted: one run per junk datagram (the last few were sent after
    # the daemon exited)
    codec = f.summary()["codec"]
    assert codec["rx_bad_data"] >= 0.8 * (junk.count + halves.count)
    assert f.summary()["telemetry_rejected"].get("stale", 0) == 0


class JunkTcpProxy(threading.Thread):
    """daemon <-> proxy <-> vehicle over TCP; towards the daemon a 10-byte bogus MAVLink 2
    header is put between two whole frames every `period_s`."""

    def __init__(self, vehicle_port: int, period_s: float = 0.02) -> None:
        super().__init__(daemon=True)
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.vehicle_port, self.period_s = vehicle_port, period_s
        self.halt = threading.Event()
        self.inserted = 0

    def run(self) -> None:
        self.server.settimeout(0.1)
        while not self.halt.is_set():
            try:
                daemon, _ = self.server.accept()
            except TimeoutError:
                continue
            vehicle = socket.create_connection(("127.0.0.1", self.vehicle_port))
            self._pump(daemon, vehicle)
            daemon.close()
            vehicle.close()

    def _pump(self, daemon: socket.socket, vehicle: socket.socket) -> None:
        pending = bytearray()
        next_s = time.monotonic()
        while not self.halt.is_set():
            ready, _, _ = select.select([daemon, vehicle], [], [], 0.05)
            for s in ready:
                data = s.recv(65536)
                if not data:
                    return
                if s is daemon:
                    vehicle.sendall(data)
                    continue
                pending += data
                out = bytearray()
                while len(pending) >= 3 and pending[0] == 0xFD:
                    n = 12 + pending[1] + (13 if pending[2] & 1 else 0)
                    if len(pending) < n:
                        break
                    out += pending[:n]
                    del pending[:n]
                    if time.monotonic() >= next_s:
                        # start byte, a random length, flags 0: a header the parser must try
                        out += bytes([0xFD, 0x80 | os.urandom(1)[0], 0]) + os.urandom(7)
                        self.inserted += 1
                        next_s += self.period_s
                daemon.sendall(out)

    def stop(self) -> None:
        self.halt.set()
        self.join(1.0)
        self.server.close()


def test_bogus_headers_between_tcp_frames_do_not_make_ardupilot_telemetry_stale(flight):
    # GIVEN an ArduPilot flight over TCP through a proxy that puts a 10-byte bogus v2 header
    # between frames every 20 ms
    f = flight("ardupilot")
    f.start_vehicle()
    proxy = JunkTcpProxy(f.port)
    proxy.start()
    f.port = proxy.port  # the daemon connects to the proxy
    try:
        f.start_daemon()
        # WHEN it flies  THEN it completes: the parser resynchronises after each header
        _completed(f)
    finally:
        proxy.stop()
    assert proxy.inserted > 100
    # (a header whose claimed end lands on a frame start counts as another dialect's frame)
    codec = f.summary()["codec"]
    assert codec["rx_bad_data"] + codec["rx_unknown_id"] >= 0.9 * proxy.inserted
    assert codec["rx_messages"] > 1000


def test_junk_from_another_port_gets_no_reply_and_the_vehicle_gets_the_hold(flight):
    # GIVEN a PX4 flight, and a local process sending one byte every 5 ms to the daemon's
    # udpin port from its own port (started before the vehicle speaks)
    f = flight("px4")
    f.port = free_port()
    d = f.start_daemon()
    injector = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    injector.bind(("127.0.0.1", 0))
    injector.setblocking(False)
    received: list[bytes] = []

    def poke() -> None:
        injector.sendto(b"\xfd", ("127.0.0.1", f.port))
        with contextlib.suppress(BlockingIOError):
            while True:
                received.append(injector.recv(65536))

    junk = Every(0.005, poke)
    junk.start()
    try:
        time.sleep(0.5)
        f.start_vehicle()
        assert f.wait_state("guiding", 40), states(f.log)
        # WHEN the daemon gets SIGTERM while guiding
        d.send_signal(signal.SIGTERM)
        assert f.wait_exit(10) == 0
    finally:
        junk.stop()
        injector.close()
    # THEN the vehicle got the hold (by its ground truth), and the injector got nothing
    assert wait_for(lambda: f.truth_log().mode[-1] == "AUTO.LOITER", 3.0)
    assert received == []
    # AND its datagrams after the autopilot was bound were seen and ignored
    assert f.summary()["link"]["rx_foreign"] > 100


def _signed_config(f: Flight) -> tuple[str, ...]:
    cfg = f.tmp / "signed.yaml"
    cfg.write_text(f"connection: {{signing_key_hex: {KEY.hex()}}}\n")
    return ("--config", str(cfg))


def test_a_forged_far_future_signed_frame_does_not_block_the_genuine_link(flight):
    # GIVEN a PX4 flight with MAVLink 2 signing on both sides, through a relay
    f = flight("px4")
    f.extra_sitl = ["--signing-key", KEY.hex()]
    f.start_vehicle(relay=True)
    f.start_daemon(extra=_signed_config(f))
    relay = f.relay
    assert relay is not None
    # (both sides up: the daemon answered the vehicle through the relay, so its socket is
    # open and every forged frame from now on reaches it)
    assert wait_for(lambda: relay.vehicle_addr is not None and relay.daemon_heard.is_set(), 30.0)
    # WHEN frames signed with a wrong key and stamped ten years ahead arrive, from the
    # autopilot's own address at the daemon (as the vehicle, system 1/1, link id 0) and at
    # the vehicle as the daemon (1/191, link id 0): once before the flight, then every 0.5 s
    as_vehicle = MavCodec(1, 1, signing_key=bytes(32))
    as_daemon = MavCodec(1, 191, signing_key=bytes(32))
    for c in (as_vehicle, as_daemon):
        c.mav.signing.timestamp = signing_timestamp_now() + FAR_FUTURE

    daemon = f.procs.procs["daemon"]

    def forge() -> bool:
        if daemon.poll() is not None:
            return False  # the daemon has exited: nothing sent now can be counted by it
        relay.inject(as_vehicle.encode(as_vehicle.heartbeat_encode(2, 12, 0x81, 0, 4)))
        relay.inject(
            as_vehicle.encode(as_vehicle.local_position_ned_encode(0, 0, 0, -3, 0, 0, 0))
        )
        if relay.vehicle_addr is not None:
            frame = as_daemon.encode(as_daemon.command_long_encode(1, 1, 400, 0, 0, 21196,
                                                                   0, 0, 0, 0, 0))  # fmt: skip
            relay.vehicle_side.sendto(frame, relay.vehicle_addr)
        return True

    forge()
    forger = Every(0.5, forge)
    forger.start()
    try:
        # THEN the flight completes: neither side stopped hearing the other
        _completed(f)
    finally:
        forger.stop()
    # (the forged force-disarm at the vehicle would have ended the flight had it been obeyed)
    # (minus the rounds sent while it was exiting)
    assert f.summary()["codec"]["rx_bad_signature"] >= 2 * (forger.count - 2)
    assert f.summary()["codec"]["rx_replayed"] == 0


class SignedGcs:
    """A GCS with the signing key on its own UDP port, talking to one vehicle port."""

    def __init__(self, port: int, codec: MavCodec) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addr = ("127.0.0.1", port)
        self.codec = codec
        self.rx = MavCodec(255, 190, signing_key=KEY, datagrams=True)

    def send_raw(self, frame: bytes) -> None:
        self.sock.sendto(frame, self.addr)

    def ack(self, command: int, timeout_s: float = 1.5) -> int | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for m in self.rx.decode(data):
                if m.get_type() == "COMMAND_ACK" and m.command == command:
                    return int(m.result)
        return None

    def wait_until_answered(self, timeout_s: float = 30.0) -> bool:
        """Ask REQUEST_AUTOPILOT_CAPABILITIES (a command nothing below sends) until the vehicle
        answers: its links are open, however long its start-up takes on a loaded machine."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.send_raw(self.codec.encode(self.codec.command_long_encode(1, 1, 520, 0, 1,
                                                                           *(0,) * 6)))  # fmt: skip
            if self.ack(520, 0.5) is not None:
                return True
        return False

    def close(self) -> None:
        self.sock.close()


def test_a_signed_arm_replayed_from_a_new_port_is_refused_by_the_vehicle(tmp_path):
    # GIVEN a PX4 vehicle with signing and two GCS ports, and a GCS with the key
    p1, p2 = free_port(), free_port()
    truth = tmp_path / "truth.csv"
    args = sitl_args("px4", free_port(), truth, ["--signing-key", KEY.hex(),
                     "--listen", f"udpin:127.0.0.1:{p1}", "--listen", f"udpin:127.0.0.1:{p2}"])
    with Procs() as procs:
        log = (tmp_path / "sitl.log").open("w")
        procs.start("sitl", args, stdout=log, stderr=subprocess.STDOUT)
        codec = MavCodec(255, 190, signing_key=KEY)
        gcs = SignedGcs(p1, codec)
        assert gcs.wait_until_answered()
        time.sleep(1.0)  # the position estimate is ready 1 s after boot (before it answered)
        nan = (math.nan,) * 5
        arm = codec.encode(codec.command_long_encode(1, 1, 400, 0, 1, 0, *nan))
        gcs.send_raw(arm)
        assert gcs.ack(400) == 0  # ACCEPTED: armed
        gcs.send_raw(codec.encode(codec.command_long_encode(1, 1, 400, 0, 0, 0, *nan)))
        assert gcs.ack(400) == 0  # disarmed again
        # WHEN the captured ARM is replayed from a new port, on the other GCS port at once
        # and on the same port once the first GCS has been silent for the peer timeout
        replay2 = SignedGcs(p2, codec)
        replay2.send_raw(arm)
        got2 = replay2.ack(400)
        time.sleep(3.5)
        replay1 = SignedGcs(p1, codec)
        replay1.send_raw(arm)
        got1 = replay1.ack(400)
        # AND a fresh signed command from the new port is answered (the port is not dead):
        # REQUEST_MESSAGE AUTOPILOT_VERSION, which leaves the armed state alone
        replay1.send_raw(codec.encode(codec.command_long_encode(1, 1, 512, 0, 148, *nan, 0)))
        fresh = replay1.ack(512)
        time.sleep(1.5)  # the truth CSV is flushed every 0.2 s
        armed_at_end = bool(flightlog.read_truth_csv(truth).armed[-1])
        for g in (gcs, replay1, replay2):
            g.close()
        procs.stop("sitl")
        log.close()
    # THEN neither replay was answered or obeyed (a replayed ARM would leave it armed)
    assert got2 is None and got1 is None
    assert fresh == 0
    assert not armed_at_end


def test_junk_from_a_port_does_not_swallow_that_ports_next_command_at_the_vehicle(tmp_path):
    # GIVEN the PX4 vehicle with a udpin GCS port, and a GCS (unsigned) on one local port
    port = free_port()
    args = sitl_args("px4", free_port(), None, ["--listen", f"udpin:127.0.0.1:{port}"])
    with Procs() as procs:
        procs.start("sitl", args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        codec = MavCodec(255, 190)
        gcs = SignedGcs(port, codec)
        gcs.rx = MavCodec(255, 190, datagrams=True)
        assert gcs.wait_until_answered()
        answered = 0
        for k in range(20):
            # WHEN every command comes right after a datagram holding half a frame (the case
            # that used to swallow the command)
            frame = codec.encode(codec.command_long_encode(1, 1, 512, 0, 148, *(0,) * 6))
            gcs.send_raw(frame[: 10 + k % 8])
            gcs.send_raw(frame)
            answered += gcs.ack(512, 1.0) == 0
        gcs.close()
    # THEN every command is answered
    assert answered == 20
