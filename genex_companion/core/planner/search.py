"""The route search: roadmap path, waypoints, fly-out, refinement, until a route passes.

Each round flies one route (the shortest roadmap path, shortcut, with its GMPs). When its
fly-out loses clearance on a leg, the leg is split (the curve is pulled onto the free segment)
up to MAX_SPLITS times per route; when that does not help, or the flight does not reach the
destination or arrives off its direction, the roadmap segment the leg came from is blocked and
the next shortest path is tried. Every round blocks a segment or splits a leg, so the search
ends; when the roadmap has no path left the enclosure check decides whether the destination is
walled off. There is no budget on an open map: MAX_ROUNDS is a backstop that the campaigns never
reach (docs/planner.md), and its message says so.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

import genex_companion.core.planner.shaping as shaping
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner.dualmap import build_dual_roadmap
from genex_companion.core.planner.endgame import EndGame, end_games
from genex_companion.core.planner.flyout import FlyOut, FlyOutCheck
from genex_companion.core.planner.gategraph import GateFinder
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.planner.report import (
    ACCEPTED,
    FLOWN_HIT,
    FLOWN_NOT_REACHED,
    FLOWN_TOO_TIGHT,
    FLOWN_WRONG_DIRECTION,
    Candidate,
)
from genex_companion.core.planner.roadmap import (
    ENTRY_CANDIDATES,
    Node,
    NodeKind,
    Roadmap,
    build_roadmap,
)

MAX_SPLITS = 6
MAX_ROUNDS = 200
# Rounds still searched for a route that passes at the requested speed once one passed slower
# (as many as the search has: the slower route is the last resort; with fewer, a campaign map
# took a tight arc end-game at a quarter of the speed where a straight approach passed at full
# speed a few rounds later).
FALLBACK_ROUNDS = MAX_ROUNDS
# The first roadmap's segments keep this fraction of the standoff from every surface.
COMFORT = 0.8


@dataclass(frozen=True, slots=True)
class SearchSettings:
    """The knobs of one search (lengths [m], angles [deg])."""

    min_gap_m: float
    margin_m: float
    standoff_m: float
    approach_m: float
    start_cone_deg: float
    entry_cone_deg: float
    direct_cone_deg: float
    neighbours: int
    max_gap_m: float
    arcs: bool = False


@dataclass
class SearchResult:
    waypoints: tuple[Waypoint, ...] | None
    flyout: FlyOut | None
    candidates: list[Candidate]
    roadmap_nodes: int
    exhausted: bool
    speed_m_s: float = math.nan


def narrow_gap_nodes(
    index: ObstacleIndex, finder: GateFinder, min_gap_m: float, max_gap_m: float
) -> list[Node]:
    """GMP nodes of the gaps in (min_gap_m, max_gap_m]: passages too narrow for the points
    beside the obstacles (query_pairs of the k-d tree: linear in the obstacles)."""
    if index.n < 2:
        return []
    pairs = index.tree.query_pairs(2.0 * index.r_max + max_gap_m, output_type="ndarray")
    if not len(pairs):
        return []
    a, b = pairs[:, 0], pairs[:, 1]
    delta = index.centres[b] - index.centres[a]
    dist = np.linalg.norm(delta, axis=1)
    gap = dist - index.radii[a] - index.radii[b]
    ok = (gap > min_gap_m) & (gap <= max_gap_m)
    out = []
    for i, j in zip(a[ok].tolist(), b[ok].tolist(), strict=True):
        gate = finder.gate(i, j)
        if gate is not None:
            out.append(Node(np.asarray(gate.gmp_m, dtype=float), NodeKind.GMP, i, j, gate))
    return out


# When no roadmap path leaves the start within the start cone at all (an obstacle right ahead
# of the start), the search is run again with these wider cones [deg]: GENEX turns a start
# heading far off the first leg's chord (at its tightest turn) where it has the room.
WIDER_START_CONES_DEG = (90.0, 135.0)


def search(
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    obstacles: Sequence[Obstacle],
    index: ObstacleIndex,
    params: GuidanceParams,
    checks: Sequence[FlyOutCheck],
    settings: SearchSettings,
) -> SearchResult:
    """The search (module docstring): checks[0] flies at the requested speed, checks[1:] are
    the speed ladder; with wider start cones when no path left the start (no route flown)."""
    result = _search(start, start_dir, dest, dest_dir, obstacles, index, params, checks,
                     settings)  # fmt: skip
    for cone in WIDER_START_CONES_DEG:
        if result.waypoints is not None or result.candidates or cone <= settings.start_cone_deg:
            break
        wider = dataclasses.replace(settings, start_cone_deg=cone)
        again = _search(start, start_dir, dest, dest_dir, obstacles, index, params, checks,
                        wider)  # fmt: skip
        again.roadmap_nodes += result.roadmap_nodes
        result = again
    return result


def _search(
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    obstacles: Sequence[Obstacle],
    index: ObstacleIndex,
    params: GuidanceParams,
    checks: Sequence[FlyOutCheck],
    settings: SearchSettings,
) -> SearchResult:
    """One search at the settings' start cone."""
    s = settings
    fallback: list[_Fallback] = []
    finder = GateFinder(obstacles, index, s.min_gap_m, s.max_gap_m)
    narrow: list[Node] | None = None
    candidates: list[Candidate] = []
    expanded = 0
    exhausted = False
    # First roadmaps whose segments keep COMFORT of the standoff from every surface (GENEX's
    # curves between the waypoints then stay clear without refinement), then ones that only
    # ask for the passability threshold (narrow passages). Each time the triangulation's dual
    # first (2D: built in a few array operations), then the sector roadmap of the points beside
    # every obstacle (3D, and what the dual's paths missed).
    for need in (COMFORT * s.standoff_m, 0.5 * s.min_gap_m):
        for kind in ("dual", "sector"):
            if kind == "dual":
                rm = build_dual_roadmap(
                    index, finder, start, start_dir, dest, dest_dir,
                    min_gap_m=s.min_gap_m, need_m=need, standoff_m=s.standoff_m,
                    approach_m=s.approach_m, start_cone_deg=s.start_cone_deg,
                    entry_cone_deg=s.entry_cone_deg, direct_cone_deg=s.direct_cone_deg,
                    arcs=s.arcs,
                )  # fmt: skip
                if rm is None:
                    continue
            else:
                if narrow is None:
                    narrow = narrow_gap_nodes(
                        index, finder, s.min_gap_m, 2.0 * s.standoff_m + s.min_gap_m
                    )
                rm = build_roadmap(
                    index, start, start_dir, dest, dest_dir,
                    min_gap_m=s.min_gap_m, need_m=need, standoff_m=np.full(index.n, s.standoff_m),
                    approach_m=s.approach_m, start_cone_deg=s.start_cone_deg,
                    entry_cone_deg=s.entry_cone_deg, direct_cone_deg=s.direct_cone_deg,
                    neighbours=s.neighbours, extra=narrow, arcs=s.arcs,
                )  # fmt: skip
            wps, result, exhausted = _rounds(rm, start, finder, checks, candidates, fallback)
            expanded += rm.expanded
            if wps is not None:
                return SearchResult(wps, result, candidates, expanded, False, checks[0].speed)
            if fallback and fallback[0].rounds_left <= 0:
                break
        if fallback and fallback[0].rounds_left <= 0:
            break
    if fallback:
        # the ladder's route before the end-games: the daemon's speed fit flies a tight
        # end-game slower anyway, and the end-games cost hundreds of flights
        f = fallback[0]
        return SearchResult(f.waypoints, f.flyout, candidates, expanded, False, f.speed_m_s)
    # Nothing at full speed: the tight end-games (endgame.py), joined to the roadmap
    # (an arc much tighter than the tightest turn at this speed saturates all along)
    tightest = checks[0].speed**2 / params.accel_limit_m_s2
    games = end_games(index, dest, dest_dir, need_m=s.margin_m,
                      dest_clear_m=float(index.clearance(dest[None])[0][0]),
                      min_radius_m=END_GAME_SATURATION * tightest)  # fmt: skip
    if games:
        for need in (COMFORT * s.standoff_m, 0.5 * s.min_gap_m):
            rm = _plain_roadmap(index, finder, start, start_dir, dest, dest_dir, s, need)
            wps, result = _end_game_rounds(rm, games, start, finder, checks[0], candidates, s)
            expanded += rm.expanded
            if wps is not None:
                return SearchResult(wps, result, candidates, expanded, False, checks[0].speed)
    return SearchResult(None, None, candidates, expanded, exhausted)


