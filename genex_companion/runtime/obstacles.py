"""The obstacle source the flight reads each step: static obstacles, and the place for tracked ones.

Static obstacles are the ones the flight plan was planned against (`FlightPlan.obstacles`: the
mission's, the fence's, or both, after keep-out placement); they never expire. Tracked obstacles
(a future ADSB_VEHICLE or OBSTACLE_DISTANCE reader calls `update`) carry the time they were
received and a velocity: `current(now)` extrapolates each to now and drops any older than
`max_age_s`, so a lost traffic feed never leaves a ghost obstacle nor hides a real one for long.
The core checks the predicted clearance to the tracked ones every step and holds when one comes
within the margin (the guidance was not planned around them). Math frame (x east, y north, z up),
pure.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from genex_companion.core.geometry import Obstacle, surface_distance_m
from genex_companion.mission import Mission
from genex_companion.runtime.telemetry import Area

MAX_TRACKED = 64  # a flood of tracks is bounded; the oldest is dropped first


@dataclass(frozen=True, slots=True)
class TrackedObstacle:
    """A moving obstacle: key (e.g. "adsb:4840d6"), its shape at received_s, and its velocity
    (math frame, m/s, as many components as the centre)."""

    key: str
    obstacle: Obstacle
    velocity_m_s: tuple[float, ...]
    received_s: float

    def at(self, now_s: float) -> Obstacle:
        dt = max(0.0, now_s - self.received_s)
        ob = self.obstacle
        c = tuple(x + v * dt for x, v in zip(ob.center_m, self.velocity_m_s, strict=True))
        return Obstacle(c, self.obstacle.radius_m, self.obstacle.safety_radius_m, self.obstacle.mu)


class ObstacleSource:
    """Static obstacles plus tracked ones with a staleness limit (time passed in)."""

    def __init__(self, static: Iterable[Obstacle], *, max_age_s: float = 1.0) -> None:
        self.static = tuple(static)
        self.max_age_s = max_age_s
        self._tracked: dict[str, TrackedObstacle] = {}
        self.dropped_stale = 0

    def update(self, track: TrackedObstacle) -> None:
        """A new observation of a tracked obstacle (replaces the older one with its key)."""
        if not all(math.isfinite(x) for x in (*track.obstacle.center_m, *track.velocity_m_s)):
            return
        self._tracked.pop(track.key, None)
        self._tracked[track.key] = track
        while len(self._tracked) > MAX_TRACKED:
            self._tracked.pop(next(iter(self._tracked)))

    def tracked(self, now_s: float) -> tuple[Obstacle, ...]:
        """The fresh tracked obstacles extrapolated to now_s (stale ones dropped, counted)."""
        for key in [k for k, t in self._tracked.items() if now_s - t.received_s > self.max_age_s]:
            del self._tracked[key]
            self.dropped_stale += 1
        return tuple(t.at(now_s) for t in self._tracked.values())

    def current(self, now_s: float) -> tuple[Obstacle, ...]:
        """Everything to keep clear of at now_s."""
        return self.static + self.tracked(now_s)

    def nearest_tracked(
        self, position_m: tuple[float, ...], now_s: float
    ) -> tuple[Obstacle, float] | None:
        """The closest fresh tracked obstacle and its surface distance [m], or None."""
        best: tuple[Obstacle, float] | None = None
        for ob in self.tracked(now_s):
            d = surface_distance_m(position_m[: ob.dim], ob)
            if best is None or d < best[1]:
                best = (ob, d)
        return best


def mission_area(mission: Mission, margin_m: float) -> Area:
    """The box around the mission's start, destination, route and obstacles, grown by margin_m:
    telemetry and planning inputs outside it are implausible for this mission."""
    points: list[tuple[float, ...]] = [mission.start.position_m, mission.destination.position_m]
    for ob in mission.obstacles:
        r = ob.radius_m
        c = ob.center_m
        points.append(tuple(x - r for x in c))
        points.append(tuple(x + r for x in c))
    for gate in mission.route or ():
        points.append(gate.gmp_m)
    if mission.dim == 2:
        points.append((*mission.start.position_m[:2], mission.altitude_m))
    return Area.around(points, margin_m)
