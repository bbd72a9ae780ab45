"""Fence download client against the built-in vehicle's fence: in memory, then over loopback."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mavlink.fence import (
    CMD_CIRCLE_EXCLUSION,
    CMD_POLYGON_EXCLUSION,
    CMD_RETURN_POINT,
    FenceDownload,
    FenceDownloadError,
    fetch_fence,
)
from genex_sitl.config import FenceCircle as SitlCircle
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle

M = mavlink2
FENCE = M.MAV_MISSION_TYPE_FENCE
ZURICH_FENCE = (
    SitlCircle(47.3984615, 8.5458589, 8.0),
    SitlCircle(47.3983715, 8.5455675, 7.0),
    SitlCircle(47.3977419, 8.545594, 800.0, inclusion=True),
)


class InMemoryLink:
    """The client's codec and the built-in vehicle's codec wired back to back, no sockets.

    `drop(predicate)` loses vehicle->client messages the predicate selects (a lossy radio).
    """

    def __init__(self, vehicle: Vehicle) -> None:
        self.vehicle = vehicle
        self.client_codec = MavCodec(1, 191)
        self.vehicle_codec = MavCodec(1, 1)
        self.now_s = 0.0
        self.dropped: list[str] = []
        self._drop = lambda msg: False
        self.sent_by_client: list[str] = []

    def drop(self, predicate) -> None:
        self._drop = predicate

    def exchange(self, download: FenceDownload, datas: list[bytes]) -> None:
        """Deliver client bytes to the vehicle and its answers back, until quiet."""
        queue = list(datas)
        while queue:
            data = queue.pop(0)
            for msg in self.vehicle_codec.decode(data):
                self.sent_by_client.append(msg.get_type())
                for out in self.vehicle.handle(msg, self.now_s, link=0):
                    if out.msg is None or out.msg.get_type() == "HEARTBEAT":
                        continue
                    reply = self.client_codec.decode(self.vehicle_codec.encode(out.msg))[0]
                    if self._drop(reply):
                        self.dropped.append(reply.get_type())
                        continue
                    queue += download.handle(reply, self.now_s)

    def run(self, download: FenceDownload, step_s: float = 0.1, limit_s: float = 60.0) -> None:
        self.exchange(download, download.start(self.now_s))
        while not download.finished and self.now_s < limit_s:
            self.now_s += step_s
            self.exchange(download, download.poll(self.now_s))


def _vehicle(autopilot=Autopilot.PX4, fence=ZURICH_FENCE) -> Vehicle:
    return Vehicle(autopilot, VehicleConfig(fence=fence), now_s=0.0)


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_downloads_the_exclusion_circles_and_reports_the_inclusion_one(autopilot):
    # GIVEN the built-in vehicle with two exclusion circles and one inclusion circle preloaded
    link = InMemoryLink(_vehicle(autopilot))
    download = FenceDownload(link.client_codec, 1, 1)
    # WHEN the client downloads the fence
    link.run(download)
    # THEN the exclusion circles come back exactly (1e-7 deg on the wire), in item order ...
    assert download.state == "done", download.error
    got = [(c.seq, c.lat_deg, c.lon_deg, c.radius_m) for c in download.result.circles]
    assert got == [(0, 47.3984615, 8.5458589, 8.0), (1, 47.3983715, 8.5455675, 7.0)]
    # ... the inclusion circle is reported, not dropped, and the transfer was acknowledged
    (line,) = download.result.not_supported
    assert line.startswith("fence item 2: inclusion circle") and "not supported" in line
    assert link.sent_by_client == [
        "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT", "MISSION_REQUEST_INT",
        "MISSION_REQUEST_INT", "MISSION_ACK",
    ]  # fmt: skip
    assert download.retries_used == 0


def _upload(link: InMemoryLink, items: list[tuple[int, float, float, float]]) -> None:
    """Upload a fence to the vehicle with the mission protocol (the GCS side, for the test)."""
    codec, vcodec, vehicle = MavCodec(255, 190), link.vehicle_codec, link.vehicle

    def send(msg):
        replies = []
        for decoded in vcodec.decode(codec.encode(msg)):
            for out in vehicle.handle(decoded, 0.0, link=1):
                if out.msg is not None and out.msg.get_type() != "HEARTBEAT":
                    replies += codec.decode(vcodec.encode(out.msg))
        return replies

    replies = send(codec.mission_count_encode(1, 1, len(items), FENCE))
    while replies and replies[-1].get_type() == "MISSION_REQUEST_INT":
        seq = replies[-1].seq
        cmd, param1, lat, lon = items[seq]
        replies = send(codec.mission_item_int_encode(
            1, 1, seq, M.MAV_FRAME_GLOBAL, cmd, 0, 1, param1, 0, 0, 0,
            round(lat * 1e7), round(lon * 1e7), 0, FENCE))  # fmt: skip
    assert replies[-1].get_type() == "MISSION_ACK" and replies[-1].type == M.MAV_MISSION_ACCEPTED


def test_polygons_and_return_point_are_reported_not_dropped():
    # GIVEN a GCS uploaded: return point, a 4-vertex exclusion polygon, one exclusion circle
    link = InMemoryLink(_vehicle(fence=()))
    square = [(47.3990, 8.5440), (47.3992, 8.5440), (47.3992, 8.5443), (47.3990, 8.5443)]
    _upload(link, [(CMD_RETURN_POINT, 0, 47.3977, 8.5455)]
            + [(CMD_POLYGON_EXCLUSION, 4, lat, lon) for lat, lon in square]
            + [(CMD_CIRCLE_EXCLUSION, 15.5, 47.3985, 8.5461)])  # fmt: skip
    # WHEN downloaded
    download = FenceDownload(link.client_codec, 1, 1)
    link.run(download)
    # THEN the circle is an obstacle and the polygon is one "not supported" line (items 1-4)
    assert [(c.seq, c.radius_m) for c in download.result.circles] == [(5, 15.5)]
    assert download.result.not_supported == (
        "fence items 1-4: exclusion polygon (4 vertices): polygons are not supported",
    )
    assert download.result.item_count == 6


def test_lost_answers_are_requested_again():
    # GIVEN a radio that loses the first MISSION_COUNT and the first copy of item 1
    link = InMemoryLink(_vehicle())
    lost = {"MISSION_COUNT": 1, 1: 1}

    def lossy(msg):
        key = msg.seq if msg.get_type() == "MISSION_ITEM_INT" else msg.get_type()
        if lost.get(key):
            lost[key] -= 1
            return True
        return False

    link.drop(lossy)
    download = FenceDownload(link.client_codec, 1, 1, timeout_s=0.5)
    # WHEN downloading  THEN both are re-requested after the timeout and the result is complete
    link.run(download)
    assert link.dropped == ["MISSION_COUNT", "MISSION_ITEM_INT"]
    assert download.retries_used == 2
    assert len(download.result.circles) == 2
    assert link.now_s == pytest.approx(1.0, abs=0.11)  # two 0.5 s timeouts


def test_a_silent_vehicle_fails_after_the_retries():
    # GIVEN a vehicle whose answers never arrive
    link = InMemoryLink(_vehicle())
    link.drop(lambda msg: True)
    download = FenceDownload(link.client_codec, 1, 1, timeout_s=1.0, max_retries=3)
    # WHEN downloading  THEN after 1 + 3 requests, 1 s apart, it fails saying what was missing
    link.run(download)
    assert download.state == "failed"
    assert download.error == "no MISSION_COUNT from system 1 after 4 requests 1 s apart"
    assert link.sent_by_client == ["MISSION_REQUEST_LIST"] * 4
    assert link.now_s == pytest.approx(4.0, abs=0.11)


def test_an_empty_fence_is_an_empty_result():
    link = InMemoryLink(_vehicle(fence=()))
    download = FenceDownload(link.client_codec, 1, 1)
    link.run(download)
    assert (download.state, download.result.circles, download.result.item_count) == ("done", (), 0)
    assert link.sent_by_client == ["MISSION_REQUEST_LIST", "MISSION_ACK"]


def _from_vehicle(msg, system=1, component=1):
    """A message as the client would decode it from (system, component)."""
    return MavCodec(1, 191).decode(MavCodec(system, component).encode(msg))[0]


def test_vehicle_errors_and_unrelated_traffic():
    codec = MavCodec(1, 191)
    download = FenceDownload(codec, 1, 1)
    download.start(0.0)
    # GIVEN traffic that is not our transfer: another system, a MISSION-type count
    assert (
        download.handle(_from_vehicle(codec.mission_count_encode(1, 191, 3, FENCE), 2), 0.1) == []
    )
    assert download.handle(_from_vehicle(codec.mission_count_encode(1, 191, 3, 0)), 0.1) == []
    assert download.state == "count"
    # WHEN the vehicle refuses  THEN the download fails with the vehicle's reason
    refusal = codec.mission_ack_encode(1, 191, M.MAV_MISSION_UNSUPPORTED, FENCE)
    download.handle(_from_vehicle(refusal), 0.2)
    assert (download.state, download.error) == (
        "failed", "the vehicle refused the fence download: MAV_MISSION_UNSUPPORTED")  # fmt: skip


def test_a_circle_with_a_nan_radius_is_reported_not_used():
    codec = MavCodec(1, 191)
    download = FenceDownload(codec, 1, 1)
    download.start(0.0)
    download.handle(_from_vehicle(codec.mission_count_encode(1, 191, 1, FENCE)), 0.1)
    item = codec.mission_item_int_encode(1, 191, 0, 0, CMD_CIRCLE_EXCLUSION, 0, 1, math.nan, 0, 0,
                                         0, 473984615, 85458589, 0, FENCE)  # fmt: skip
    (ack,) = download.handle(_from_vehicle(item), 0.2)
    assert download.result.circles == ()
    assert "invalid centre" in download.result.not_supported[0]
    assert MavCodec(1, 1).decode(ack)[0].get_type() == "MISSION_ACK"


@pytest.mark.loopback
def test_fetch_fence_from_a_real_genex_sitl_process(tmp_path):
    # GIVEN a real genex-sitl process (PX4 flavor) with the QGC plan's fence preloaded,
    # listening on a UDP port (it learns our address from our first HEARTBEAT)
    plan = Path(__file__).resolve().parents[1] / "data" / "zurich-keepout.plan"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    sitl = subprocess.Popen(
        [sys.executable, "-m", "genex_sitl.cli", "--autopilot", "px4", "--fence", str(plan),
         "--listen", f"udpin:127.0.0.1:{port}", "--quiet", "--duration", "60"],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])},
    )  # fmt: skip

    async def scenario():
        # WHEN the companion side downloads the fence over that real socket
        return await fetch_fence(f"udpout:127.0.0.1:{port}", heartbeat_timeout_s=20.0)

    try:
        fence = asyncio.run(scenario())
    finally:
        sitl.send_signal(signal.SIGTERM)
        sitl.communicate(timeout=20)
    # THEN the plan's two exclusion circles arrive; the inclusion circle is reported
    assert [(c.lat_deg, c.lon_deg, c.radius_m) for c in fence.circles] == [
        (47.3984615, 8.5458589, 8.0),
        (47.3983715, 8.5455675, 7.0),
    ]
    assert len(fence.not_supported) == 1 and "inclusion circle" in fence.not_supported[0]


def test_fetch_fence_without_a_vehicle_fails_clearly():
    # GIVEN nothing on the other end  THEN a one-line error after the heartbeat timeout
    with pytest.raises(FenceDownloadError, match=r"no HEARTBEAT from system 1 within 0\.3 s"):
        asyncio.run(fetch_fence("udpin:127.0.0.1:0", heartbeat_timeout_s=0.3))
