"""The real genex-sitl process over loopback sockets, driven by MAVSDK (a third-party stack).

Ephemeral ports only (these tests run in parallel); every process is killed in a finally.
A "monitor" is a second link of the vehicle read with the project's own codec, so the
failsafe timing can be seen after MAVSDK has gone away.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from genex_companion.mavlink.codec import MavCodec
from genex_companion.mavlink.transport import open_link

pytestmark = pytest.mark.loopback
ROOT = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sitl:
    """genex-sitl as a subprocess; ports it opened are parsed from its status lines."""

    def __init__(self, *args: str, tmp: Path) -> None:
        self.stderr_path = tmp / f"sitl-{time.monotonic_ns()}.log"
        self._err = self.stderr_path.open("w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "genex_sitl.cli", *args],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=self._err,
        )

    def log(self) -> str:
        return self.stderr_path.read_text()

    def port(self, link: int, timeout_s: float = 10.0) -> int:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            m = re.search(rf"link {link}: \S+ \(port (\d+)\)", self.log())
            if m:
                return int(m.group(1))
            assert self.proc.poll() is None, self.log()
            time.sleep(0.05)
        raise AssertionError(f"no port for link {link}: {self.log()}")

    def wait_started(self, timeout_s: float = 10.0) -> None:
        end = time.monotonic() + timeout_s
        while "vehicle, model" not in self.log():
            assert time.monotonic() < end and self.proc.poll() is None, self.log()
            time.sleep(0.05)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._err.close()
        return self.proc.returncode


@pytest.fixture
def sitl(tmp_path):
    started: list[Sitl] = []

    def start(*args: str) -> Sitl:
        s = Sitl(*args, tmp=tmp_path)
        started.append(s)
        return s

    try:
        yield start
    finally:
        for s in started:
            s.stop()


async def _wait_for_log(v: Sitl, text: str, timeout_s: float = 15.0) -> None:
    """Until the vehicle's status log says `text` (it stamps events with its own clock)."""
    end = time.monotonic() + timeout_s
    while text not in v.log():
        assert time.monotonic() < end, v.log()
        await asyncio.sleep(0.05)


class Monitor:
    """Our own codec on one of the vehicle's links: records what the vehicle sends."""

    def __init__(self) -> None:
        self.codec = MavCodec(255, 200)
        self.msgs: list[tuple[float, object]] = []
        self.link = None

    async def open(self, url: str) -> None:
        def on_data(data: bytes, _src: object) -> None:
            now = time.monotonic()
            self.msgs.extend((now, m) for m in self.codec.decode(data))

        self.link = await open_link(url, on_data)
        # udpin on the vehicle side answers whoever talked last: say hello.
        self.link.send(self.codec.encode(self.codec.heartbeat_encode(6, 8, 0, 0, 4)))

    def of(self, kind: str, since: float = 0.0) -> list[tuple[float, object]]:
        return [(t, m) for t, m in self.msgs if m.get_type() == kind and t >= since]

    def close(self) -> None:
        if self.link is not None:
            self.link.close()


async def _mavsdk_fly(url: str, *, ardupilot: bool) -> tuple[float, dict]:
    """Connect, check the autopilot type, arm, take off, fly offboard accel north 2 s.

    Returns the time the MAVSDK instance was closed (the setpoint stream stops) and findings.
    """
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import AccelerationNed, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    found: dict = {}
    cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        found["autopilot"] = await system.autopilot_type()
        assert found["autopilot"] == (Autopilot.ARDUPILOT if ardupilot else Autopilot.PX4)
        action, offboard, tel = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        if ardupilot:  # ArduPilot streams nothing until asked (as the real one)
            await tel.set_rate_position_velocity_ned(20.0)
        await asyncio.sleep(1.5)  # position estimate ready (--ekf-ready 1)
        await action.arm()
        await action.set_takeoff_altitude(3.0)
        await action.takeoff()
        pv = None
        for _ in range(200):
            pv = await tel.position_velocity_ned()
            if -pv.position.down_m > 2.85:
                break
            await asyncio.sleep(0.1)
        assert pv is not None and -pv.position.down_m > 2.85
        await offboard.set_acceleration_ned(AccelerationNed(0.0, 0.0, 0.0))
        if not ardupilot:
            await asyncio.sleep(1.2)  # PX4: setpoints must stream > 1 s before OFFBOARD
        await offboard.start()
        start = await tel.position_velocity_ned()
        await offboard.set_acceleration_ned(AccelerationNed(1.0, 0.0, 0.0))
        await asyncio.sleep(2.0)
        end = await tel.position_velocity_ned()
        found["dv_north"] = end.velocity.north_m_s - start.velocity.north_m_s
        found["dv_east"] = end.velocity.east_m_s - start.velocity.east_m_s
        found["dx_north"] = end.position.north_m - start.position.north_m
        found["mode"] = await tel.flight_mode()
        assert found["mode"] == FlightMode.OFFBOARD
        closed = time.monotonic()
    return closed, found


