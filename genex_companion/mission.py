"""Mission files: YAML, validated once at the edge into frozen dataclasses (docs/missions.md).

Everything downstream works in the mission's math frame (x east, y north, z up, heading from +x
toward +y, pitch up positive). A file written with `frame: ned` (x north, y east, z down,
heading = compass yaw from north, clockwise) is converted here, through genex_companion.frames.
Errors are MissionError, whose text names the file, the field and what was expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import yaml

from genex_companion import frames
from genex_companion.core.gates import Gate, make_gate
from genex_companion.core.geometry import Obstacle, direction_from_angles, surface_distance_m
from genex_companion.core.guidance import GuidanceParams

DEFAULT_ALTITUDE_M = 10.0
# Any number in a mission is at most this big: beyond it products in the law overflow (and no
# real parameter is near it).
MAX_MAGNITUDE = 1e6
# Positions are in a local frame about the mission's (or the EKF's) origin [m].
MAX_COORDINATE_M = 1e5
# Start to destination [m]: far beyond any obstacle-avoidance leg; it bounds the planner's
# fly-outs (their step count grows with the leg's length).
MAX_LEG_M = 1e4
# A barrier zone is metres to tens of metres (the paper: 5 and 9 m); the planner's detour
# points stand off by it, so a huge one sends its fly-outs kilometres away.
MAX_SAFETY_RADIUS_M = 1e3
FRAMES = ("enu", "ned")


class MissionError(ValueError):
    """A mission file that cannot be flown as written. str() is one line: file, field, expected."""

    def __init__(self, message: str, *, path: str | None = None, field: str | None = None):
        super().__init__(message)
        self.path = path
        self.field = field


@dataclass(frozen=True)
class StartState:
    """position_m [m], speed_m_s [m/s] (> 0), heading_rad (math frame), pitch_rad (0 in 2D)."""

    position_m: tuple[float, ...]
    speed_m_s: float
    heading_rad: float
    pitch_rad: float = 0.0

    @property
    def direction(self) -> tuple[float, ...]:
        return direction_from_angles(len(self.position_m), self.heading_rad, self.pitch_rad)

    @property
    def velocity_m_s(self) -> tuple[float, ...]:
        return tuple(self.speed_m_s * d for d in self.direction)


@dataclass(frozen=True)
class Destination:
    """position_m [m]; the final heading_rad / pitch_rad (math frame) to arrive with."""

    position_m: tuple[float, ...]
    heading_rad: float
    pitch_rad: float = 0.0

    @property
    def direction(self) -> tuple[float, ...]:
        return direction_from_angles(len(self.position_m), self.heading_rad, self.pitch_rad)


@dataclass(frozen=True)
class VehicleParams:
    """width_m: the vehicle's span [m]; margin_m: extra room a gap must leave [m].
    A gap narrower than width_m + margin_m is not a gate."""

    width_m: float = 0.5
    margin_m: float = 0.3

    @property
    def min_gap_m(self) -> float:
        return self.width_m + self.margin_m


@dataclass(frozen=True)
class SimulationParams:
    """Offline simulation settings: dt_s [s] RK4 step; t_max_s [s] (None: from the route
    length); reach_tolerance_m [m]: largest miss distance that counts as reached."""

    dt_s: float = 0.001
    t_max_s: float | None = None
    reach_tolerance_m: float = 0.5


@dataclass(frozen=True)
class Mission:
    """A validated mission, math frame. route: gates forced by the file (None: the planner
    chooses). altitude_m: the height a 2D mission is flown at by the daemon [m, up]."""

    name: str
    dim: int
    frame: str
    start: StartState
    destination: Destination
    obstacles: tuple[Obstacle, ...]
    altitude_m: float
    guidance: GuidanceParams
    vehicle: VehicleParams
    simulation: SimulationParams
    route: tuple[Gate, ...] | None = None
    source: str = field(default="<mission>", compare=False)
    geodetic: GeodeticMission | None = field(default=None, compare=False)  # see _resolve_geodetic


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


class _Parser:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, fld: str, expected: str, got: Any = None, *, show_got: bool = True) -> None:
        tail = f", got {_show(got)}" if show_got else ""
        raise MissionError(
            f"{self.source}: {fld}: expected {expected}{tail}", path=self.source, field=fld
        )

    def mapping(self, value: Any, fld: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(fld, "a mapping (key: value)", value)
        for key in value:
            if key not in allowed:
                where = f"{fld}.{key}" if fld != "(top level)" else str(key)
                self.fail(where, f"a known key (one of: {', '.join(allowed)})",
                          show_got=False)  # fmt: skip
        return value

    def required(self, m: Mapping[str, Any], key: str, fld: str) -> Any:
        if key not in m:
            self.fail(fld, "this key to be present", show_got=False)
        return m[key]

    def number(self, value: Any, fld: str, *, minimum: float | None = None,
               exclusive: bool = False, maximum: float = MAX_MAGNITUDE) -> float:  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(fld, "a number", value)
        x = float(value)
        if not math.isfinite(x):
            self.fail(fld, "a finite number", value)
        if abs(x) > MAX_MAGNITUDE:
            self.fail(fld, f"a number of magnitude <= {MAX_MAGNITUDE:g}", value)
        if x > maximum:
            self.fail(fld, f"a number <= {maximum:g}", value)
        if minimum is not None and (x <= minimum if exclusive else x < minimum):
            self.fail(fld, f"a number {'>' if exclusive else '>='} {minimum:g}", value)
        return x

    def boolean(self, value: Any, fld: str) -> bool:
        if not isinstance(value, bool):
            self.fail(fld, "true or false", value)
        return value

    def vector(self, value: Any, fld: str, dim: int | None) -> tuple[float, ...]:
        want = f"a list of {dim} numbers" if dim else "a list of 2 or 3 numbers"
        if not isinstance(value, list | tuple):
            self.fail(fld, want, value)
        if (dim is not None and len(value) != dim) or (dim is None and len(value) not in (2, 3)):
            self.fail(fld, want + (f" (this mission is {dim}D)" if dim else ""), value)
        out = tuple(self.number(x, f"{fld}[{k}]") for k, x in enumerate(value))
        if fld.endswith("_m"):
            for k, x in enumerate(out):
                if abs(x) > MAX_COORDINATE_M:
                    self.fail(f"{fld}[{k}]", f"a coordinate within {MAX_COORDINATE_M:g} m of the "
                              "mission's origin", x)  # fmt: skip
        return out


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def load_mission(path: str | Path, *, local_frame: Any = None) -> Mission:
    """Read and validate a mission file. Raises MissionError (never anything else for bad
    content; a missing or unreadable file is a MissionError too). `local_frame`: a
    geodesy.LocalFrame to place `*_lla` fields in (default: about the file's origin_lla)."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise MissionError(f"{source}: cannot read the file ({exc.strerror or exc})",
                           path=source) from None  # fmt: skip
    except UnicodeDecodeError:
        raise MissionError(f"{source}: (file): expected a UTF-8 text file", path=source) from None
    return parse_mission_text(text, source, local_frame=local_frame)


