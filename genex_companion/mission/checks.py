"""Geometric checks of a mission, shared by loading (metres from the file) and placement (metres
computed about the vehicle's origin): points outside obstacles, the leg's length, coordinates
near the origin, the forced route's gates. Failures go through files.fields.Fields."""

from __future__ import annotations

import math
from collections.abc import Sequence

from genex_companion.core.gates import Gate, make_gate
from genex_companion.core.geometry import Obstacle, surface_distance_m
from genex_companion.files.fields import Fields
from genex_companion.mission.model import MAX_COORDINATE_M, MAX_LEG_M, frame_vectors


def check_coordinates(F: Fields, fld: str, point_m: Sequence[float]) -> None:
    for k, x in enumerate(point_m):
        if abs(x) > MAX_COORDINATE_M:
            F.fail(f"{fld}[{k}]", f"a coordinate within {MAX_COORDINATE_M:g} m of the mission's "
                   "origin", x)  # fmt: skip


def _shown(frame: str, center_m: Sequence[float]) -> str:
    values = [float(x) for x in frame_vectors(frame, list(center_m))]
    return "[" + ", ".join(f"{x:g}" for x in values) + "]"


def check_endpoints(F: Fields, frame: str, start_m: Sequence[float], destination_m: Sequence[float],
                    obstacles: Sequence[Obstacle], *, start_field: str = "start.position_m",
                    destination_field: str = "destination.position_m") -> None:  # fmt: skip
    """Start and destination outside every obstacle, distinct and at most MAX_LEG_M apart."""
    for label, point in ((start_field, start_m), (destination_field, destination_m)):
        for k, ob in enumerate(obstacles):
            if surface_distance_m(point, ob) <= 0.0:
                F.fail(
                    label,
                    f"a point outside every obstacle, but it is inside obstacles[{k}] "
                    f"(centre {_shown(frame, ob.center_m)}, radius {ob.radius_m:g} m)",
                )
    leg_m = math.dist(start_m, destination_m)
    if leg_m < 1e-6:
        F.fail(destination_field, f"a point different from {start_field}")
    if leg_m > MAX_LEG_M:
        F.fail(destination_field, f"a point within {MAX_LEG_M:g} m of {start_field} "
               f"(it is {leg_m:.0f} m away; split a longer mission)")  # fmt: skip


def route_gates(F: Fields, pairs: Sequence[tuple[int, int]], obstacles: Sequence[Obstacle],
                min_gap_m: float) -> tuple[Gate, ...]:  # fmt: skip
    """The forced route's gates; pairs are 0-based obstacle indices, already range-checked."""
    gates = []
    for k, (i, j) in enumerate(pairs):
        gate = make_gate(obstacles, i, j, min_gap_m)
        if gate is None:
            F.fail(f"route[{k}]", f"a gap wider than vehicle width + margin ({min_gap_m:g} m) "
                   f"between obstacles {i + 1} and {j + 1}")  # fmt: skip
        gates.append(gate)
    return tuple(gates)