async def _px4_canonical(url: str) -> tuple[float, dict]:
    """MAVSDK's canonical offboard sequence, as every MAVSDK example does it: set a setpoint,
    start() at once, fly acceleration setpoints, stop(); then start again and close MAVSDK
    without stop() (the setpoint stream ends: offboard loss). Returns when it closed and what
    it saw."""
    from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import AccelerationNed, OffboardAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    found: dict = {}
    cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None and await system.autopilot_type() == Autopilot.PX4
        action, offboard, tel = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        await asyncio.sleep(1.5)  # position estimate ready (--ekf-ready 1)
        await action.arm()
        await action.set_takeoff_altitude(3.0)
        await action.takeoff()
        for _ in range(200):
            if -(await tel.position_velocity_ned()).position.down_m > 2.85:
                break
            await asyncio.sleep(0.1)
        await asyncio.sleep(1.0)
        found["before"] = await tel.flight_mode()
        await offboard.set_acceleration_ned(AccelerationNed(0.0, 0.0, 0.0))
        await offboard.start()  # at once: no waiting for a stream
        await asyncio.sleep(1.2)  # the next 1 Hz HEARTBEAT shows the mode
        found["after_start"] = await tel.flight_mode()
        start = await tel.position_velocity_ned()
        await offboard.set_acceleration_ned(AccelerationNed(1.0, 0.0, 0.0))
        await asyncio.sleep(2.0)
        end = await tel.position_velocity_ned()
        found["dv_north"] = end.velocity.north_m_s - start.velocity.north_m_s
        found["dv_east"] = end.velocity.east_m_s - start.velocity.east_m_s
        found["in_offboard"] = await tel.flight_mode()
        await offboard.stop()  # MAVSDK: to Hold
        await asyncio.sleep(1.5)
        found["after_stop"] = await tel.flight_mode()
        await offboard.set_acceleration_ned(AccelerationNed(0.0, 0.0, 0.0))
        await offboard.start()
        await asyncio.sleep(1.0)
        found["restarted"] = await tel.flight_mode()
        found["offboard_mode"] = FlightMode.OFFBOARD
        closed = time.monotonic()
    return closed, found


