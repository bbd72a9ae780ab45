"""The built-in vehicle's configuration file (config/vehicle.yaml), validated once into dataclasses.

Every error names the file, the field and what was expected (`VehicleConfigError`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import yaml

from genex_companion.mavlink.autopilot import Autopilot

from .dynamics import FeedForwardParams, MultirotorParams
from .params import ARDUPILOT_PARAMS, PX4_PARAMS

MODELS = ("multirotor", "constant-speed-2d", "constant-speed-3d")


class VehicleConfigError(ValueError):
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
    multirotor: MultirotorParams = field(default_factory=MultirotorParams)  # ArduPilot
    feedforward: FeedForwardParams = field(default_factory=FeedForwardParams)  # PX4 + SIH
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


def _num(where: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise VehicleConfigError(f"{where}: expected a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise VehicleConfigError(f"{where}: expected a number in [{lo}, {hi}], got {value!r}")
    return float(value)


def _mapping(where: str, value: Any, allowed: set[str]) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise VehicleConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
    unknown = set(value) - allowed
    if unknown:
        raise VehicleConfigError(
            f"{where}: unknown field(s) {sorted(unknown)}; expected some of {sorted(allowed)}"
        )
    return value


def _circle(where: str, item: Any) -> FenceCircle:
    d = _mapping(where, item, {"lat_deg", "lon_deg", "radius_m", "inclusion"})
    for key in ("lat_deg", "lon_deg", "radius_m"):
        if key not in d:
            raise VehicleConfigError(f"{where}: missing field {key!r}")
    inclusion = d.get("inclusion", False)
    if not isinstance(inclusion, bool):
        raise VehicleConfigError(f"{where}.inclusion: expected true or false")
    return FenceCircle(
        _num(f"{where}.lat_deg", d["lat_deg"], lo=-90, hi=90),
        _num(f"{where}.lon_deg", d["lon_deg"], lo=-180, hi=180),
        _num(f"{where}.radius_m", d["radius_m"], lo=0.1, hi=1e6),
        inclusion,
    )


def parse_fence(where: str, raw: Any) -> tuple[FenceCircle, ...]:
    """A fence: a list of circles, {circles: [...]}, or a QGroundControl .plan's geoFence."""
    if isinstance(raw, dict) and "geoFence" in raw:  # QGC .plan
        circles = []
        for i, c in enumerate((raw["geoFence"] or {}).get("circles", [])):
            w = f"{where}.geoFence.circles[{i}]"
            try:
                (lat, lon), radius = c["circle"]["center"], c["circle"]["radius"]
            except (KeyError, TypeError, ValueError):
                raise VehicleConfigError(f"{w}: expected {{circle: {{center, radius}}}}") from None
            circles.append(
                _circle(
                    w,
                    {
                        "lat_deg": lat,
                        "lon_deg": lon,
                        "radius_m": radius,
                        "inclusion": bool(c.get("inclusion", False)),
                    },
                )
            )
        return tuple(circles)
    if isinstance(raw, dict):
        raw = _mapping(where, raw, {"circles"}).get("circles", [])
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise VehicleConfigError(f"{where}: expected a list of circles")
    return tuple(_circle(f"{where}[{i}]", c) for i, c in enumerate(raw))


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
            out = replace(out, **{key: _num(f"{where}.{key}", d[key], lo=0, hi=600)})
    if "rc_throttle" in d:
        if d["rc_throttle"] not in ("center", "low"):
            raise VehicleConfigError(f"{where}.rc_throttle: expected 'center' or 'low'")
        out = replace(out, rc_throttle=d["rc_throttle"])
    specs = {p.name: p for p in (PX4_PARAMS if autopilot is Autopilot.PX4 else ARDUPILOT_PARAMS)}
    params = _mapping(f"{where}.params", d.get("params"), set(specs))
    checked = {}
    for name, value in params.items():
        spec = specs[name]
        checked[name] = _num(f"{where}.params.{name}", value, lo=spec.min_value, hi=spec.max_value)
    return replace(out, params=checked)


