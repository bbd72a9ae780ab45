"""Tight end-games: a destination with an obstacle a few metres behind it, flown at full speed.

No straight approach fits there, and GENEX's time-to-go floor (GuidanceParams.t_go_floor_s) is a
distance floor of V x that: one curved last leg lands degrees off at 7-10 m/s where it lands
exactly at 2 m/s (the speed ladder). What lands exactly at full speed is an end-game of short,
nearly straight legs: a lead-in along the tangent of a circular arc, waypoints on the arc (each
with the arc's tangent), and a short straight piece along the destination's direction (or
none). The family below (END_* tables) was chosen by flying it on the planner property map
with a 7 m obstacle 3 m behind the destination (docs/planner.md, Tight end-games): at every
speed of 4-15 m/s some members land within 0.5 deg at the 0.2 m and 5 cm steps, and no
single member does at all of them. So the search flies them, shortest route first, after the
roadmap search found nothing at full speed.

`end_games` builds the members whose whole geometry keeps more than the need from every
surface; `search` joins each to the roadmap (the shortest roadmap path from the start to a node
that sees the lead-in point within the entry cone) and flies it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from genex_companion.core.planner.obstacle_index import ObstacleIndex

# The straight piece before the destination [m], the arc's radius [m] and sweep [deg], the
# legs on the arc, the lead-in before the arc [m] (the most often passing first, from the scan
# in docs/planner.md; the 1-1.25 m radii and the 6 m lead-in last: a 7 m obstacle 2.3 m behind
# the destination, flown at 5.5 and 7 m/s, lands within 0.5 deg only with them, docs/planner.md).
END_STRAIGHT_M = (1.0, 1.5, 0.0, 0.5, 2.0)
END_RADII_M = (2.0, 2.5, 1.5, 3.0, 4.0, 5.0, 1.0, 1.25)
END_SWEEPS_DEG = (90.0, 120.0, 150.0, 60.0, 45.0)
END_ARC_LEGS = (1, 2, 3, 4, 6)
END_LEAD_M = (3.0, 10.0, 6.0)
# Samples per arc for the clearance check.
ARC_SAMPLES = 25


@dataclass(frozen=True, slots=True)
class EndGame:
    """One member: the lead-in point and its direction (the arc's tangent at its start), then
    for each number of legs on the arc the waypoints after the lead-in point up to (not
    including) the destination, as (position [m], unit direction) pairs; `length_m` the
    member's length from the lead-in point to the destination."""

    lead_m: np.ndarray
    lead_dir: np.ndarray
    tails: tuple[tuple[tuple[np.ndarray, np.ndarray], ...], ...]
    length_m: float


def turn_plane_normals(dest_dir: np.ndarray) -> list[np.ndarray]:
    """Unit normals of the planes a turn onto dest_dir (unit) lies in: 2D the one normal; 3D
    the horizontal and the vertical plane through dest_dir (a vertical dest_dir takes +x as
    its horizontal normal)."""
    if dest_dir.size == 2:
        return [np.array([-dest_dir[1], dest_dir[0]])]
    h = np.array([-dest_dir[1], dest_dir[0], 0.0])
    if float(np.linalg.norm(h)) < 1e-6:
        h = np.array([1.0, 0.0, 0.0])
    h /= np.linalg.norm(h)
    return [h, np.cross(dest_dir, h)]


def end_games(
    index: ObstacleIndex,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    *,
    need_m: float,
    dest_clear_m: float,
    min_radius_m: float = 0.0,
) -> list[EndGame]:
    """The members of the family (module docstring) that keep more than need_m from every
    surface (less only within 2 need_m of the destination, which may itself sit closer) and
    whose arc is not tighter than min_radius_m, in the order of the END_* tables. 2D: both
    turns; 3D: both turns in the horizontal and the vertical plane through the destination's
    direction."""
    normals = turn_plane_normals(dest_dir)
    combos = [
        c for c in itertools.product(
            END_STRAIGHT_M, END_RADII_M, END_SWEEPS_DEG, END_LEAD_M, range(len(normals)),
            (1.0, -1.0),
        )
        if c[1] >= min_radius_m
    ]  # fmt: skip
    if not combos:
        return []
    # every member's samples (lead-in line, arc, straight piece) checked in one call
    line = np.linspace(0.0, 1.0, 7)[:, None]
    phi = np.linspace(1.0, 0.0, ARC_SAMPLES)[:, None]
    shapes = []
    for straight, rho, sweep_deg, lead, ni, side in combos:
        n = normals[ni]
        end = dest - straight * dest_dir
        # from the arc's start (angle = sweep) to its end (0), `straight` before the
        # destination along its direction
        ang = math.radians(sweep_deg) * phi
        arc = end - rho * np.sin(ang) * dest_dir + side * rho * (1.0 - np.cos(ang)) * n
        start_dir = math.cos(ang[0, 0]) * dest_dir - side * math.sin(ang[0, 0]) * n
        lead_point = arc[0] - lead * start_dir
        shapes.append((lead_point, start_dir, np.concatenate(
            [lead_point + line * (arc[0] - lead_point), arc, end + line * (dest - end)]
        )))  # fmt: skip
    samples = np.concatenate([sh[2] for sh in shapes])
    clear = index.clearance_within(samples, need_m + 1.0)
    near_dest = np.linalg.norm(samples - dest, axis=1) < 2.0 * need_m
    good = np.where(near_dest, clear > min(need_m, dest_clear_m * 0.999), clear > need_m)
    good = good.reshape(len(combos), -1).all(axis=1)
    out = []
    for (straight, rho, sweep_deg, lead, ni, side), (lead_point, start_dir, _), ok in zip(
        combos, shapes, good.tolist(), strict=True
    ):
        if not ok:
            continue
        n = normals[ni]
        end = dest - straight * dest_dir
        tails = []
        for k in END_ARC_LEGS:
            sweep = math.radians(sweep_deg)
            tail = []
            for j in range(k + 1):
                a = sweep * (1.0 - j / k)
                p = end - rho * math.sin(a) * dest_dir + side * rho * (1.0 - math.cos(a)) * n
                d = math.cos(a) * dest_dir - side * math.sin(a) * n
                if j == k and straight == 0.0:
                    break  # the arc ends at the destination
                tail.append((p, d))
            tails.append(tuple(tail))
        length = lead + rho * math.radians(sweep_deg) + straight
        out.append(EndGame(lead_point, start_dir, tuple(tails), length))
    return out
