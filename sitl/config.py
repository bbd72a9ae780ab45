"""The built-in vehicle's configuration file (config/vehicle.yaml), validated once into dataclasses.

Every error is one line naming the file, the field and what was expected (`VehicleConfigError`,
`FILE: FIELD: expected ...`). Files are read by genex_companion.files: YAML 1.2, or JSON for a
.plan/.json fence, regular files only, size and nesting bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from genex_companion.files.errors import FileError
from genex_companion.files.fields import show
from genex_companion.files.jsonfile import load_json
from genex_companion.files.yaml12 import load_yaml
from genex_companion.mavlink.autopilot import Autopilot

from .dynamics import MultirotorParams
from .params import ARDUPILOT_PARAMS, PX4_PARAMS

MODELS = ("multirotor", "constant-speed-2d", "constant-speed-3d")
# Fence circles the vehicle holds (the companion's planner takes at most 200 obstacles).
MAX_FENCE_CIRCLES = 200


class VehicleConfigError(FileError):
    """A configuration or fence file that cannot be used; the message says where and why."""


@dataclass(frozen=True)
class Home:
    lat_deg: float = 47.397742  # PX4 SITL default home (Zurich)
    lon_deg: float = 8.545594
    alt_m: float = 488.0  # AMSL


@dataclass(frozen=True)
class FenceCircle:
    """A circular keep-out zone (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION) or keep-in (inclusion)."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = False


@dataclass(frozen=True)
class Noise:
    seed: int | None = None
    position_std_m: float = 0.0
    velocity_std_m_s: float = 0.0
    attitude_std_rad: float = 0.0

    @property
    def enabled(self) -> bool:
        return any((self.position_std_m, self.velocity_std_m_s, self.attitude_std_rad))


@dataclass(frozen=True)
class FlavorConfig:
    """Per-autopilot settings that are not MAVLink parameters."""

    ekf_ready_s: float  # position estimate (GPS) available this long after boot
    attitude_ready_s: float  # arming in a non-position mode possible this long after boot
    takeoff_spool_s: float  # from NAV_TAKEOFF to lift-off
    rc_throttle: str = "center"  # ArduPilot manual-throttle modes: "center" holds, "low" sinks
    offboard_min_stream_s: float = 1.0  # PX4: setpoints at > 2 Hz this long before OFFBOARD
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class VehicleConfig:
    model: str = "multirotor"
    constant_speed_m_s: float = 5.0
    home: Home = Home()
    heading_deg: float = 0.0
    multirotor: MultirotorParams = field(default_factory=MultirotorParams)
    wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise: Noise = Noise()
    physics_rate_hz: float = 200.0
    px4: FlavorConfig = FlavorConfig(ekf_ready_s=1.0, attitude_ready_s=0.5, takeoff_spool_s=0.5)
    ardupilot: FlavorConfig = FlavorConfig(
        ekf_ready_s=4.0, attitude_ready_s=2.0, takeoff_spool_s=2.4
    )
    fence: tuple[FenceCircle, ...] = ()

    def flavor(self, autopilot: Autopilot) -> FlavorConfig:
        return self.px4 if autopilot is Autopilot.PX4 else self.ardupilot


# A `where` is either a file's root, "FILE:", or a field in it, "FILE: a.b[2]".


def _at(where: str, key: str) -> str:
    """The field `key` inside `where`."""
    if where.endswith(":"):
        return f"{where} (top level){key}" if key.startswith("[") else f"{where} {key}"
    return f"{where}{key}" if key.startswith("[") else f"{where}.{key}"


def _label(where: str) -> str:
    return f"{where} (top level)" if where.endswith(":") else where


def _fail(where: str, message: str) -> VehicleConfigError:
    return VehicleConfigError(f"{_label(where)}: {message}")


