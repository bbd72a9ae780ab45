"""The kinematic proof that the start is boxed in (2D): no turn within the acceleration limit
gets out past the obstacles ahead.

The fly-out (and the vehicle) flies at a constant speed V with |a| <= A, so its path has
curvature at most 1/R, R = V²/A. In the start's frame (x along the start direction, y to the
left), let theta be the heading. While |theta| < pi/2 the path is a graph over x with
d theta/dx = kappa / cos(theta) <= 1 / (R cos(theta)); the tightest left turn,
theta_L(x) = asin(x / R), has equality, so by ODE comparison |theta(x)| <= theta_L(x) < pi/2
for 0 <= x < R and |y(x)| <= integral of tan(theta_L) = R - sqrt(R² - x²): the path stays in
the wedge W = {0 <= x <= R, outside the two tightest-turn disks (centres (0, +-R), radius R)}
until it reaches x = R, which it does within an arc length of pi R / 2 (ds/dx = 1/cos(theta) <=
1/cos(theta_L)). A flight arrives when it passes within the reach tolerance of the destination,
so when the destination lies farther than that from W, every route contains a curve in W from
the start to the far side x = R.

The proof: a grid of W's box (CELLS along x, 2 CELLS along y). A cell is shut when it lies
entirely inside one tightest-turn disk (every point of it is outside W), or entirely inside
one obstacle grown by the clearance margin (every point of it loses the margin); the others
are open. A curve visits a chain of closed cells each sharing at least a corner with the
next (8-neighbours), all open, so when no open cell touching the start is 8-connected to an
open cell touching x = R, every route loses the margin. Both tests keep SLACK_M of room (a
cell is shut only when it is that much inside), which covers the fly-out's RK4 steps (their
samples follow a curvature-bounded curve within far less). The converse does not hold: this
proves "boxed in" and never "free". 3D is not covered (the wedge is a solid of revolution;
not done).
"""

from __future__ import annotations

import math

import numpy as np

from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import DEFAULT_REACH_TOLERANCE_M

# Grid cells along the start direction (twice as many across).
CELLS = 64
# How far inside a disk (tightest turn or grown obstacle) a cell must be to be shut [m].
SLACK_M = 1e-3


def start_boxed_in(
    index: ObstacleIndex,
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    turn_radius_m: float,
    margin_m: float,
) -> tuple[int, ...] | None:
    """The obstacles (0-based) that every turn from the start within the tightest turn radius
    turn_radius_m [m] meets (within margin_m [m] of their surface) before it has come
    turn_radius_m ahead, or None when the grid does not prove it (3D, no obstacle near, the
    destination inside the wedge, an open way out)."""
    from scipy import ndimage  # only when a search failed (its import costs ~0.5 s)

    radius = float(turn_radius_m)
    if start.size != 2 or not index.n or not (math.isfinite(radius) and radius > 0.0):
        return None
    ux, uy = float(start_dir[0]), float(start_dir[1])
    norm = math.hypot(ux, uy)
    ux, uy = ux / norm, uy / norm

    def local(p: np.ndarray) -> np.ndarray:
        d = np.atleast_2d(p) - start
        return np.stack([d[:, 0] * ux + d[:, 1] * uy, -d[:, 0] * uy + d[:, 1] * ux], axis=1)

    # a flight counts as arriving when it passes within the reach tolerance of the
    # destination: a destination that close to the wedge may be reached from inside it (the
    # points within tol of the wedge lie in its box grown by tol, outside the turn circles
    # shrunk by tol)
    dx, dy = local(dest)[0]
    tol = DEFAULT_REACH_TOLERANCE_M
    shrunk = max(radius - tol, 0.0) ** 2
    inside_left = dx * dx + (dy - radius) ** 2 < shrunk
    inside_right = dx * dx + (dy + radius) ** 2 < shrunk
    if -tol <= dx <= radius + tol and abs(dy) <= radius + tol and not (inside_left or inside_right):
        return None  # the destination is (nearly) in the wedge: a route may end before x = R
    near = index.near(start, radius * math.sqrt(2.0) + margin_m)
    if not near.size:
        return None
    h = radius / CELLS
    x0 = h * np.arange(CELLS)
    y0 = -radius + h * np.arange(2 * CELLS)
    cx0, cy0 = np.meshgrid(x0, y0, indexing="ij")
    corners = [(cx0 + ax, cy0 + ay) for ax in (0.0, h) for ay in (0.0, h)]

    def far_corner(px: float, py: float, r: float) -> np.ndarray:
        """Cells whose farthest corner lies within r - SLACK_M of (px, py): inside the disk."""
        if r <= SLACK_M:
            return np.zeros(cx0.shape, dtype=bool)  # (an obstacle shrunk to nothing)
        d2 = np.max([(x - px) ** 2 + (y - py) ** 2 for x, y in corners], axis=0)
        return d2 <= (r - SLACK_M) ** 2

    shut = far_corner(0.0, radius, radius) | far_corner(0.0, -radius, radius)
    centres = local(index.centres[near])
    blockers = np.zeros(shut.shape, dtype=int) - 1
    for k, (px, py) in zip(near.tolist(), centres.tolist(), strict=True):
        inside = far_corner(px, py, float(index.radii[k]) + margin_m) & ~shut
        blockers[inside] = k
        shut |= inside
    labels, _ = ndimage.label(~shut, structure=np.ones((3, 3), dtype=bool))
    # the start (0, 0) is a corner of the cells (0, CELLS - 1) and (0, CELLS)
    first = {int(labels[0, CELLS - 1]), int(labels[0, CELLS])} - {0}
    last = set(np.unique(labels[-1, :]).tolist()) - {0}
    if first & last:
        return None
    touch = ndimage.binary_dilation(np.isin(labels, list(first)),
                                    structure=np.ones((3, 3), dtype=bool))  # fmt: skip
    named = sorted({int(k) for k in blockers[touch & shut].tolist() if k >= 0})
    return tuple(named) if named else tuple(sorted(set(blockers[blockers >= 0].tolist())))


def destination_boxed_in(
    index: ObstacleIndex,
    start: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    turn_radius_m: float,
    margin_m: float,
    tolerance_rad: float,
    step_m: float,
) -> tuple[int, ...] | None:
    """The same proof flown backwards from the destination: the obstacles (0-based) that every
    arrival within the tightest turn radius meets, or None. A flight reversed in time is a path
    of the same curvature bound, from its last sample back to the start. The fly-out judges the
    heading at its last sample (where the sequencer completed: at most one step of step_m [m]
    past the closest approach, which is within the reach tolerance of the destination), within
    tolerance_rad [rad] of dest_dir, and the clearance on every sample; so the reversed path
    starts from a state within tol + step_m of (dest, -dest_dir) in position and tolerance_rad
    in heading. Each is a rigid motion of the exact one that moves the wedge's points (within
    R sqrt 2 of its apex) by at most tol + step_m + R sqrt 2 tolerance_rad; so the proof runs
    from the exact state with every obstacle shrunk by that much (margin_m less it), and a
    route that keeps the margin from such a state would, moved back, keep the shrunk margin in
    the exact wedge."""
    radius = float(turn_radius_m)
    if not (math.isfinite(radius) and radius > 0.0):
        return None
    moved = (DEFAULT_REACH_TOLERANCE_M + float(step_m)
             + radius * math.sqrt(2.0) * float(tolerance_rad))  # fmt: skip
    return start_boxed_in(index, dest, -np.asarray(dest_dir, dtype=float), start, radius,
                          margin_m - moved)  # fmt: skip
