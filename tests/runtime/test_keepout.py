"""Keep-out zones at start-up (obstacles_from): the vehicle's origin and fence, placed with the
autopilot's own projection, against the built-in vehicle in memory (no sockets)."""

from __future__ import annotations

import asyncio
import dataclasses
import time
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from genex_companion import frames
from genex_companion.geodesy import GeodeticPoint, LocalFrame
from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mavlink.fence import FenceCircle, FenceContents
from genex_companion.mission import load_mission
from genex_companion.runtime.keepout import (
    KeepoutError,
    OriginRequest,
    mission_for_vehicle,
    resolve_keepout,
)
from genex_sitl.config import FenceCircle as SitlCircle
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle

MISSIONS = Path(__file__).resolve().parents[2] / "config" / "missions"
HOME = GeodeticPoint(47.397742, 8.545594, 488.0)  # the built-in vehicle's default home
FENCE = (
    SitlCircle(47.3984615, 8.5458589, 8.0),
    SitlCircle(47.3983715, 8.5455675, 7.0),
    SitlCircle(47.3977419, 8.545594, 800.0, inclusion=True),
)


class VehicleOverMemory:
    """The built-in vehicle behind send()/subscribe(), as the daemon's link offers them."""

    def __init__(self, autopilot: Autopilot, fence=FENCE) -> None:
        self.t0 = time.monotonic()
        self.vehicle = Vehicle(autopilot, VehicleConfig(fence=fence), now_s=0.0)
        self.vehicle.tick(5.0)  # past the EKF's start-up: origin and home are set
        self.codec = MavCodec(1, 191)  # the companion's
        self._vehicle_codec = MavCodec(1, 1)
        self._listeners = []
        self.sent: list[str] = []

    def now(self) -> float:
        return 5.0 + time.monotonic() - self.t0

    def send(self, data: bytes) -> None:
        loop = asyncio.get_running_loop()
        for msg in self._vehicle_codec.decode(data):
            self.sent.append(msg.get_type())
            for out in self.vehicle.handle(msg, self.now(), link=0):
                if out.msg is not None:
                    for reply in self.codec.decode(self._vehicle_codec.encode(out.msg)):
                        loop.call_soon(self._deliver, reply)  # like a socket: later, not nested

    def _deliver(self, msg) -> None:
        for listener in list(self._listeners):
            listener(msg)

    def subscribe(self, callback):
        self._listeners.append(callback)
        return lambda: self._listeners.remove(callback)


def _resolve(mission, obstacles_from: str, autopilot: Autopilot = Autopilot.PX4, fence=FENCE):
    link = VehicleOverMemory(autopilot, fence)

    async def go():
        return await resolve_keepout(
            mission, obstacles_from=obstacles_from, autopilot=autopilot.value, send=link.send,
            subscribe=link.subscribe, codec=link.codec, target_system=1, target_component=1,
            origin_timeout_s=5.0, fence_timeout_s=0.5,
        )  # fmt: skip

    return asyncio.run(go()), link



def _paper_2d_two_unrouted():
    """paper-2d-two without its forced gate (fence obstacles replace the mission's own)."""
    return dataclasses.replace(load_mission(MISSIONS / "paper-2d-two.yaml"), route=None)

@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_fence_circles_become_the_obstacles_in_the_autopilots_projection(autopilot):
    # GIVEN a 2D mission and the built-in vehicle with 2 exclusion + 1 inclusion circle
    mission = _paper_2d_two_unrouted()
    # WHEN start-up resolves obstacles_from: fence
    (flown, lines), link = _resolve(mission, "fence", autopilot)
    # THEN the vehicle was asked for its origin and its fence ...
    assert link.sent[:2] == ["COMMAND_LONG", "COMMAND_LONG"]
    assert "MISSION_REQUEST_LIST" in link.sent and link.sent[-1] == "MISSION_ACK"
    # ... the obstacles are exactly the exclusion circles, placed about the vehicle's origin with
    # this autopilot's own formula, in the mission's math frame (x east, y north)
    frame = LocalFrame(HOME, autopilot.value)
    want = [
        frames.ned_to_enu(frame.to_ned(c.lat_deg, c.lon_deg, HOME.alt_m))[:2] for c in FENCE[:2]
    ]
    assert [ob.radius_m for ob in flown.obstacles] == [8.0, 7.0]
    assert_allclose([ob.center_m for ob in flown.obstacles], want, atol=1e-6)
    assert_allclose(flown.obstacles[0].center_m, (20.0, 80.0), atol=0.35)  # ~ (20 E, 80 N)
    # ... and the log says where everything came from, the inclusion circle included
    assert lines[0].startswith("vehicle origin from GPS_GLOBAL_ORIGIN: 47.3977420, 8.5455940")
    assert any("fence item 0: exclusion circle" in line for line in lines)
    assert any(line.startswith("not used: fence item 2: inclusion circle") for line in lines)
    assert flown.destination == mission.destination


