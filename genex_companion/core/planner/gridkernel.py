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

from genex_companion.core.kernel import _jit, last_leg_miss_m


@_jit("float64(float64, float64, float64, float64, float64, float64, float64, float64[:, ::1], "
      "float64[::1], float64, float64[::1], float64, int64[::1], int64[::1])")  # fmt: skip
def segment_clearance(ax, ay, az, bx, by, bz, reach, centres, radii, r_max, lo, cell, shape,
                      start):  # fmt: skip
    """The smallest surface distance along the segment a -> b of the obstacles whose centres
    lie in the grid cells within reach + r_max of its bounding box [m] (exact below reach;
    +inf when there is none). The grid: see `segments_clearance`."""
    grow = reach + r_max
    nx, ny, nz = shape[0], shape[1], shape[2]
    dx, dy, dz = bx - ax, by - ay, bz - az
    dd = dx * dx + dy * dy + dz * dz
    x0 = max(math.floor((min(ax, bx) - grow - lo[0]) / cell), 0)
    x1 = min(math.floor((max(ax, bx) + grow - lo[0]) / cell), nx - 1)
    y0 = max(math.floor((min(ay, by) - grow - lo[1]) / cell), 0)
    y1 = min(math.floor((max(ay, by) + grow - lo[1]) / cell), ny - 1)
    z0 = max(math.floor((min(az, bz) - grow - lo[2]) / cell), 0)
    z1 = min(math.floor((max(az, bz) + grow - lo[2]) / cell), nz - 1)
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
    return best


@_jit("float64[::1](float64[:, ::1], float64[:, ::1], float64, float64[:, ::1], float64[::1], "
      "float64, float64[::1], float64, int64[::1], int64[::1])")  # fmt: skip
def segments_clearance(a, b, reach, centres, radii, r_max, lo, cell, shape, start):
    """Per segment a[k] -> b[k] ((m, 3) each): `segment_clearance`. centres (n, 3) sorted by
    cell, radii (n,); the grid: origin lo (3,), cell size [m], shape (3,) cells per axis,
    start (cells + 1,) the first obstacle of each cell (row-major x, y, z)."""
    m = a.shape[0]
    out = np.empty(m)
    for k in range(m):
        out[k] = segment_clearance(a[k, 0], a[k, 1], a[k, 2], b[k, 0], b[k, 1], b[k, 2], reach,
                                   centres, radii, r_max, lo, cell, shape, start)  # fmt: skip
    return out


@_jit("int64[:, ::1](int64[::1], float64[:, ::1], int64[:, ::1], float64[:, ::1], "
      "float64[:, ::1], boolean[::1], float64[::1], float64, float64[:, ::1], float64[::1], "
      "float64, float64[::1], float64, int64[::1], int64[::1])")  # fmt: skip
def sector_edges_of(rows, points, near, dist, sectors, skip, need, reach, centres, radii, r_max,
                    lo, cell, shape, start):  # fmt: skip
    """The sector roadmap's edges out of the nodes `rows` (points (n, 3)): for every a = rows[i]
    not in `skip`, among its nearest nodes near[i] (nearest first; dist their distances; ids
    >= n are none), the first one in each direction sector (the unit rows of `sectors`, by the
    largest dot product) whose segment keeps more than min(need[a], need[b]) from every
    surface; nodes in `skip` and at zero distance are left out. Returns the (m, 2) pairs
    (a, b)."""
    n = points.shape[0]
    k = near.shape[1]
    n_sec = sectors.shape[0]
    out = np.empty((rows.shape[0] * n_sec, 2), dtype=np.int64)
    m = 0
    found = np.zeros(n_sec, dtype=np.bool_)
    for i in range(rows.shape[0]):
        a = rows[i]
        if skip[a]:
            continue
        found[:] = False
        left = n_sec
        ax, ay, az = points[a, 0], points[a, 1], points[a, 2]
        for j in range(k):
            b = near[i, j]
            if b >= n or b == a or skip[b] or not dist[i, j] > 0.0:
                continue
            rx, ry, rz = points[b, 0] - ax, points[b, 1] - ay, points[b, 2] - az
            best_s = 0
            best_v = -np.inf
            for q in range(n_sec):
                v = rx * sectors[q, 0] + ry * sectors[q, 1] + rz * sectors[q, 2]
                if v > best_v:
                    best_v = v
                    best_s = q
            if found[best_s]:
                continue
            nd = need[a] if need[a] < need[b] else need[b]
            c = segment_clearance(ax, ay, az, points[b, 0], points[b, 1], points[b, 2], reach,
                                  centres, radii, r_max, lo, cell, shape, start)  # fmt: skip
            if c > nd:
                found[best_s] = True
                out[m, 0] = a
                out[m, 1] = b
                m += 1
                left -= 1
                if left == 0:
                    break
    return out[:m].copy()


