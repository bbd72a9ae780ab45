"""A roadmap of the free space and a shortest-path search over it.

Nodes: points beside every obstacle (`standoff` beyond its surface in 8 directions in 2D, 26 in
3D) that are free, the GMPs of the gates (narrow passages where the points beside the obstacles
do not fit), lead-out points ahead of the start, and the destination with its approach point
and the points round it. An edge joins a node to the nearest node in each direction sector
(among its `neighbours` nearest) whose straight segment keeps more than `need_m` from every
surface. That sector roadmap is searched by A*, each node's edges found (its nearest nodes from
the k-d tree, one compiled sector pass) when the search first expands it: building them for
every node up front cost most of a 3D plan (docs/planner.md). A roadmap given its candidate
segments (the 2D dual) has them all checked at once (`ObstacleIndex.segments_clearance`) and
is searched by scipy's compiled Dijkstra. Memory is linear in the obstacle count (nodes,
`neighbours` candidate edges per node, no n x n matrix).

Direction rules that GENEX needs: the first segment leaves the start within `start_cone_deg` of
the start direction, and the last one enters the destination (or its approach point, which
then flies straight in along the destination's direction) within `entry_cone_deg` of it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from genex_companion.core.gates import Gate
from genex_companion.core.planner.endgame import turn_plane_normals
from genex_companion.core.planner.gridkernel import dijkstra_csr
from genex_companion.core.planner.obstacle_index import ObstacleIndex

# Nearest nodes looked at per node (3x in 3D; one edge kept per direction sector among them),
# and the nearest nodes (besides the start) given an edge into the destination / each approach
# point when the entry rules allow it.
CANDIDATES = 32
ENTRY_CANDIDATES = 64


class NodeKind:
    """What a roadmap node is (Node.kind)."""

    START = "start"
    DESTINATION = "destination"
    APPROACH = "approach"
    BESIDE = "beside obstacle"
    GMP = "gap middle point"
    OPEN = "open"
    APPROACH_RING = "round the approach point"


# NodeList.kinds holds these as codes 0, 1, 2 (an int array: an object array of the strings
# cost more to build than the rest of its roadmap's nodes).
GENERATED_KINDS = (NodeKind.GMP, NodeKind.BESIDE, NodeKind.OPEN)


@dataclass(frozen=True, slots=True)
class Node:
    """A roadmap node: position [m], kind, the obstacle(s) it belongs to (-1: none), for a GMP
    its gate; for an approach point its direction (None: the destination's, a straight
    approach; else the tangent of its arc into the destination)."""

    position_m: np.ndarray
    kind: str
    i: int = -1
    j: int = -1
    gate: Gate | None = None
    direction: np.ndarray | None = None


class NodeList:
    """The roadmap's nodes by id: the explicit ones (start, destination, approach and lead-out
    points, extra GMPs) first, then the generated ones (points beside the obstacles, crossing
    points of the triangulation) made on access from arrays: thousands of them, few ever
    looked at."""

    def __init__(
        self,
        explicit: list[Node],
        points: np.ndarray,
        owner_i: np.ndarray,
        kinds: np.ndarray | None = None,
        owner_j: np.ndarray | None = None,
        gate=None,
    ) -> None:  # fmt: skip
        self.explicit = explicit
        self.points = points
        self.owner_i = owner_i
        self.kinds = kinds
        self.owner_j = owner_j
        self.gate = gate

    def __len__(self) -> int:
        return len(self.points)

    def __getitem__(self, k: int) -> Node:
        k = int(k)
        if k < 0:
            k += len(self.points)
        if k < len(self.explicit):
            return self.explicit[k]
        g = k - len(self.explicit)
        i = int(self.owner_i[g])
        if self.kinds is None:
            return Node(self.points[k], NodeKind.BESIDE, i)
        kind, j = GENERATED_KINDS[int(self.kinds[g])], int(self.owner_j[g])
        if kind == NodeKind.GMP:
            gate = self.gate(i, j) if self.gate is not None else None
            if gate is None:
                return Node(self.points[k], NodeKind.OPEN, i, j)
            return Node(self.points[k], kind, i, j, gate)
        return Node(self.points[k], kind, i, j)

    def __iter__(self):
        return (self[k] for k in range(len(self.points)))


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """np.unique of a 1-D integer array by one sort (numpy 2.4's np.unique hashes first: 262
    against 20 us for 3000 edge codes on this machine)."""
    if values.size < 2:
        return np.array(values, copy=True)
    out = np.sort(values)
    return out[np.concatenate(([True], out[1:] != out[:-1]))]


def sorted_unique_inverse(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.unique(values, return_inverse=True) of a 1-D integer array by one stable argsort
    (the same reason as sorted_unique: 170 us against about 30 us per plan)."""
    order = np.argsort(values, kind="stable")
    ordered = values[order]
    first = np.ones(ordered.size, dtype=bool)
    first[1:] = ordered[1:] != ordered[:-1]
    inverse = np.empty(values.size, dtype=np.intp)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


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
    na, nb = math.sqrt(float(a @ a)), math.sqrt(float(b @ b))
    if na <= 0.0 or nb <= 0.0:
        return 0.0
    c = float(a @ b) / (na * nb)
    return math.acos(max(-1.0, min(1.0, c)))


