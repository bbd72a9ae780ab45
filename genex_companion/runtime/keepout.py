"""Keep-out zones at start-up: the mission's, the autopilot's fence, or both (`obstacles_from`).

Geodetic positions (fence circles, a mission's `*_lla` fields) are placed in the vehicle's local
NED frame about *its* EKF origin, with *its* projection (genex_companion.geodesy), because that
is the frame of LOCAL_POSITION_NED. The origin comes from GPS_GLOBAL_ORIGIN (asked for with
MAV_CMD_REQUEST_MESSAGE), or from HOME_POSITION (lat/lon/alt plus its local x/y/z) when the
autopilot does not answer for the origin.

Sans-I/O pieces (:class:`OriginRequest`, :func:`mission_for_vehicle`) and one asyncio entry
point for the daemon, :func:`resolve_keepout`, which sends through the daemon's link and
listens in on its receive path.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion import frames
from genex_companion.core.geometry import Obstacle, surface_distance_m
from genex_companion.geodesy import GeodeticPoint, LocalFrame, model_for_autopilot
from genex_companion.mavlink.codec import MavCodec, MAVLinkMessage
from genex_companion.mavlink.fence import FenceContents, FenceDownloadError, download_fence
from genex_companion.mission import MAX_OBSTACLES, Mission, MissionError, place_mission
from genex_companion.runtime.config import OBSTACLES_FROM

MSG_GPS_GLOBAL_ORIGIN = mavlink2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN  # 49
MSG_HOME_POSITION = mavlink2.MAVLINK_MSG_ID_HOME_POSITION  # 242


class KeepoutError(RuntimeError):
    """The keep-out zones for this flight could not be set up; str() says why and what to do."""


@dataclass(frozen=True)
class VehicleOrigin:
    """Where the vehicle's local frame is: a geodetic anchor and its local NED position.

    From GPS_GLOBAL_ORIGIN the anchor is the origin itself (anchor_ned_m = 0); from
    HOME_POSITION it is home, at home's local (x, y, z).
    """

    point: GeodeticPoint
    source: str
    anchor_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def frame(self, autopilot: str) -> LocalFrame:
        """The local frame as ``autopilot`` ('px4' / 'ardupilot') computes it."""
        return LocalFrame(self.point, model_for_autopilot(autopilot), self.anchor_ned_m)


def origin_from_message(msg: MAVLinkMessage) -> VehicleOrigin | None:
    """GPS_GLOBAL_ORIGIN / HOME_POSITION -> VehicleOrigin (None for other or invalid messages)."""
    kind = msg.get_type()
    if kind not in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
        return None
    try:
        point = GeodeticPoint(msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0)
    except ValueError:
        return None
    if point.lat_deg == 0.0 and point.lon_deg == 0.0:
        return None  # "not set"
    if kind == "GPS_GLOBAL_ORIGIN":
        return VehicleOrigin(point, kind)
    anchor = (float(msg.x), float(msg.y), float(msg.z))
    if not all(math.isfinite(v) for v in anchor):
        return None
    return VehicleOrigin(point, kind, anchor)


class OriginRequest:
    """Ask the autopilot for its EKF origin until it answers (sans-I/O, time passed in).

    Sends MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN and HOME_POSITION every ``period_s``.
    Done on the first GPS_GLOBAL_ORIGIN; a HOME_POSITION is used when no GPS_GLOBAL_ORIGIN came
    within ``prefer_origin_s``. Fails after ``timeout_s`` with nothing.
    """

    def __init__(
        self,
        codec: MavCodec,
        target_system: int,
        target_component: int,
        *,
        period_s: float = 1.0,
        prefer_origin_s: float = 3.0,
        timeout_s: float = 15.0,
    ) -> None:
        self.codec = codec
        self.target = (target_system, target_component)
        self.period_s = period_s
        self.prefer_origin_s = prefer_origin_s
        self.timeout_s = timeout_s
        self.origin: VehicleOrigin | None = None
        self.home: VehicleOrigin | None = None
        self.error: str | None = None
        self._start_s = math.nan
        self._next_s = math.inf

    @property
    def finished(self) -> bool:
        return self.origin is not None or self.error is not None

    @property
    def deadline_s(self) -> float:
        return self._next_s

    def start(self, now_s: float) -> list[bytes]:
        self._start_s = now_s
        return self._requests(now_s)

    def _requests(self, now_s: float) -> list[bytes]:
        self._next_s = now_s + self.period_s
        out = []
        for msg_id in (MSG_GPS_GLOBAL_ORIGIN, MSG_HOME_POSITION):
            cmd = self.codec.command_long_encode(
                *self.target, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0
            )
            out.append(self.codec.encode(cmd))
        return out

    def handle(self, msg: MAVLinkMessage, now_s: float) -> None:
        if self.finished or (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            return
        found = origin_from_message(msg)
        if found is None:
            return
        if found.source == "GPS_GLOBAL_ORIGIN":
            self.origin = found
        else:
            self.home = found
            if now_s - self._start_s >= self.prefer_origin_s:
                self.origin = found

    def poll(self, now_s: float) -> list[bytes]:
        if self.finished or now_s < self._next_s:
            return []
        elapsed = now_s - self._start_s
        if self.home is not None and elapsed >= self.prefer_origin_s:
            self.origin = self.home
            return []
        if elapsed >= self.timeout_s:
            self.error = (
                f"no GPS_GLOBAL_ORIGIN or HOME_POSITION from system {self.target[0]} within "
                f"{self.timeout_s:g} s (does the vehicle have a position estimate?)"
            )
            return []
        return self._requests(now_s)


def _fence_obstacle(frame: LocalFrame, lat: float, lon: float, r: float) -> Obstacle:
    ned = frame.to_ned(lat, lon, frame.origin.alt_m)
    enu = frames.ned_to_enu(ned)  # math frame: x east, y north
    return Obstacle((float(enu[0]), float(enu[1])), float(r))


def mission_for_vehicle(
    mission: Mission,
    *,
    obstacles_from: str,
    frame: LocalFrame | None,
    fence: FenceContents | None,
) -> tuple[Mission, list[str]]:
    """The mission to fly: its geodetic fields placed in ``frame``, its obstacles and/or the
    fence's exclusion circles. Returns (mission, lines saying what was loaded). Pure.

    Raises KeepoutError when the combination cannot be flown (a 3D mission with fence circles,
    a forced route with the mission's obstacles dropped, start or destination in a fence zone).
    """
    if obstacles_from not in OBSTACLES_FROM:
        raise KeepoutError(
            f"obstacles_from {obstacles_from!r}: expected one of mission, fence, both"
        )
    lines: list[str] = []
    geodetic = getattr(mission, "geodetic", None)
    if geodetic is not None:
        if frame is None:
            raise KeepoutError(f"{mission.source}: geodetic fields need the vehicle's origin")
        try:
            mission = place_mission(mission, frame)
        except MissionError as exc:
            raise KeepoutError(f"placed about the vehicle's origin: {exc}") from None
        lines.append(
            f"mission geodetic fields placed about the vehicle's origin "
            f"({frame.origin.lat_deg:.7f}, {frame.origin.lon_deg:.7f}, {frame.origin.alt_m:.1f} m, "
            f"{frame.model} projection)"
        )
    obstacles: list[Obstacle] = []
    if obstacles_from in ("mission", "both"):
        obstacles += mission.obstacles
        lines.append(f"{len(mission.obstacles)} obstacle(s) from the mission")
    elif mission.route is not None:
        raise KeepoutError(
            f"{mission.source}: route: a forced route names the mission's obstacles, which "
            "obstacles_from: fence drops; remove the route or use obstacles_from: both"
        )
    if obstacles_from in ("fence", "both"):
        if fence is None or frame is None:
            raise KeepoutError("obstacles_from includes the fence, but it was not downloaded")
        if mission.dim != 2 and fence.circles:
            raise KeepoutError(
                f"{mission.source}: the fence's circles are 2D keep-out zones (vertical "
                "cylinders) and this is a 3D mission; use a 2D mission or obstacles_from: mission"
            )
        for c in fence.circles:
            ob = _fence_obstacle(frame, c.lat_deg, c.lon_deg, c.radius_m)
            # (the start is the vehicle's live position: the planner checks that one)
            if surface_distance_m(mission.destination.position_m, ob) <= 0.0:
                raise KeepoutError(
                    f"the mission's destination is inside fence item {c.seq} (exclusion "
                    f"circle at {c.lat_deg:.7f}, {c.lon_deg:.7f}, radius {c.radius_m:g} m)"
                )
            obstacles.append(ob)
            lines.append(
                f"fence item {c.seq}: exclusion circle {c.lat_deg:.7f}, {c.lon_deg:.7f} radius "
                f"{c.radius_m:g} m -> centre {_fmt(ob.center_m)} m (x east, y north)"
            )
        lines += [f"not used: {line}" for line in fence.not_supported]
    if len(obstacles) > MAX_OBSTACLES:
        raise KeepoutError(
            f"{len(obstacles)} obstacles with the fence's circles: expected at most "
            f"{MAX_OBSTACLES} (the planner's limit); remove fence circles or mission obstacles"
        )
    return dataclasses.replace(mission, obstacles=tuple(obstacles)), lines


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in p) + ")"


def needs_vehicle(mission: Mission, obstacles_from: str) -> bool:
    """Whether start-up must ask the vehicle for its origin (and maybe its fence)."""
    return obstacles_from != "mission" or getattr(mission, "geodetic", None) is not None


async def resolve_keepout(
    mission: Mission,
    *,
    obstacles_from: str,
    autopilot: str,
    send: Callable[[bytes], None],
    subscribe: Callable[[Callable[[MAVLinkMessage], None]], Callable[[], None]],
    codec: MavCodec,
    target_system: int,
    target_component: int,
    origin_timeout_s: float = 15.0,
    fence_timeout_s: float = 1.5,
    fence_retries: int = 5,
    clock: Callable[[], float] = time.monotonic,
) -> tuple[Mission, list[str]]:
    """Daemon start-up: the vehicle's origin (when needed), its fence (when asked for), and the
    mission to fly with the obstacles it should avoid. Raises KeepoutError with the reason."""
    if not needs_vehicle(mission, obstacles_from):
        return mission, [f"{len(mission.obstacles)} obstacle(s) from the mission"]
    request = OriginRequest(codec, target_system, target_component, timeout_s=origin_timeout_s)
    wake = asyncio.Event()

    def on_message(msg: MAVLinkMessage) -> None:
        request.handle(msg, clock())
        if request.finished:
            wake.set()

    unsubscribe = subscribe(on_message)
    try:
        for data in request.start(clock()):
            send(data)
        while not request.finished:
            wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(wake.wait(), max(0.0, request.deadline_s - clock()))
            for data in request.poll(clock()):
                send(data)
    finally:
        unsubscribe()
    if request.origin is None:
        raise KeepoutError(request.error or "no vehicle origin")
    frame = request.origin.frame(autopilot)
    fence = None
    if obstacles_from in ("fence", "both"):
        try:
            fence = await download_fence(
                send,
                subscribe,
                codec,
                target_system,
                target_component,
                timeout_s=fence_timeout_s,
                max_retries=fence_retries,
                clock=clock,
            )
        except FenceDownloadError as exc:
            raise KeepoutError(f"fence download failed: {exc}") from None
    flown, lines = mission_for_vehicle(
        mission, obstacles_from=obstacles_from, frame=frame, fence=fence
    )
    origin = request.origin
    lines.insert(
        0,
        f"vehicle origin from {origin.source}: {origin.point.lat_deg:.7f}, "
        f"{origin.point.lon_deg:.7f}, {origin.point.alt_m:.1f} m ({frame.model} projection)",
    )
    return flown, lines