def test_both_keeps_the_missions_obstacles_first():
    mission = _paper_2d_two_unrouted()
    (flown, lines), _ = _resolve(mission, "both")
    assert flown.obstacles[:2] == mission.obstacles
    assert [ob.radius_m for ob in flown.obstacles[2:]] == [8.0, 7.0]
    assert "2 obstacle(s) from the mission" in lines


def test_mission_only_does_not_touch_the_vehicle():
    mission = _paper_2d_two_unrouted()
    (flown, lines), link = _resolve(mission, "mission")
    assert flown is mission and link.sent == []
    assert lines == ["2 obstacle(s) from the mission"]


def _fence(*circles: tuple[float, float, float]) -> FenceContents:
    return FenceContents(tuple(FenceCircle(k, *c) for k, c in enumerate(circles)), (), len(circles))


def test_combinations_that_cannot_be_flown_are_refused_with_the_reason():
    frame = LocalFrame(HOME, "px4")
    fence = _fence((47.3984615, 8.5458589, 8.0))
    # a 3D mission cannot take 2D fence cylinders
    with pytest.raises(KeepoutError, match="3D mission"):
        mission_for_vehicle(load_mission(MISSIONS / "paper-3d-two.yaml"), obstacles_from="fence",
                            frame=frame, fence=fence)  # fmt: skip
    # a forced route names mission obstacles that `fence` would drop
    with pytest.raises(KeepoutError, match="forced route"):
        mission_for_vehicle(load_mission(MISSIONS / "barrier-walls.yaml"), obstacles_from="fence",
                            frame=frame, fence=fence)  # fmt: skip
    # a destination inside a fence zone
    lat, lon, _ = frame.to_geodetic([45.0, 25.0, 0.0])  # the mission's destination (25 E, 45 N)
    with pytest.raises(KeepoutError, match="destination is inside fence item 0"):
        mission_for_vehicle(_paper_2d_two_unrouted(), obstacles_from="fence",
                            frame=frame, fence=_fence((float(lat), float(lon), 3.0)))  # fmt: skip
    with pytest.raises(KeepoutError, match="expected one of mission, fence, both"):
        mission_for_vehicle(_paper_2d_two_unrouted(), obstacles_from="fences",
                            frame=frame, fence=fence)  # fmt: skip


def _home_position(codec: MavCodec, x: float, y: float, z: float):
    msg = codec.home_position_encode(473977420, 85455940, 488000, x, y, z, [1, 0, 0, 0], 0, 0, 0)
    return MavCodec(1, 191).decode(MavCodec(1, 1).encode(msg))[0]


def test_origin_falls_back_to_home_with_its_local_offset():
    # GIVEN an autopilot that answers only with HOME_POSITION (home at local (3, -4, -0.5))
    codec = MavCodec(1, 191)
    request = OriginRequest(codec, 1, 1, period_s=1.0, prefer_origin_s=3.0, timeout_s=10.0)
    assert len(request.start(0.0)) == 2  # REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN and HOME
    request.handle(_home_position(codec, 3.0, -4.0, -0.5), 0.2)
    # WHEN GPS_GLOBAL_ORIGIN does not come within prefer_origin_s
    assert not request.finished
    for t in (1.0, 2.0, 3.0):
        request.poll(t)
    # THEN home is the anchor, at its local position
    assert request.origin.source == "HOME_POSITION"
    frame = request.origin.frame("px4")
    assert_allclose(frame.to_ned(47.397742, 8.545594, 488.0), [3.0, -4.0, -0.5], atol=1e-6)