@dataclass
class Roadmap:
    """The node set and the search. Build with `build_roadmap`."""

    index: ObstacleIndex
    nodes: NodeList
    points: np.ndarray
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
    end_clearance: dict[int, float] = field(default_factory=dict)
    _edge: dict[tuple[int, int], bool] = field(default_factory=dict)
    # the directed edges (from, to, length + approach penalty), built on the first search
    _graph: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    # undirected candidate segments given by the builder (None: the nearest-nodes sector rule)
    _pairs: np.ndarray | None = None
    # start, destination and approach points as a mask over the nodes (built on first use)
    _special: np.ndarray | None = None
    # the sector rule's edges out of each node expanded so far: (targets, lengths with the
    # approach penalty), and what every expansion shares (built on the first lazy search)
    _out: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    _lazy: dict | None = None
    _tree: cKDTree | None = None

    @property
    def tree(self) -> cKDTree:
        """A k-d tree of the nodes (built on first use: the dual roadmap's search needs none)."""
        if self._tree is None:
            self._tree = cKDTree(self.points)
        return self._tree

    def set_candidate_pairs(self, pairs: np.ndarray) -> None:
        """Use these (m, 2) node-id pairs, both ways, as the candidate edges (their segments
        are checked on the first search) instead of the sector rule."""
        self._pairs = np.asarray(pairs, dtype=int).reshape(-1, 2)
        self._graph = None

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
            return angle_rad(self.approach_dir(b), chord) <= self.entry_cone_rad
        if b == self.destination:
            if a is not None and a in self.approaches:
                return True
            cone = self.direct_cone_rad if self.approaches else self.entry_cone_rad
            return angle_rad(self.dest_dir, chord) <= cone
        return True

    def approach_dir(self, t: int) -> np.ndarray:
        """The direction the vehicle flies through approach point t (unit)."""
        d = self.nodes[t].direction
        return self.dest_dir if d is None else d

    def _need(self, a: int, b: int) -> float:
        need = self.need_m
        for end in (a, b):
            if end in self.end_clearance:
                # the ends may sit closer than need (the margin is checked on them)
                need = min(need, self.end_clearance[end] * 0.999)
        return need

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
            need = self._need(a, b)
            ok = self.index.segment_clearance(pa, pb, need) > need
            self._edge[key] = ok
        return ok

    def visible(self, a: int, bs: np.ndarray) -> np.ndarray:
        """edge_ok(a, b) for every b in bs, the plain ones in one fan query."""
        bs = np.asarray(bs, dtype=int)
        out = np.zeros(len(bs), dtype=bool)
        if self._special is None:
            self._special = np.zeros(len(self.points), dtype=bool)
            self._special[[self.start, self.destination, *self.approaches]] = True
        special = self._special[bs]
        if a == self.destination or a in self.approaches:
            special[:] = True
        for n in np.nonzero(special)[0].tolist():
            out[n] = self.edge_ok(a, int(bs[n]))
        plain = np.nonzero(~special & (bs != a))[0]
        if plain.size:
            ends = self.points[bs[plain]]
            pa = self.points[a]
            ok = np.ones(plain.size, dtype=bool)
            if self.blocked:
                ok = np.array([(a, int(b)) not in self.blocked for b in bs[plain]], dtype=bool)
            if a == self.start:
                chord = ends - pa
                cos = chord @ self.start_dir / np.maximum(np.linalg.norm(chord, axis=1), 1e-12)
                ok &= cos >= math.cos(self.start_cone_rad) - 1e-12
            need = self._need(a, -1)
            ok &= self.index.fan_clearance(pa, ends, need) > need
            out[plain] = ok
        return out

    def distances(self) -> tuple[np.ndarray, np.ndarray]:
        """Shortest path lengths from the start to every node and the predecessors (compiled
        Dijkstra, gridkernel.dijkstra_csr; segments in `blocked` left out; -9999: none)."""
        if self._graph is None:
            self._graph = self._edges()
        src, dst, w = self._graph
        n = len(self.points)
        if self.blocked:
            codes = src.astype(np.int64) * n + dst
            gone = np.array([a * n + b for a, b in self.blocked], dtype=np.int64)
            keep = ~np.isin(codes, gone)
            src, dst, w = src[keep], dst[keep], w[keep]
        # the edges come sorted by (src, dst) (`_edges`): the CSR rows directly, no COO sort
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
        dist, pred = dijkstra_csr(indptr, np.ascontiguousarray(dst, dtype=np.int64),
                                  np.ascontiguousarray(w, dtype=float), int(self.start))
        self.expanded += int(np.isfinite(dist).sum())
        return dist, pred

    def search(self) -> list[int] | None:
        """Shortest path of node ids start -> destination, or None (segments in `blocked`
        are left out). The sector roadmap (3D, and 2D's fallback) is searched by A* whose
        nodes get their edges when first expanded (`_out_edges`: the same edges as `_edges`
        builds for every node, `test_lazy_sector_edges_are_the_full_edge_set`); the dual
        roadmap's few candidate segments are all checked at once and searched by Dijkstra."""
        if self._pairs is None and self.neighbours > 0:
            return self._astar()
        dist, pred = self.distances()
        if not math.isfinite(float(dist[self.destination])):
            return None
        path = [self.destination]
        while path[-1] != self.start:
            path.append(int(pred[path[-1]]))
        return path[::-1]

    def _astar(self) -> list[int] | None:
        """A* from the start to the destination over `_out_edges` (heuristic: the straight
        distance to the destination, never more than the cost: every edge costs at least its
        length), leaving out the segments in `blocked`."""
        import heapq

        pts = self.points
        goal = pts[self.destination]
        h = np.sqrt(((pts - goal) ** 2).sum(axis=1)).tolist()
        best = {self.start: 0.0}
        pred: dict[int, int] = {}
        done: set[int] = set()
        heap = [(h[self.start], 0.0, self.start)]
        blocked = self.blocked
        while heap:
            _, g, a = heapq.heappop(heap)
            if a in done:
                continue
            done.add(a)
            self.expanded += 1
            if a == self.destination:
                path = [a]
                while path[-1] != self.start:
                    path.append(pred[path[-1]])
                return path[::-1]
            dst, w = self._out_edges(a)
            for b, wb in zip(dst.tolist(), w.tolist(), strict=True):
                if b in done or (blocked and (a, b) in blocked):
                    continue
                gb = g + wb
                if gb < best.get(b, math.inf):
                    best[b] = gb
                    pred[b] = a
                    heapq.heappush(heap, (gb + h[b], gb, b))
        return None

    def _out_edges(self, a: int) -> tuple[np.ndarray, np.ndarray]:
        """The sector roadmap's edges out of node a (targets, costs), as `_edges` builds them
        for every node: the nearest free node per direction sector among a's `neighbours`
        nearest, the 3 nearest points round the approach point, the entry edges, the start
        cone; found on a's first expansion and kept."""
        got = self._out.get(a)
        if got is not None:
            return got
        lazy = self._lazy_state()
        pts = self.points
        n = len(pts)
        special = lazy["special"]
        parts = [lazy["entry"].get(a, np.zeros(0, dtype=int))]
        if not special[a]:
            k = min(self.neighbours, n - 1)
            dist, near = self.tree.query(pts[a], k=k + 1)
            pairs = self.index.grid.sector_edges_3(
                np.array([a], dtype=np.int64), lazy["p3"], near[None, :].astype(np.int64),
                dist[None, :], lazy["s3"], special, lazy["need"], self.need_m,
            )  # fmt: skip
            parts.append(pairs[:, 1])
            ring = self.approach_ring
            if ring.size:
                _, near = lazy["ring_tree"].query(pts[a], k=min(3, ring.size))
                cols = ring[np.atleast_1d(near)]
                cols = cols[cols != a]
                parts.append(cols[self._free_pairs(np.full(cols.size, a), cols, distinct=True)])
        if a in self.approaches:
            parts.append(np.array([self.destination], dtype=int))
        dst = sorted_unique(np.concatenate(parts).astype(int))
        if a == self.start and dst.size:
            chord = pts[dst] - pts[a]
            cos = chord @ self.start_dir / np.maximum(np.linalg.norm(chord, axis=1), 1e-12)
            dst = dst[cos >= math.cos(self.start_cone_rad) - 1e-12]
        w = np.linalg.norm(pts[dst] - pts[a], axis=1) + lazy["penalty"][dst]
        got = (dst, np.maximum(w, 1e-9))
        self._out[a] = got
        return got

    def _lazy_state(self) -> dict:
        """What every lazy expansion shares: the nodes in 3 components, the sectors, the
        per-node need, the special mask, the approach penalties, the entry edges by source."""
        if self._lazy is not None:
            return self._lazy
        pts = self.points
        n, dim = pts.shape
        special = np.zeros(n, dtype=np.bool_)
        special[[self.destination, *self.approaches]] = True
        p3 = np.zeros((n, 3))
        p3[:, :dim] = pts
        s3 = np.zeros((len(self.sectors), 3))
        s3[:, :dim] = self.sectors
        need = np.full(n, self.need_m)
        for end, clear in self.end_clearance.items():
            need[end] = min(self.need_m, clear * 0.999)
        penalty = np.zeros(n)
        for t in self.approaches:
            if self.nodes[t].direction is not None:
                penalty[t] = self.approach_m
            else:
                penalty[t] = 2.0 * max(0.0, self.approach_m - self._approach_length(t))
        rows, cols = self._entry_edges(special)
        order = np.argsort(rows, kind="stable")
        rows, cols = rows[order], cols[order]
        cut = np.flatnonzero(np.diff(rows)) + 1
        entry = {int(r[0]): c for r, c in zip(np.split(rows, cut), np.split(cols, cut),
                                                strict=True) if r.size}  # fmt: skip
        ring = self.approach_ring
        self._lazy = {
            "p3": p3, "s3": s3, "need": need, "special": special, "penalty": penalty,
            "entry": entry, "ring_tree": cKDTree(pts[ring]) if ring.size else None,
        }  # fmt: skip
        return self._lazy

    def _entry_edges(self, special: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The free entry edges (rows[k] -> cols[k]) of the destination and every approach
        point, checked in one call."""
        cands = [(t, self._entry_candidates(t, special)) for t in (self.destination,
                                                                  *self.approaches)]  # fmt: skip
        rows = np.concatenate([c for _, c in cands]) if cands else np.zeros(0, dtype=int)
        cols = np.concatenate([np.full(c.size, t) for t, c in cands]) if cands else rows
        free = self._free_pairs(rows, cols, distinct=True)
        return rows[free], cols[free]

    def _edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every directed edge of the roadmap, its segment checked (see the module docstring)."""
        pts = self.points
        n = len(pts)
        special = np.zeros(n, dtype=bool)
        special[[self.destination, *self.approaches]] = True
        k = min(self.neighbours, n - 1)
        parts_src, parts_dst = [], []
        if self._pairs is not None:
            p = self._pairs
            p = p[~special[p[:, 0]] & ~special[p[:, 1]]]
            free = self._free_pairs(p[:, 0], p[:, 1])
            p = p[free]
            parts_src += [p[:, 0], p[:, 1]]
            parts_dst += [p[:, 1], p[:, 0]]
        elif k > 0:
            # the nearest free node of each direction sector among the k nearest, in one
            # compiled pass (planner/gridkernel.sector_edges: the segments checked in the
            # order of the candidates, only while their sector has no free node yet)
            dist, near = self.tree.query(pts, k=k + 1)
            need = np.full(n, self.need_m)
            for end, clear in self.end_clearance.items():
                need[end] = min(self.need_m, clear * 0.999)
            pairs = self.index.grid.sector_edges(pts, near, dist, self.sectors, special, need,
                                                 self.need_m)  # fmt: skip
            parts_src.append(pairs[:, 0])
            parts_dst.append(pairs[:, 1])
        ring = self.approach_ring
        if ring.size and self._pairs is None:
            # the 3 points round the approach point nearest each node: the entry rule makes
            # them the way in
            m = min(3, ring.size)
            _, near = cKDTree(pts[ring]).query(pts, k=m)
            rows = np.repeat(np.arange(n), m)
            cols = ring[near.reshape(-1)]
            ok = (rows != cols) & ~special[rows]
            rows, cols = rows[ok], cols[ok]
            free = self._free_pairs(rows, cols)
            parts_src.append(rows[free])
            parts_dst.append(cols[free])
        # the entry edges of the destination and every approach point, checked in one call
        rows, cols = self._entry_edges(special)
        parts_src.append(rows)
        parts_dst.append(cols)
        if self.approaches:
            # into the destination from its approach points: their straight approach (or arc)
            # was checked free
            parts_src.append(np.array(self.approaches, dtype=int))
            parts_dst.append(np.full(len(self.approaches), self.destination))
        src = np.concatenate(parts_src) if parts_src else np.zeros(0, dtype=int)
        dst = np.concatenate(parts_dst) if parts_dst else np.zeros(0, dtype=int)
        if self.start is not None and src.size:
            # the first segment leaves the start within the start cone
            out = src == self.start
            if out.any():
                chord = pts[dst[out]] - pts[self.start]
                cos = chord @ self.start_dir / np.maximum(np.linalg.norm(chord, axis=1), 1e-12)
                keep = np.ones(src.size, dtype=bool)
                keep[np.nonzero(out)[0]] = cos >= math.cos(self.start_cone_rad) - 1e-12
                src, dst = src[keep], dst[keep]
        codes = sorted_unique(src.astype(np.int64) * n + dst)
        src, dst = (codes // n).astype(int), (codes % n).astype(int)
        w = np.linalg.norm(pts[dst] - pts[src], axis=1)
        for t in self.approaches:
            # the longest straight approach first: a shorter one costs its shortfall twice
            # (its last leg turns harder), an arc one approach length more (it turns hardest)
            if self.nodes[t].direction is not None:
                w[dst == t] += self.approach_m
            else:
                w[dst == t] += 2.0 * max(0.0, self.approach_m - self._approach_length(t))
        return src, dst, np.maximum(w, 1e-9)

    def _free_pairs(self, rows: np.ndarray, cols: np.ndarray, distinct: bool = False) -> np.ndarray:
        """The segments rows[k] -> cols[k] keep more than the need (each checked once;
        `distinct`: the caller's segments are all different, none is looked for twice)."""
        if not rows.size:
            return np.zeros(0, dtype=bool)
        if distinct:
            a, b, inverse = rows, cols, None
        else:
            n = len(self.points)
            lo, hi = np.minimum(rows, cols), np.maximum(rows, cols)
            codes, inverse = sorted_unique_inverse(lo.astype(np.int64) * n + hi)
            a, b = (codes // n).astype(int), (codes % n).astype(int)
        need = np.full(a.size, self.need_m)
        for end, clear in self.end_clearance.items():
            need[(a == end) | (b == end)] = min(self.need_m, clear * 0.999)
        clear = self.index.segments_clearance(self.points[a], self.points[b], self.need_m)
        free = clear > need
        return free if inverse is None else free[inverse.reshape(-1)]

    def _entry_candidates(self, t: int, special: np.ndarray) -> np.ndarray:
        """The nodes that may have an edge into t (the destination or an approach point) by the
        entry rules: the ENTRY_CANDIDATES nearest of them, and the start (their segments are
        checked by the caller); distinct ids."""
        pts = self.points
        chord = pts[t] - pts
        length = np.sqrt(np.einsum("ij,ij->i", chord, chord))
        cos = np.einsum("ij,j->i", chord, self.approach_dir(t)) / np.maximum(length, 1e-12)
        if t == self.destination:
            cone = self.direct_cone_rad if self.approaches else self.entry_cone_rad
            may = (cos >= math.cos(cone) - 1e-12) & (length >= self.approach_m)
            may[self.start] = cos[self.start] >= math.cos(cone) - 1e-12
            may[list(self.approaches)] = False
        else:
            may = cos >= math.cos(self.entry_cone_rad) - 1e-12
        may &= ~special
        start_may = bool(may[self.start])
        cand = np.nonzero(may)[0]
        if cand.size > ENTRY_CANDIDATES:
            keep = np.argpartition(length[cand], ENTRY_CANDIDATES - 1)[:ENTRY_CANDIDATES]
            cand = cand[keep]
            if start_may and not (cand == self.start).any():
                cand = np.append(cand, self.start)
        return cand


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
    arcs: bool = False,
) -> Roadmap:
    """The roadmap for one query (see the module docstring).

    standoff_m: per obstacle, how far beyond its surface the points beside it lie [m].
    approach_m: length of the straight final approach (0: none) and of the lead-out [m].
    extra: more nodes (e.g. GMPs).
    """
    dim = start.size
    need = max(need_m, 0.5 * min_gap_m)
    dirs = unit_directions(dim)
    nodes, approaches = special_nodes(
        index, start, start_dir, dest, dest_dir, need=need, approach_m=approach_m,
        start_cone_deg=start_cone_deg, arcs=arcs,
    )  # fmt: skip
    nodes.extend(extra or [])
    explicit = np.array([n.position_m for n in nodes], dtype=float).reshape(-1, dim)
    if index.n:
        beside = (
            index.centres[:, None, :] + (index.radii + standoff_m)[:, None, None] * dirs[None, :, :]
        ).reshape(-1, dim)
        owner = np.repeat(np.arange(index.n), len(dirs))
    else:
        beside, owner = np.zeros((0, dim)), np.zeros(0, dtype=int)
    points = np.concatenate([explicit, beside])
    clear = index.clearance_within(points, need + 1.0)  # (exact below the need)
    keep = clear > need
    keep[: 2 + len(approaches)] = True
    # renumber the kept nodes (start 0, destination 1, the approaches 2.. stay where they are)
    kept = np.nonzero(keep)[0]
    n_explicit = len(nodes)
    kept_explicit = kept[kept < n_explicit]
    node_list = NodeList([nodes[k] for k in kept_explicit.tolist()], points[kept],
                         owner[kept[kept >= n_explicit] - n_explicit])  # fmt: skip
    points = points[kept]
    rm = Roadmap(
        index=index, nodes=node_list, points=points, start=0,
        destination=1, approaches=approaches, start_dir=start_dir, dest_dir=dest_dir,
        need_m=need, start_cone_rad=math.radians(start_cone_deg),
        entry_cone_rad=math.radians(entry_cone_deg), neighbours=neighbours,
        sectors=unit_directions(dim), approach_m=approach_m,
        direct_cone_rad=math.radians(direct_cone_deg),
    )  # fmt: skip
    rm.end_clearance = {0: float(clear[0]), 1: float(clear[1])}
    rm.approach_ring = np.array(
        [k for k, n in enumerate(node_list.explicit) if n.kind == NodeKind.APPROACH_RING],
        dtype=int,
    )
    return rm


def special_nodes(
    index: ObstacleIndex,
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    *,
    need: float,
    approach_m: float,
    start_cone_deg: float,
    arcs: bool = False,
) -> tuple[list[Node], tuple[int, ...]]:
    """The start (id 0), the destination (1), its approach points (2..: straight, and with
    `arcs` the arc ones where no full straight one fits) and the points round them, and the
    lead-out points ahead of the start; and the approach points' ids."""
    dirs = unit_directions(start.size)
    nodes: list[Node] = [Node(start, NodeKind.START), Node(dest, NodeKind.DESTINATION)]
    # straight approaches of approach_m, /2, /4 where free (an obstacle may be behind the
    # destination, or its way in blocked at one length and not another); each has its ring
    rings: list[Node] = []
    lengths = np.array([x for x in (approach_m, 0.5 * approach_m, 0.25 * approach_m)
                        if x >= 2.0 * need])  # fmt: skip
    a_points = dest - lengths[:, None] * dest_dir
    # the destination's and the approach points' clearances, and the approaches', in two calls
    clear = index.clearance_within(np.concatenate([dest[None], a_points]), need + 1.0)
    dest_clear = float(clear[0])
    way_in = index.segments_clearance(a_points, np.broadcast_to(dest, a_points.shape), need)
    for length, a_point, c, w in zip(lengths.tolist(), a_points, clear[1:].tolist(),
                                     way_in.tolist(), strict=True):  # fmt: skip
        if c > need and w > min(need, dest_clear * 0.999):
            nodes.append(Node(a_point, NodeKind.APPROACH))
            rings += [Node(q, NodeKind.APPROACH_RING) for q in a_point + length * dirs]
    # arcs only where the full straight approach does not fit (they turn harder, and GENEX
    # lands their short leg exactly only at lower speeds: the planner's speed ladder)
    first = nodes[2].position_m if len(nodes) > 2 else dest
    full = float(np.linalg.norm(first - dest)) >= 0.999 * approach_m
    arc_nodes = [] if full or not arcs else arc_approaches(
        index, dest, dest_dir, need=need, approach_m=approach_m, dest_clear=dest_clear
    )
    for node in arc_nodes:
        nodes.append(node)
        reach = max(float(np.linalg.norm(node.position_m - dest)), 2.0 * need)
        rings += [Node(node.position_m + reach * u, NodeKind.APPROACH_RING) for u in dirs]
    approaches = tuple(range(2, len(nodes)))
    nodes += rings
    lead = max(approach_m, 2.0 * need)
    cos = dirs @ start_dir / max(float(np.linalg.norm(start_dir)), 1e-12)
    for u in dirs[cos >= math.cos(math.radians(start_cone_deg) + 1e-9)]:
        nodes.append(Node(start + lead * u, NodeKind.OPEN))
    nodes.append(Node(start + lead * start_dir, NodeKind.OPEN))
    return nodes, approaches


# Arc approaches: radii (fractions of the approach length), how far round (deg), waypoints on
# the arc every ARC_STEP_DEG.
ARC_RADII = (1.0, 0.5, 0.25, 0.125)
ARC_SWEEPS_DEG = (90.0, 60.0, 45.0)


def arc_approaches(
    index: ObstacleIndex,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    *,
    need: float,
    approach_m: float,
    dest_clear: float,
) -> list[Node]:
    """Approach points at the start of circular arcs that end at the destination along its
    direction (turning either way; in 3D in the horizontal and the vertical plane), where the
    whole arc keeps more than `need` from every surface, each with the arc's tangent as its
    direction. For a destination with an obstacle a few metres behind it, where no straight
    approach fits: the leg from the point to the destination has its chord half the sweep off
    both ends, which GENEX flies as about that arc, turning onto the destination's direction
    in the room there is."""
    if dest.size == 3 and math.hypot(dest_dir[0], dest_dir[1]) < 1e-6:
        return []  # a vertical destination direction: no arc approach
    normals = turn_plane_normals(dest_dir)
    out = []
    for frac, sweep_deg, n, side in itertools.product(ARC_RADII, ARC_SWEEPS_DEG, normals, (1, -1)):
        rho = frac * approach_m
        if rho < 2.0 * need:
            continue
        phi = np.linspace(0.0, math.radians(sweep_deg), 31)[:, None]
        # the arc ending at the destination along its direction, centre dest + side rho n
        pos = dest - rho * np.sin(phi) * dest_dir + side * rho * (1.0 - np.cos(phi)) * n
        clear, _ = index.clearance(pos)
        near_dest = phi[:, 0] < 2.0 * need / rho
        if not np.where(near_dest, clear > min(need, dest_clear * 0.999), clear > need).all():
            continue
        tangent = math.cos(phi[-1, 0]) * dest_dir - side * math.sin(phi[-1, 0]) * n
        out.append(Node(pos[-1], NodeKind.APPROACH, direction=tangent))
    return out


def _clear(index: ObstacleIndex, point: np.ndarray, need: float) -> float:
    """The point's clearance, exact below need + 1 m (all the callers compare it with need)."""
    return float(index.clearance_within(point[None], need + 1.0)[0])
