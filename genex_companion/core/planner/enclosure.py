"""The enclosure check: a proof that the start and the destination are separated.

A grid of the bounding box (GRID_CELLS per axis) marks a cell free when its centre is within half
a cell diagonal of a point where the vehicle fits (clearance > min_gap_m / 2): every path of
such points then runs through face-, edge- or corner-adjacent free cells, so when the start's
and the destination's cells are in different connected components (scipy.ndimage.label) there
is no passage wider than min_gap_m at all. The converse does not hold (the grid may join cells
through a gap slightly too narrow), so this proves "walled off" and never "open". Memory: the
grid (independent of the obstacle count) and the obstacle index.
"""

from __future__ import annotations

import math

import numpy as np

from genex_companion.core.planner.obstacle_index import ObstacleIndex

# Grid cells along the longest side (2D, 3D).
GRID_CELLS = {2: 256, 3: 48}


def enclosure(
    index: ObstacleIndex, start: np.ndarray, dest: np.ndarray, min_gap_m: float
) -> tuple[int, ...] | None:
    """The obstacles walling the destination off from the start (0-based), or None when the
    grid does not prove them separated."""
    from scipy import ndimage  # only when a search failed (its import costs ~0.5 s)

    dim = start.size
    if not index.n:
        return None
    pad = index.r_max + 2.0 * min_gap_m
    lo = np.minimum(np.minimum(start, dest), (index.centres - index.radii[:, None]).min(axis=0))
    hi = np.maximum(np.maximum(start, dest), (index.centres + index.radii[:, None]).max(axis=0))
    lo, hi = lo - pad, hi + pad
    h = float((hi - lo).max()) / GRID_CELLS[dim]
    shape = tuple(math.ceil(float(e) / h) + 1 for e in hi - lo)
    axes = [lo[k] + h * np.arange(shape[k]) for k in range(dim)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    clearance, nearest = index.clearance(grid)
    free = (clearance > 0.5 * min_gap_m - 0.5 * h * math.sqrt(dim)).reshape(shape)
    s_cell = tuple(round(float(x)) for x in (start - lo) / h)
    d_cell = tuple(round(float(x)) for x in (dest - lo) / h)
    free[s_cell] = free[d_cell] = True
    labels, _ = ndimage.label(free, structure=np.ones((3,) * dim, dtype=bool))
    if labels[s_cell] == labels[d_cell]:
        return None
    region = labels == labels[s_cell]
    touch = ndimage.binary_dilation(region, structure=np.ones((3,) * dim, dtype=bool))
    border = (touch & ~free).reshape(-1)
    return tuple(sorted({int(k) for k in nearest[border] if k >= 0}))
