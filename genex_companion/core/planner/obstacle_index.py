"""Nearest-surface queries on circles/spheres through a k-d tree of their centres.

Memory is linear in the number of obstacles (the tree and two arrays); a query touches only the
obstacles near it. Distances are to the surface [m] (negative inside).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

# Nearest centres looked at first by `clearance`; the answer is exact (checked per point).
_K_FIRST = 8
# Nearest centres looked at first per segment by `segments_clearance` (exact all the same).
_K_SEGMENT = 8


class ObstacleIndex:
    """centres (n, dim) [m], radii (n,) [m]; n may be 0 (every clearance is then +inf)."""

    def __init__(self, centres: np.ndarray, radii: np.ndarray) -> None:
        self.centres = np.asarray(centres, dtype=float)
        self.radii = np.asarray(radii, dtype=float)
        self.n = int(self.radii.size)
        self.dim = int(self.centres.shape[1])
        self.r_max = float(self.radii.max()) if self.n else 0.0
        self.r_min = float(self.radii.min()) if self.n else 0.0
        self.tree = cKDTree(self.centres) if self.n else None

    def clearance(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(surface distance of the nearest obstacle, its index) per row of points (m, dim)."""
        pts = np.asarray(points, dtype=float).reshape(-1, self.dim)
        if not self.n:
            return np.full(len(pts), np.inf), np.full(len(pts), -1)
        k = min(_K_FIRST, self.n)
        dist, idx = self.tree.query(pts, k=k)
        dist, idx = dist.reshape(len(pts), k), idx.reshape(len(pts), k)
        surface = dist - self.radii[idx]
        best = surface.argmin(axis=1)
        rows = np.arange(len(pts))
        value, which = surface[rows, best], idx[rows, best]
        if k < self.n:
            # A centre beyond the k-th can still be nearer by surface when its radius is larger.
            unsure = np.nonzero(dist[:, -1] - self.r_max < value)[0]
            for row in unsure.tolist():
                near = self.tree.query_ball_point(pts[row], value[row] + self.r_max)
                if near:
                    near = np.asarray(near)
                    s = np.linalg.norm(self.centres[near] - pts[row], axis=1) - self.radii[near]
                    j = int(s.argmin())
                    value[row], which[row] = s[j], near[j]
        return value, which

    def near(self, point: np.ndarray, reach_m: float) -> np.ndarray:
        """Indices of the obstacles whose surface comes within reach_m of point."""
        if not self.n:
            return np.zeros(0, dtype=int)
        return np.asarray(self.tree.query_ball_point(point, reach_m + self.r_max), dtype=int)

    def segment_clearance(self, p0: np.ndarray, p1: np.ndarray, reach_m: float) -> float:
        """Smallest surface distance along the segment p0-p1, exact when below reach_m (else a
        number >= reach_m or +inf)."""
        if not self.n:
            return math.inf
        mid = 0.5 * (p0 + p1)
        half = 0.5 * float(np.linalg.norm(p1 - p0))
        cand = self.near(mid, half + reach_m)
        if not cand.size:
            return math.inf
        return float(segment_surface(p0, p1, self.centres[cand], self.radii[cand]).min())

    def fan_clearance(self, p0: np.ndarray, ends: np.ndarray, reach_m: float) -> np.ndarray:
        """Smallest surface distance along each segment p0 -> ends[k] (ends (m, dim)), exact
        when below reach_m: one tree query and one array operation for the whole fan (the
        roadmap's edges out of one node)."""
        ends = np.asarray(ends, dtype=float).reshape(-1, self.dim)
        if not self.n or not len(ends):
            return np.full(len(ends), math.inf)
        d = ends - p0
        dd = np.einsum("ij,ij->i", d, d)
        # every point of every segment is within the longest of them of p0
        reach = math.sqrt(float(dd.max())) + reach_m
        cand = self.tree.query_ball_point(p0, reach + self.r_max)
        if not cand:
            return np.full(len(ends), math.inf)
        rel = self.centres[cand] - p0
        s = np.clip((d @ rel.T) / np.maximum(dd, 1e-18)[:, None], 0.0, 1.0)
        gap = rel[None, :, :] - s[:, :, None] * d[:, None, :]
        surface = np.sqrt(np.einsum("ijk,ijk->ij", gap, gap)) - self.radii[cand]
        return surface.min(axis=1)

    def segments_clearance(self, p0: np.ndarray, p1: np.ndarray, reach_m: float) -> np.ndarray:
        """Smallest surface distance along each segment p0[k] -> p1[k] ((m, dim) each), exact
        when below reach_m (else a number >= reach_m): the k-d tree's nearest centres to every
        midpoint in one query, then one array operation; a segment whose nearest centres do
        not rule out the others (long, or in a crowd) is asked again with more of them."""
        p0 = np.asarray(p0, dtype=float).reshape(-1, self.dim)
        p1 = np.asarray(p1, dtype=float).reshape(-1, self.dim)
        out = np.full(len(p0), math.inf)
        if not self.n or not len(p0):
            return out
        todo = np.arange(len(p0))
        k = min(_K_SEGMENT, self.n)
        while todo.size:
            a, b = p0[todo], p1[todo]
            mid = 0.5 * (a + b)
            half = 0.5 * np.linalg.norm(b - a, axis=1)
            dist, idx = self.tree.query(mid, k=k)
            dist, idx = dist.reshape(len(todo), k), idx.reshape(len(todo), k)
            d = b - a
            dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-18)
            rel = self.centres[idx] - a[:, None, :]
            s = np.clip(np.einsum("ikj,ij->ik", rel, d) / dd[:, None], 0.0, 1.0)
            gap = rel - s[:, :, None] * d[:, None, :]
            surface = np.sqrt(np.einsum("ikj,ikj->ik", gap, gap)) - self.radii[idx]
            out[todo] = surface.min(axis=1)
            if k >= self.n:
                break
            # an obstacle beyond the k nearest centres is at least this far from the segment
            sure = dist[:, -1] - half - self.r_max >= np.minimum(out[todo], reach_m)
            todo = todo[~sure]
            k = min(4 * k, self.n)
        return out

    def path_clearance(self, points: np.ndarray) -> tuple[float, int]:
        """(smallest surface distance along a densely sampled path (m, dim), obstacle index)."""
        value, which = self.clearance(points)
        k = int(np.argmin(value))
        return float(value[k]), int(which[k])


def segment_surface(
    p0: np.ndarray, p1: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Surface distance of each obstacle to the segment p0-p1 [m]."""
    d = p1 - p0
    dd = float(d @ d)
    s = np.zeros(len(centres)) if dd <= 0.0 else np.clip((centres - p0) @ d / dd, 0.0, 1.0)
    closest = p0 + s[:, None] * d
    return np.linalg.norm(centres - closest, axis=1) - radii
