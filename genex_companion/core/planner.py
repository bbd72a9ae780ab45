"""Gate planner: which gaps to fly through between start and destination (issue 2).

The paper never says which obstacle pairs to pass between ("it goes between them through the
different GMPs"). The rule used here (docs/planner.md has the reasons and the measurements):

1. Candidate gates. For each obstacle take its `neighbours` nearest obstacles by surface gap.
   The pair (i, j) is a candidate when `make_gate` gives a passable gate (GAP > vehicle width
   plus margin) and no third obstacle reaches into the ball of radius GAP/2 about the GMP:
   i and j are the two nearest surfaces to their GMP (a Gabriel graph of the obstacles weighted
   by their radii: the real passages; a pair with something in its gap is not one). A blocker k
   always has gap(i, k) < gap(i, j), so checking the neighbour lists is exact for listed pairs.
2. Passing between two neighbours means passing through their GMP: a leg that crosses a gate's
   disc (radius GAP/2 about the GMP, normal to the pair's axis; in 2D the gap segment) gets
   that gate inserted ("completion"). So the straight route is taken only when it crosses no gap.
3. Search. Best-first over routes (sequences of gates), shortest path through the GMPs first
   (a detour point counts DETOUR_PENALTY_M more). A route is screened with a predicted path
   (a cubic Hermite curve per leg, tangents = the waypoints' final directions times the chord)
   and then flown; where the prediction or the fly-out first hits obstacle k on leg l, the
   children insert at leg l each gate of k's cluster (k and the obstacles joined to it by gaps
   too narrow to pass: one wall) and detour points beside that cluster (for obstacles with no
   neighbour on that side, where there is no gate). Legs that failed in a fly-out are not flown
   again, and of routes failing on the same leg with the same rest only the shortest is expanded.
4. Acceptance: a fly-out of the guidance law (`simulator.fly`) reaches the destination with
   clearance > `clearance_margin_m`, at `flyout_step_m` and again at `verify_step_m` (flights
   near saturation through many GMPs can change with the step). The fly-out goes one leg at a
   time (the same flight: the guidance's only state is the waypoint index), stops at the first
   clearance loss, resumes from cached states, and leaves out obstacles far from the predicted
   path (exact: checked afterwards against their barrier zones, re-flown with all otherwise).

NoRouteError names the obstacles the candidates hit and the too-narrow gaps; when a grid flood
fill proves the start and the destination separated, it names the wall. Pure: numpy and the
standard library. Obstacles are numbered from 1 in messages, from 0 in the data.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.gates import Gate, gate_final_direction, make_gate
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.simulator import fly

# Node ids of the start and the destination in the search (gates are 0, 1, ...).
_START = -1
_DEST = -2
# Obstacles farther than this plus their barrier zone from the predicted path are left out of
# the fly-out (checked afterwards, see fly_out) [m].
CORRIDOR_M = 5.0
# The predicted path must keep this clearance for a route to be flown (it screens) [m].
PREDICTION_MARGIN_M = 0.0
# Added to a route's length per detour point when ranking: the paper's GMPs come first [m].
DETOUR_PENALTY_M = 5.0
# Failed fly-outs, or candidates, after which the planner checks (once; the answer is kept)
# whether the map is walled off.
WALL_CHECK_AFTER = 8
WALL_CHECK_CANDIDATES = 400
# Grid cells per axis of that check (2D, 3D).
WALL_GRID_CELLS = {2: 100, 3: 32}

# Default passability threshold (vehicle width + margin) when the caller has none [m].
DEFAULT_MIN_GAP_M = 1.0

# Outcomes of a candidate route, as recorded in PlanReport.candidates.
ACCEPTED = "accepted"
PREDICTED_HIT = "predicted path hits an obstacle"
FLOWN_HIT = "fly-out hits an obstacle (or loops round a waypoint near it)"
FINE_HIT = "fly-out at the finer verification step hits an obstacle"
FLOWN_NOT_REACHED = "fly-out did not reach the destination"
FLOWN_WRONG_DIRECTION = "fly-out reaches the destination with the wrong final direction"
LEG_FAILED = "has a leg that failed in an earlier fly-out"


class NoRouteError(ValueError):
    """No sequence of gates gets the vehicle to the destination without touching an obstacle.

    `report` holds the PlanReport of the failed search (None for a start/destination inside an
    obstacle, where nothing was searched).
    """

    def __init__(self, message: str, report: PlanReport | None = None) -> None:
        super().__init__(message)
        self.report = report


@dataclass(frozen=True, slots=True)
class Candidate:
    """One route the planner looked at.

    obstacle_pairs: the gates as (i, j) obstacle indices (0-based), in flying order; (k, k) is
    a detour point around obstacle k.
    length_m: path length through the GMPs [m]. outcome: one of the module's outcome strings.
    hit_obstacle: 0-based index of the obstacle hit (None when accepted or not reached).
    hit_leg: 0-based leg (0 = start to first waypoint) where it was hit, or None.
    min_clearance_m: smallest clearance of the fly-out [m] (None when not flown).
    final_direction_error_deg: angle between the fly-out's final velocity and the destination's
    direction [deg] (None unless the fly-out reached the destination).
    """

    obstacle_pairs: tuple[tuple[int, int], ...]
    length_m: float
    outcome: str
    hit_obstacle: int | None = None
    hit_leg: int | None = None
    min_clearance_m: float | None = None
    final_direction_error_deg: float | None = None


@dataclass(frozen=True, slots=True)
class PlanReport:
    """What the planner did.

    waypoints: the accepted route (GMP waypoints then the destination), empty when it failed.
    gates: the Gate of each GMP waypoint. candidate_gates: number of candidate gates found.
    closed_pairs: neighbouring obstacle pairs (0-based) whose gap is too narrow to pass.
    candidates: every route screened or flown, in the order it was looked at.
    flyouts: number of fly-outs. min_gap_m: the passability threshold used [m].
    min_clearance_m: clearance of the accepted fly-out [m] (nan when it failed).
    wall: when no route was found and a grid search of the free space proves the start and the
    destination are separated (no passage wider than min_gap_m), the obstacles that separate
    them (0-based); else empty.
    """

    waypoints: tuple[Waypoint, ...]
    gates: tuple[Gate, ...]
    candidate_gates: int
    closed_pairs: tuple[tuple[int, int], ...]
    candidates: tuple[Candidate, ...]
    flyouts: int
    min_gap_m: float
    min_clearance_m: float
    wall: tuple[int, ...] = ()


def plan_route(
    start_position_m: Sequence[float],
    start_velocity_dir: Sequence[float],
    destination_m: Sequence[float],
    destination_dir: Sequence[float],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    *,
    speed_m_s: float,
    **options: float,
) -> tuple[Waypoint, ...]:
    """The waypoints to fly: the GMPs of the chosen gates (possibly none), then the destination.

    Each GMP waypoint carries its final direction from `gate_final_direction` (toward the next
    waypoint); the destination waypoint carries `destination_dir`. Positions [m] and unit
    directions have 2 or 3 components (the obstacles' dimension). `options` are those of `plan`.
    Raises NoRouteError when no route is found, ValueError for malformed input.
    """
    return plan(
        start_position_m,
        start_velocity_dir,
        destination_m,
        destination_dir,
        obstacles,
        params,
        speed_m_s=speed_m_s,
        **options,
    ).waypoints


def plan(
    start_position_m: Sequence[float],
    start_velocity_dir: Sequence[float],
    destination_m: Sequence[float],
    destination_dir: Sequence[float],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    *,
    speed_m_s: float,
    min_gap_m: float = DEFAULT_MIN_GAP_M,
    clearance_margin_m: float = 0.2,
    flyout_step_m: float = 0.2,
    verify_step_m: float | None = 0.125,
    neighbours: int | None = None,
    max_candidates: int = 2000,
    max_flyouts: int = 40,
    final_direction_tolerance_deg: float = 5.0,
) -> PlanReport:
    """Plan a route and report how (see the module docstring for the rule).

    speed_m_s: the vehicle's (constant) speed, for the fly-out [m/s].
    min_gap_m: a gap must be wider than this to pass: the vehicle width plus margin [m].
    clearance_margin_m: the accepted fly-out keeps more than this from every surface [m].
    flyout_step_m: distance flown per fly-out step [m] (dt = this / speed; with T = R/V the
    GENEX path does not depend on the speed, so a fixed distance keeps the accuracy).
    verify_step_m: the accepted route is flown again at this finer step and must keep the
    clearance there too (near-saturated flights through many GMPs can change with the step);
    None skips that check (faster, less safe).
    neighbours: neighbour list length per obstacle (default 10 in 2D, 16 in 3D).
    max_candidates / max_flyouts: search budget.
    final_direction_tolerance_deg: the accepted fly-out ends within this angle of the
    destination's direction [deg]. A final direction far (> ~150 deg) from the line of sight
    is not flyable by GENEX in one leg: the vehicle arrives up to 180 deg wrong, and such a
    route must not be accepted (reference note §2).
    Raises NoRouteError (with .report) when no candidate is accepted.
    """
    start = _vector("start_position_m", start_position_m)
    dim = start.size
    dest = _vector("destination_m", destination_m, dim)
    start_dir = _direction("start_velocity_dir", start_velocity_dir, dim)
    dest_dir = _direction("destination_dir", destination_dir, dim)
    centres, radii = _obstacle_arrays(obstacles, dim)
    speed = float(speed_m_s)
    if not (math.isfinite(speed) and speed > 0.0):
        raise ValueError(f"speed_m_s must be a positive number, got {speed_m_s!r}")
    if not math.isfinite(min_gap_m):
        raise ValueError(f"min_gap_m must be finite, got {min_gap_m!r}")
    for name, step in (("flyout_step_m", flyout_step_m), ("verify_step_m", verify_step_m)):
        if step is not None and not (math.isfinite(step) and step > 0.0):
            raise ValueError(f"{name} must be positive, got {step!r}")
    if not (math.isfinite(final_direction_tolerance_deg) and final_direction_tolerance_deg > 0):
        raise ValueError(
            f"final_direction_tolerance_deg must be positive, got {final_direction_tolerance_deg!r}"
        )
    if not math.isfinite(clearance_margin_m):
        raise ValueError(f"clearance_margin_m must be finite, got {clearance_margin_m!r}")
    if neighbours is None:
        neighbours = 10 if dim == 2 else 16

    for name, point in (("start", start), ("destination", dest)):
        if centres.shape[0]:
            surface = np.linalg.norm(centres - point, axis=1) - radii
            k = int(np.argmin(surface))
            if surface[k] <= clearance_margin_m:
                raise NoRouteError(
                    f"the {name} {_fmt(point)} is inside obstacle {k + 1} "
                    f"{_describe(obstacles[k])} (or within the {clearance_margin_m:g} m margin)"
                )

    gates, closed, cluster_gates, cluster_of = _candidate_gates(
        obstacles, centres, radii, float(min_gap_m), int(neighbours)
    )
    search = _Search(
        start=start,
        start_dir=start_dir,
        dest=dest,
        dest_dir=dest_dir,
        obstacles=obstacles,
        centres=centres,
        radii=radii,
        params=params,
        speed=speed,
        gates=gates,
        cluster_gates=cluster_gates,
        cluster_of=cluster_of,
        min_gap=float(min_gap_m),
        margin=float(clearance_margin_m),
        dt=float(flyout_step_m) / speed,
        fine_dt=None if verify_step_m is None else float(verify_step_m) / speed,
        direction_tolerance_rad=math.radians(final_direction_tolerance_deg),
    )
    wall: list[tuple[int, ...] | None] = []

    def walled_off() -> bool:
        if not wall:
            wall.append(_enclosure(start, dest, centres, radii, float(min_gap_m)))
        return wall[0] is not None

    route, clearance = search.run(max_candidates, max_flyouts, walled_off)
    if route is None:
        walled_off()
    report = PlanReport(
        waypoints=search.waypoints(route) if route is not None else (),
        gates=tuple(gates[g] for g in route if g < len(gates)) if route is not None else (),
        candidate_gates=len(gates),
        closed_pairs=tuple(closed),
        candidates=tuple(search.candidates),
        flyouts=search.flyouts,
        min_gap_m=float(min_gap_m),
        min_clearance_m=clearance,
        wall=(wall[0] or ()) if wall else (),
    )
    if route is None:
        raise NoRouteError(_no_route_message(report, obstacles, search.exhausted), report)
    return report


# --- candidate gates -----------------------------------------------------------------------


def candidate_gates(
    obstacles: Sequence[Obstacle],
    min_gap_m: float = DEFAULT_MIN_GAP_M,
    neighbours: int | None = None,
) -> tuple[Gate, ...]:
    """The gates the planner may route through (rule 1 of the module docstring).

    min_gap_m: a gap must be wider than this [m]; neighbours: neighbour list length per obstacle
    (default 10 in 2D, 16 in 3D). For the `check` command and the tests.
    """
    if not obstacles:
        return ()
    dim = len(obstacles[0].center_m)
    centres, radii = _obstacle_arrays(obstacles, dim)
    if neighbours is None:
        neighbours = 10 if dim == 2 else 16
    return tuple(_candidate_gates(obstacles, centres, radii, float(min_gap_m), int(neighbours))[0])


def _candidate_gates(
    obstacles: Sequence[Obstacle],
    centres: np.ndarray,
    radii: np.ndarray,
    min_gap_m: float,
    neighbours: int,
) -> tuple[list[Gate], list[tuple[int, int]], dict[int, list[int]], np.ndarray]:
    """(gates, closed neighbour pairs, gate ids per cluster, cluster label per obstacle)."""
    n = centres.shape[0]
    if n < 2:
        return [], [], {}, np.arange(n)
    diff = centres[:, None, :] - centres[None, :, :]
    gap = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff)) - radii[:, None] - radii[None, :]
    np.fill_diagonal(gap, np.inf)
    k = min(neighbours, n - 1)
    near = np.argpartition(gap, k - 1, axis=1)[:, :k] if k < n - 1 else _all_but_self(n)

    # Clusters: obstacles joined by gaps too narrow to pass form one wall (union-find).
    parent = list(range(n))

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    ci, cj = np.nonzero(np.triu(gap <= min_gap_m, 1))
    for a, b in zip(ci.tolist(), cj.tolist(), strict=True):
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[ra] = rb
    cluster_of = np.array([root(a) for a in range(n)])

    rows = np.repeat(np.arange(n), k)
    cols = near.ravel()
    lo, hi = np.minimum(rows, cols), np.maximum(rows, cols)
    pairs = np.unique(np.stack([lo, hi], axis=1), axis=0)
    open_mask = gap[pairs[:, 0], pairs[:, 1]] > min_gap_m
    closed = [(int(a), int(b)) for a, b in pairs[~open_mask]]
    gates: list[Gate] = []
    for a, b in pairs[open_mask].tolist():
        gate = make_gate(obstacles, a, b, min_gap_m)
        if gate is not None:
            gates.append(gate)
    if gates:
        # Gabriel test: no third surface nearer the GMP than GAP/2. Any blocker of (i, j) is
        # nearer to i than j is (and to j than i is), so it is in i's (or j's) neighbour list.
        gi = np.array([g.i for g in gates])
        gj = np.array([g.j for g in gates])
        gmp = np.array([g.gmp_m for g in gates], dtype=float)
        half = np.array([0.5 * g.gap_m for g in gates])
        cand = np.concatenate([near[gi], near[gj]], axis=1)
        surface = np.linalg.norm(centres[cand] - gmp[:, None, :], axis=2) - radii[cand]
        surface[(cand == gi[:, None]) | (cand == gj[:, None])] = np.inf
        keep = surface.min(axis=1) >= half * (1.0 - 1e-9)
        gates = [g for g, ok in zip(gates, keep.tolist(), strict=True) if ok]

    cluster_gates: dict[int, list[int]] = {}
    for gid, g in enumerate(gates):
        for c in {int(cluster_of[g.i]), int(cluster_of[g.j])}:
            cluster_gates.setdefault(c, []).append(gid)
    return gates, closed, cluster_gates, cluster_of


def _all_but_self(n: int) -> np.ndarray:
    idx = np.arange(n)
    return np.array([np.delete(idx, a) for a in range(n)])


# --- search --------------------------------------------------------------------------------


class _Search:
    """Best-first search over gate sequences (see the module docstring)."""

    def __init__(
        self,
        *,
        start: np.ndarray,
        start_dir: np.ndarray,
        dest: np.ndarray,
        dest_dir: np.ndarray,
        obstacles: Sequence[Obstacle],
        centres: np.ndarray,
        radii: np.ndarray,
        params: GuidanceParams,
        speed: float,
        gates: list[Gate],
        cluster_gates: dict[int, list[int]],
        cluster_of: np.ndarray,
        min_gap: float,
        margin: float,
        dt: float,
        fine_dt: float | None,
        direction_tolerance_rad: float,
    ) -> None:
        self.start, self.start_dir = start, start_dir
        self.dest, self.dest_dir = dest, dest_dir
        self.obstacles = obstacles
        self.centres, self.radii = centres, radii
        self.params, self.speed = params, speed
        self.gates = list(gates)  # detours are appended during the search
        self.n_gates = len(gates)
        self.min_gap = min_gap
        self._detour_nodes: list[Gate] = []
        self._detour_ids: dict[tuple[int, int], int] = {}
        self.detour_dirs = _directions(start.size)
        self.gmps = np.array([g.gmp_m for g in gates], dtype=float).reshape(-1, start.size)
        self.axes = np.array([g.axis for g in gates], dtype=float).reshape(-1, start.size)
        self.half = np.array([0.5 * g.gap_m for g in gates], dtype=float)
        self.cluster_gates, self.cluster_of = cluster_gates, cluster_of
        self.margin, self.dt, self.fine_dt = margin, dt, fine_dt
        self.direction_tolerance_rad = direction_tolerance_rad
        self.candidates: list[Candidate] = []
        self._crossings: dict[tuple[int, int], list[int]] = {}
        self._legs: dict[tuple, tuple[np.ndarray, int]] = {}
        self._dead: dict[tuple, int] = {}
        self._dist: dict[tuple[int, int], float] = {}
        self._states: dict[tuple, tuple[tuple[np.ndarray, np.ndarray], float]] = {}
        self._fine_states: dict[tuple, tuple[tuple[np.ndarray, np.ndarray], float]] = {}
        self.flyouts = 0
        self.loops = 0
        self.exhausted = False
        # Barrier activation distance per obstacle (padded by one step of flight): an obstacle
        # the flight stays farther from than this has no effect on it.
        default_rs = float(params.barrier_safety_radius_m) if params.barrier_enabled else 0.0
        pad = speed * dt
        self.zone_m = np.array(
            [
                (default_rs if ob.safety_radius_m is None else ob.safety_radius_m)
                * params.barrier_enabled
                + pad
                for ob in obstacles
            ],
            dtype=float,
        )

    # route = tuple of node ids in flying order: gates 0..G-1, then detours G, G+1, ...
    def points(self, route: tuple[int, ...]) -> np.ndarray:
        return np.array(
            [self.start, *[self.node_position(g) for g in route], self.dest], dtype=float
        )

    def is_detour(self, node: int) -> bool:
        return node >= self.n_gates

    def detours_for(self, route: tuple[int, ...], leg: int, obstacle: int) -> list[int]:
        """Detour nodes around the hit obstacle's cluster, on the sides roughly normal to the
        leg: for each fixed direction u within 45° of the leg's normal plane, the cluster
        member farthest along u, and the point `standoff` beyond its surface along u (skipped
        when another obstacle is there). A detour is a Gate-like node with the axis u, so its
        final direction (gate_final_direction) is tangent to the obstacle."""
        nodes = (_START, *route, _DEST)
        p0, p1 = self.node_position(nodes[leg]), self.node_position(nodes[leg + 1])
        chord = p1 - p0
        length = float(np.linalg.norm(chord))
        if length < 1e-9:
            return []
        along = np.abs(self.detour_dirs @ (chord / length))
        members = np.nonzero(self.cluster_of == self.cluster_of[obstacle])[0]
        out = []
        for m in np.nonzero(along <= math.sqrt(0.5) + 1e-9)[0].tolist():
            u = self.detour_dirs[m]
            reach = self.centres[members] @ u + self.radii[members]
            k = int(members[int(np.argmax(reach))])
            key = (k, m)
            node = self._detour_ids.get(key)
            if node is None:
                standoff = max(2.0 * self.min_gap, 0.5 * float(self.radii[k]), self.zone_m[k])
                point = self.centres[k] + (self.radii[k] + standoff) * u
                free = _surface(point[None], self.centres, self.radii).min()
                node = -3  # blocked
                if free >= 0.5 * standoff:
                    node = self.n_gates + len(self._detour_nodes)
                    gate = Gate(k, k, 2.0 * standoff, tuple(float(x) for x in point),
                                tuple(float(x) for x in u))  # fmt: skip
                    self._detour_nodes.append(gate)
                    self.gates.append(gate)
                self._detour_ids[key] = node
            if node >= 0:
                out.append(node)
        return out

    def rank(self, route: tuple[int, ...]) -> float:
        """Search order: path length plus DETOUR_PENALTY_M per detour (GMPs first) [m]."""
        return self.length(route) + DETOUR_PENALTY_M * sum(g >= self.n_gates for g in route)

    def length(self, route: tuple[int, ...]) -> float:
        """Path length through the route's nodes [m]."""
        nodes = (_START, *route, _DEST)
        total = 0.0
        for a, b in itertools.pairwise(nodes):
            d = self._dist.get((a, b))
            if d is None:
                d = self._dist[(a, b)] = float(
                    np.linalg.norm(self.node_position(b) - self.node_position(a))
                )
            total += d
        return total

    def waypoints(self, route: tuple[int, ...]) -> tuple[Waypoint, ...]:
        pts = [tuple(float(x) for x in p) for p in self.points(route)]
        out = []
        for idx, gid in enumerate(route):
            gate = self.gates[gid]
            direction = gate_final_direction(gate, pts[idx], pts[idx + 2])
            real = None if self.is_detour(gid) else gate
            out.append(Waypoint(position_m=gate.gmp_m, direction=direction, gate=real))
        out.append(Waypoint(position_m=pts[-1], direction=tuple(float(x) for x in self.dest_dir)))
        return tuple(out)

    def run(
        self, max_candidates: int, max_flyouts: int, walled_off: Callable[[], bool]
    ) -> tuple[tuple[int, ...] | None, float]:
        """The accepted route and its clearance, or (None, nan). walled_off() (costly) is asked
        after WALL_CHECK_AFTER failed fly-outs or WALL_CHECK_CANDIDATES candidates (it caches its
        answer), to stop early on a walled-off map."""
        first = self.complete(())
        queue: list[tuple[float, int, tuple[int, ...]]] = [(self.rank(first), 0, first)]
        seen = {first}
        counter = 1
        # Routes only the prediction rejected: flown, shortest first, if nothing else works
        # (the prediction is a screen, the fly-out is the judge).
        screened_out: list[tuple[float, int, tuple[int, ...]]] = []
        expanded: set[tuple] = set()
        while queue:
            if len(self.candidates) >= max_candidates or self.flyouts >= max_flyouts:
                self.exhausted = True
                break
            late = self.flyouts >= WALL_CHECK_AFTER or len(self.candidates) >= WALL_CHECK_CANDIDATES
            if late and walled_off():
                break
            _, order, route = heapq.heappop(queue)
            length = self.length(route)
            hit = self.failed_leg(route)
            if hit is not None:
                self.record(route, length, LEG_FAILED, hit)
            else:
                hit = self.predicted_hit(route)
                if hit is None:
                    accepted, hit = self.judge(route, length, self.waypoints(route))
                    if accepted is not None:
                        return route, accepted
                else:
                    self.record(route, length, PREDICTED_HIT, hit)
                    screened_out.append((self.rank(route), order, route))
            if hit is None:
                continue
            leg, obstacle = hit
            # Routes that fail on the same leg with the same rest of the route differ only in
            # how they got there; the shortest (popped first) stands for all of them.
            nodes = (_START, *route, _DEST)
            key = (nodes[leg - 1] if leg else None, nodes[leg:])
            if key in expanded:
                continue
            expanded.add(key)
            options = [
                *self.cluster_gates.get(int(self.cluster_of[obstacle]), ()),
                *self.detours_for(route, leg, obstacle),
            ]
            for gid in options:
                if gid in route:
                    continue
                child = self.complete((*route[:leg], gid, *route[leg:]))
                if child in seen:
                    continue
                seen.add(child)
                heapq.heappush(queue, (self.rank(child), counter, child))
                counter += 1
        for _, _, route in sorted(screened_out):
            length = self.length(route)
            if walled_off():
                break
            if self.flyouts >= max_flyouts:
                self.exhausted = True
                break
            accepted, _ = self.judge(route, length, self.waypoints(route))
            if accepted is not None:
                return route, accepted
        return None, math.nan

    def judge(
        self, route: tuple[int, ...], length: float, wps: tuple[Waypoint, ...]
    ) -> tuple[float | None, tuple[int, int] | None]:
        """Fly the route: (its clearance if accepted else None, (leg, obstacle) of a hit)."""
        clearance, hit, reached, end_error = self.fly_out(route, wps)
        outcome = FLOWN_HIT
        # A fly-out that arrives pointing the wrong way (final direction far from the line of
        # sight) is not a route: GENEX cannot turn it round on the last leg.
        wrong_way = reached and end_error > self.direction_tolerance_rad
        if hit is None and reached and not wrong_way and self.fine_dt is not None:
            fine_clearance, hit, reached, end_error = self.fly_out(route, wps, fine=True)
            clearance = min(clearance, fine_clearance)
            outcome = FINE_HIT
            wrong_way = reached and end_error > self.direction_tolerance_rad
        error_deg = math.degrees(end_error) if reached else None
        if hit is None and wrong_way:
            self.record(route, length, FLOWN_WRONG_DIRECTION, None, clearance, error_deg)
            return None, None
        if hit is None and reached:
            self.record(route, length, ACCEPTED, None, clearance, error_deg)
            return clearance, None
        if hit is not None:
            # The leg (and the next node, which sets the direction at its end) is dead for every
            # route: the arrival state differs a little with the earlier legs, but re-flying
            # near-copies of a failed leg is what makes the search blow up on forests.
            nodes = (_START, *route, _DEST)
            leg = hit[0]
            after = nodes[leg + 2] if leg + 2 < len(nodes) else None
            self._dead[(nodes[leg], nodes[leg + 1], after)] = hit[1]
        self.record(route, length, outcome if hit else FLOWN_NOT_REACHED, hit, clearance)
        return None, hit

    def record(
        self,
        route: tuple[int, ...],
        length: float,
        outcome: str,
        hit: tuple[int, int] | None,
        clearance: float | None = None,
        final_direction_error_deg: float | None = None,
    ) -> None:
        pairs = tuple((self.gates[g].i, self.gates[g].j) for g in route)
        leg, obstacle = hit if hit is not None else (None, None)
        self.candidates.append(
            Candidate(pairs, length, outcome, obstacle, leg, clearance, final_direction_error_deg)
        )

    def failed_leg(self, route: tuple[int, ...]) -> tuple[int, int] | None:
        """(leg, obstacle) of the first leg of the route that failed in an earlier fly-out."""
        if not self._dead:
            return None
        nodes = (_START, *route, _DEST)
        for leg in range(len(nodes) - 1):
            after = nodes[leg + 2] if leg + 2 < len(nodes) else None
            obstacle = self._dead.get((nodes[leg], nodes[leg + 1], after))
            if obstacle is not None:
                return leg, obstacle
        return None

    def complete(self, route: tuple[int, ...]) -> tuple[int, ...]:
        """Insert every gate a leg passes through away from its GMP (passing between two
        neighbouring obstacles means passing through their GMP), first crossing first."""
        for _ in range(len(self.gates) + 1):
            crossing = self.first_crossing(route)
            if crossing is None:
                break
            leg, gid = crossing
            route = (*route[:leg], gid, *route[leg:])
        return route

    def first_crossing(self, route: tuple[int, ...]) -> tuple[int, int] | None:
        """(leg, gate) of the first gate disc crossed by a leg of the route, skipping the gates
        already in it."""
        nodes = (_START, *route, _DEST)
        for leg in range(len(nodes) - 1):
            for gid in self.leg_crossings(nodes[leg], nodes[leg + 1]):
                if gid not in route:
                    return leg, gid
        return None

    def leg_crossings(self, a: int, b: int) -> list[int]:
        """Gates whose disc (radius GAP/2 about the GMP, normal to the axis; in 2D the gap
        segment) the straight leg from node a to node b crosses, in order along the leg."""
        key = (a, b)
        hit = self._crossings.get(key)
        if hit is not None:
            return hit
        hit = []
        if self.gates:
            p0, p1 = self.node_position(a), self.node_position(b)
            s0 = np.einsum("gk,gk->g", p0 - self.gmps, self.axes)
            s1 = np.einsum("gk,gk->g", p1 - self.gmps, self.axes)
            idx = np.nonzero(s0 * s1 < 0.0)[0]
            if idx.size:
                t = s0[idx] / (s0[idx] - s1[idx])
                x = p0 + t[:, None] * (p1 - p0)
                inside = np.linalg.norm(x - self.gmps[idx], axis=1) <= self.half[idx]
                order = np.argsort(t[inside], kind="stable")
                hit = [int(g) for g in idx[inside][order] if g != a and g != b]
        self._crossings[key] = hit
        return hit

    def node_position(self, node: int) -> np.ndarray:
        if node == _START:
            return self.start
        if node == _DEST:
            return self.dest
        if node < self.n_gates:
            return self.gmps[node]
        return np.asarray(self.gates[node].gmp_m, dtype=float)

    def node_direction(self, before: int | None, node: int, after: int | None) -> np.ndarray:
        """Final direction at a node (the start's is its velocity direction)."""
        if node == _START:
            return self.start_dir
        if node == _DEST:
            return self.dest_dir
        return np.asarray(
            gate_final_direction(
                self.gates[node], self.node_position(before), self.node_position(after)
            ),
            dtype=float,
        )

    def predicted_hit(self, route: tuple[int, ...]) -> tuple[int, int] | None:
        """(leg, obstacle) of the first point of the Hermite-predicted path inside an obstacle."""
        nodes = (_START, *route, _DEST)
        for leg in range(len(nodes) - 1):
            key = (nodes[leg - 1] if leg else None, nodes[leg], nodes[leg + 1],
                   nodes[leg + 2] if leg + 2 < len(nodes) else None)  # fmt: skip
            _, obstacle = self.predicted_leg(key)
            if obstacle >= 0:
                return leg, obstacle
        return None

    def predicted_leg(self, key: tuple) -> tuple[np.ndarray, int]:
        """(sampled path, first obstacle it enters or -1) of one leg: a cubic Hermite curve
        between the nodes with tangents = their final directions times the chord."""
        cached = self._legs.get(key)
        if cached is not None:
            return cached
        before, a, b, after = key
        p0, p1 = self.node_position(a), self.node_position(b)
        d0 = self.node_direction(before, a, b)
        d1 = self.node_direction(a, b, after)
        chord = float(np.linalg.norm(p1 - p0))
        m = int(min(max(math.ceil(chord / 0.5), 8), 256))
        s = np.linspace(0.0, 1.0, m + 1)[1:, None]
        s2, s3 = s * s, s * s * s
        path = (
            (2 * s3 - 3 * s2 + 1) * p0
            + (s3 - 2 * s2 + s) * chord * d0
            + (3 * s2 - 2 * s3) * p1
            + (s3 - s2) * chord * d1
        )
        obstacle = -1
        if self.centres.shape[0]:
            surface = _surface(path, self.centres, self.radii)
            inside = np.nonzero(surface.min(axis=1) < PREDICTION_MARGIN_M)[0]
            if inside.size:
                obstacle = int(np.argmin(surface[inside[0]]))
        self._legs[key] = (path, obstacle)
        return path, obstacle

    def fly_out(
        self, route: tuple[int, ...], wps: tuple[Waypoint, ...], fine: bool = False
    ) -> tuple[float, tuple[int, int] | None, bool, float]:
        """(min clearance [m], (leg, obstacle) of the first clearance loss or None, reached,
        angle between the final velocity and the destination's direction [rad], nan unless
        reached).

        Flown one leg at a time, which is the same flight (the guidance's only state is the
        waypoint index): it stops at the first leg that loses clearance, and a route resumes
        from the state where an earlier fly-out passed the same waypoints with the same
        directions (waypoint k's direction depends on the node after it). fine: fly at the
        verification step instead (its own resume cache).
        """
        self.flyouts += 1
        dt, states = (self.fine_dt, self._fine_states) if fine else (self.dt, self._states)
        nodes = (_START, *route, _DEST)
        first, state, clearance = 0, (self.start, self.start_dir * self.speed), math.inf
        for k in range(len(wps) - 2, -1, -1):
            cached = states.get(nodes[: k + 3])
            if cached is not None:
                first, (state, clearance) = k + 1, cached
                break
        for k in range(first, len(wps)):
            after = nodes[k + 2] if k + 2 < len(nodes) else None
            key = (nodes[k - 1] if k else None, nodes[k], nodes[k + 1], after)
            flight, surface = self.fly_leg(state, wps[k], key, dt)
            per_sample = surface.min(axis=1) if surface.shape[1] else np.full(len(surface), np.inf)
            clearance = min(clearance, float(per_sample.min()))
            bad = np.nonzero(per_sample <= self.margin)[0]
            if bad.size:
                return clearance, (k, int(np.argmin(surface[int(bad[0])]))), False, math.nan
            if _turned_rad(flight.velocity_m_s) > 2.0 * math.pi and surface.shape[1]:
                # A full circle on one leg: the vehicle missed the waypoint and came round
                # again. Such a flight changes with the step (a finer one may not loop, and go
                # elsewhere), so it is not accepted; the nearest obstacle is routed around.
                self.loops += 1
                nearest = int(np.unravel_index(np.argmin(surface), surface.shape)[1])
                return clearance, (k, nearest), False, math.nan
            if not flight.complete:
                return clearance, None, False, math.nan
            if k == len(wps) - 1:
                end = _angle_rad(flight.velocity_m_s[-1], wps[k].direction)
                return clearance, None, bool(flight.reached), end
            state = (flight.position_m[-1], flight.velocity_m_s[-1])
            states[nodes[: k + 3]] = (state, clearance)
        return clearance, None, False, math.nan  # pragma: no cover - the loop always returns

    def fly_leg(self, state: tuple[np.ndarray, np.ndarray], wp: Waypoint, key: tuple, dt: float):
        """Fly from `state` (position, velocity) to one waypoint: (Flight, (N, n) surface
        distances of its samples to every obstacle)."""
        n = len(self.obstacles)
        subset = np.arange(n)
        if n:
            # Only the obstacles near the predicted leg; redo with all of them if the flight
            # came within a left-out obstacle's barrier zone (then it was not the same flight).
            near = _surface(self.predicted_leg(key)[0], self.centres, self.radii).min(axis=0)
            subset = np.nonzero(near <= self.zone_m + CORRIDOR_M)[0]
        pos = tuple(float(x) for x in state[0])
        vel = tuple(float(x) for x in state[1])
        chord = math.dist(pos, wp.position_m)
        while True:
            flight = fly(
                pos, vel, (wp,), [self.obstacles[i] for i in subset.tolist()], self.params,
                dt, 4.0 * chord / self.speed + 5.0,
            )  # fmt: skip
            surface = _surface(np.asarray(flight.position_m, dtype=float), self.centres, self.radii)
            left_out = np.ones(n, dtype=bool)
            left_out[subset] = False
            if not left_out.any() or (surface[:, left_out] > self.zone_m[left_out]).all():
                return flight, surface
            subset = np.arange(n)


# --- helpers -------------------------------------------------------------------------------


def _surface(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(m, n) distances from each point to each obstacle surface [m]."""
    d = points[:, None, :] - centres[None, :, :]
    return np.sqrt(np.einsum("mnk,mnk->mn", d, d)) - radii[None, :]


def _enclosure(
    start: np.ndarray, dest: np.ndarray, centres: np.ndarray, radii: np.ndarray, min_gap_m: float
) -> tuple[int, ...] | None:
    """The obstacles walling the destination off from the start, or None when not proven.

    A grid flood fill of the points where the vehicle fits (clearance > min_gap_m / 2, the
    gate rule's passability): a cell counts as free when its centre is within half a cell
    diagonal of such a point, so every path of such points runs through free, adjacent cells
    (8/26-neighbours): no free path on the grid proves there is none at all. The reverse does
    not hold (the grid may join cells through a gap slightly too narrow).
    """
    dim = start.size
    if not centres.shape[0]:
        return None
    pad = float(radii.max()) + 2.0 * min_gap_m
    lo = np.minimum(np.minimum(start, dest), (centres - radii[:, None]).min(axis=0)) - pad
    hi = np.maximum(np.maximum(start, dest), (centres + radii[:, None]).max(axis=0)) + pad
    cells = WALL_GRID_CELLS[dim]
    h = float((hi - lo).max()) / cells
    shape = tuple(math.ceil(float(e) / h) + 1 for e in hi - lo)
    axes = [lo[k] + h * np.arange(shape[k]) for k in range(dim)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    nearest = np.full(grid.shape[0], -1)
    clearance = np.full(grid.shape[0], np.inf)
    for chunk in range(0, centres.shape[0], 64):
        surface = _surface(grid, centres[chunk : chunk + 64], radii[chunk : chunk + 64])
        k = surface.argmin(axis=1)
        d = surface[np.arange(grid.shape[0]), k]
        better = d < clearance
        clearance[better], nearest[better] = d[better], k[better] + chunk
    free = (clearance > 0.5 * min_gap_m - 0.5 * h * math.sqrt(dim)).reshape(shape)
    cell = lambda p: tuple(round(float(x)) for x in (p - lo) / h)  # noqa: E731
    s_cell, d_cell = cell(start), cell(dest)
    free[s_cell] = free[d_cell] = True
    reach = np.zeros(shape, dtype=bool)
    reach[s_cell] = True
    while True:
        grown = reach.copy()
        padded = np.pad(reach, 1)
        for offset in np.ndindex(*(3,) * dim):
            grown |= padded[tuple(slice(o, o + n) for o, n in zip(offset, shape, strict=True))]
        grown &= free
        if grown[d_cell]:
            return None
        if np.array_equal(grown, reach):
            break
        reach = grown
    # The wall: the obstacles nearest to the blocked cells that touch the start's region.
    padded = np.pad(reach, 1)
    touch = np.zeros(shape, dtype=bool)
    for offset in np.ndindex(*(3,) * dim):
        touch |= padded[tuple(slice(o, o + n) for o, n in zip(offset, shape, strict=True))]
    border = (touch & ~free).reshape(-1)
    return tuple(sorted({int(k) for k in nearest[border]}))


def _turned_rad(velocity_m_s: np.ndarray) -> float:
    """Total angle the velocity turned through along a sampled flight [rad]."""
    v = np.asarray(velocity_m_s, dtype=float)
    if len(v) < 2:
        return 0.0
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    return float(np.arccos(np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)).sum())


def _angle_rad(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle between two non-zero vectors [rad], in [0, pi] (atan2: exact near 0 and pi)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    cross = math.sqrt(max(float(a @ a) * float(b @ b) - float(a @ b) ** 2, 0.0))
    return math.atan2(cross, float(a @ b))


def _directions(dim: int) -> np.ndarray:
    """Fixed detour directions: 8 at 45° steps in 2D, the 26 of the unit cube's grid in 3D."""
    if dim == 2:
        a = np.arange(8) * (math.pi / 4.0)
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    steps = (-1.0, 0.0, 1.0)
    grid = np.array([(x, y, z) for x in steps for y in steps for z in steps if x or y or z])
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


def _vector(name: str, value: Sequence[float], dim: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or arr.size not in (2, 3) or (dim is not None and arr.size != dim):
        want = f"{dim}" if dim is not None else "2 or 3"
        raise ValueError(f"{name} must have {want} components, got {value!r}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _direction(name: str, value: Sequence[float], dim: int) -> np.ndarray:
    arr = _vector(name, value, dim)
    norm = float(np.linalg.norm(arr))
    if norm < 1e-9:
        raise ValueError(f"{name} must be a non-zero direction, got {value!r}")
    return arr / norm


def _obstacle_arrays(obstacles: Sequence[Obstacle], dim: int) -> tuple[np.ndarray, np.ndarray]:
    for k, ob in enumerate(obstacles):
        if len(ob.center_m) != dim:
            raise ValueError(
                f"obstacle {k + 1} has {len(ob.center_m)} coordinates, the start has {dim}"
            )
        if not (np.isfinite(ob.center_m).all() and math.isfinite(ob.radius_m) and ob.radius_m > 0):
            raise ValueError(f"obstacle {k + 1} needs a finite centre and a positive radius")
    centres = np.array([ob.center_m for ob in obstacles], dtype=float).reshape(-1, dim)
    radii = np.array([ob.radius_m for ob in obstacles], dtype=float)
    return centres, radii


def _fmt(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(x):.2f}" for x in point) + ")"


def _describe(ob: Obstacle) -> str:
    return f"(centre {_fmt(ob.center_m)}, radius {ob.radius_m:g} m)"


def _no_route_message(report: PlanReport, obstacles: Sequence[Obstacle], exhausted: bool) -> str:
    hits: dict[int, int] = {}
    for c in report.candidates:
        if c.hit_obstacle is not None:
            hits[c.hit_obstacle] = hits.get(c.hit_obstacle, 0) + 1
    tried = f"{len(report.candidates)} candidate routes checked, {report.flyouts} flown"
    narrow = f"{report.min_gap_m:g} m (the vehicle width + margin)"
    if report.wall:
        shown = ", ".join(str(k + 1) for k in report.wall[:12])
        more = f" and {len(report.wall) - 12} more" if len(report.wall) > 12 else ""
        parts = [
            f"no route to the destination: obstacles {shown}{more} wall it off from the start, "
            f"with no passage wider than {narrow} ({tried})"
        ]
    elif exhausted:
        parts = [f"no route to the destination found within the search budget ({tried})"]
    elif hits:
        parts = [f"no route to the destination: every candidate route hits an obstacle ({tried})"]
    else:
        wrong = [c.final_direction_error_deg for c in report.candidates
                 if c.outcome == FLOWN_WRONG_DIRECTION]  # fmt: skip
        why = (
            f"the fly-out arrives {min(wrong):.1f} deg off the destination's direction "
            "(a final direction this far from the line of sight cannot be flown in one leg)"
            if wrong
            else "the fly-out does not reach the destination"
        )
        parts = [f"no route to the destination: {why} ({tried})"]
    blockers = sorted(hits, key=lambda k: (-hits[k], k))
    if blockers:
        shown = ", ".join(f"{k + 1} {_describe(obstacles[k])}" for k in blockers[:5])
        more = f" and {len(blockers) - 5} more" if len(blockers) > 5 else ""
        parts.append(f"the routes tried hit obstacle(s) {shown}{more}")
    near = [p for p in report.closed_pairs if p[0] in hits or p[1] in hits]
    if near:
        shown = ", ".join(f"{a + 1}-{b + 1}" for a, b in near[:8])
        more = f" and {len(near) - 8} more" if len(near) > 8 else ""
        parts.append(f"gaps too narrow to pass (<= {narrow}) between obstacles {shown}{more}")
    if report.candidate_gates == 0 and not report.wall and len(obstacles) >= 2:
        parts.append("there is no passable gate between neighbouring obstacles")
    return "; ".join(parts)
