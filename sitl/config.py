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
from genex_companion.files.fields import Fields, show, where
from genex_companion.files.jsonfile import load_json
from genex_companion.files.yaml12 import load_yaml
from genex_companion.mavlink.autopilot import Autopilot

from .dynamics import FeedForwardParams, MultirotorParams
from .flavors import FLAVORS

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
    # PX4: 0 = Commander's rule (one setpoint younger than COM_OF_LOSS_T); > 0 also wants
    # setpoints at > 2 Hz for this long, the stricter rule of the PX4 docs
    offboard_min_stream_s: float = 0.0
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
        # The field is named after the autopilot: a new flavor without its field fails at import
        # (below), never silently flies another flavor's settings.
        return getattr(self, autopilot.value)


assert all(isinstance(getattr(VehicleConfig, a.value, None), FlavorConfig) for a in Autopilot), (
    "every autopilot needs its FlavorConfig field in VehicleConfig"
)


def _num(where: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    """A command-line flag's number (`where` names the flag)."""
    ok = not isinstance(value, bool) and isinstance(value, int | float)
    try:
        x = float(value) if ok else math.nan
    except OverflowError:  # an integer beyond a double
        x = math.nan
    if not math.isfinite(x):
        raise VehicleConfigError(f"{where}: expected a finite number, got {show(value)}")
    if not lo <= x <= hi:
        raise VehicleConfigError(f"{where}: expected a number in [{lo}, {hi}], got {show(value)}")
    return x


def _number(F: Fields, fld: str, value: Any, lo: float, hi: float) -> float:
    return F.number(value, fld, minimum=lo, maximum=hi)


def _mapping(F: Fields, fld: str, value: Any, allowed: set[str]) -> dict[str, Any]:
    """A mapping (None: empty) whose keys are all in `allowed`."""
    if value is None:
        return {}
    m = F.mapping(value, fld or "(top level)", what="a mapping (key: value)")
    for key in m:
        if key not in allowed:
            F.fail(where(fld, key), f"a known field (one of: {', '.join(sorted(allowed))}), "
                   "got an unknown field")  # fmt: skip
    return dict(m)


def _circle(F: Fields, fld: str, item: Any) -> FenceCircle:
    d = _mapping(F, fld, item, {"lat_deg", "lon_deg", "radius_m", "inclusion"})
    for key in ("lat_deg", "lon_deg", "radius_m"):
        F.required(d, key, where(fld, key))
    return FenceCircle(
        _number(F, where(fld, "lat_deg"), d["lat_deg"], -90, 90),
        _number(F, where(fld, "lon_deg"), d["lon_deg"], -180, 180),
        _number(F, where(fld, "radius_m"), d["radius_m"], 0.1, 1e6),
        F.boolean(d.get("inclusion", False), where(fld, "inclusion")),
    )


def parse_fence(F: Fields, fld: str, raw: Any) -> tuple[FenceCircle, ...]:
    """A fence: a list of circles, {circles: [...]}, or a QGroundControl .plan's geoFence."""
    if isinstance(raw, dict) and "geoFence" in raw:  # a .plan: read by its one reader
        from genex_companion.qgc_plan import PlanError, parse_plan

        try:
            plan = parse_plan({"fileType": "Plan", **raw}, F.source)
        except PlanError as exc:
            raise VehicleConfigError(str(exc)) from None
        if len(plan.circles) > MAX_FENCE_CIRCLES:
            F.fail(where(fld, "geoFence.circles"), f"at most {MAX_FENCE_CIRCLES} circles, got "
                   f"{len(plan.circles)}")  # fmt: skip
        return tuple(
            FenceCircle(c.center.lat_deg, c.center.lon_deg,
                        _number(F, f"{c.field}.circle.radius", c.radius_m, 0.1, 1e6), c.inclusion)
            for c in plan.circles
        )  # fmt: skip
    if isinstance(raw, dict):
        raw = _mapping(F, fld, raw, {"circles"}).get("circles", [])
        fld = where(fld, "circles")
    if raw is None:
        return ()
    circles = F.sequence(raw, fld or "(top level)", "a list of circles",
                         max_items=MAX_FENCE_CIRCLES)  # fmt: skip
    return tuple(_circle(F, f"{fld or 'circles'}[{i}]", c) for i, c in enumerate(circles))


_FLAVOR_KEYS = {"ekf_ready_s", "attitude_ready_s", "takeoff_spool_s", "rc_throttle", "params",
                "offboard_min_stream_s"}  # fmt: skip


def _flavor(F: Fields, fld: str, raw: Any, default: FlavorConfig,
            autopilot: Autopilot) -> FlavorConfig:  # fmt: skip
    d = _mapping(F, fld, raw, _FLAVOR_KEYS)
    out = default
    for key in ("ekf_ready_s", "attitude_ready_s", "takeoff_spool_s", "offboard_min_stream_s"):
        if key in d:
            out = replace(out, **{key: _number(F, where(fld, key), d[key], 0, 600)})
    if "rc_throttle" in d:
        out = replace(out, rc_throttle=F.string(d["rc_throttle"], where(fld, "rc_throttle"),
                                                ("center", "low")))  # fmt: skip
    specs = {p.name: p for p in FLAVORS[autopilot].params}
    params = _mapping(F, where(fld, "params"), d.get("params"), set(specs))
    checked = {}
    for name, value in params.items():
        spec = specs[name]
        checked[name] = _number(F, where(fld, f"params.{name}"), value, spec.min_value,
                                spec.max_value)  # fmt: skip
    return replace(out, params=checked)


_TOP_KEYS = {"model", "constant_speed_m_s", "home", "heading_deg", "multirotor", "feedforward",
             "wind_ned_m_s", "noise", "physics_rate_hz", "px4", "ardupilot",
             "fence"}  # fmt: skip


def parse_config(raw: Any, source: str = "vehicle config") -> VehicleConfig:
    """Validate parsed YAML; `source` names the file in errors (`FILE: FIELD: expected ...`)."""
    F = Fields(source, VehicleConfigError)
    top = _mapping(F, "", raw, _TOP_KEYS)
    cfg = VehicleConfig()
    if "model" in top:
        cfg = replace(cfg, model=F.string(top["model"], "model", MODELS))
    if "constant_speed_m_s" in top:
        v = _number(F, "constant_speed_m_s", top["constant_speed_m_s"], 0.5, 50)
        cfg = replace(cfg, constant_speed_m_s=v)
    if "home" in top:
        h = _mapping(F, "home", top["home"], {"lat_deg", "lon_deg", "alt_m"})
        home = Home(
            _number(F, "home.lat_deg", h.get("lat_deg", Home.lat_deg), -90, 90),
            _number(F, "home.lon_deg", h.get("lon_deg", Home.lon_deg), -180, 180),
            _number(F, "home.alt_m", h.get("alt_m", Home.alt_m), -500, 9000),
        )
        cfg = replace(cfg, home=home)
    if "heading_deg" in top:
        cfg = replace(cfg, heading_deg=_number(F, "heading_deg", top["heading_deg"], -1e6, 1e6))
    if "multirotor" in top:
        names = {f.name for f in fields(MultirotorParams)}
        m = _mapping(F, "multirotor", top["multirotor"], names)
        vals = {k: _number(F, f"multirotor.{k}", v, 0, 100) for k, v in m.items()}
        cfg = replace(cfg, multirotor=replace(cfg.multirotor, **vals))
    if "feedforward" in top:
        names = {f.name for f in fields(FeedForwardParams)}
        m = _mapping(F, "feedforward", top["feedforward"], names)
        vals = {k: _number(F, f"feedforward.{k}", v, 0, 100) for k, v in m.items()}
        cfg = replace(cfg, feedforward=replace(cfg.feedforward, **vals))
    if "wind_ned_m_s" in top:
        w = top["wind_ned_m_s"]
        if not isinstance(w, list | tuple) or len(w) != 3:
            F.fail("wind_ned_m_s", "[north, east, down] in m/s", w)
        wind = tuple(_number(F, f"wind_ned_m_s[{i}]", x, -30, 30) for i, x in enumerate(w))
        cfg = replace(cfg, wind_ned_m_s=wind)
    if "noise" in top:
        noise_keys = {"seed", "position_std_m", "velocity_std_m_s", "attitude_std_rad"}
        n = _mapping(F, "noise", top["noise"], noise_keys)
        seed = n.get("seed")
        if seed is not None:
            F.integer(seed, "noise.seed", what="an integer or null")
        noise = Noise(seed, *(_number(F, f"noise.{k}", n.get(k, 0.0), 0, 10)
                              for k in ("position_std_m", "velocity_std_m_s",
                                        "attitude_std_rad")))  # fmt: skip
        cfg = replace(cfg, noise=noise)
    if "physics_rate_hz" in top:
        cfg = replace(cfg, physics_rate_hz=_number(F, "physics_rate_hz", top["physics_rate_hz"],
                                                   50, 2000))  # fmt: skip
    cfg = replace(cfg, **{
        a.value: _flavor(F, a.value, top.get(a.value), cfg.flavor(a), a) for a in Autopilot
    })  # fmt: skip
    if "fence" in top:
        cfg = replace(cfg, fence=parse_fence(F, "fence", top["fence"]))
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
    return parse_fence(Fields(str(p), VehicleConfigError), "", _read(p))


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
