"""QGroundControl ``.plan`` files (JSON): geofence zones, home and the planned destination.

Parsed and validated once into frozen dataclasses. What a keep-out-zone importer needs:

* ``geoFence.circles[]``: ``{circle: {center: [lat, lon], radius: m}, inclusion: bool}``;
  ``inclusion: false`` is an exclusion zone, i.e. an obstacle.
* ``geoFence.polygons[]``: ``{polygon: [[lat, lon], ...], inclusion: bool}`` (version 1 files
  have a single ``geoFence.polygon`` instead).
* ``mission.plannedHomePosition``: ``[lat, lon, alt AMSL]``.
* ``mission.items[]``: SimpleItems ``{command, frame, params: [p1..p4, lat, lon, alt]}``
  (JSON null = NaN) and ComplexItems (surveys, ...). The last SimpleItem with a position is the
  planned destination.

Format versions (the `version` keys QGroundControl writes) are checked: a version this reader
does not know is refused rather than read as if it were a known one (SUPPORTED_VERSIONS); a
missing version is read as the current one (hand-written files).

Errors are PlanError, whose text is one line naming the file, the field and what was expected.
The file is read by genex_companion.files (regular file, size cap, bounded JSON).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from genex_companion.files.errors import FileError
from genex_companion.files.fields import Fields, show
from genex_companion.files.jsonfile import load_json
from genex_companion.geodesy import GeodeticPoint

# field -> the versions of it this reader knows (QGroundControl 4.x writes the last of each).
SUPPORTED_VERSIONS: dict[str, tuple[int, ...]] = {
    "version": (1,),
    "mission.version": (2,),
    "geoFence.version": (1, 2),
    "geoFence.circles[].version": (1,),
    "geoFence.polygons[].version": (1,),
    "rallyPoints.version": (1, 2),
}

# MAV_FRAME values QGC writes for positioned items.
FRAME_GLOBAL = 0  # altitude AMSL
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10
FRAME_GLOBAL_TERRAIN_ALT_INT = 11
_AMSL_FRAMES = (FRAME_GLOBAL, FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT)
_TERRAIN_FRAMES = (FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT)

# MAV_CMD ids of NAV commands whose params 5-7 are a position the vehicle flies to.
_POSITIONED_NAV_COMMANDS = {
    16: "NAV_WAYPOINT",
    17: "NAV_LOITER_UNLIM",
    18: "NAV_LOITER_TURNS",
    19: "NAV_LOITER_TIME",
    21: "NAV_LAND",
    22: "NAV_TAKEOFF",
    31: "NAV_LOITER_TO_ALT",
    82: "NAV_SPLINE_WAYPOINT",
    84: "NAV_VTOL_TAKEOFF",
    85: "NAV_VTOL_LAND",
}

#: QGC mission.vehicleType values (MAV_TYPE) that hover (multirotors, helicopters).
_HOVERING_TYPES = {2, 3, 4, 13, 14, 15}


class PlanError(FileError):
    """A .plan file that cannot be read as written. str() is one line: file, field, expected."""


@dataclass(frozen=True)
class FenceCircle:
    """A geofence circle: centre (lat/lon deg), radius_m; inclusion True = keep-in zone."""

    center: GeodeticPoint
    radius_m: float
    inclusion: bool
    field: str  # where it is in the file, e.g. "geoFence.circles[2]"


@dataclass(frozen=True)
class FencePolygon:
    """A geofence polygon: vertices (lat, lon) in degrees; inclusion True = keep-in zone."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool
    field: str


@dataclass(frozen=True)
class PlannedPosition:
    """A positioned mission item: where the plan flies to.

    alt_m is in the item's frame: AMSL (frames 0, 5), above home (3, 6) or above terrain (10, 11).
    yaw_deg is param 4 (compass yaw at the item) or None when the plan leaves it unset.
    """

    index: int
    command: int
    frame: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_deg: float | None

    @property
    def command_name(self) -> str:
        return _POSITIONED_NAV_COMMANDS.get(self.command, f"MAV_CMD {self.command}")

    def altitude_above_home_m(self, home_alt_amsl_m: float | None) -> float | None:
        """The altitude above home (m), or None when the frame does not allow it."""
        if self.frame in _RELATIVE_FRAMES:
            return self.alt_m
        if self.frame in _AMSL_FRAMES and home_alt_amsl_m is not None:
            return self.alt_m - home_alt_amsl_m
        return None