def _num(where: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    ok = not isinstance(value, bool) and isinstance(value, int | float)
    try:
        x = float(value) if ok else math.nan
    except OverflowError:  # an integer beyond a double
        x = math.nan
    if not math.isfinite(x):
        raise _fail(where, f"expected a finite number, got {show(value)}")
    if not lo <= x <= hi:
        raise _fail(where, f"expected a number in [{lo:g}, {hi:g}], got {show(value)}")
    return x


def _mapping(where: str, value: Any, allowed: set[str]) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise _fail(where, f"expected a mapping, got {type(value).__name__}")
    unknown = set(value) - allowed
    if unknown:
        raise _fail(where, f"expected some of {sorted(allowed)}, got unknown field(s) "
                    f"{show(sorted(map(str, unknown)))}")  # fmt: skip
    return value


def _circle(where: str, item: Any) -> FenceCircle:
    d = _mapping(where, item, {"lat_deg", "lon_deg", "radius_m", "inclusion"})
    for key in ("lat_deg", "lon_deg", "radius_m"):
        if key not in d:
            raise _fail(where, f"expected the field {key!r}, it is missing")
    inclusion = d.get("inclusion", False)
    if not isinstance(inclusion, bool):
        raise VehicleConfigError(f"{_at(where, 'inclusion')}: expected true or false")
    return FenceCircle(
        _num(_at(where, "lat_deg"), d["lat_deg"], lo=-90, hi=90),
        _num(_at(where, "lon_deg"), d["lon_deg"], lo=-180, hi=180),
        _num(_at(where, "radius_m"), d["radius_m"], lo=0.1, hi=1e6),
        inclusion,
    )


def parse_fence(where: str, raw: Any) -> tuple[FenceCircle, ...]:
    """A fence: a list of circles, {circles: [...]}, or a QGroundControl .plan's geoFence."""
    if isinstance(raw, dict) and "geoFence" in raw:  # QGC .plan: its one reader
        from genex_companion.qgc_plan import PlanError, parse_plan

        try:
            plan = parse_plan({"fileType": "Plan", **raw}, _label(where))
        except PlanError as exc:
            raise VehicleConfigError(str(exc)) from None
        if len(plan.circles) > MAX_FENCE_CIRCLES:
            raise _fail(where, f"expected at most {MAX_FENCE_CIRCLES} fence circles, got "
                        f"{len(plan.circles)}")  # fmt: skip
        return tuple(
            FenceCircle(c.center.lat_deg, c.center.lon_deg,
                        _num(f"{_label(where)}: {c.field}.circle.radius", c.radius_m, lo=0.1,
                             hi=1e6), c.inclusion)
            for c in plan.circles
        )  # fmt: skip
    if isinstance(raw, dict):
        raw = _mapping(where, raw, {"circles"}).get("circles", [])
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise _fail(where, "expected a list of circles")
    if len(raw) > MAX_FENCE_CIRCLES:
        raise _fail(where, f"expected at most {MAX_FENCE_CIRCLES} circles, got {len(raw)}")
    return tuple(_circle(_at(where, f"[{i}]"), c) for i, c in enumerate(raw))


def _flavor(where: str, raw: Any, default: FlavorConfig, autopilot: Autopilot) -> FlavorConfig:
    d = _mapping(
        where,
        raw,
        {
            "ekf_ready_s",
            "attitude_ready_s",
            "takeoff_spool_s",
            "rc_throttle",
            "params",
            "offboard_min_stream_s",
        },
    )
    out = default
    for key in ("ekf_ready_s", "attitude_ready_s", "takeoff_spool_s", "offboard_min_stream_s"):
        if key in d:
            out = replace(out, **{key: _num(_at(where, key), d[key], lo=0, hi=600)})
    if "rc_throttle" in d:
        if d["rc_throttle"] not in ("center", "low"):
            raise VehicleConfigError(f"{_at(where, 'rc_throttle')}: expected 'center' or 'low'")
        out = replace(out, rc_throttle=d["rc_throttle"])
    specs = {p.name: p for p in (PX4_PARAMS if autopilot is Autopilot.PX4 else ARDUPILOT_PARAMS)}
    params = _mapping(_at(where, "params"), d.get("params"), set(specs))
    checked = {}
    for name, value in params.items():
        spec = specs[name]
        checked[name] = _num(
            _at(where, f"params.{name}"), value, lo=spec.min_value, hi=spec.max_value
        )
    return replace(out, params=checked)


def parse_config(raw: Any, where: str = "vehicle config") -> VehicleConfig:
    """Validate parsed YAML; `where` names the file in errors."""
    where = where if where.endswith(":") else f"{where}:"
    top = _mapping(
        where,
        raw,
        {
            "model",
            "constant_speed_m_s",
            "home",
            "heading_deg",
            "multirotor",
            "wind_ned_m_s",
            "noise",
            "physics_rate_hz",
            "px4",
            "ardupilot",
            "fence",
        },
    )
    cfg = VehicleConfig()
    if "model" in top:
        if top["model"] not in MODELS:
            raise VehicleConfigError(f"{_at(where, 'model')}: expected one of {MODELS}")
        cfg = replace(cfg, model=top["model"])
    if "constant_speed_m_s" in top:
        v = _num(_at(where, "constant_speed_m_s"), top["constant_speed_m_s"], lo=0.5, hi=50)
        cfg = replace(cfg, constant_speed_m_s=v)
    if "home" in top:
        h = _mapping(_at(where, "home"), top["home"], {"lat_deg", "lon_deg", "alt_m"})
        home = Home(
            _num(_at(where, "home.lat_deg"), h.get("lat_deg", Home.lat_deg), lo=-90, hi=90),
            _num(_at(where, "home.lon_deg"), h.get("lon_deg", Home.lon_deg), lo=-180, hi=180),
            _num(_at(where, "home.alt_m"), h.get("alt_m", Home.alt_m), lo=-500, hi=9000),
        )
        cfg = replace(cfg, home=home)
    if "heading_deg" in top:
        cfg = replace(cfg, heading_deg=_num(_at(where, "heading_deg"), top["heading_deg"]))
    if "multirotor" in top:
        names = {f.name for f in fields(MultirotorParams)}
        m = _mapping(_at(where, "multirotor"), top["multirotor"], names)
        vals = {k: _num(_at(where, f"multirotor.{k}"), v, lo=0, hi=100) for k, v in m.items()}
        cfg = replace(cfg, multirotor=replace(cfg.multirotor, **vals))
    if "wind_ned_m_s" in top:
        w = top["wind_ned_m_s"]
        if not isinstance(w, list | tuple) or len(w) != 3:
            raise VehicleConfigError(
                f"{_at(where, 'wind_ned_m_s')}: expected [north, east, down] in m/s"
            )
        wind = tuple(
            _num(_at(where, f"wind_ned_m_s[{i}]"), x, lo=-30, hi=30) for i, x in enumerate(w)
        )
        cfg = replace(cfg, wind_ned_m_s=wind)
    if "noise" in top:
        n = _mapping(
            _at(where, "noise"),
            top["noise"],
            {"seed", "position_std_m", "velocity_std_m_s", "attitude_std_rad"},
        )
        seed = n.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise VehicleConfigError(f"{_at(where, 'noise.seed')}: expected an integer or null")
        noise = Noise(
            seed,
            *(
                _num(_at(where, f"noise.{k}"), n.get(k, 0.0), lo=0, hi=10)
                for k in ("position_std_m", "velocity_std_m_s", "attitude_std_rad")
            ),
        )
        cfg = replace(cfg, noise=noise)
    if "physics_rate_hz" in top:
        rate = _num(_at(where, "physics_rate_hz"), top["physics_rate_hz"], lo=50, hi=2000)
        cfg = replace(cfg, physics_rate_hz=rate)
    cfg = replace(
        cfg,
        px4=_flavor(_at(where, "px4"), top.get("px4"), cfg.px4, Autopilot.PX4),
        ardupilot=_flavor(
            _at(where, "ardupilot"), top.get("ardupilot"), cfg.ardupilot, Autopilot.ARDUPILOT
        ),
    )
    if "fence" in top:
        cfg = replace(cfg, fence=parse_fence(_at(where, "fence"), top["fence"]))
    return cfg


def _read(path: Path) -> Any:
    if path.suffix in (".plan", ".json"):
        return load_json(path, VehicleConfigError)
    return load_yaml(path, VehicleConfigError)


def load_config(path: str | Path | None) -> VehicleConfig:
    """Read and validate a vehicle config file; None gives the documented defaults."""
    if path is None:
        return VehicleConfig()
    p = Path(path)
    return parse_config(_read(p), str(p))


def load_fence(path: str | Path) -> tuple[FenceCircle, ...]:
    """A --fence file: YAML list/{circles}, or a QGroundControl .plan (JSON)."""
    p = Path(path)
    return parse_fence(f"{p}:", _read(p))


def parse_home(text: str) -> Home:
    """`LAT,LON,ALT` (degrees, degrees, metres AMSL) as given to --home."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(x) for x in parts)
    except ValueError:
        raise VehicleConfigError(
            f"--home {text!r}: expected LAT,LON,ALT (degrees, degrees, metres AMSL)"
        ) from None
    return Home(
        _num("--home LAT", lat, lo=-90, hi=90),
        _num("--home LON", lon, lo=-180, hi=180),
        _num("--home ALT", alt, lo=-500, hi=9000),
    )