class CentreGrid:
    """The obstacles' centres binned in cubes of about the mean spacing (at least 2 r_max),
    with `segments_clearance` above. Memory: linear in the obstacles (the cells number about
    the obstacles)."""

    def __init__(self, centres: np.ndarray, radii: np.ndarray) -> None:
        n, dim = centres.shape
        pts = np.zeros((n, 3))
        pts[:, :dim] = centres
        lo = pts.min(axis=0) if n else np.zeros(3)
        hi = pts.max(axis=0) if n else np.zeros(3)
        extent = np.maximum(hi - lo, 1e-9)
        span = float(np.prod(extent[:dim])) / max(n, 1)
        r_max = float(radii.max()) if n else 0.0
        self.cell = max(2.0 * r_max, span ** (1.0 / dim), 1e-3)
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
        self.r_max = r_max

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

    def one(self, p0: np.ndarray, p1: np.ndarray, reach_m: float) -> float:
        """`clearance` of the one segment p0 -> p1 (no arrays built)."""
        a = [float(x) for x in p0] + [0.0] * (3 - self.dim)
        b = [float(x) for x in p1] + [0.0] * (3 - self.dim)
        return float(segment_clearance(a[0], a[1], a[2], b[0], b[1], b[2], float(reach_m),
                                       self.centres, self.radii, self.r_max, self.lo,
                                       self.cell, self.shape, self.start))  # fmt: skip

    def sector_edges(self, points: np.ndarray, near: np.ndarray, dist: np.ndarray,
                     sectors: np.ndarray, skip: np.ndarray, need: np.ndarray,
                     reach_m: float, rows: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """`sector_edges_of` above on this grid (points (n, dim), sectors (s, dim)): out of the
        nodes `rows` (near and dist one row each), or of every node (rows None: near and dist
        of every node)."""
        n = len(points)
        p3 = np.zeros((n, 3))
        p3[:, : self.dim] = points
        s3 = np.zeros((len(sectors), 3))
        s3[:, : self.dim] = sectors
        rows = np.arange(n, dtype=np.int64) if rows is None else rows
        return self.sector_edges_3(np.ascontiguousarray(rows, dtype=np.int64), p3,
                                   np.ascontiguousarray(near, dtype=np.int64),
                                   np.ascontiguousarray(dist, dtype=float), s3,
                                   np.ascontiguousarray(skip, dtype=np.bool_),
                                   np.ascontiguousarray(need, dtype=float), reach_m)  # fmt: skip

    def sector_edges_3(self, rows: np.ndarray, p3: np.ndarray, near: np.ndarray, dist: np.ndarray,
                       s3: np.ndarray, skip: np.ndarray, need: np.ndarray,
                       reach_m: float) -> np.ndarray:  # fmt: skip
        """`sector_edges_of` with the arrays already in its types (3 components, contiguous):
        no copies, for one node's edges at a time."""
        return sector_edges_of(rows, p3, near, dist, s3, skip, need, float(reach_m),
                               self.centres, self.radii, self.r_max, self.lo, self.cell,
                               self.shape, self.start)  # fmt: skip


@_jit("Tuple((float64[::1], int64[::1]))(int64[::1], int64[::1], float64[::1], int64)")
def dijkstra_csr(indptr, indices, weights, source):
    """Shortest path lengths from `source` over the directed graph in CSR form (row u's edges
    indices[indptr[u]:indptr[u + 1]] with their weights, all > 0), and the predecessors
    (-9999: none, as scipy's dijkstra): a binary heap of (length, node) with lazy deletion.
    scipy's own (csr_matrix, then csgraph.dijkstra's input checks and copies) took 0.5 ms per
    100-obstacle plan, several times the search."""
    n = indptr.shape[0] - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -9999, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    cap = indices.shape[0] + 1
    hk = np.empty(cap, dtype=np.float64)
    hv = np.empty(cap, dtype=np.int64)
    size = 1
    hk[0], hv[0] = 0.0, source
    dist[source] = 0.0
    while size > 0:
        d, u = hk[0], hv[0]
        # pop: the last entry sifted down from the root
        size -= 1
        if size > 0:
            kk, vv = hk[size], hv[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                r = c + 1
                if r < size and (hk[r] < hk[c] or (hk[r] == hk[c] and hv[r] < hv[c])):
                    c = r
                if hk[c] < kk or (hk[c] == kk and hv[c] < vv):
                    hk[i], hv[i] = hk[c], hv[c]
                    i = c
                else:
                    break
            hk[i], hv[i] = kk, vv
        if done[u]:
            continue
        done[u] = True
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            nd = d + weights[e]
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = u
                # push (nd, v): sift up
                i = size
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if hk[p] > nd or (hk[p] == nd and hv[p] > v):
                        hk[i], hv[i] = hk[p], hv[p]
                        i = p
                    else:
                        break
                hk[i], hv[i] = nd, v
    return dist, pred


@_jit("UniTuple(float64, 4)(float64[:, ::1], int64[::1], int64, float64, float64, float64)")
def arrival_of(rows, idxs, n_wp, dest_x, dest_y, dest_z):
    """What the planner's fly-out reads of core/kernel.fly_loop's rows, as
    core/kernel.flight_summary computes it (the same arithmetic, so the same bits): the last
    row's heading and pitch [rad], the miss distance to the destination along the last leg's
    samples [m], and the peak |command| [m/s²]; without flight_summary's heading, pitch and
    command components of every row, which the planner never reads. Row layout: core/kernel
    (t, position 1-3, velocity 4-6, command 7-9)."""
    n = rows.shape[0]
    peak = 0.0
    first = -1
    for k in range(n):
        ax, ay, az = rows[k, 7], rows[k, 8], rows[k, 9]
        m = math.sqrt(ax * ax + ay * ay + az * az)
        if m > peak:
            peak = m
        if first < 0 and idxs[k] >= n_wp - 1:
            first = k
    if first < 0:
        first = n - 1
    first = first - 1 if first > 0 else 0
    vx, vy, vz = rows[n - 1, 4], rows[n - 1, 5], rows[n - 1, 6]
    heading = math.atan2(vy, vx)
    pitch = math.atan2(vz, math.hypot(vx, vy))
    miss = last_leg_miss_m(rows, first, dest_x, dest_y, dest_z)
    return heading, pitch, miss, peak