# End-game arcs down to this fraction of the tightest turn radius V²/accel_limit are flown
# (the property map passes at 8.5 m/s on a 1.5 m arc, 1.25 x tighter than V²/60 m/s²).
END_GAME_SATURATION = 0.75
# Flights of the end-game stage at most (a backstop: the property and campaign maps that need
# it pass within a few hundred).
MAX_END_GAME_FLIGHTS = 2000


def _plain_roadmap(
    index: ObstacleIndex,
    finder: GateFinder,
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    s: SearchSettings,
    need: float,
) -> Roadmap:
    """The dual roadmap (2D; else the sector one) to join the end-games to."""
    rm = None
    if start.size == 2:
        rm = build_dual_roadmap(
            index, finder, start, start_dir, dest, dest_dir,
            min_gap_m=s.min_gap_m, need_m=need, standoff_m=s.standoff_m,
            approach_m=s.approach_m, start_cone_deg=s.start_cone_deg,
            entry_cone_deg=s.entry_cone_deg, direct_cone_deg=s.direct_cone_deg,
        )  # fmt: skip
    if rm is None:
        rm = build_roadmap(
            index, start, start_dir, dest, dest_dir,
            min_gap_m=s.min_gap_m, need_m=need, standoff_m=np.full(index.n, s.standoff_m),
            approach_m=s.approach_m, start_cone_deg=s.start_cone_deg,
            entry_cone_deg=s.entry_cone_deg, direct_cone_deg=s.direct_cone_deg,
            neighbours=s.neighbours,
        )  # fmt: skip
    return rm


