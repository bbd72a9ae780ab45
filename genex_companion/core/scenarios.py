"""Seeded random maps for campaigns: a start, a destination and obstacles near the line.

The default spread is that of the held-out maps in docs/planner.md: a 40-80 m leg, 3-8
non-overlapping obstacles of radius 2-7 m near the straight line (none over the start or the
destination), a start heading up to 60 deg off the line of sight, a destination heading drawn
uniformly from all directions; in 3D the obstacles are spheres and the destination is 15 m
below to 25 m above the start. The first START_LINE_M of the start direction is kept clear
(the daemon speeds up along it before GENEX takes over). Pure numpy, deterministic per
(options, seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from genex_companion.core.geometry import Obstacle, direction_from_angles

# No obstacle within clear_m of the first this-many metres along the start direction [m].
START_LINE_M = 25.0


@dataclass(frozen=True, slots=True)
class MapSpec:
    """How random maps are drawn (lengths [m], angles [deg]).

    dim: 2 or 3. leg_m: (min, max) start-destination distance. obstacles: (min, max) count.
    radius_m: (min, max) obstacle radius. lateral_m: obstacles' centres lie within this of the
    straight line (the density knob). clear_m: free space kept round start and destination and
    between obstacles. start_spread_deg: start heading up to this off the line of sight.
    dest_spread_deg: destination heading up to this off the line of sight (180: any).
    dest_pitch_deg: 3D destination pitch drawn in [-this, this]. climb_m: (min, max) height of
    the destination above the start in 3D. speed_m_s: cruise speed.
    """

    dim: int = 2
    leg_m: tuple[float, float] = (40.0, 80.0)
    obstacles: tuple[int, int] = (3, 8)
    radius_m: tuple[float, float] = (2.0, 7.0)
    lateral_m: float = 12.0
    clear_m: float = 3.0
    start_spread_deg: float = 60.0
    dest_spread_deg: float = 180.0
    dest_pitch_deg: float = 30.0
    climb_m: tuple[float, float] = (-15.0, 25.0)
    speed_m_s: float = 10.0

    def __post_init__(self) -> None:
        checks = (
            ("dim", self.dim in (2, 3), "2 or 3"),
            ("leg_m", 0.0 < self.leg_m[0] <= self.leg_m[1], "0 < min <= max"),
            ("obstacles", 0 <= self.obstacles[0] <= self.obstacles[1], "0 <= min <= max"),
            ("radius_m", 0.0 < self.radius_m[0] <= self.radius_m[1], "0 < min <= max"),
            ("lateral_m", self.lateral_m >= 0.0, ">= 0"),
            ("clear_m", self.clear_m >= 0.0, ">= 0"),
            ("start_spread_deg", 0.0 <= self.start_spread_deg <= 180.0, "in [0, 180]"),
            ("dest_spread_deg", 0.0 <= self.dest_spread_deg <= 180.0, "in [0, 180]"),
            ("dest_pitch_deg", 0.0 <= self.dest_pitch_deg < 90.0, "in [0, 90)"),
            ("climb_m", self.climb_m[0] <= self.climb_m[1], "min <= max"),
            ("speed_m_s", self.speed_m_s > 0.0, "> 0"),
        )
        for name, ok, expected in checks:
            if not ok:
                raise ValueError(f"{name}: expected {expected}, got {getattr(self, name)!r}")


@dataclass(frozen=True, slots=True)
class Scenario:
    """One drawn map (math frame). Directions are unit vectors with dim components."""

    seed: int
    dim: int
    start_m: tuple[float, ...]
    start_dir: tuple[float, ...]
    destination_m: tuple[float, ...]
    destination_dir: tuple[float, ...]
    obstacles: tuple[Obstacle, ...]
    speed_m_s: float


def _rotate(v: np.ndarray, deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array(
        [v[0] * math.cos(a) - v[1] * math.sin(a), v[0] * math.sin(a) + v[1] * math.cos(a)]
    )


def draw_scenario(spec: MapSpec, seed: int) -> Scenario:
    """The map of `seed` under `spec` (same seed, same map)."""
    rng = np.random.default_rng([seed, spec.dim])
    dim = spec.dim
    length = float(rng.uniform(*spec.leg_m))
    bearing = float(rng.uniform(-180.0, 180.0))
    start = np.zeros(dim)
    horizontal = np.array(direction_from_angles(2, math.radians(bearing)))
    if dim == 2:
        dest = start + length * horizontal
    else:
        climb = float(rng.uniform(*spec.climb_m))
        flat = math.sqrt(max(length * length - climb * climb, 1.0))
        dest = np.array([*(flat * horizontal), climb])
    los = (dest - start) / np.linalg.norm(dest - start)
    los_heading = math.degrees(math.atan2(los[1], los[0]))
    los_pitch = math.degrees(math.asin(float(los[2]))) if dim == 3 else 0.0
    start_heading = los_heading + float(rng.uniform(-spec.start_spread_deg, spec.start_spread_deg))
    dest_heading = los_heading + float(rng.uniform(-spec.dest_spread_deg, spec.dest_spread_deg))
    if dim == 2:
        start_dir = direction_from_angles(2, math.radians(start_heading))
        dest_dir = direction_from_angles(2, math.radians(dest_heading))
    else:
        start_dir = direction_from_angles(3, math.radians(start_heading), math.radians(los_pitch))
        pitch = float(rng.uniform(-spec.dest_pitch_deg, spec.dest_pitch_deg))
        dest_dir = direction_from_angles(3, math.radians(dest_heading), math.radians(pitch))
    start_v = np.asarray(start_dir, dtype=float)
    count = int(rng.integers(spec.obstacles[0], spec.obstacles[1] + 1))
    centres: list[np.ndarray] = []
    radii: list[float] = []
    for _ in range(200 * max(count, 1)):
        if len(centres) >= count:
            break
        r = float(rng.uniform(*spec.radius_m))
        t = float(rng.uniform(0.1, 0.9))
        offset = rng.uniform(-spec.lateral_m, spec.lateral_m, dim)
        c = start + t * (dest - start) + offset
        if min(np.linalg.norm(c - start), np.linalg.norm(c - dest)) < r + spec.clear_m:
            continue
        # the daemon speeds up along the start direction before GENEX takes over: keep that
        # line (the first START_LINE_M) clear
        along = float(np.clip((c - start) @ start_v, 0.0, START_LINE_M))
        if float(np.linalg.norm(c - (start + along * start_v))) < r + spec.clear_m:
            continue
        if centres:
            gaps = np.linalg.norm(np.array(centres) - c, axis=1) - np.array(radii) - r
            if gaps.min() < spec.clear_m:
                continue
        centres.append(c)
        radii.append(r)
    obstacles = tuple(
        Obstacle(tuple(float(x) for x in c), r) for c, r in zip(centres, radii, strict=True)
    )
    return Scenario(
        seed=seed, dim=dim,
        start_m=tuple(float(x) for x in start), start_dir=tuple(float(x) for x in start_dir),
        destination_m=tuple(float(x) for x in dest),
        destination_dir=tuple(float(x) for x in dest_dir),
        obstacles=obstacles, speed_m_s=spec.speed_m_s,
    )  # fmt: skip
