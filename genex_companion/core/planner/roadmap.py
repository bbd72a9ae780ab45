"""A roadmap of the free space and a shortest-path search over it (A*, edges checked lazily).

Nodes: points beside every obstacle (`standoff` beyond its surface in 8 directions in 2D, 26 in
3D) that are free, the GMPs of the gates (narrow passages where the points beside the obstacles
do not fit), lead-out points ahead of the start, and the destination with its approach point
and the points round it. An edge joins a node to its nearest nodes when the straight segment
between them keeps more than `need_m` (half the passability threshold: the vehicle fits) from
every surface. Only the nodes the search expands get their edges checked, so a query costs what
the route needs, and memory is linear in the obstacle count (a k-d tree of the nodes).

Direction rules that GENEX needs: the first segment leaves the start within `start_cone_deg` of
the start direction, and the last one enters the destination (or its approach point, which
then flies straight in along the destination's direction) within `entry_cone_deg` of it.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from genex_companion.core.gates import Gate
from genex_companion.core.planner.obstacle_index import ObstacleIndex

# Nodes looked at per expansion (nearest first; 3x in 3D), edges kept per direction sector; the
# heuristic weight > 1 trades a little path length (the shortcut takes it back) for far fewer
# expansions (docs/planner.md).
HEURISTIC_WEIGHT = 1.5
CANDIDATES = 32
PER_SECTOR = 1


class NodeKind:
    """What a roadmap node is (Node.kind)."""

    START = "start"
    DESTINATION = "destination"
    APPROACH = "approach"
    BESIDE = "beside obstacle"
    GMP = "gap middle point"
    OPEN = "open"
    APPROACH_RING = "round the approach point"


@dataclass(frozen=True, slots=True)
class Node:
    """A roadmap node: position [m], kind, the obstacle(s) it belongs to (-1: none), and for a
    GMP its gate."""

    position_m: np.ndarray
    kind: str
    i: int = -1
    j: int = -1
    gate: Gate | None = None


def unit_directions(dim: int) -> np.ndarray:
    """8 unit vectors at 45 deg steps in 2D; the 26 of the unit cube's grid in 3D."""
    if dim == 2:
        a = np.arange(8) * (math.pi / 4.0)
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    steps = (-1.0, 0.0, 1.0)
    grid = np.array([(x, y, z) for x in steps for y in steps for z in steps if x or y or z])
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