def test_px4_flavor_flies_mavsdk_canonical_offboard_sequence_and_its_loss_failsafe(sitl):
    # GIVEN MAVSDK listening like a companion and the PX4-flavored vehicle sending to it
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    port = free_udp_port()
    v = sitl(
        "--autopilot",
        "px4",
        "--connect",
        f"udpout:127.0.0.1:{port}",
        "--local-port",
        "0",
        "--listen",
        "udpin:127.0.0.1:0",
        "--ekf-ready",
        "1",
    )
    monitor = Monitor()

    async def scenario():
        try:
            task = asyncio.create_task(_px4_canonical(f"udpin://127.0.0.1:{port}"))
            await monitor.open(f"udpout:127.0.0.1:{v.port(1)}")
            closed, found = await task
            await _wait_for_log(v, "offboard loss")  # on the vehicle's clock, however slow we are
            await asyncio.sleep(1.5)  # for the next HEARTBEAT to reach the monitor
            return closed, found
        finally:
            monitor.close()

    closed, found = asyncio.run(scenario())
    # THEN start() right after the first setpoint switched to OFFBOARD (as on real PX4)
    assert found["before"] == FlightMode.HOLD
    assert found["after_start"] == FlightMode.OFFBOARD == found["in_offboard"]
    # AND 1 m/s^2 north for 2 s gained what the fitted feed-forward model gives (drag 1.2/s,
    # ~0.22 s of delay and lag: 1/1.2 (1 - exp(-1.2 * 1.8)) = 0.74 m/s), not 2 m/s
    assert 0.5 < found["dv_north"] < 1.0 and abs(found["dv_east"]) < 0.1
    # AND stop() went to Hold, and start() again to OFFBOARD
    assert found["after_stop"] == FlightMode.HOLD
    assert found["restarted"] == FlightMode.OFFBOARD
    # AND when MAVSDK went away the loss failsafe fired: POSCTL, "Failsafe activated"
    fs = [t for t, m in monitor.of("STATUSTEXT", since=closed - 1.0) if "Failsafe" in m.text]
    assert fs, v.log()
    assert fs[0] - closed >= 0.85  # MAVSDK streams until it is torn down, after `closed`
    assert monitor.of("HEARTBEAT")[-1][1].custom_mode == 0x30000  # POSCTL
    # AND on the vehicle's own clock it came COM_OF_LOSS_T + ~0.09 s after the last setpoint
    # (recording: 1.08-1.11 s)
    at, last = map(
        float,
        re.search(r"offboard loss.* t=([\d.]+)s, last setpoint t=([\d.]+)s", v.log()).groups(),
    )
    assert at - last == pytest.approx(1.09, abs=0.03)


