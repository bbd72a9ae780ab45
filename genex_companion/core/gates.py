"""Gates between two obstacles: GAP, GMP and the final velocity direction (paper eqs 2-21).

Vector form of the reference note §4, the same in 2D and 3D:

    d = |C_j - C_i|,  GAP = d - R_i - R_j,  ê = (C_j - C_i)/d,  GMP = C_i + (R_i + GAP/2) ê

This replaces eqs 14-18 (slopes used as angles, the C_2 -> C_1 direction that puts the 3D GMP on
the far side of obstacle 1) and eq. 20 (arctan loses the quadrant).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from genex_companion.core.geometry import Obstacle


@dataclass(frozen=True, slots=True)
class Gate:
    """A passable gap between obstacles i and j (indices into the obstacle list).

    gap_m: surface-to-surface distance [m]. gmp_m: gap middle point [m].
    axis: unit vector from C_i to C_j.
    """

    i: int
    j: int
    gap_m: float
    gmp_m: tuple[float, ...]
    axis: tuple[float, ...]


def make_gate(obstacles: Sequence[Obstacle], i: int, j: int, min_gap_m: float) -> Gate | None:
    """The gate between obstacles i and j, or None when GAP <= min_gap_m (vehicle width + margin).

    Overlapping or touching obstacles (GAP <= 0) never form a gate.
    """
    oi, oj = obstacles[i], obstacles[j]
    ci, cj = oi.center_m, oj.center_m
    if len(ci) != len(cj):
        raise ValueError(f"obstacles {i} and {j} have different dimensions")
    delta = tuple(b - a for a, b in zip(ci, cj, strict=True))
    d = math.hypot(*delta)
    gap = d - oi.radius_m - oj.radius_m
    if gap <= max(min_gap_m, 0.0):
        return None
    axis = tuple(x / d for x in delta)
    s = oi.radius_m + 0.5 * gap  # eq. 8 / 16 in vector form
    gmp = tuple(a + s * e for a, e in zip(ci, axis, strict=True))
    return Gate(i=i, j=j, gap_m=gap, gmp_m=gmp, axis=axis)


def gate_final_direction(
    gate: Gate, prev_point_m: Sequence[float], next_point_m: Sequence[float]
) -> tuple[float, ...]:
    """Unit final velocity direction at the gate's GMP.

    2D: perpendicular to the axis (eq. 19's two choices ψ_f = α ± 90°), the one aligned with the
    direction of travel d_t = next - prev: v̂_f = normalize(d_t - (d_t·ê) ê).
    3D: the heading is chosen the same way from the horizontal projections (the paper's ψ_f with
    α = α_h), and the pitch is eq. 21 with atan2: the vertical LOS angle from the GMP to the next
    point (next GMP or the destination).
    Degenerate cases (travel parallel to the axis, vertical axis) fall back to the travel
    direction's horizontal part, then to +90° from the axis: deterministic, never NaN.
    """
    g = gate.gmp_m
    e = gate.axis
    if len(g) == 2:
        dt = (next_point_m[0] - prev_point_m[0], next_point_m[1] - prev_point_m[1])
        return _perp_aligned_2d(e, dt)
    dt_h = (next_point_m[0] - prev_point_m[0], next_point_m[1] - prev_point_m[1])
    eh = (e[0], e[1])
    eh_n = math.hypot(*eh)
    if eh_n < 1e-9:
        # vertical axis: every horizontal direction is perpendicular; keep the travel heading
        n = math.hypot(*dt_h)
        h = (dt_h[0] / n, dt_h[1] / n) if n > 1e-12 else (1.0, 0.0)
    else:
        h = _perp_aligned_2d((eh[0] / eh_n, eh[1] / eh_n), dt_h)
    dz = next_point_m[2] - g[2]
    dh = math.hypot(next_point_m[0] - g[0], next_point_m[1] - g[1])
    pitch = math.atan2(dz, dh)  # eq. 21 with atan2
    cp = math.cos(pitch)
    return (cp * h[0], cp * h[1], math.sin(pitch))


def _perp_aligned_2d(e: tuple[float, float], dt: tuple[float, float]) -> tuple[float, float]:
    """The unit normal of 2D unit vector e on the side of dt (left normal when dt ∥ e)."""
    left = (-e[1], e[0])  # α + 90°
    s = left[0] * dt[0] + left[1] * dt[1]
    if s < 0.0:
        return (-left[0], -left[1])  # α - 90°
    return left