class _MissionLoader(yaml.SafeLoader):
    """SafeLoader that reads `1e-3` as a number (YAML 1.2; PyYAML's 1.1 rules make it the
    string '1e-3', which a user cannot tell from a number in an error) and refuses duplicate
    keys (YAML allows the last one to win silently, hiding a typo'd edit)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: set = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:
                continue  # unhashable: the base class reports it
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark
                )
        return super().construct_mapping(node, deep=deep)


_MissionLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def parse_mission_text(text: str, source: str = "<mission>", *, local_frame: Any = None) -> Mission:
    """Validate mission YAML text; `source` names it in errors."""
    try:
        data = yaml.load(text, Loader=_MissionLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise MissionError(f"{source}: (file): expected valid YAML, {problem}{where}",
                           path=source) from None  # fmt: skip
    except RecursionError:
        raise MissionError(f"{source}: (file): expected valid YAML, nested too deeply",
                           path=source) from None  # fmt: skip
    return parse_mission(data, source, local_frame=local_frame)


def parse_mission(data: Any, source: str = "<mission>", *, local_frame: Any = None) -> Mission:
    """Validate an already-parsed mission mapping."""
    P = _Parser(source)
    data, geodetic = _resolve_geodetic(P, data, local_frame)
    top = P.mapping(data, "(top level)", _TOP_KEYS)

    name = P.required(top, "name", "name")
    if not isinstance(name, str) or not name.strip():
        P.fail("name", "a non-empty string", name)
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
    if not isinstance(raw_obs, list):
        P.fail("obstacles", "a list of {center_m, radius_m} entries", raw_obs)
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
    for label, point in (("start.position_m", start_pos), ("destination.position_m", dest_pos)):
        for k, ob in enumerate(obstacle_objs):
            if surface_distance_m(point, ob) <= 0.0:
                P.fail(label, f"a point outside every obstacle, but it is inside obstacles[{k}] "
                       f"(centre {list(raw_obs[k]['center_m'])}, radius {ob.radius_m:g} m)",
                       show_got=False)  # fmt: skip
    if math.dist(start_pos, dest_pos) < 1e-6:
        P.fail("destination.position_m", "a point different from start.position_m",
               show_got=False)  # fmt: skip
    if math.dist(start_pos, dest_pos) > MAX_LEG_M:
        P.fail("destination.position_m", f"a point within {MAX_LEG_M:g} m of start.position_m "
               f"(it is {math.dist(start_pos, dest_pos):.0f} m away; split a longer mission)",
               show_got=False)  # fmt: skip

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
                if isinstance(value, bool) or not isinstance(value, int | float) or not (
                    value > 0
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
    gates = []
    n = len(obstacles)
    for k, pair in enumerate(raw):
        fld = f"route[{k}]"
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in pair)):
            P.fail(fld, "a pair [i, j] of obstacle numbers", pair)  # fmt: skip
        i, j = pair
        if not (1 <= i <= n and 1 <= j <= n) or i == j:
            if n < 2:
                P.fail(fld, f"no route entries (a gate needs two obstacles, the mission has {n})",
                       show_got=False)  # fmt: skip
            P.fail(fld, f"two different obstacle numbers between 1 and {n}", pair)
        gate = make_gate(obstacles, i - 1, j - 1, min_gap_m)
        if gate is None:
            P.fail(fld, f"a gap wider than vehicle width + margin ({min_gap_m:g} m) between "
                   f"obstacles {i} and {j}", show_got=False)  # fmt: skip
        gates.append(gate)
    return tuple(gates)


# --- geodetic fields: origin_lla, *_lla (docs/keep-out-zones.md; added by the ops helper) ---------


@dataclass(frozen=True)
class GeodeticMission:
    """How a mission written with `*_lla` fields was placed, kept so that the daemon can place
    it again about the vehicle's own EKF origin with the autopilot's projection.

    origin: the file's origin_lla (None for `origin_lla: vehicle`). frame: the LocalFrame its
    metric fields were computed in. raw: the file's parsed YAML.
    """

    origin: Any
    frame: Any
    raw: Any = field(compare=False, repr=False)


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
    origin_lla with the WGS84 projection). Returns (data to validate, how it was placed)."""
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

    def place(value: Any, fld: str) -> list[float]:
        lla = P.vector(value, fld, None)
        for k, lo, hi in ((0, -90.0, 90.0), (1, -180.0, 180.0)):
            if not lo <= lla[k] <= hi:
                P.fail(f"{fld}[{k}]", f"a {'latitude' if k == 0 else 'longitude'} in "
                       f"{lo:g}..{hi:g} degrees", lla[k])  # fmt: skip
        alt = lla[2] if len(lla) == 3 else frame.origin.alt_m
        n, e, d = (float(x) for x in frame.to_ned(lla[0], lla[1], alt))
        point = [n, e, d] if ned_file else [e, n, -d]
        return point[: len(lla)]

    out = dict(data)
    out.pop("origin_lla")
    for section, lla_key, m_key in _LLA_KEYS:
        entry = data.get(section)
        if isinstance(entry, Mapping) and lla_key in entry:
            if m_key in entry:
                P.fail(f"{section}.{lla_key}", f"either {m_key} or {lla_key}, not both",
                       show_got=False)  # fmt: skip
            entry = dict(entry)
            entry[m_key] = place(entry.pop(lla_key), f"{section}.{lla_key}")
            out[section] = entry
    if isinstance(data.get("obstacles"), list):
        placed = []
        for k, ob in enumerate(data["obstacles"]):
            if isinstance(ob, Mapping) and "center_lla" in ob:
                if "center_m" in ob:
                    P.fail(f"obstacles[{k}].center_lla", "either center_m or center_lla, not both",
                           show_got=False)  # fmt: skip
                ob = dict(ob)
                ob["center_m"] = place(ob.pop("center_lla"), f"obstacles[{k}].center_lla")
            placed.append(ob)
        out["obstacles"] = placed
    return out, GeodeticMission(origin, frame, data)


# --- back to the file's frame (for outputs the user compares with the file) ------------------


def vectors_to_file_frame(mission: Mission, vectors_m: Any) -> Any:
    """Math-frame vector(s), shape (D,) or (N, D), in the frame the file was written in."""
    import numpy as np

    v = np.asarray(vectors_m, dtype=float)
    if mission.frame == "enu":
        return v
    if v.shape[-1] == 3:
        return frames.enu_to_ned(v)
    padded = np.concatenate([v, np.zeros((*v.shape[:-1], 1))], axis=-1)
    return frames.enu_to_ned(padded)[..., :2]


def heading_to_file_frame_rad(mission: Mission, heading_rad: Any) -> Any:
    """Math heading(s) [rad] in the file's convention (NED files: compass yaw from north)."""
    import numpy as np

    if mission.frame == "enu":
        return heading_rad
    if np.ndim(heading_rad) == 0:
        return frames.heading_enu_rad_to_yaw_ned_rad(float(heading_rad))
    # frames' converter is scalar; keep the one place for the convention
    return np.array([frames.heading_enu_rad_to_yaw_ned_rad(float(h)) for h in heading_rad])
