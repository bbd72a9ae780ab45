"""Obstacles and clearance in the mission's math frame (x east, y north, z up).

Obstacles are circles (2D) or spheres (3D). A 2D obstacle evaluated with a 3D point is a
vertical cylinder of infinite height: only the horizontal distance counts.
Plain float math: these functions sit on the guidance hot path.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A static keep-out circle/sphere.

    center_m: centre, 2 or 3 components [m]. radius_m: physical radius [m] (> 0).
    safety_radius_m: barrier activation distance from the *surface* [m]; None = guidance default.
    mu: barrier gain of this obstacle [-]; None = guidance default.
    """

    center_m: tuple[float, ...]
    radius_m: float
    safety_radius_m: float | None = None
    mu: float | None = None

    @property
    def dim(self) -> int:
        return len(self.center_m)


def surface_distance_m(position_m: Sequence[float], obstacle: Obstacle) -> float:
    """Distance from position_m to the obstacle's surface [m]; negative inside."""
    c = obstacle.center_m
    if len(c) == 2:
        d = math.hypot(position_m[0] - c[0], position_m[1] - c[1])
    else:
        z = position_m[2] if len(position_m) > 2 else c[2]
        d = math.hypot(position_m[0] - c[0], position_m[1] - c[1], z - c[2])
    return d - obstacle.radius_m


def clearance_m(position_m: Sequence[float], obstacles: Iterable[Obstacle]) -> float:
    """Distance from position_m to the nearest obstacle surface [m] (inf with no obstacles).

    Negative means the point is inside an obstacle.
    """
    best = math.inf
    for ob in obstacles:
        d = surface_distance_m(position_m, ob)
        if d < best:
            best = d
    return best


def norm(v: Sequence[float]) -> float:
    """Euclidean norm of a 2- or 3-vector."""
    return math.hypot(*v)


def unit(v: Sequence[float]) -> tuple[float, ...]:
    """v / |v|; raises ValueError for a (near-)zero vector."""
    n = math.hypot(*v)
    if not n > 1e-12:
        raise ValueError("cannot normalise a zero vector")
    return tuple(x / n for x in v)


def direction_from_angles(dim: int, heading_rad: float, pitch_rad: float = 0.0) -> tuple:
    """Unit vector for a math heading (from +x toward +y) and a pitch (up positive)."""
    if dim == 2:
        return (math.cos(heading_rad), math.sin(heading_rad))
    cg = math.cos(pitch_rad)
    return (cg * math.cos(heading_rad), cg * math.sin(heading_rad), math.sin(pitch_rad))


def heading_pitch_rad(direction: Sequence[float]) -> tuple[float, float]:
    """(heading, pitch) of a 2- or 3-vector [rad]; pitch is 0 in 2D (eqs 25, 28 with atan2)."""
    heading = math.atan2(direction[1], direction[0])
    if len(direction) == 2:
        return heading, 0.0
    return heading, math.atan2(direction[2], math.hypot(direction[0], direction[1]))


def wrap_angle_rad(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def segment_distance_m(point: Sequence[float], a: Sequence[float], b: Sequence[float]) -> float:
    """Distance from `point` to the segment a-b (any dimension, metres): how close a track
    sampled at a and b passed a point (the destination's miss distance between two samples)."""
    ab = [y - x for x, y in zip(a, b, strict=True)]
    den = sum(x * x for x in ab)
    s = 0.0
    if den > 0.0:
        s = sum((pt - x) * d for pt, x, d in zip(point, a, ab, strict=True)) / den
        s = max(0.0, min(1.0, s))
    return math.dist(point, [x + s * d for x, d in zip(a, ab, strict=True)])
