"""Mission files: read (genex_companion.files), validated once into mission.model's dataclasses.

Everything downstream works in the mission's math frame (x east, y north, z up, heading from +x
toward +y, pitch up positive). A file written with `frame: ned` (x north, y east, z down,
heading = compass yaw from north, clockwise) is converted here, through genex_companion.frames.
Errors are MissionError, whose text names the file, the field and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

from genex_companion import frames
from genex_companion.core.gates import Gate
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams
from genex_companion.files.fields import Fields
from genex_companion.files.yaml12 import load_yaml, parse_yaml
from genex_companion.mission.checks import check_coordinates, check_endpoints, route_gates
from genex_companion.mission.model import (
    DEFAULT_ALTITUDE_M,
    FRAMES,
    MAX_MAGNITUDE,
    MAX_OBSTACLES,
    MAX_SAFETY_RADIUS_M,
    Destination,
    GeodeticMission,
    Mission,
    MissionError,
    SimulationParams,
    StartState,
    VehicleParams,
)
from genex_companion.mission.placement import lla_to_file_m

# --- parsing ------------------------------------------------------------------------------

_TOP_KEYS = ("name", "frame", "start", "destination", "obstacles", "altitude_m", "route",
             "guidance", "barrier", "vehicle", "simulation", "description")  # fmt: skip
# YAML key -> GuidanceParams field
_GUIDANCE_KEYS = {
    "n": "n", "t_go_mode": "t_go_mode", "t_go_floor_s": "t_go_floor_s",
    "accel_limit_m_s2": "accel_limit_m_s2", "t_switch_s": "t_switch_s",
    "capture_radius_m": "capture_radius_m", "switch_radius_m": "switch_radius_m",
    "min_speed_m_s": "min_speed_m_s",
}  # fmt: skip
_BARRIER_KEYS = {
    "enabled": "barrier_enabled", "rho": "barrier_rho",
    "safety_radius_m": "barrier_safety_radius_m", "mu": "barrier_mu",
    "d_min_m": "barrier_d_min_m", "closing_weight": "barrier_closing_weight",
    "closing_ramp": "barrier_closing_ramp",
    "reference_speed_m_s": "barrier_reference_speed_m_s",
    "tie_sin": "barrier_tie_sin", "literal_eq22": "literal_eq22",
}  # fmt: skip


_NO_VALUE = object()


class _Parser(Fields):
    """Fields with the mission's conventions: every number within MAX_MAGNITUDE, `*_m`
    vectors within MAX_COORDINATE_M of the origin."""

    def __init__(self, source: str) -> None:
        super().__init__(source, MissionError)

    def fail(self, fld: str, expected: str, got: Any = _NO_VALUE, *, show_got: bool = True) -> None:
        if show_got and got is not _NO_VALUE:
            super().fail(fld, expected, got)
        super().fail(fld, expected)

    def number(self, value: Any, fld: str, *, minimum: float | None = None,
               exclusive: bool = False, maximum: float | None = None) -> float:  # fmt: skip
        return super().number(value, fld, minimum=minimum, exclusive=exclusive,
                              maximum=maximum, magnitude=MAX_MAGNITUDE)  # fmt: skip

    def vector(self, value: Any, fld: str, dim: int | None) -> tuple[float, ...]:
        want = f"a list of {dim} numbers" if dim else "a list of 2 or 3 numbers"
        if not isinstance(value, list | tuple):
            self.fail(fld, want, value)
        if (dim is not None and len(value) != dim) or (dim is None and len(value) not in (2, 3)):
            self.fail(fld, want + (f" (this mission is {dim}D)" if dim else ""), value)
        out = tuple(self.number(x, f"{fld}[{k}]") for k, x in enumerate(value))
        if fld.endswith("_m"):
            check_coordinates(self, fld, out)
        return out


def load_mission(path: str | Path, *, local_frame: Any = None) -> Mission:
    """Read and validate a mission file. Raises MissionError (never anything else for bad
    content; a missing, unreadable, oversized or non-regular file is a MissionError too).
    `local_frame`: a geodesy.LocalFrame to place `*_lla` fields in (default: about the file's
    origin_lla). File limits and the YAML dialect: genex_companion.files (docs/missions.md)."""
    data = load_yaml(path, MissionError)
    return parse_mission(data, str(path), local_frame=local_frame)


def parse_mission_text(text: str, source: str = "<mission>", *, local_frame: Any = None) -> Mission:
    """Validate mission YAML text; `source` names it in errors."""
    return parse_mission(parse_yaml(text, source, MissionError), source, local_frame=local_frame)


def parse_mission(data: Any, source: str = "<mission>", *, local_frame: Any = None) -> Mission:
    """Validate an already-parsed mission mapping."""
    P = _Parser(source)
    data, geodetic = _resolve_geodetic(P, data, local_frame)
    top = P.mapping(data, "(top level)", _TOP_KEYS)

    name = P.required(top, "name", "name")
    if not isinstance(name, str) or not name.strip():
        P.fail("name", "a non-empty string", name)
    if not name.isprintable():  # it is printed and logged: no newline, no terminal escape
        P.fail("name", "a name of printable characters (no newline, tab or escape)", name)
    frame = top.get("frame", "enu")
    if frame not in FRAMES:
        P.fail("frame", f"one of {', '.join(FRAMES)}", frame)

    s = P.mapping(P.required(top, "start", "start"), "start",
                  ("position_m", "speed_m_s", "heading_deg", "pitch_deg"))  # fmt: skip
    start_pos = P.vector(P.required(s, "position_m", "start.position_m"), "start.position_m", None)
    dim = len(start_pos)
    speed = P.number(P.required(s, "speed_m_s", "start.speed_m_s"), "start.speed_m_s",
                     minimum=0.0, exclusive=True)  # fmt: skip
    start_heading = P.number(P.required(s, "heading_deg", "start.heading_deg"), "start.heading_deg")
    start_pitch = _pitch(P, s, "start", dim)

    d = P.mapping(P.required(top, "destination", "destination"), "destination",
                  ("position_m", "heading_deg", "pitch_deg"))  # fmt: skip
    dest_pos = P.vector(P.required(d, "position_m", "destination.position_m"),
                        "destination.position_m", dim)  # fmt: skip
    dest_heading = P.number(P.required(d, "heading_deg", "destination.heading_deg"),
                            "destination.heading_deg")  # fmt: skip
    dest_pitch = _pitch(P, d, "destination", dim)

    raw_obs = top.get("obstacles", [])
    if raw_obs is None:
        raw_obs = []
    raw_obs = P.sequence(raw_obs, "obstacles", "a list of {center_m, radius_m} entries",
                         max_items=MAX_OBSTACLES)  # fmt: skip
    obstacles = []
    for k, ob in enumerate(raw_obs):
        fld = f"obstacles[{k}]"
        m = P.mapping(ob, fld, ("center_m", "radius_m", "safety_radius_m", "mu", "name"))
        c = P.vector(P.required(m, "center_m", f"{fld}.center_m"), f"{fld}.center_m", dim)
        r = P.number(P.required(m, "radius_m", f"{fld}.radius_m"), f"{fld}.radius_m",
                     minimum=0.0, exclusive=True)  # fmt: skip
        rs = m.get("safety_radius_m")
        rs = None if rs is None else P.number(rs, f"{fld}.safety_radius_m", minimum=0.0,
                                              maximum=MAX_SAFETY_RADIUS_M)  # fmt: skip
        mu = m.get("mu")
        mu = None if mu is None else P.number(mu, f"{fld}.mu", minimum=0.0)
        obstacles.append((c, r, rs, mu))

    altitude = top.get("altitude_m")
    if altitude is not None and dim == 3:
        P.fail("altitude_m", "no altitude_m in a 3D mission (z is in the positions)",
               show_got=False)  # fmt: skip
    altitude_m = DEFAULT_ALTITUDE_M if altitude is None else P.number(altitude, "altitude_m",
                                                                       minimum=0.0)  # fmt: skip

    # --- frame conversion: the one place is genex_companion.frames ---
    if frame == "ned":
        start_pos = _ned_to_enu(start_pos)
        dest_pos = _ned_to_enu(dest_pos)
        obstacles = [(_ned_to_enu(c), r, rs, mu) for c, r, rs, mu in obstacles]
        start_heading_rad = frames.yaw_ned_rad_to_heading_enu_rad(math.radians(start_heading))
        dest_heading_rad = frames.yaw_ned_rad_to_heading_enu_rad(math.radians(dest_heading))
    else:
        start_heading_rad = math.radians(start_heading)
        dest_heading_rad = math.radians(dest_heading)
    obstacle_objs = tuple(Obstacle(c, r, rs, mu) for c, r, rs, mu in obstacles)

    start = StartState(start_pos, speed, start_heading_rad, math.radians(start_pitch))
    destination = Destination(dest_pos, dest_heading_rad, math.radians(dest_pitch))
    check_endpoints(P, frame, start_pos, dest_pos, obstacle_objs)

    guidance = _guidance(P, top)
    if speed < guidance.min_speed_m_s:
        P.fail("start.speed_m_s", f"a speed >= guidance.min_speed_m_s "
               f"({guidance.min_speed_m_s:g} m/s; below it there is no velocity normal to steer)",
               speed)  # fmt: skip
    vehicle = _section(P, top, "vehicle", VehicleParams, {"width_m": 0.0, "margin_m": 0.0})
    simulation = _simulation(P, top)
    route = _route(P, top, obstacle_objs, vehicle.min_gap_m)
    return Mission(
        name=name.strip(), dim=dim, frame=frame, start=start, destination=destination,
        obstacles=obstacle_objs, altitude_m=altitude_m, guidance=guidance, vehicle=vehicle,
        simulation=simulation, route=route, source=source, geodetic=geodetic,
    )  # fmt: skip


def _pitch(P: _Parser, m: Mapping[str, Any], where: str, dim: int) -> float:
    if dim == 2:
        if "pitch_deg" in m:
            P.fail(f"{where}.pitch_deg", "no pitch_deg in a 2D mission (positions have 2 numbers)",
                   show_got=False)  # fmt: skip
        return 0.0
    pitch = P.number(P.required(m, "pitch_deg", f"{where}.pitch_deg"), f"{where}.pitch_deg")
    if not -90.0 < pitch < 90.0:
        P.fail(f"{where}.pitch_deg", "a pitch strictly between -90 and 90 degrees", pitch)
    return pitch


def _ned_to_enu(v: tuple[float, ...]) -> tuple[float, ...]:
    if len(v) == 2:
        out = frames.ned_to_enu((v[0], v[1], 0.0))
        return (float(out[0]), float(out[1]))
    out = frames.ned_to_enu(v)
    return (float(out[0]), float(out[1]), float(out[2]))


def _guidance(P: _Parser, top: Mapping[str, Any]) -> GuidanceParams:
    values: dict[str, Any] = {}
    defaults = GuidanceParams()
    for section, keys in (("guidance", _GUIDANCE_KEYS), ("barrier", _BARRIER_KEYS)):
        raw = top.get(section)
        if raw is None:
            continue
        m = P.mapping(raw, section, tuple(keys))
        for key, value in m.items():
            fname = keys[key]
            fld = f"{section}.{key}"
            default = getattr(defaults, fname)
            if isinstance(default, bool):
                values[fname] = P.boolean(value, fld)
            elif isinstance(default, str):
                if not isinstance(value, str):
                    P.fail(fld, "a string", value)
                values[fname] = value
            elif fname == "barrier_reference_speed_m_s" and value is None:
                values[fname] = None  # no speed scaling
            elif fname == "accel_limit_m_s2":
                if (
                    isinstance(value, bool) or not isinstance(value, int | float) or not (value > 0)
                ):  # inf (no limit) is allowed offline
                    P.fail(fld, "a number > 0", value)
                values[fname] = float(value)
            elif fname == "barrier_safety_radius_m":
                values[fname] = P.number(value, fld, maximum=MAX_SAFETY_RADIUS_M)
            else:
                values[fname] = P.number(value, fld)
    try:
        return GuidanceParams(**values)
    except ValueError as exc:
        name, _, rest = str(exc).partition(": ")
        sections = (("guidance", _GUIDANCE_KEYS), ("barrier", _BARRIER_KEYS))
        fld = next(
            (f"{sec}.{k}" for sec, keys in sections for k, f in keys.items() if f == name), name
        )
        raise MissionError(f"{P.source}: {fld}: {rest}", path=P.source, field=fld) from None


def _section(P: _Parser, top: Mapping[str, Any], section: str, cls: type, minima: dict):
    raw = top.get(section)
    if raw is None:
        return cls()
    names = tuple(f.name for f in fields(cls))
    m = P.mapping(raw, section, names)
    values = {k: P.number(v, f"{section}.{k}", minimum=minima.get(k)) for k, v in m.items()}
    return cls(**values)


def _simulation(P: _Parser, top: Mapping[str, Any]) -> SimulationParams:
    raw = top.get("simulation")
    if raw is None:
        return SimulationParams()
    m = P.mapping(raw, "simulation", ("dt_s", "t_max_s", "reach_tolerance_m"))
    values: dict[str, Any] = {}
    if "dt_s" in m:
        values["dt_s"] = P.number(m["dt_s"], "simulation.dt_s", minimum=0.0, exclusive=True)
        if values["dt_s"] > 0.1:
            P.fail("simulation.dt_s", "a step <= 0.1 s", m["dt_s"])
    if m.get("t_max_s") is not None:
        values["t_max_s"] = P.number(m["t_max_s"], "simulation.t_max_s", minimum=0.0,
                                     exclusive=True)  # fmt: skip
    if "reach_tolerance_m" in m:
        values["reach_tolerance_m"] = P.number(m["reach_tolerance_m"],
                                               "simulation.reach_tolerance_m", minimum=0.0,
                                               exclusive=True)  # fmt: skip
    return SimulationParams(**values)


def _route(P: _Parser, top: Mapping[str, Any], obstacles: tuple[Obstacle, ...],
           min_gap_m: float) -> tuple[Gate, ...] | None:  # fmt: skip
    raw = top.get("route")
    if raw is None:
        return None
    want = "a list of [i, j] obstacle-number pairs (numbered from 1 in file order)"
    if not isinstance(raw, list):
        P.fail("route", want, raw)
    pairs = []
    n = len(obstacles)
    for k, pair in enumerate(raw):
        fld = f"route[{k}]"
        if (
            not isinstance(pair, list)
            or len(pair) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) for x in pair)
        ):
            P.fail(fld, "a pair [i, j] of obstacle numbers", pair)  # fmt: skip
        i, j = pair
        if not (1 <= i <= n and 1 <= j <= n) or i == j:
            if n < 2:
                P.fail(fld, f"no route entries (a gate needs two obstacles, the mission has {n})",
                       show_got=False)  # fmt: skip
            P.fail(fld, f"two different obstacle numbers between 1 and {n}", pair)
        pairs.append((i - 1, j - 1))
    return route_gates(P, pairs, obstacles, min_gap_m)


# --- geodetic fields: origin_lla, *_lla (docs/keep-out-zones.md) ----------------------------

_LLA_KEYS = (("start", "position_lla", "position_m"), ("destination", "position_lla", "position_m"))


def _has_lla(data: Mapping[str, Any]) -> bool:
    entries = [data.get(section) for section, _, _ in _LLA_KEYS]
    obstacles = data.get("obstacles")
    if isinstance(obstacles, list):
        entries += obstacles
    return "origin_lla" in data or any(
        isinstance(e, Mapping) and ("position_lla" in e or "center_lla" in e) for e in entries
    )


def _resolve_geodetic(
    P: _Parser, data: Any, local_frame: Any
) -> tuple[Any, GeodeticMission | None]:
    """Replace `*_lla` positions by metric ones in the file's frame (about `local_frame`, or
    origin_lla with the WGS84 projection). Returns (data to validate, the geodetic fields)."""
    if not isinstance(data, Mapping) or not _has_lla(data):
        return data, None
    from genex_companion.geodesy import GeodeticPoint, LocalFrame

    if "origin_lla" not in data:
        P.fail("origin_lla", "this key when positions are given as *_lla: [lat, lon, alt] of the "
               "local frame's origin (the EKF origin), or vehicle", show_got=False)  # fmt: skip
    raw_origin = data["origin_lla"]
    origin = None
    if raw_origin != "vehicle":
        values = P.vector(raw_origin, "origin_lla", 3)
        try:
            origin = GeodeticPoint(*values)
        except ValueError as exc:
            P.fail("origin_lla", f"a valid [lat, lon, alt] ({exc})", show_got=False)
    frame = local_frame
    if frame is None:
        if origin is None:
            P.fail("origin_lla", "a point [lat, lon, alt] for use off the vehicle: `vehicle` is "
                   "known only once connected (genex-companion check --origin LAT,LON,ALT)",
                   show_got=False)  # fmt: skip
        frame = LocalFrame(origin, "wgs84")
    ned_file = data.get("frame", "enu") == "ned"

    def lla(value: Any, fld: str) -> tuple[float, ...]:
        out = P.vector(value, fld, None)
        for k, lo, hi in ((0, -90.0, 90.0), (1, -180.0, 180.0)):
            if not lo <= out[k] <= hi:
                P.fail(f"{fld}[{k}]", f"a {'latitude' if k == 0 else 'longitude'} in "
                       f"{lo:g}..{hi:g} degrees", out[k])  # fmt: skip
        return out

    out = dict(data)
    out.pop("origin_lla")
    placed_lla: dict[str, tuple[float, ...]] = {}
    for section, lla_key, m_key in _LLA_KEYS:
        entry = data.get(section)
        if isinstance(entry, Mapping) and lla_key in entry:
            if m_key in entry:
                P.fail(f"{section}.{lla_key}", f"either {m_key} or {lla_key}, not both",
                       show_got=False)  # fmt: skip
            entry = dict(entry)
            placed_lla[section] = lla(entry.pop(lla_key), f"{section}.{lla_key}")
            entry[m_key] = lla_to_file_m(frame, placed_lla[section], ned_file)
            out[section] = entry
    obstacle_lla: list[tuple[float, ...] | None] = []
    if isinstance(data.get("obstacles"), list):
        placed = []
        for k, ob in enumerate(data["obstacles"][: MAX_OBSTACLES + 1]):
            center = None
            if isinstance(ob, Mapping) and "center_lla" in ob:
                if "center_m" in ob:
                    P.fail(f"obstacles[{k}].center_lla", "either center_m or center_lla, not both",
                           show_got=False)  # fmt: skip
                ob = dict(ob)
                center = lla(ob.pop("center_lla"), f"obstacles[{k}].center_lla")
                ob["center_m"] = lla_to_file_m(frame, center, ned_file)
            placed.append(ob)
            obstacle_lla.append(center)
        out["obstacles"] = placed + data["obstacles"][MAX_OBSTACLES + 1 :]
    geodetic = GeodeticMission(origin, frame, placed_lla.get("start"),
                               placed_lla.get("destination"), tuple(obstacle_lla))  # fmt: skip
    return out, geodetic
