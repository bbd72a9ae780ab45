"""Gates: the passable gaps between neighbouring obstacles and their GMPs (paper eqs 2-21).

A pair (i, j) is a gate when its gap is wider than min_gap_m (vehicle width plus margin) and no
third obstacle reaches into the ball of radius GAP/2 about its GMP: i and j are the two surfaces
nearest their GMP (a Gabriel graph of the obstacles weighted by their radii; a pair with
something in its gap is no passage). Passing between two such neighbours means passing through
their GMP: a route segment that enters a gate's ball (radius GAP/2 about the GMP, touching both
surfaces) gets the GMP as a waypoint (planner/shaping.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.spatial import cKDTree

from genex_companion.core.gates import Gate, make_gate
from genex_companion.core.geometry import Obstacle
from genex_companion.core.planner.obstacle_index import ObstacleIndex


def is_gabriel(index: ObstacleIndex, gate: Gate) -> bool:
    """No obstacle but the gate's two comes nearer its GMP than GAP/2."""
    gmp = np.asarray(gate.gmp_m, dtype=float)
    half = 0.5 * gate.gap_m
    near = index.near(gmp, half)
    near = near[(near != gate.i) & (near != gate.j)]
    if not near.size:
        return True
    surface = np.linalg.norm(index.centres[near] - gmp, axis=1) - index.radii[near]
    return bool(surface.min() >= half * (1.0 - 1e-9))


def candidate_gates(
    obstacles: Sequence[Obstacle], index: ObstacleIndex, min_gap_m: float, neighbours: int
) -> list[Gate]:
    """Every gate between an obstacle and one of its `neighbours` nearest (by centre)."""
    n = index.n
    if n < 2:
        return []
    k = min(neighbours + 1, n)
    _, near = index.tree.query(index.centres, k=k)
    pairs = {(min(a, int(b)), max(a, int(b))) for a in range(n) for b in near[a][1:]}
    out = []
    for a, b in sorted(pairs):
        gate = make_gate(obstacles, a, b, min_gap_m)
        if gate is not None and is_gabriel(index, gate):
            out.append(gate)
    return out


