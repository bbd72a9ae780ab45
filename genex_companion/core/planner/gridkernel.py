"""Compiled segment clearances on a uniform grid of the obstacle centres (numba, like
core/kernel.py: compiled or loaded from numba's cache when imported; plain Python without it).

The roadmap checks thousands of candidate segments per query. A k-d tree query per segment
midpoint costs about 2 us in scipy and the exact distances a few numpy passes; here each segment
visits the grid cells of its bounding box grown by `reach + r_max` and takes the exact distance
to every centre stored there (each obstacle is in the cell of its centre): every obstacle whose
surface comes within `reach` of the segment has its centre in those cells, so the answer is exact
below `reach` (else a number >= reach, or +inf). Vectors have 3 components (2D: z = 0).
Every compiled function here is self-contained (numba's cache is keyed on this file).
"""

from __future__ import annotations

import math

import numpy as np

from genex_companion.core.kernel import _jit


@_jit("float64[::1](float64[:, ::1], float64[:, ::1], float64, float64[:, ::1], float64[::1], "
      "float64, float64[::1], float64, int64[::1], int64[::1])")  # fmt: skip
def segments_clearance(a, b, reach, centres, radii, r_max, lo, cell, shape, start):
    """Per segment a[k] -> b[k] ((m, 3) each): the smallest surface distance of the obstacles
    whose centres lie in the grid cells within reach + r_max of its bounding box [m] (exact
    below reach; +inf when there is none). centres (n, 3) sorted by cell, radii (n,); the grid:
    origin lo (3,), cell size [m], shape (3,) cells per axis, start (cells + 1,) the first
    obstacle of each cell (row-major x, y, z)."""
    m = a.shape[0]
    out = np.full(m, np.inf)
    grow = reach + r_max
    nx, ny, nz = shape[0], shape[1], shape[2]
    for k in range(m):
        ax, ay, az = a[k, 0], a[k, 1], a[k, 2]
        dx, dy, dz = b[k, 0] - ax, b[k, 1] - ay, b[k, 2] - az
        dd = dx * dx + dy * dy + dz * dz
        x0 = math.floor((min(ax, ax + dx) - grow - lo[0]) / cell)
        x1 = math.floor((max(ax, ax + dx) + grow - lo[0]) / cell)
        y0 = math.floor((min(ay, ay + dy) - grow - lo[1]) / cell)
        y1 = math.floor((max(ay, ay + dy) + grow - lo[1]) / cell)
        z0 = math.floor((min(az, az + dz) - grow - lo[2]) / cell)
        z1 = math.floor((max(az, az + dz) + grow - lo[2]) / cell)
        x0, y0, z0 = max(x0, 0), max(y0, 0), max(z0, 0)
        x1, y1, z1 = min(x1, nx - 1), min(y1, ny - 1), min(z1, nz - 1)
        best = np.inf
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                for iz in range(z0, z1 + 1):
                    c = (ix * ny + iy) * nz + iz
                    for i in range(start[c], start[c + 1]):
                        rx = centres[i, 0] - ax
                        ry = centres[i, 1] - ay
                        rz = centres[i, 2] - az
                        s = 0.0
                        if dd > 0.0:
                            s = (rx * dx + ry * dy + rz * dz) / dd
                            s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
                        gx, gy, gz = rx - s * dx, ry - s * dy, rz - s * dz
                        d = math.sqrt(gx * gx + gy * gy + gz * gz) - radii[i]
                        if d < best:
                            best = d
        out[k] = best
    return out


class CentreGrid:
    """The obstacles' centres binned in cubes of about the mean spacing (at least 2 r_max),
    with `segments_clearance` above. Memory: linear in the obstacles (the cells number about
    the obstacles)."""

    def __init__(self, centres: np.ndarray, radii: np.ndarray) -> None:
        n, dim = centres.shape
        pts = np.zeros((n, 3))
        pts[:, :dim] = centres
        lo = pts.min(axis=0)
        hi = pts.max(axis=0)
        extent = np.maximum(hi - lo, 1e-9)
        span = float(np.prod(extent[:dim])) / max(n, 1)
        self.cell = max(2.0 * float(radii.max()), span ** (1.0 / dim), 1e-3)
        shape = np.maximum(np.floor(extent / self.cell).astype(np.int64) + 1, 1)
        if dim == 2:
            shape[2] = 1
        ijk = np.minimum(np.floor((pts - lo) / self.cell).astype(np.int64), shape - 1)
        code = (ijk[:, 0] * shape[1] + ijk[:, 1]) * shape[2] + ijk[:, 2]
        order = np.argsort(code, kind="stable")
        self.centres = np.ascontiguousarray(pts[order])
        self.radii = np.ascontiguousarray(radii[order], dtype=float)
        self.start = np.zeros(int(np.prod(shape)) + 1, dtype=np.int64)
        np.cumsum(np.bincount(code, minlength=int(np.prod(shape))), out=self.start[1:])
        self.lo, self.shape, self.dim = lo, shape, dim
        self.r_max = float(radii.max())

    def clearance(self, p0: np.ndarray, p1: np.ndarray, reach_m: float) -> np.ndarray:
        """Smallest surface distance along each segment p0[k] -> p1[k] ((m, dim) each), exact
        below reach_m (else >= reach_m or +inf)."""
        m = len(p0)
        a = np.zeros((m, 3))
        b = np.zeros((m, 3))
        a[:, : self.dim] = p0
        b[:, : self.dim] = p1
        return segments_clearance(a, b, float(reach_m), self.centres, self.radii, self.r_max,
                                  self.lo, self.cell, self.shape, self.start)  # fmt: skip
