"""From a roadmap path to the waypoints GENEX flies.

1. Shortcut: from each kept node, jump to the farthest later node the segment to which is free
   (the same edge rule as the roadmap): fewer, longer legs.
2. Gates: a segment that crosses a gate's disc gets the gate's GMP as a waypoint (passing
   between two neighbouring obstacles means passing through their GMP), when the two new
   segments are free and the start / entry direction rules still hold.
3. Directions: a GMP gets `gate_final_direction` (normal to the gate's axis, along the travel);
   the approach point the destination's direction; any other point the bisector of its two
   segments (the tangent of a smooth curve through it); the destination its own.
4. Refinement (after a fly-out that lost clearance on leg l): the leg is split at its middle,
   with the chord's direction there, which pulls the GENEX curve onto the free segment.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from genex_companion.core.gates import Gate, gate_final_direction
from genex_companion.core.guidance import Waypoint
from genex_companion.core.planner.gategraph import GateFinder
from genex_companion.core.planner.roadmap import NodeKind, Roadmap, angle_rad


@dataclass(frozen=True, slots=True)
class RoutePoint:
    """A waypoint in the making: position, gate (GMP) or None, kind, the roadmap segment
    (node ids) it lies on, and a fixed direction (None: from its neighbours)."""

    position_m: np.ndarray
    kind: str
    segment: tuple[int, int]
    gate: Gate | None = None
    obstacle: int = -1
    direction: np.ndarray | None = None


# The shortcut looks this many path nodes ahead (a thousand-obstacle path has a hundred nodes
# and its long segments cross most of the map).
SHORTCUT_WINDOW = 40


def shortcut(rm: Roadmap, path: list[int]) -> list[int]:
    """Greedy farthest-visible shortcut of a roadmap path (node ids), within SHORTCUT_WINDOW
    nodes ahead."""
    out = [path[0]]
    i = 0
    while i < len(path) - 1:
        ahead = np.asarray(path[i + 2 : i + 2 + SHORTCUT_WINDOW], dtype=int)
        seen = np.nonzero(rm.visible(path[i], ahead))[0]
        j = i + 2 + int(seen[-1]) if seen.size else i + 1
        out.append(path[j])
        i = j
    return out


def route_points(rm: Roadmap, path: list[int], finder: GateFinder) -> list[RoutePoint]:
    """The points after the start (the last is the destination), with the gates inserted."""
    pts: list[RoutePoint] = []
    ids = np.asarray(path, dtype=np.intp)
    crossings = finder.crossed_many(rm.points[ids[:-1]], rm.points[ids[1:]])
    for (a, b), crossing in zip(itertools.pairwise(path), crossings, strict=True):
        p0, p1 = rm.points[a], rm.points[b]
        prev = p0
        for _, gate in crossing:
            gmp = np.asarray(gate.gmp_m, dtype=float)
            if any(p.gate is gate for p in pts) or min(
                float(np.linalg.norm(gmp - p0)), float(np.linalg.norm(gmp - p1))
            ) < shaping_min_spacing(rm):
                continue
            if not _free(rm, prev, gmp) or not _free(rm, gmp, p1):
                continue
            if (
                a == rm.start
                and prev is p0
                and angle_rad(rm.start_dir, gmp - p0) > rm.start_cone_rad
            ):
                continue
            if (b == rm.destination or b in rm.approaches) and not rm.entry_ok(p1 - gmp, b):
                continue
            pts.append(RoutePoint(gmp, NodeKind.GMP, (a, b), gate, gate.i))
            prev = gmp
        node = rm.nodes[b]
        fixed = (
            rm.approach_dir(b) if node.kind == NodeKind.APPROACH
            else rm.dest_dir if node.kind == NodeKind.DESTINATION else None
        )  # fmt: skip
        if node.gate is not None and not any(p.gate is node.gate for p in pts):
            pts.append(RoutePoint(rm.points[b], node.kind, (a, b), node.gate, node.i))
            continue
        pts.append(RoutePoint(rm.points[b], node.kind, (a, b), None, node.i, fixed))
    return pts


def shaping_min_spacing(rm: Roadmap) -> float:
    """A GMP this close to a path node is not inserted (the node already passes the gap) [m]."""
    return max(rm.need_m, 0.25)


def simplify(rm: Roadmap, pts: list[RoutePoint], start: np.ndarray) -> list[RoutePoint]:
    """Drop the turn points (not GMPs, not the approach) whose neighbours see each other: the
    GMPs inserted into a path often make the points beside them unnecessary."""
    out = list(pts)
    k = 0
    while k < len(out) - 1:
        p = out[k]
        if p.gate is not None or p.kind == NodeKind.APPROACH:
            k += 1
            continue
        before = start if k == 0 else out[k - 1].position_m
        after = out[k + 1]
        ok = _free(rm, before, after.position_m)
        if ok and k == 0:
            ok = angle_rad(rm.start_dir, after.position_m - before) <= rm.start_cone_rad
        if ok and after.kind == NodeKind.APPROACH:
            ok = rm.entry_ok(after.position_m - before, after.segment[1])
        if ok and after.kind == NodeKind.DESTINATION:
            prior = out[k - 1].kind if k > 0 else None
            ok = prior != NodeKind.APPROACH and rm.entry_ok(
                after.position_m - before, rm.destination
            )
        if ok and after.kind == NodeKind.DESTINATION and k > 0:
            # the last leg stays long enough to turn onto the destination's direction
            ok = out[k - 1].kind != NodeKind.APPROACH and (
                float(np.linalg.norm(after.position_m - before)) >= rm.approach_m
            )
        if ok:
            del out[k]
        else:
            k += 1
    return out


def _free(rm: Roadmap, p0: np.ndarray, p1: np.ndarray) -> bool:
    need = rm.need_m
    return rm.index.segment_clearance(p0, p1, need) > need


def split_leg(pts: list[RoutePoint], start: np.ndarray, leg: int) -> list[RoutePoint] | None:
    """pts with leg `leg` (0: start -> pts[0]) split at its middle, or None if too short."""
    p0 = start if leg == 0 else pts[leg - 1].position_m
    p1 = pts[leg].position_m
    chord = p1 - p0
    length = float(np.linalg.norm(chord))
    if length < MIN_LEG_M:
        return None
    mid = RoutePoint(0.5 * (p0 + p1), NodeKind.OPEN, pts[leg].segment, None, -1, chord / length)
    return [*pts[:leg], mid, *pts[leg:]]


# Legs are not split below this length [m]: a shorter leg is no easier for GENEX to fly.
MIN_LEG_M = 4.0


def waypoints(pts: list[RoutePoint], start: np.ndarray) -> tuple[Waypoint, ...]:
    """The Waypoints of the route (directions by rule 3)."""
    out = []
    positions = [start, *(p.position_m for p in pts)]
    for k, p in enumerate(pts):
        before, after = positions[k], positions[k + 2] if k + 2 < len(positions) else None
        if p.direction is not None:
            d = p.direction
        elif p.gate is not None:
            d = np.asarray(gate_final_direction(p.gate, before, after), dtype=float)
        else:
            d = bisector(p.position_m - before, after - p.position_m)
        d = d / np.linalg.norm(d)
        out.append(Waypoint(_tuple(p.position_m), _tuple(d), p.gate))
    return tuple(out)


def bisector(incoming: np.ndarray, outgoing: np.ndarray) -> np.ndarray:
    """Unit tangent at a corner: the mean of the two unit segment directions (a U-turn: the
    left normal of the incoming one)."""
    na, nb = float(np.linalg.norm(incoming)), float(np.linalg.norm(outgoing))
    if na < 1e-9 or nb < 1e-9:
        v = incoming if na >= nb else outgoing
        return v / max(float(np.linalg.norm(v)), 1e-12)
    a, b = incoming / na, outgoing / nb
    s = a + b
    n = float(np.linalg.norm(s))
    if n > 1e-6:
        return s / n
    if a.size == 2:
        return np.array([-a[1], a[0]])
    side = np.cross(a, np.array([0.0, 0.0, 1.0]))
    if float(np.linalg.norm(side)) < 1e-6:
        side = np.cross(a, np.array([1.0, 0.0, 0.0]))
    return side / np.linalg.norm(side)


def route_length(pts: list[RoutePoint], start: np.ndarray) -> float:
    positions = [start, *(p.position_m for p in pts)]
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(positions)))


def pair_labels(pts: list[RoutePoint]) -> tuple[tuple[int, int], ...]:
    """Report labels per waypoint but the destination: gate (i, j), (k, k) beside obstacle k,
    else (-1, -1)."""
    out = []
    for p in pts[:-1]:
        if p.gate is not None:
            out.append((p.gate.i, p.gate.j))
        else:
            out.append((p.obstacle, p.obstacle))
    return tuple(out)


def _tuple(v: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in v)