async def _px4_refusal(url: str) -> dict:
    """Armed and hovering, no setpoint ever sent: DO_SET_MODE OFFBOARD through MAVSDK's
    MavlinkDirect (offboard.start() itself refuses client-side without a setpoint)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.mavlink_direct import MavlinkMessage

    found: dict = {"texts": []}
    cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        action, tel = ActionAsync(system), TelemetryAsync(system)
        direct = MavlinkDirectAsync(system)

        async def texts() -> None:
            async for st in tel.subscribe_status_text():
                found["texts"].append(st.text)

        reader = asyncio.create_task(texts())
        await asyncio.sleep(1.5)
        await action.arm()
        await action.set_takeoff_altitude(3.0)
        await action.takeoff()
        await asyncio.sleep(5.0)
        found["before"] = await tel.flight_mode()
        try:
            await OffboardAsync(system).start()
            found["mavsdk_start"] = "started"
        except OffboardError as exc:
            found["mavsdk_start"] = str(exc)
        command = MavlinkMessage(
            message_name="COMMAND_LONG",
            system_id=245,
            component_id=191,
            target_system_id=1,
            target_component_id=1,
            fields_json=json.dumps(
                {
                    "target_system": 1,
                    "target_component": 1,
                    "command": 176,
                    "confirmation": 0,
                    "param1": 129.0,  # CUSTOM_MODE_ENABLED | SAFETY_ARMED
                    "param2": 6.0,  # OFFBOARD
                    "param3": 0.0,
                    "param4": 0.0,
                    "param5": 0.0,
                    "param6": 0.0,
                    "param7": 0.0,
                }
            ),
        )
        ack = await direct.send_command(command)
        found["ack_result"] = json.loads(ack.fields_json)["result"]
        await asyncio.sleep(2.5)  # two HEARTBEATs
        found["after"] = await tel.flight_mode()
        reader.cancel()
    return found


def test_px4_flavor_refuses_offboard_with_no_setpoint_like_px4_accepted_text_mode_kept(sitl):
    # GIVEN the PX4-flavored vehicle hovering in Hold after a MAVSDK take-off, no setpoint sent
    from mavsdk.asyncio.plugins.telemetry import FlightMode

    port = free_udp_port()
    sitl(
        "--autopilot",
        "px4",
        "--connect",
        f"udpout:127.0.0.1:{port}",
        "--local-port",
        "0",
        "--ekf-ready",
        "1",
    )
    # WHEN MAVSDK asks for OFFBOARD
    found = asyncio.run(_px4_refusal(f"udpin://127.0.0.1:{port}"))
    # THEN (recording 3) the ACK says ACCEPTED, the STATUSTEXT says no, the mode stays Hold;
    # MAVSDK's own start() refuses before sending anything
    assert found["before"] == FlightMode.HOLD
    assert "NO_SETPOINT_SET" in found["mavsdk_start"].upper().replace(" ", "_")
    assert found["ack_result"] == 0
    assert "Switching to Offboard is currently not available" in found["texts"]
    assert found["after"] == FlightMode.HOLD


def test_ardupilot_flavor_with_mavsdk_guided_accel_and_guid_timeout_stop(sitl):
    # GIVEN the ArduPilot-flavored vehicle serving TCP on an ephemeral port
    v = sitl("--autopilot", "ardupilot", "--listen", "tcpin:127.0.0.1:0", "--ekf-ready", "1")
    port = v.port(0)
    monitor = Monitor()

    async def scenario():
        try:
            await monitor.open(f"tcp:127.0.0.1:{port}")
            closed, found = await _mavsdk_fly(f"tcpout://127.0.0.1:{port}", ardupilot=True)
            await _wait_for_log(v, "GUID_TIMEOUT: stopping")
            await asyncio.sleep(4.0)  # braking from < 6 m/s at WPNAV_ACCEL 2.5 m/s^2 takes < 3 s
            return closed, found
        finally:
            monitor.close()

    _closed, found = asyncio.run(scenario())
    # THEN MAVSDK saw an ArduPilot, and GUIDED accel 1 m/s^2 north moved it north
    assert 1.4 < found["dv_north"] < 2.2 and abs(found["dv_east"]) < 0.1
    # AND after the stream stopped the last accel acted until GUID_TIMEOUT (3 s), then it
    # braked to a stop; all on the vehicle's clock (log times and time_boot_ms share it)
    at, last = map(
        float,
        re.search(
            r"GUID_TIMEOUT: stopping at t=([\d.]+)s, last setpoint "
            r"t=([\d.]+)s",
            v.log(),
        ).groups(),
    )
    assert at - last == pytest.approx(3.0, abs=0.03)
    lpn = [(m.time_boot_ms / 1000.0, m.vx) for _, m in monitor.of("LOCAL_POSITION_NED")]
    peak_t, peak = max(((t, vx) for t, vx in lpn if t >= last), key=lambda p: p[1])
    assert at - 0.1 <= peak_t <= at + 0.6, (peak_t - at, peak)  # trace: peak 0.15 s after
    stopped = [vx for t, vx in lpn if t >= at + 3.5]
    assert stopped and all(abs(vx) < 0.5 for vx in stopped), stopped[:5]
    # AND it stayed in GUIDED (custom_mode 4)
    assert monitor.of("HEARTBEAT")[-1][1].custom_mode == 4


def test_junk_over_udp_is_counted_and_the_vehicle_keeps_answering(sitl):
    # GIVEN a vehicle listening on UDP
    v = sitl("--autopilot", "ardupilot", "--listen", "udpin:127.0.0.1:0")
    port = v.port(0)
    v.wait_started()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(2.0)
    codec = MavCodec(255, 190)
    import random

    rng = random.Random(1)
    try:
        # WHEN 1.5 s of random datagrams arrive (some with MAVLink start bytes)
        end = time.monotonic() + 1.5
        n = 0
        while time.monotonic() < end:
            blob = bytes(rng.randrange(256) for _ in range(rng.randint(2, 273)))
            if rng.random() < 0.3:
                blob = b"\xfd" + blob
            sock.sendto(blob, ("127.0.0.1", port))
            n += 1
            time.sleep(0.002)
        sock.sendto(bytes(300), ("127.0.0.1", port))
        # THEN a valid request is still answered
        sock.sendto(
            codec.encode(codec.param_request_read_encode(1, 1, b"GUID_TIMEOUT", -1)),
            ("127.0.0.1", port),
        )
        got = []
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and not got:
            with contextlib.suppress(TimeoutError):
                got = [m for m in codec.decode(sock.recv(65536)) if m.get_type() == "PARAM_VALUE"]
        assert got and got[0].param_value == 3.0
    finally:
        sock.close()
    # AND it exits cleanly on SIGTERM, reporting the junk it counted
    assert v.stop() == 0
    bad = int(re.search(r"(\d+) bad", v.log()).group(1))
    assert bad > 0 and n > 100


def test_cli_truth_file_is_readable_while_running_and_complete_at_exit(sitl, tmp_path):
    truth = tmp_path / "truth.csv"
    v = sitl(
        "--autopilot",
        "px4",
        "--connect",
        f"udpout:127.0.0.1:{free_udp_port()}",
        "--local-port",
        "0",
        "--truth",
        str(truth),
    )
    v.wait_started()
    time.sleep(1.0)
    # GIVEN a running vehicle  THEN the truth file already has its header and rows
    lines = truth.read_text().splitlines()
    assert lines[0] == "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed"
    assert len(lines) > 10
    # WHEN SIGTERM  THEN a clean exit (0) and the file ends with a full row
    assert v.stop() == 0
    rows = truth.read_text().splitlines()[1:]
    last = rows[-1].split(",")
    assert len(last) == 9 and last[7] == "AUTO.LOITER" and last[8] == "0"
    # AND time only moves forward, rows never closer than half the 50 Hz period
    ts = [float(r.split(",")[0]) for r in rows]
    assert all(b - a >= 0.0099 for a, b in itertools.pairwise(ts[:-1]))
    assert ts[-1] >= 0.5  # it ran through most of the 1 s sleep (a loaded CI box lags)


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["--home", "1,2"], "LAT,LON,ALT"),
        (["--param", "NOPE=1"], "unknown px4 parameter"),
        (["--config", "/nonexistent.yaml"], "cannot read"),
        (["--connect", "udpin:0.0.0.0:1"], "--connect"),
        (["--signing-key", "abcd"], "64 hex digits"),
        (["--param", "COM_OF_LOSS_T=nan"], "--param COM_OF_LOSS_T: expected a finite number"),
        (["--param", "COM_OF_LOSS_T=1e9"], "expected a number in [0.0, 60.0]"),
        (["--heading", "nan"], "--heading: expected a finite number"),
    ],
)
def test_cli_bad_input_exits_2_with_a_clear_message(args, text):
    r = subprocess.run(
        [sys.executable, "-m", "genex_sitl.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert r.returncode == 2
    assert text in r.stderr and "Traceback" not in r.stderr


def test_cli_port_in_use_exits_1(sitl):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "genex_sitl.cli",
                "--autopilot",
                "ardupilot",
                "--listen",
                f"tcpin:127.0.0.1:{port}",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=30,
        )
    assert r.returncode == 1 and "cannot open link" in r.stderr


def test_cli_help_lists_every_option():
    r = subprocess.run(
        [sys.executable, "-m", "genex_sitl.cli", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        env={**os.environ},
    )
    assert r.returncode == 0
    for opt in (
        "--autopilot",
        "--truth",
        "--home",
        "--config",
        "--connect",
        "--listen",
        "--fence",
        "--signing-key",
        "--model",
        "--ekf-ready",
        "--param",
    ):
        assert opt in r.stdout


def test_signing_key_refuses_unsigned_requests_and_answers_signed_ones(sitl):
    key = bytes(range(32))
    v = sitl("--autopilot", "px4", "--listen", "udpin:127.0.0.1:0", "--signing-key", key.hex())
    port = v.port(0)
    v.wait_started()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.3)

    def ask(codec: MavCodec) -> list:
        sock.sendto(
            codec.encode(codec.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1)),
            ("127.0.0.1", port),
        )
        got, end = [], time.monotonic() + 1.5
        while time.monotonic() < end and not got:
            with contextlib.suppress(TimeoutError):
                got = [m for m in reader.decode(sock.recv(65536)) if m.get_type() == "PARAM_VALUE"]
        return got

    reader = MavCodec(255, 190, signing_key=key)
    try:
        # GIVEN a vehicle with a signing key  WHEN an unsigned request arrives  THEN no answer
        assert ask(MavCodec(255, 190)) == []
        # WHEN the same request is signed with the key  THEN it is answered (and signed)
        assert ask(MavCodec(255, 191, signing_key=key))
    finally:
        sock.close()
    assert v.stop() == 0
    assert int(re.search(r"(\d+) unsigned refused", v.log()).group(1)) >= 1