def _end_game_rounds(
    rm: Roadmap,
    games: list[EndGame],
    start: np.ndarray,
    finder: GateFinder,
    check: FlyOutCheck,
    candidates: list[Candidate],
    s: SearchSettings,
) -> tuple[tuple[Waypoint, ...] | None, FlyOut | None]:
    """Fly the end-games, the shortest route first: each joined to the roadmap node with the
    shortest path from the start whose segment to the lead-in point is free and enters it
    within the entry cone (the start itself within the start cone)."""
    dist, pred = rm.distances()
    leads = np.array([g.lead_m for g in games])
    dirs = np.array([g.lead_dir for g in games])
    k = min(ENTRY_CANDIDATES, len(rm.points))
    _, near = rm.tree.query(leads, k=k)
    near = near.reshape(len(games), k)
    rows = np.repeat(np.arange(len(games)), k)
    cols = near.reshape(-1)
    ok = (cols < len(rm.points)) & (cols != rm.destination)
    ok &= ~np.isin(cols, rm.approaches)
    rows, cols = rows[ok], cols[ok]
    ok = np.isfinite(dist[cols])
    rows, cols = rows[ok], cols[ok]
    chord = leads[rows] - rm.points[cols]
    length = np.linalg.norm(chord, axis=1)
    unit = chord / np.maximum(length, 1e-12)[:, None]
    ok = (np.einsum("ij,ij->i", unit, dirs[rows]) >= math.cos(rm.entry_cone_rad) - 1e-12)
    from_start = cols == rm.start
    ok &= ~from_start | (unit @ rm.start_dir >= math.cos(rm.start_cone_rad) - 1e-12)
    ok &= length > 1e-6
    rows, cols, length = rows[ok], cols[ok], length[ok]
    clear = rm.index.segments_clearance(rm.points[cols], leads[rows], rm.need_m)
    need = np.where(from_start, 0.0, 0.0)[ok] + rm.need_m
    need[cols == rm.start] = min(rm.need_m, rm.end_clearance.get(rm.start, rm.need_m) * 0.999)
    free = clear > need
    rows, cols, length = rows[free], cols[free], length[free]
    cost = dist[cols] + length + np.array([games[r].length_m for r in rows.tolist()])
    order = np.lexsort((cost, rows))
    best: dict[int, tuple[float, int]] = {}
    for r, c, v in zip(rows[order].tolist(), cols[order].tolist(), cost[order].tolist(),
                       strict=True):  # fmt: skip
        best.setdefault(r, (v, c))
    flights = 0
    for r, (_, u) in sorted(best.items(), key=lambda item: item[1][0]):
        game = games[r]
        path = [u]
        while path[-1] != rm.start:
            path.append(int(pred[path[-1]]))
        path = path[::-1]
        head = shaping.route_points(rm, shaping.shortcut(rm, path), finder) if len(path) > 1 else []
        lead = shaping.RoutePoint(game.lead_m, NodeKind.OPEN, (u, -1), None, -1, game.lead_dir)
        end = shaping.RoutePoint(rm.points[rm.destination], NodeKind.DESTINATION,
                                 (-1, rm.destination), None, -1, rm.dest_dir)  # fmt: skip
        for tail in game.tails:
            on = [shaping.RoutePoint(p, NodeKind.OPEN, (-1, -1), None, -1, d) for p, d in tail]
            pts = [*head, lead, *on, end]
            wps = shaping.waypoints(pts, start)
            result = check.fly(wps)
            flights += 1
            candidates.append(_candidate(pts, start, result))
            if result.ok:
                return wps, result
            if flights >= MAX_END_GAME_FLIGHTS:
                return None, None
    return None, None