def test_no_origin_at_all_times_out_with_the_reason():
    request = OriginRequest(MavCodec(1, 191), 1, 1, period_s=1.0, timeout_s=3.0)
    request.start(0.0)
    sent = sum(len(request.poll(t)) for t in (1.0, 2.0, 3.0))
    assert sent == 4 and request.finished and request.origin is None
    assert "no GPS_GLOBAL_ORIGIN or HOME_POSITION from system 1 within 3 s" in request.error


def test_fence_download_failure_is_a_keepout_error():
    # GIVEN a vehicle whose fence requests go unanswered (it answers the origin only)
    mission = _paper_2d_two_unrouted()
    link = VehicleOverMemory(Autopilot.PX4)
    real_send = link.send

    def send(data: bytes) -> None:
        if data != b"" and MavCodec(1, 1).decode(data)[0].get_type().startswith("MISSION"):
            return  # lost
        real_send(data)

    async def go():
        return await resolve_keepout(
            mission, obstacles_from="fence", autopilot="px4", send=send,
            subscribe=link.subscribe, codec=link.codec, target_system=1, target_component=1,
            fence_timeout_s=0.1, fence_retries=2,
        )  # fmt: skip

    with pytest.raises(KeepoutError, match="fence download failed: no MISSION_COUNT"):
        asyncio.run(go())


def test_a_geodetic_mission_is_placed_about_the_vehicles_own_origin(tmp_path):
    # GIVEN a mission imported from a QGC plan (origin_lla = the plan's home) and a vehicle
    # whose EKF origin is 10 m south of that home
    from genex_companion.cli import main
    from genex_sitl.config import Home

    plan = Path(__file__).resolve().parents[1] / "data" / "zurich-keepout.plan"
    path = tmp_path / "m.yaml"
    assert main(["import-plan", str(plan), "-o", str(path)]) == 0
    mission = load_mission(path)
    planned = GeodeticPoint(47.3977419, 8.545594, 487.989)
    lat, lon, _ = LocalFrame(planned, "px4").to_geodetic([-10.0, 0.0, 0.0])
    link = VehicleOverMemory(Autopilot.PX4, fence=())
    link.vehicle = Vehicle(Autopilot.PX4, VehicleConfig(home=Home(float(lat), float(lon), 488.0)),
                           now_s=0.0)  # fmt: skip
    link.vehicle.tick(5.0)

    async def go():
        return await resolve_keepout(
            mission, obstacles_from="mission", autopilot="px4", send=link.send,
            subscribe=link.subscribe, codec=link.codec, target_system=1, target_component=1,
        )  # fmt: skip

    flown, lines = asyncio.run(go())
    # THEN every geodetic position moved 10 m north in the vehicle's frame (x east, y north)
    for before, after in zip(mission.obstacles, flown.obstacles, strict=True):
        assert_allclose(after.center_m, (before.center_m[0], before.center_m[1] + 10.0), atol=0.3)
    assert_allclose(flown.destination.position_m[1], mission.destination.position_m[1] + 10.0,
                    atol=0.5)  # fmt: skip
    assert any("placed about the vehicle's origin" in line and "px4 projection" in line
               for line in lines)  # fmt: skip


def test_mission_and_fence_obstacles_together_are_bounded():
    # GIVEN a mission's 2 obstacles and a fence of 199 exclusion circles far from the route
    frame = LocalFrame(HOME, "px4")
    circles = []
    for k in range(199):
        lat, lon, _ = frame.to_geodetic([-500.0 - 30.0 * (k // 20), 30.0 * (k % 20), 0.0])
        circles.append((float(lat), float(lon), 5.0))
    # WHEN both are asked for  THEN refused with the planner's limit (201 > 200), never planned
    with pytest.raises(KeepoutError, match="201 obstacles with the fence's circles: expected at "
                       "most 200"):  # fmt: skip
        mission_for_vehicle(_paper_2d_two_unrouted(), obstacles_from="both", frame=frame,
                            fence=_fence(*circles))  # fmt: skip
    # ... and one circle fewer is accepted
    flown, _ = mission_for_vehicle(_paper_2d_two_unrouted(), obstacles_from="both", frame=frame,
                                   fence=_fence(*circles[:-1]))  # fmt: skip
    assert len(flown.obstacles) == 200
