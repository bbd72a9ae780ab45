"""Geodetic (lat, lon, alt) <-> the vehicle's local NED frame about an origin, with pyproj.

An autopilot's LOCAL_POSITION_NED is not a true metric frame: each one projects GPS positions
about its EKF origin with its own flat-earth formula, and the altitude above the origin is -z:

    px4        azimuthal equidistant on a sphere, R = 6371000 m (PX4 ``MapProjection``)
    ardupilot  equirectangular on a sphere, R = 6378100 m, longitude scaled by the cosine of the
               mean latitude of origin and point (ArduPilot ``Location::get_distance_NE``)
    wgs84      azimuthal equidistant on the WGS84 ellipsoid (pyproj): distances from the origin
               exact, the metric reference used offline (``simulate``, ``check``)
    ltp        the local tangent plane (geodetic -> ECEF -> ENU, pyproj): straight lines, but a
               point at the origin's altitude sinks below the plane by ~d^2 / (2 R)

A keep-out zone given in lat/lon must be placed with the *autopilot's* formula, since that is
where the vehicle's own position estimate will be when it stands at that spot. The spheres differ
from the ellipsoid by up to ~0.3 % of the distance from the origin at mid-latitudes (measured by
:func:`model_mismatch_m`, see docs/keep-out-zones.md); the flat-earth step itself (treating the
``wgs84`` frame as Euclidean) is measured by :func:`flat_earth_error`.

Angles in degrees, distances in metres; altitudes are whatever datum the origin uses (AMSL for
GPS_GLOBAL_ORIGIN), as long as points and origin share it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pyproj

from genex_companion.frames import enu_to_ned, ned_to_enu

#: Earth radii of the autopilots' flat-earth formulas (m).
PX4_EARTH_RADIUS_M = 6371000.0
ARDUPILOT_EARTH_RADIUS_M = 6378100.0

MODELS = ("px4", "ardupilot", "wgs84", "ltp")

_WGS84 = pyproj.Geod(ellps="WGS84")


@dataclass(frozen=True)
class GeodeticPoint:
    """A position: latitude and longitude (deg, WGS84), altitude (m, origin's datum)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        values = (self.lat_deg, self.lon_deg, self.alt_m)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"geodetic point {values}: lat, lon and alt must be finite numbers")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"latitude {self.lat_deg} deg: expected -90..90")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"longitude {self.lon_deg} deg: expected -180..180")


def parse_lla(text: str) -> GeodeticPoint:
    """``"LAT,LON[,ALT]"`` (degrees, metres) -> GeodeticPoint; ValueError says what is wrong."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (2, 3):
        raise ValueError(f"{text!r}: expected LAT,LON or LAT,LON,ALT (degrees, metres)")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{text!r}: expected numbers as LAT,LON[,ALT]") from None
    return GeodeticPoint(*values)


def model_for_autopilot(autopilot: str) -> str:
    """The projection model matching an autopilot flavor name ('px4' or 'ardupilot')."""
    name = autopilot.lower()
    if name in ("px4", "ardupilot"):
        return name
    if name in ("ardupilotmega", "apm", "arducopter"):
        return "ardupilot"
    raise ValueError(f"autopilot {autopilot!r}: expected px4 or ardupilot")


class LocalFrame:
    """The local NED frame about ``origin`` as computed by ``model`` (one of MODELS).

    Parameters
    ----------
    origin:
        The frame's origin (the EKF origin, GPS_GLOBAL_ORIGIN), or another anchor point.
    model:
        'px4', 'ardupilot', 'wgs84' or 'ltp' (see the module docstring).
    anchor_ned_m:
        Local NED position (m) of ``origin`` when it is not the frame's origin, e.g. the
        HOME_POSITION's (x, y, z) when only home is known.
    """

    def __init__(
        self,
        origin: GeodeticPoint,
        model: str = "wgs84",
        anchor_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        if model not in MODELS:
            raise ValueError(f"projection model {model!r}: expected one of {', '.join(MODELS)}")
        self.origin = origin
        self.model = model
        self.anchor_ned_m = np.asarray(anchor_ned_m, dtype=float)

    @cached_property
    def _transformer(self) -> pyproj.Transformer:
        o = self.origin
        if self.model == "ltp":
            # lat/lon/h (deg, deg, m) -> ECEF -> topocentric ENU, all inside PROJ.
            return pyproj.Transformer.from_pipeline(
                "+proj=pipeline +step +proj=axisswap +order=2,1 "
                "+step +proj=unitconvert +xy_in=deg +xy_out=rad "
                "+step +proj=cart +ellps=WGS84 "
                f"+step +proj=topocentric +ellps=WGS84 +lat_0={o.lat_deg!r} "
                f"+lon_0={o.lon_deg!r} +h_0={o.alt_m!r}"
            )
        shape = "+ellps=WGS84" if self.model == "wgs84" else f"+R={PX4_EARTH_RADIUS_M!r}"
        return pyproj.Transformer.from_crs(
            "EPSG:4326",
            f"+proj=aeqd +lat_0={o.lat_deg!r} +lon_0={o.lon_deg!r} {shape} +units=m +no_defs",
            always_xy=True,
        )

    def to_ned(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        """Geodetic position(s) -> local NED (m); scalars give shape (3,), arrays (N, 3)."""
        lat = np.asarray(lat_deg, dtype=float)
        lon = np.asarray(lon_deg, dtype=float)
        up = np.asarray(alt_m, dtype=float) - self.origin.alt_m
        if self.model == "ardupilot":
            scale = math.radians(1.0) * ARDUPILOT_EARTH_RADIUS_M
            mid_lat_rad = np.radians((lat + self.origin.lat_deg) / 2.0)
            d_lon = (lon - self.origin.lon_deg + 180.0) % 360.0 - 180.0
            north = (lat - self.origin.lat_deg) * scale
            east = d_lon * scale * np.cos(mid_lat_rad)
        elif self.model == "ltp":
            east, north, up = self._transformer.transform(lat, lon, np.asarray(alt_m, float))
        else:
            east, north = self._transformer.transform(lon, lat)
        enu = np.stack(np.broadcast_arrays(east, north, up), axis=-1).astype(float)
        return enu_to_ned(enu) + self.anchor_ned_m

    def to_enu(self, lat_deg, lon_deg, alt_m) -> np.ndarray:
        """Geodetic position(s) -> local ENU (m) about the same origin."""
        return ned_to_enu(self.to_ned(lat_deg, lon_deg, alt_m))

    def to_geodetic(self, ned_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local NED position(s) (m) -> (lat_deg, lon_deg, alt_m): the inverse of to_ned."""
        enu = ned_to_enu(np.asarray(ned_m, dtype=float) - self.anchor_ned_m)
        east, north, up = enu[..., 0], enu[..., 1], enu[..., 2]
        if self.model == "ardupilot":
            scale = math.radians(1.0) * ARDUPILOT_EARTH_RADIUS_M
            lat = self.origin.lat_deg + north / scale
            mid_lat_rad = np.radians((lat + self.origin.lat_deg) / 2.0)
            lon = self.origin.lon_deg + east / (scale * np.cos(mid_lat_rad))
            return lat, (lon + 180.0) % 360.0 - 180.0, up + self.origin.alt_m
        if self.model == "ltp":
            lat, lon, h = self._transformer.transform(east, north, up, direction="INVERSE")
            return np.asarray(lat), np.asarray(lon), np.asarray(h)
        lon, lat = self._transformer.transform(east, north, direction="INVERSE")
        return np.asarray(lat), np.asarray(lon), up + self.origin.alt_m


def geodesic_distance_m(a: GeodeticPoint, b: GeodeticPoint) -> float:
    """Horizontal geodesic distance on the WGS84 ellipsoid (pyproj.Geod, Karney), metres."""
    return float(_WGS84.inv(a.lon_deg, a.lat_deg, b.lon_deg, b.lat_deg)[2])


def _ring(origin: GeodeticPoint, radius_m: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) of n points on the geodesic circle of radius_m about origin (origin first)."""
    az = np.linspace(0.0, 360.0, n, endpoint=False)
    lon, lat, _ = _WGS84.fwd(
        np.full(n, origin.lon_deg), np.full(n, origin.lat_deg), az, np.full(n, radius_m)
    )
    return np.concatenate([[origin.lat_deg], lat]), np.concatenate([[origin.lon_deg], lon])


@dataclass(frozen=True)
class FlatEarthError:
    """Worst error of a local frame treated as flat, for points within ``extent_m`` of its origin.

    horizontal_m: largest |Euclidean distance in the frame - WGS84 geodesic distance| between
    two such points; vertical_m: largest |local up - altitude above the origin| at the origin's
    altitude (the tangent plane's drop; zero for the projection models).
    """

    extent_m: float
    model: str
    horizontal_m: float
    vertical_m: float

    @property
    def relative(self) -> float:
        """horizontal_m over the longest distance considered (2 * extent_m)."""
        return self.horizontal_m / (2.0 * self.extent_m)


def flat_earth_error(
    extent_m: float, origin: GeodeticPoint, model: str = "wgs84", n: int = 36
) -> FlatEarthError:
    """Measure the flat-earth error of ``model`` for a mission reaching ``extent_m`` from origin.

    Compares, for all pairs of the origin and ``n`` points on the circle of radius ``extent_m``,
    the straight-line distance in the local frame with the geodesic distance (pyproj.Geod).
    """
    if not extent_m > 0:
        raise ValueError(f"extent {extent_m} m: expected > 0")
    lat, lon = _ring(origin, extent_m, n)
    frame = LocalFrame(origin, model)
    ned = frame.to_ned(lat, lon, np.full_like(lat, origin.alt_m))
    i, j = np.triu_indices(len(lat), k=1)
    local_m = np.hypot(ned[i, 0] - ned[j, 0], ned[i, 1] - ned[j, 1])
    true_m = _WGS84.inv(lon[i], lat[i], lon[j], lat[j])[2]
    return FlatEarthError(
        extent_m=float(extent_m),
        model=model,
        horizontal_m=float(np.max(np.abs(local_m - true_m))),
        vertical_m=float(np.max(np.abs(ned[:, 2]))),
    )


def model_mismatch_m(
    extent_m: float, origin: GeodeticPoint, model_a: str, model_b: str, n: int = 36
) -> float:
    """Largest horizontal distance (m) between where two models put the same point, for points
    within ``extent_m`` of the origin: the error of converting with the wrong autopilot's formula.
    """
    lat, lon = _ring(origin, extent_m, n)
    alt = np.full_like(lat, origin.alt_m)
    a = LocalFrame(origin, model_a).to_ned(lat, lon, alt)
    b = LocalFrame(origin, model_b).to_ned(lat, lon, alt)
    return float(np.max(np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])))


def main() -> None:
    """The figures quoted in docs/keep-out-zones.md: ``python -m genex_companion.geodesy``."""
    origin = GeodeticPoint(47.397742, 8.545594, 488.0)  # PX4 SITL's default home, Zurich
    print(f"origin {origin.lat_deg}, {origin.lon_deg}, {origin.alt_m} m")
    for extent_m in (1_000.0, 10_000.0):
        for model in MODELS:
            err = flat_earth_error(extent_m, origin, model)
            print(
                f"extent {extent_m / 1000:g} km  {model:9s}  horizontal {err.horizontal_m:.3g} m "
                f"({err.relative:.2e})  vertical {err.vertical_m:.3g} m"
            )
        for other in ("px4", "ardupilot"):
            mismatch = model_mismatch_m(extent_m, origin, "wgs84", other)
            print(f"extent {extent_m / 1000:g} km  wgs84 vs {other}: {mismatch:.3g} m")


if __name__ == "__main__":
    main()