@dataclass(frozen=True)
class QgcPlan:
    """What a .plan holds that matters here."""

    source: str
    planned_home: GeodeticPoint | None
    circles: tuple[FenceCircle, ...]
    polygons: tuple[FencePolygon, ...]
    positions: tuple[PlannedPosition, ...]  # positioned SimpleItems, in mission order
    complex_items: tuple[str, ...]  # e.g. ("mission.items[3] (survey)",)
    rally_points: int
    vehicle_type: int | None
    cruise_speed_m_s: float | None
    hover_speed_m_s: float | None

    @property
    def exclusion_circles(self) -> tuple[FenceCircle, ...]:
        return tuple(c for c in self.circles if not c.inclusion)

    @property
    def destination(self) -> PlannedPosition | None:
        """The last positioned mission item, or None when the plan has none."""
        return self.positions[-1] if self.positions else None

    @property
    def planned_speed_m_s(self) -> float | None:
        """hoverSpeed for hovering vehicles, cruiseSpeed otherwise (as QGC uses them)."""
        if self.vehicle_type in _HOVERING_TYPES:
            return self.hover_speed_m_s or self.cruise_speed_m_s
        return self.cruise_speed_m_s or self.hover_speed_m_s


class _Reader(Fields):
    """The shared field checker, with JSON's words and JSON-looking values in errors."""

    def __init__(self, source: str) -> None:
        super().__init__(source, PlanError)

    def fail(self, fld: str, expected: str, got: Any = ...) -> NoReturn:
        tail = "" if got is ... else f", got {_show(got)}"
        raise PlanError(f"{self.source}: {fld}: expected {expected}{tail}", path=self.source,
                        field=fld)  # fmt: skip

    def mapping(self, value: Any, fld: str) -> Mapping[str, Any]:
        return super().mapping(value, fld, what="a JSON object")

    def array(self, value: Any, fld: str) -> list[Any]:
        return self.sequence(value, fld, "a JSON array")

    def number(self, value: Any, fld: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(fld, "a number", value)
        x = float(value)
        if not math.isfinite(x) or (positive and x <= 0):
            self.fail(fld, "a finite number > 0" if positive else "a finite number", value)
        return x

    def version(self, m: Mapping[str, Any], fld: str, key: str | None = None) -> None:
        """m's `version`, when present, is one SUPPORTED_VERSIONS[key or fld] lists."""
        if "version" not in m:
            return
        known = SUPPORTED_VERSIONS[key or fld]
        value = m["version"]
        if isinstance(value, bool) or value not in known:
            self.fail(fld, f"a format version this reader knows ({', '.join(map(str, known))}; "
                      "re-save the plan with QGroundControl 4)", value)  # fmt: skip

    def lat_lon(self, value: Any, fld: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) < 2:
            self.fail(fld, "[latitude, longitude] in degrees", value)
        lat = self.number(value[0], f"{fld}[0]")
        lon = self.number(value[1], f"{fld}[1]")
        if not -90.0 <= lat <= 90.0:
            self.fail(f"{fld}[0]", "a latitude in -90..90 degrees", lat)
        if not -180.0 <= lon <= 180.0:
            self.fail(f"{fld}[1]", "a longitude in -180..180 degrees", lon)
        return lat, lon


def _show(value: Any) -> str:
    if isinstance(value, list | dict) and len(value) <= 8:
        text = json.dumps(value)[:200]
    else:
        text = show(value)
    return text if len(text) <= 60 else text[:57] + "..."


def load_plan(path: str | Path) -> QgcPlan:
    """Read and validate a .plan file. Raises PlanError for anything unreadable or malformed."""
    return parse_plan(load_json(path, PlanError), str(path))


def parse_plan(data: Any, source: str = "<plan>") -> QgcPlan:
    """Validate an already-decoded .plan JSON document."""
    r = _Reader(source)
    top = r.mapping(data, "(top level)")
    if top.get("fileType") != "Plan":
        r.fail("fileType", '"Plan" (a QGroundControl plan file)', top.get("fileType"))
    r.version(top, "version")

    mission = r.mapping(top.get("mission", {}), "mission")
    r.version(mission, "mission.version")
    home = None
    if mission.get("plannedHomePosition") is not None:
        raw_home = mission["plannedHomePosition"]
        lat, lon = r.lat_lon(raw_home, "mission.plannedHomePosition")
        alt = r.number(raw_home[2], "mission.plannedHomePosition[2]") if len(raw_home) > 2 else 0.0
        home = GeodeticPoint(lat, lon, alt)

    positions, complex_items = _mission_items(r, mission)
    circles, polygons = _geofence(r, top.get("geoFence"))

    rally = top.get("rallyPoints")
    rally_points = 0
    if rally is not None:
        rally = r.mapping(rally, "rallyPoints")
        r.version(rally, "rallyPoints.version")
        rally_points = len(r.array(rally.get("points", []), "rallyPoints.points"))

    def optional_speed(key: str) -> float | None:
        value = mission.get(key)
        return None if value is None else r.number(value, f"mission.{key}", positive=True)

    vehicle_type = mission.get("vehicleType")
    if vehicle_type is not None and (isinstance(vehicle_type, bool)
                                     or not isinstance(vehicle_type, int)):  # fmt: skip
        r.fail("mission.vehicleType", "an integer (MAV_TYPE)", vehicle_type)
    return QgcPlan(
        source=source,
        planned_home=home,
        circles=circles,
        polygons=polygons,
        positions=positions,
        complex_items=complex_items,
        rally_points=rally_points,
        vehicle_type=vehicle_type,
        cruise_speed_m_s=optional_speed("cruiseSpeed"),
        hover_speed_m_s=optional_speed("hoverSpeed"),
    )


def _mission_items(
    r: _Reader, mission: Mapping[str, Any]
) -> tuple[tuple[PlannedPosition, ...], tuple[str, ...]]:
    positions: list[PlannedPosition] = []
    complex_items: list[str] = []
    for k, raw in enumerate(r.array(mission.get("items", []), "mission.items")):
        fld = f"mission.items[{k}]"
        item = r.mapping(raw, fld)
        kind = item.get("type")
        if kind == "ComplexItem":
            complex_items.append(f"{fld} ({item.get('complexItemType', 'complex item')})")
            continue
        if kind != "SimpleItem":
            r.fail(f"{fld}.type", '"SimpleItem" or "ComplexItem"', kind)
        command = item.get("command")
        if isinstance(command, bool) or not isinstance(command, int):
            r.fail(f"{fld}.command", "an integer MAV_CMD id", command)
        if command not in _POSITIONED_NAV_COMMANDS:
            continue  # DO_/CONDITION_ items, RTL, ...: no position to fly to
        frame = item.get("frame")
        if isinstance(frame, bool) or not isinstance(frame, int):
            r.fail(f"{fld}.frame", "an integer MAV_FRAME", frame)
        params = r.array(item.get("params"), f"{fld}.params")
        if len(params) != 7:
            r.fail(f"{fld}.params", "7 values [p1, p2, p3, p4, lat, lon, alt]", params)
        if params[4] is None or params[5] is None:
            continue  # "current position" items (e.g. takeoff in place): no planned point
        lat, lon = r.lat_lon(params[4:6], f"{fld}.params[4:6]")
        if lat == 0.0 and lon == 0.0:
            continue  # QGC writes 0, 0 for "here"
        alt = 0.0 if params[6] is None else r.number(params[6], f"{fld}.params[6]")
        yaw = params[3]
        if yaw is not None:
            yaw = r.number(yaw, f"{fld}.params[3]")
        positions.append(PlannedPosition(k, command, frame, lat, lon, alt, yaw))
    return tuple(positions), tuple(complex_items)


def _geofence(r: _Reader, raw: Any) -> tuple[tuple[FenceCircle, ...], tuple[FencePolygon, ...]]:
    if raw is None:
        return (), ()
    fence = r.mapping(raw, "geoFence")
    r.version(fence, "geoFence.version")
    circles: list[FenceCircle] = []
    for k, raw_circle in enumerate(r.array(fence.get("circles", []), "geoFence.circles")):
        fld = f"geoFence.circles[{k}]"
        entry = r.mapping(raw_circle, fld)
        r.version(entry, f"{fld}.version", "geoFence.circles[].version")
        circle = r.mapping(entry.get("circle"), f"{fld}.circle")
        lat, lon = r.lat_lon(circle.get("center"), f"{fld}.circle.center")
        radius = r.number(circle.get("radius"), f"{fld}.circle.radius", positive=True)
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            r.fail(f"{fld}.inclusion", "true or false", inclusion)
        circles.append(FenceCircle(GeodeticPoint(lat, lon), radius, inclusion, fld))

    polygons: list[FencePolygon] = []
    raw_polygons = [
        (f"geoFence.polygons[{k}]", p)
        for k, p in enumerate(r.array(fence.get("polygons", []), "geoFence.polygons"))
    ]
    if fence.get("polygon"):  # version 1: one keep-in polygon, a bare vertex list
        raw_polygons.append(("geoFence.polygon", {"polygon": fence["polygon"], "inclusion": True}))
    for fld, raw_polygon in raw_polygons:
        entry = r.mapping(raw_polygon, fld)
        if fld != "geoFence.polygon":
            r.version(entry, f"{fld}.version", "geoFence.polygons[].version")
        vertices = r.array(entry.get("polygon"), f"{fld}.polygon")
        points = tuple(r.lat_lon(v, f"{fld}.polygon[{i}]") for i, v in enumerate(vertices))
        inclusion = entry.get("inclusion", True)
        if not isinstance(inclusion, bool):
            r.fail(f"{fld}.inclusion", "true or false", inclusion)
        polygons.append(FencePolygon(points, inclusion, fld))
    return tuple(circles), tuple(polygons)
