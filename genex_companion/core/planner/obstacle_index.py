"""Nearest-surface queries on circles/spheres through a k-d tree of their centres.

Memory is linear in the number of obstacles (the tree and two arrays); a query touches only the
obstacles near it. Distances are to the surface [m] (negative inside).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from genex_companion.core.planner.gridkernel import CentreGrid

# Nearest centres looked at first by `clearance`; the answer is exact (checked per point).
_K_FIRST = 8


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
        self._grid: CentreGrid | None = None

    @property
    def grid(self) -> CentreGrid:
        """The compiled segment-clearance grid (planner/gridkernel.py), built on first use."""
        if self._grid is None:
            self._grid = CentreGrid(self.centres, self.radii)
        return self._grid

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

    def clearance_within(self, points: np.ndarray, reach_m: float) -> np.ndarray:
        """Surface distance of the nearest obstacle per row of points (m, dim), exact when
        below reach_m (else a number >= reach_m or +inf): the compiled grid pass, for the
        "is it free" questions (no per-point Python work however crowded the map)."""
        pts = np.asarray(points, dtype=float).reshape(-1, self.dim)
        return self.segments_clearance(pts, pts, reach_m)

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
        return self.grid.one(p0, p1, reach_m)

    def fan_clearance(self, p0: np.ndarray, ends: np.ndarray, reach_m: float) -> np.ndarray:
        """Smallest surface distance along each segment p0 -> ends[k] (ends (m, dim)), exact
        when below reach_m (the roadmap's edges out of one node)."""
        ends = np.asarray(ends, dtype=float).reshape(-1, self.dim)
        return self.segments_clearance(np.broadcast_to(p0, ends.shape), ends, reach_m)

    def segments_clearance(self, p0: np.ndarray, p1: np.ndarray, reach_m: float) -> np.ndarray:
        """Smallest surface distance along each segment p0[k] -> p1[k] ((m, dim) each), exact
        when below reach_m (else a number >= reach_m or +inf): one compiled pass over the
        grid cells near each segment (planner/gridkernel.py)."""
        p0 = np.asarray(p0, dtype=float).reshape(-1, self.dim)
        p1 = np.asarray(p1, dtype=float).reshape(-1, self.dim)
        if not self.n or not len(p0):
            return np.full(len(p0), math.inf)
        return self.grid.clearance(p0, p1, reach_m)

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