@dataclass
class _Fallback:
    """A route that passed only at a lower speed of the ladder, and the rounds left to find one
    that passes at the requested speed."""

    waypoints: tuple[Waypoint, ...]
    flyout: FlyOut
    speed_m_s: float
    rounds_left: int = FALLBACK_ROUNDS


def _rounds(
    rm: Roadmap,
    start: np.ndarray,
    finder: GateFinder,
    checks: Sequence[FlyOutCheck],
    candidates: list[Candidate],
    fallback: list[_Fallback],
) -> tuple[tuple[Waypoint, ...] | None, FlyOut | None, bool]:
    """Fly roadmap paths until one passes at checks[0]'s speed: (waypoints, fly-out, budget
    exhausted). A route that reaches the destination clear but off its direction is flown again
    at the ladder's lower speeds (checks[1:]); the first that passes becomes the fallback, which
    `search` returns when FALLBACK_ROUNDS more rounds (all it has) find nothing at full speed."""
    check = checks[0]
    for _ in range(MAX_ROUNDS):
        if fallback and fallback[0].rounds_left <= 0:
            return None, None, False
        if fallback:
            fallback[0].rounds_left -= 1
        path = rm.search()
        if path is None:
            return None, None, False
        pts = shaping.route_points(rm, shaping.shortcut(rm, path), finder)
        pts = shaping.simplify(rm, pts, start)
        culprit: tuple[int, int] | None = None
        for _split in range(MAX_SPLITS + 1):
            wps = shaping.waypoints(pts, start)
            result = check.fly(wps)
            candidates.append(_candidate(pts, start, result))
            if result.ok:
                return wps, result, False
            # (a too tight route is as tight slower: the command scales with V²)
            if result.reached and result.hit_obstacle is None and not fallback and not (
                result.too_tight
            ):
                for slower in checks[1:]:
                    again = slower.fly(wps)
                    if again.ok:
                        candidates.append(_candidate(pts, start, again))
                        fallback.append(_Fallback(wps, again, slower.speed))
                        break
            if result.hit_leg is None:
                break
            if culprit is None:
                culprit = pts[min(result.hit_leg, len(pts) - 1)].segment
            finer = shaping.split_leg(pts, start, result.hit_leg)
            if finer is None:
                break
            pts = finer
        leg = result.hit_leg if result.hit_leg is not None else len(pts) - 1
        leg = min(leg, len(pts) - 1)
        # the straight approach itself is never the culprit: block the way into it instead
        while leg > 0 and pts[leg].segment[0] in rm.approaches and (
            pts[leg].segment[1] == rm.destination
        ):
            leg -= 1
        # a leg that lost clearance and was split is the culprit even when the split route
        # then fails otherwise (off the direction at arrival): blocking the way into the
        # approach would fly the same first legs again
        a, b = pts[leg].segment if culprit is None else culprit
        if (a, b) in rm.blocked:
            return None, None, False  # nothing new to try (defensive: cannot happen)
        rm.blocked.update({(a, b), (b, a)})
    return None, None, True


def _candidate(pts: list[shaping.RoutePoint], start: np.ndarray, r: FlyOut) -> Candidate:
    if r.ok:
        outcome = ACCEPTED
    elif r.hit_obstacle is not None:
        outcome = FLOWN_HIT
    elif r.too_tight:
        outcome = FLOWN_TOO_TIGHT
    elif r.reached:
        outcome = FLOWN_WRONG_DIRECTION
    else:
        outcome = FLOWN_NOT_REACHED
    err = math.degrees(r.end_error_rad) if r.reached else None
    return Candidate(shaping.pair_labels(pts), shaping.route_length(pts, start), outcome,
                     r.hit_obstacle, r.hit_leg, r.min_clearance_m, err)  # fmt: skip