class GateFinder:
    """Gates crossed by route segments, found lazily (only near the segments asked about)."""

    def __init__(
        self, obstacles: Sequence[Obstacle], index: ObstacleIndex, min_gap_m: float,
        max_gap_m: float,
    ) -> None:  # fmt: skip
        self.obstacles = obstacles
        self.index = index
        self.min_gap_m = min_gap_m
        self.max_gap_m = max_gap_m
        self._gates: dict[tuple[int, int], Gate | None] = {}
        self._balls = None

    def gate(self, i: int, j: int) -> Gate | None:
        key = (min(i, j), max(i, j))
        if key not in self._gates:
            g = make_gate(self.obstacles, key[0], key[1], self.min_gap_m)
            ok = g is not None and g.gap_m <= self.max_gap_m and is_gabriel(self.index, g)
            self._gates[key] = g if ok else None
        return self._gates[key]

    def crossed(self, p0: np.ndarray, p1: np.ndarray) -> list[tuple[float, Gate]]:
        """(fraction along the segment, gate) of each gate ball it enters, in order."""
        if self.index.n < 2:
            return []
        if self._balls is None:
            self._balls = self._gate_balls()
        ia, ib, gmp, half_gap, tree = self._balls
        if tree is None:
            return []
        mid = 0.5 * (p0 + p1)
        d = p1 - p0
        half = 0.5 * math.sqrt(float(d @ d))
        # a ball the segment enters has its GMP within half + GAP/2 of the segment's middle
        near = tree.query_ball_point(mid, half + 0.5 * self.max_gap_m)
        if not near:
            return []
        near = np.asarray(near, dtype=int)
        dd = max(float(d @ d), 1e-18)
        t = np.clip((gmp[near] - p0) @ d / dd, 0.0, 1.0)
        closest = p0 + t[:, None] * d
        # through the Gabriel ball (radius GAP/2 about the GMP): between the two surfaces
        crossing = np.linalg.norm(gmp[near] - closest, axis=1) < half_gap[near]
        out = []
        for g in np.nonzero(crossing)[0].tolist():
            gate = self.gate(int(ia[near[g]]), int(ib[near[g]]))
            if gate is not None:
                out.append((float(t[g]), gate))
        out.sort(key=lambda item: (item[0], item[1].i, item[1].j))
        return out

    def crossed_many(self, p0: np.ndarray, p1: np.ndarray) -> list[list[tuple[float, Gate]]]:
        """`crossed` of every segment p0[k] -> p1[k] ((m, dim) arrays), with one k-d tree query
        and one numpy pass for all of them (a path's segments: a query per segment cost
        about 70 us of fixed numpy and scipy overhead each)."""
        m = len(p0)
        if self.index.n < 2 or not m:
            return [[] for _ in range(m)]
        if self._balls is None:
            self._balls = self._gate_balls()
        ia, ib, gmp, half_gap, tree = self._balls
        if tree is None:
            return [[] for _ in range(m)]
        d = p1 - p0
        dd = np.einsum("ij,ij->i", d, d)
        reach = 0.5 * np.sqrt(dd) + 0.5 * self.max_gap_m
        near = tree.query_ball_point(0.5 * (p0 + p1), reach)
        seg = np.repeat(np.arange(m), [len(x) for x in near])
        if not seg.size:
            return [[] for _ in range(m)]
        ball = np.fromiter((b for x in near for b in x), dtype=np.intp, count=seg.size)
        ddk = np.maximum(dd[seg], 1e-18)
        t = np.clip(np.einsum("ij,ij->i", gmp[ball] - p0[seg], d[seg]) / ddk, 0.0, 1.0)
        off = gmp[ball] - (p0[seg] + t[:, None] * d[seg])
        crossing = np.sqrt(np.einsum("ij,ij->i", off, off)) < half_gap[ball]
        out: list[list[tuple[float, Gate]]] = [[] for _ in range(m)]
        for k, b, tk in zip(seg[crossing].tolist(), ball[crossing].tolist(),
                            t[crossing].tolist(), strict=True):  # fmt: skip
            gate = self.gate(int(ia[b]), int(ib[b]))
            if gate is not None:
                out[k].append((float(tk), gate))
        for row in out:
            row.sort(key=lambda item: (item[0], item[1].i, item[1].j))
        return out

    def _gate_balls(self):
        """Every pair of obstacles with a gap in (min_gap_m, max_gap_m]: (i, j, GMP, GAP/2,
        a k-d tree of the GMPs or None), found once per query with the k-d tree's
        query_pairs (linear in the obstacles)."""
        index = self.index
        pairs = index.tree.query_pairs(2.0 * index.r_max + self.max_gap_m, output_type="ndarray")
        empty = (np.zeros(0, int), np.zeros(0, int), np.zeros((0, index.dim)), np.zeros(0), None)
        if not len(pairs):
            return empty
        ia, ib = pairs[:, 0], pairs[:, 1]
        c, r = index.centres, index.radii
        delta = c[ib] - c[ia]
        dist = np.linalg.norm(delta, axis=1)
        gap = dist - r[ia] - r[ib]
        ok = (gap > self.min_gap_m) & (gap <= self.max_gap_m)
        if not ok.any():
            return empty
        ia, ib, delta, dist, gap = ia[ok], ib[ok], delta[ok], dist[ok], gap[ok]
        gmp = c[ia] + (r[ia] + 0.5 * gap)[:, None] * (delta / dist[:, None])
        return ia, ib, gmp, 0.5 * gap, cKDTree(gmp)


def pairs_of(route_gates: Sequence[Gate | None]) -> list[tuple[int, int]]:
    return [(g.i, g.j) for g in route_gates if g is not None]


__all__ = ["GateFinder", "candidate_gates", "is_gabriel", "pairs_of"]