def angle_rad(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two non-zero vectors [rad], in [0, pi]."""
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na <= 0.0 or nb <= 0.0:
        return 0.0
    c = float(a @ b) / (na * nb)
    return math.acos(max(-1.0, min(1.0, c)))


@dataclass
class Roadmap:
    """The node set and the search. Build with `build_roadmap`."""

    index: ObstacleIndex
    nodes: list[Node]
    points: np.ndarray
    tree: cKDTree
    start: int
    destination: int
    approaches: tuple[int, ...]
    start_dir: np.ndarray
    dest_dir: np.ndarray
    need_m: float
    start_cone_rad: float
    entry_cone_rad: float
    neighbours: int
    sectors: np.ndarray
    approach_m: float = 0.0
    direct_cone_rad: float = 0.0
    approach_ring: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    blocked: set[tuple[int, int]] = field(default_factory=set)
    expanded: int = 0
    _edge: dict[tuple[int, int], bool] = field(default_factory=dict)

    def _approach_length(self, node: int) -> float:
        return float(np.linalg.norm(self.points[self.destination] - self.points[node]))

    @property
    def approach(self) -> int | None:
        """The longest straight approach point (None: none is free)."""
        return self.approaches[0] if self.approaches else None

    def entry_ok(self, chord: np.ndarray, b: int, a: int | None = None) -> bool:
        """A leg along `chord` may end at node b (the destination or its approach point): into
        the approach point within entry_cone_rad of the destination's direction, straight into
        the destination within direct_cone_rad (from the approach point: always)."""
        if b in self.approaches:
            return angle_rad(self.dest_dir, chord) <= self.entry_cone_rad
        if b == self.destination:
            if a is not None and a in self.approaches:
                return True
            cone = self.direct_cone_rad if self.approaches else self.entry_cone_rad
            return angle_rad(self.dest_dir, chord) <= cone
        return True

    def edge_ok(self, a: int, b: int) -> bool:
        """The straight segment a -> b is free (and meets the start/entry direction rules)."""
        if (a, b) in self.blocked or a == b:
            return False
        pa, pb = self.points[a], self.points[b]
        if a == self.start and angle_rad(self.start_dir, pb - pa) > self.start_cone_rad:
            return False
        if (b == self.destination or b in self.approaches) and not self.entry_ok(pb - pa, b, a):
            return False
        if a == self.destination:
            return False
        if (
            b == self.destination
            and a not in self.approaches
            and a != self.start
            and (float(np.linalg.norm(pb - pa)) < self.approach_m)
        ):
            return False  # a short last leg would have to turn hard just before arriving
        if a in self.approaches and b != self.destination:
            return False
        key = (min(a, b), max(a, b))
        ok = self._edge.get(key)
        if ok is None:
            need = self.need_m
            for end in (a, b):
                if self.nodes[end].kind in (NodeKind.START, NodeKind.DESTINATION):
                    # the ends may sit closer than need (the margin is checked on them)
                    need = min(need, self.end_clearance[end] * 0.999)
            ok = self.index.segment_clearance(pa, pb, need) > need
            self._edge[key] = ok
        return ok

    def search(self) -> list[int] | None:
        """Shortest path of node ids start -> destination (A*, Euclidean heuristic), or None."""
        goal = self.points[self.destination]
        h = np.linalg.norm(self.points - goal, axis=1)
        best = {self.start: 0.0}
        parent: dict[int, int] = {}
        heap = [(float(h[self.start]), 0.0, self.start)]
        done: set[int] = set()
        k = min(self.neighbours, len(self.points))
        while heap:
            _, g, u = heapq.heappop(heap)
            if u in done:
                continue
            if u == self.destination:
                path = [u]
                while path[-1] != self.start:
                    path.append(parent[path[-1]])
                return path[::-1]
            done.add(u)
            self.expanded += 1
            for v in self.neighbours_of(u, k):
                if v in done:
                    continue
                cost = g + float(np.linalg.norm(self.points[v] - self.points[u]))
                if v in self.approaches:
                    # the longest straight approach first: a shorter one costs its shortfall
                    # twice (its last leg turns harder)
                    cost += 2.0 * (self.approach_m - self._approach_length(v))
                if cost >= best.get(v, math.inf):
                    continue
                best[v] = cost
                parent[v] = u
                heapq.heappush(heap, (cost + HEURISTIC_WEIGHT * float(h[v]), cost, v))
        return None

    end_clearance: dict[int, float] = field(default_factory=dict)

    def neighbours_of(self, u: int, k: int) -> list[int]:
        """The free edges out of u: in each direction sector (8 in 2D, 26 in 3D) the nearest
        PER_SECTOR nodes joined to u by a free segment (among u's k nearest), and the
        destination and its approach point when they can be entered from u. Sectors keep the
        graph connected where the nearest nodes all lie on one side (a ring beside one
        obstacle)."""
        if u in self.approaches:
            return [self.destination] if self.edge_ok(u, self.destination) else []
        dist, near = self.tree.query(self.points[u], k=k)
        dist, near = np.atleast_1d(dist), np.atleast_1d(near)
        ok = (near != u) & (near < len(self.points)) & (dist > 0.0)
        near = near[ok]
        out = [v for v in (self.destination, *self.approaches) if self.edge_ok(u, v)]
        # the points round the approach point, which the entry rule makes the way in
        ring = self.approach_ring
        order = np.argsort(np.linalg.norm(self.points[ring] - self.points[u], axis=1))
        for v in ring[order][:3].tolist():
            if v != u and self.edge_ok(u, v):
                out.append(v)
        sector = np.argmax((self.points[near] - self.points[u]) @ self.sectors.T, axis=1)
        taken = np.zeros(len(self.sectors), dtype=int)
        for v, sec in zip(near.tolist(), sector.tolist(), strict=True):
            if taken[sec] >= PER_SECTOR or v == self.destination or v in self.approaches:
                continue
            if self.edge_ok(u, v):
                taken[sec] += 1
                out.append(v)
        return out


def build_roadmap(
    index: ObstacleIndex,
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    *,
    min_gap_m: float,
    need_m: float,
    standoff_m: np.ndarray,
    approach_m: float,
    start_cone_deg: float,
    entry_cone_deg: float,
    direct_cone_deg: float,
    neighbours: int,
    extra: list[Node] | None = None,
) -> Roadmap:
    """The roadmap for one query (see the module docstring).

    standoff_m: per obstacle, how far beyond its surface the points beside it lie [m].
    approach_m: length of the straight final approach (0: none) and of the lead-out [m].
    extra: more nodes (e.g. GMPs).
    """
    dim = start.size
    need = max(need_m, 0.5 * min_gap_m)
    dirs = unit_directions(dim)
    nodes: list[Node] = [Node(start, NodeKind.START), Node(dest, NodeKind.DESTINATION)]
    # straight approaches of approach_m, /2, /4 where free (an obstacle may be behind the
    # destination, or its way in blocked at one length and not another); each has its ring
    rings: list[Node] = []
    for length in (approach_m, 0.5 * approach_m, 0.25 * approach_m):
        if length < 2.0 * need:
            break
        a_point = dest - length * dest_dir
        if index.clearance(a_point[None])[0][0] > need and (
            index.segment_clearance(a_point, dest, need) > min(need, _clear(index, dest) * 0.999)
        ):
            nodes.append(Node(a_point, NodeKind.APPROACH))
            rings += [Node(a_point + length * u, NodeKind.APPROACH_RING) for u in dirs]
    approaches = tuple(range(2, len(nodes)))
    nodes += rings
    for u in dirs:
        if angle_rad(u, start_dir) <= math.radians(start_cone_deg) + 1e-9:
            nodes.append(Node(start + max(approach_m, 2.0 * need) * u, NodeKind.OPEN))
    nodes.append(Node(start + max(approach_m, 2.0 * need) * start_dir, NodeKind.OPEN))
    if index.n:
        ring = (
            index.centres[:, None, :] + (index.radii + standoff_m)[:, None, None] * dirs[None, :, :]
        ).reshape(-1, dim)
        owner = np.repeat(np.arange(index.n), len(dirs))
        nodes.extend(Node(p, NodeKind.BESIDE, int(k)) for p, k in zip(ring, owner, strict=True))
    nodes.extend(extra or [])
    points = np.array([n.position_m for n in nodes], dtype=float)
    clear, _ = index.clearance(points)
    keep = clear > need
    keep[: 2 + len(approaches)] = True
    # renumber the kept nodes (start 0, destination 1, the approaches 2.. stay where they are)
    kept = np.nonzero(keep)[0]
    nodes = [nodes[k] for k in kept.tolist()]
    points = points[kept]
    rm = Roadmap(
        index=index, nodes=nodes, points=points, tree=cKDTree(points), start=0, destination=1,
        approaches=approaches, start_dir=start_dir, dest_dir=dest_dir, need_m=need,
        start_cone_rad=math.radians(start_cone_deg), entry_cone_rad=math.radians(entry_cone_deg),
        neighbours=neighbours, sectors=unit_directions(dim), approach_m=approach_m,
        direct_cone_rad=math.radians(direct_cone_deg),
    )  # fmt: skip
    rm.end_clearance = {0: float(clear[0]), 1: float(clear[1])}
    rm.approach_ring = np.array(
        [k for k, n in enumerate(nodes) if n.kind == NodeKind.APPROACH_RING], dtype=int
    )
    return rm


def _clear(index: ObstacleIndex, point: np.ndarray) -> float:
    return float(index.clearance(point[None])[0][0])