def parse_config(raw: Any, where: str = "vehicle config") -> VehicleConfig:
    top = _mapping(
        where,
        raw,
        {
            "model",
            "constant_speed_m_s",
            "home",
            "heading_deg",
            "multirotor",
            "feedforward",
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
            raise VehicleConfigError(f"{where}.model: expected one of {MODELS}")
        cfg = replace(cfg, model=top["model"])
    if "constant_speed_m_s" in top:
        v = _num(f"{where}.constant_speed_m_s", top["constant_speed_m_s"], lo=0.5, hi=50)
        cfg = replace(cfg, constant_speed_m_s=v)
    if "home" in top:
        h = _mapping(f"{where}.home", top["home"], {"lat_deg", "lon_deg", "alt_m"})
        home = Home(
            _num(f"{where}.home.lat_deg", h.get("lat_deg", Home.lat_deg), lo=-90, hi=90),
            _num(f"{where}.home.lon_deg", h.get("lon_deg", Home.lon_deg), lo=-180, hi=180),
            _num(f"{where}.home.alt_m", h.get("alt_m", Home.alt_m), lo=-500, hi=9000),
        )
        cfg = replace(cfg, home=home)
    if "heading_deg" in top:
        cfg = replace(cfg, heading_deg=_num(f"{where}.heading_deg", top["heading_deg"]))
    if "multirotor" in top:
        names = {f.name for f in fields(MultirotorParams)}
        m = _mapping(f"{where}.multirotor", top["multirotor"], names)
        vals = {k: _num(f"{where}.multirotor.{k}", v, lo=0, hi=100) for k, v in m.items()}
        cfg = replace(cfg, multirotor=replace(cfg.multirotor, **vals))
    if "feedforward" in top:
        names = {f.name for f in fields(FeedForwardParams)}
        m = _mapping(f"{where}.feedforward", top["feedforward"], names)
        vals = {k: _num(f"{where}.feedforward.{k}", v, lo=0, hi=100) for k, v in m.items()}
        cfg = replace(cfg, feedforward=replace(cfg.feedforward, **vals))
    if "wind_ned_m_s" in top:
        w = top["wind_ned_m_s"]
        if not isinstance(w, list | tuple) or len(w) != 3:
            raise VehicleConfigError(f"{where}.wind_ned_m_s: expected [north, east, down] in m/s")
        wind = tuple(_num(f"{where}.wind_ned_m_s[{i}]", x, lo=-30, hi=30) for i, x in enumerate(w))
        cfg = replace(cfg, wind_ned_m_s=wind)
    if "noise" in top:
        n = _mapping(
            f"{where}.noise",
            top["noise"],
            {"seed", "position_std_m", "velocity_std_m_s", "attitude_std_rad"},
        )
        seed = n.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
            raise VehicleConfigError(f"{where}.noise.seed: expected an integer or null")
        noise = Noise(
            seed,
            *(
                _num(f"{where}.noise.{k}", n.get(k, 0.0), lo=0, hi=10)
                for k in ("position_std_m", "velocity_std_m_s", "attitude_std_rad")
            ),
        )
        cfg = replace(cfg, noise=noise)
    if "physics_rate_hz" in top:
        rate = _num(f"{where}.physics_rate_hz", top["physics_rate_hz"], lo=50, hi=2000)
        cfg = replace(cfg, physics_rate_hz=rate)
    cfg = replace(
        cfg,
        px4=_flavor(f"{where}.px4", top.get("px4"), cfg.px4, Autopilot.PX4),
        ardupilot=_flavor(
            f"{where}.ardupilot", top.get("ardupilot"), cfg.ardupilot, Autopilot.ARDUPILOT
        ),
    )
    if "fence" in top:
        cfg = replace(cfg, fence=parse_fence(f"{where}.fence", top["fence"]))
    return cfg


def _read(path: Path) -> Any:
    try:
        text = path.read_text()
    except OSError as exc:
        raise VehicleConfigError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        if path.suffix in (".plan", ".json"):
            return json.loads(text)
        return yaml.safe_load(text)
    except (yaml.YAMLError, json.JSONDecodeError) as exc:
        raise VehicleConfigError(f"{path}: not valid YAML/JSON ({exc})") from None


def load_config(path: str | Path | None) -> VehicleConfig:
    """Read and validate a vehicle config file; None gives the documented defaults."""
    if path is None:
        return VehicleConfig()
    p = Path(path)
    return parse_config(_read(p), str(p))


def load_fence(path: str | Path) -> tuple[FenceCircle, ...]:
    """A --fence file: YAML list/{circles}, or a QGroundControl .plan (JSON)."""
    p = Path(path)
    return parse_fence(str(p), _read(p))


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
