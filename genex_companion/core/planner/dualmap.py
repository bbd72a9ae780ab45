"""The 2D roadmap from the Delaunay triangulation of the obstacle centres (its dual graph).

Neighbouring obstacles are the Delaunay edges between their centres, so the free space between
them is a set of triangles and a route is a sequence of triangles crossed through their sides:
the side between obstacles i and j through its gap middle point (the paper's GMP, when the gap
is wider than the vehicle), a side with a frame point (virtual points round everything, so that
the outside of the obstacles' hull is triangulated too) beside the obstacle. Nodes: those
crossing points, a point inside every triangle (the mean of its sides' crossing points), and
the start, lead-out, approach and destination points of `roadmap.special_nodes`; edges: within
each triangle between its crossing points and its inside point, from each special point to the
nodes of the triangle it lies in and to its nearest special points, and the entry edges of
`Roadmap.entry_sources`. About 10 nodes and 16 candidate segments per obstacle, all built and
checked in a few array operations (one `segments_clearance` call), so a query costs about the
same at 10 and at 1000 obstacles per obstacle, with no per-node Python loop (docs/planner.md).
The search and the rules are `Roadmap`'s. None when the triangulation fails (degenerate input):
the caller falls back to the sector roadmap.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from genex_companion.core.kernel import _jit
from genex_companion.core.planner.gategraph import GateFinder
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.planner.roadmap import (
    Node,
    NodeKind,
    NodeList,
    Roadmap,
    sorted_unique_inverse,
    special_nodes,
    unit_directions,
)

# Frame points: this far beyond everything [m] (and at least two approach lengths), about this
# many along each side.
FRAME_PAD_M = 10.0
FRAME_PER_SIDE = 6
# Special points are joined to this many nearest special points.
SPECIAL_NEIGHBOURS = 8


def build_dual_roadmap(
    index: ObstacleIndex,
    finder: GateFinder,
    start: np.ndarray,
    start_dir: np.ndarray,
    dest: np.ndarray,
    dest_dir: np.ndarray,
    *,
    min_gap_m: float,
    need_m: float,
    standoff_m: float,
    approach_m: float,
    start_cone_deg: float,
    entry_cone_deg: float,
    direct_cone_deg: float,
    arcs: bool = False,
) -> Roadmap | None:
    """The dual roadmap of one 2D query (see the module docstring), or None."""
    if start.size != 2:
        return None
    need = max(need_m, 0.5 * min_gap_m)
    nodes, approaches = special_nodes(
        index, start, start_dir, dest, dest_dir, need=need, approach_m=approach_m,
        start_cone_deg=start_cone_deg, arcs=arcs,
    )  # fmt: skip
    special = np.array([n.position_m for n in nodes], dtype=float)
    n_obs = index.n
    centres, radii = index.centres, index.radii
    lo = np.minimum(special.min(axis=0), (centres - radii[:, None]).min(axis=0, initial=np.inf))
    hi = np.maximum(special.max(axis=0), (centres + radii[:, None]).max(axis=0, initial=-np.inf))
    pad = max(FRAME_PAD_M, 2.0 * approach_m)
    lo, hi = lo - pad, hi + pad
    frame = _frame(lo, hi)
    verts = np.concatenate([centres, frame])
    real = np.arange(len(verts)) < n_obs
    vr = np.concatenate([radii, np.zeros(len(frame))])
    try:
        tri = Delaunay(verts)
    except (QhullError, ValueError):
        return None
    simp = tri.simplices
    n_tri = len(simp)
    # sides: side k of a triangle is opposite its vertex k
    sides = np.sort(np.stack([simp[:, [1, 2]], simp[:, [0, 2]], simp[:, [0, 1]]], axis=1), axis=2)
    nv = len(verts)
    codes, side_of = sorted_unique_inverse(
        (sides[:, :, 0].astype(np.int64) * nv + sides[:, :, 1]).reshape(-1)
    )
    side_of = side_of.reshape(n_tri, 3)
    si, sj = (codes // nv).astype(int), (codes % nv).astype(int)
    # make i the real one when only one is
    swap = ~real[si] & real[sj]
    si, sj = np.where(swap, sj, si), np.where(swap, si, sj)
    ci, cj = verts[si], verts[sj]
    delta = cj - ci
    dist = np.maximum(np.linalg.norm(delta, axis=1), 1e-12)
    axis = delta / dist[:, None]
    both = real[si] & real[sj]
    one = real[si] & ~real[sj]
    gap = dist - vr[si] - vr[sj]
    # where a side is crossed: mid-gap between two obstacles, beside the obstacle on a side to
    # the frame (two standoffs out, or mid-way when the frame is nearer), else the middle
    offset = np.where(both, vr[si] + 0.5 * gap,
                      np.where(one, vr[si] + np.minimum(2.0 * standoff_m, 0.5 * gap), 0.5 * dist))
    cross = ci + offset[:, None] * axis
    passable = ~both | (gap > min_gap_m)
    centre = cross[side_of].mean(axis=1)
    points = np.concatenate([special, cross, centre])
    n_sp, n_side = len(special), len(cross)
    clear = index.clearance_within(points, need + 1.0)  # (exact below the need)
    alive = clear > need
    alive[:n_sp] = True
    alive[n_sp : n_sp + n_side] &= passable
    # candidate segments (node ids in `points`)
    side_node = n_sp + side_of  # (n_tri, 3)
    centre_node = n_sp + n_side + np.arange(n_tri)
    pairs = [
        np.stack([side_node.reshape(-1), np.repeat(centre_node, 3)], axis=1),
        np.stack([side_node[:, [0, 0, 1]].reshape(-1), side_node[:, [1, 2, 2]].reshape(-1)],
                 axis=1),
    ]  # fmt: skip
    # special points: to the nodes of their triangle, and to their nearest special points
    where = _locate(verts, simp, special)
    inside = np.nonzero(where >= 0)[0]
    skip = np.zeros(n_sp, dtype=bool)
    skip[[1, *approaches]] = True  # their edges are the entry edges
    inside = inside[~skip[inside]]
    if inside.size:
        t = where[inside]
        around = np.concatenate([side_node[t], centre_node[t][:, None]], axis=1)
        pairs.append(np.stack([np.repeat(inside, 4), around.reshape(-1)], axis=1))
    k = min(SPECIAL_NEIGHBOURS + 1, n_sp)
    if k > 1:
        _, near = cKDTree(special).query(special, k=k)
        rows = np.repeat(np.arange(n_sp), k)
        pairs.append(np.stack([rows, near.reshape(-1)], axis=1))
    pairs = np.concatenate(pairs)
    ok = (pairs[:, 0] != pairs[:, 1]) & alive[pairs[:, 0]] & alive[pairs[:, 1]]
    ok &= ~skip[np.minimum(pairs[:, 0], n_sp - 1)] | (pairs[:, 0] >= n_sp)
    ok &= ~skip[np.minimum(pairs[:, 1], n_sp - 1)] | (pairs[:, 1] >= n_sp)
    pairs = pairs[ok]
    # renumber the alive nodes
    keep = np.nonzero(alive)[0]
    new_id = np.full(len(points), -1)
    new_id[keep] = np.arange(keep.size)
    pairs = new_id[pairs]
    kinds, owner_i, owner_j = _kinds(si, sj, both, one, n_side, n_tri)
    node_list = NodeList(
        nodes,
        points[keep],
        kinds=kinds[keep[keep >= n_sp] - n_sp],
        owner_i=owner_i[keep[keep >= n_sp] - n_sp],
        owner_j=owner_j[keep[keep >= n_sp] - n_sp],
        gate=finder.gate,
    )
    pts = points[keep]
    rm = Roadmap(
        index=index, nodes=node_list, points=pts, start=0, destination=1,
        approaches=approaches, start_dir=start_dir, dest_dir=dest_dir, need_m=need,
        start_cone_rad=math.radians(start_cone_deg), entry_cone_rad=math.radians(entry_cone_deg),
        neighbours=0, sectors=unit_directions(2), approach_m=approach_m,
        direct_cone_rad=math.radians(direct_cone_deg),
    )  # fmt: skip
    rm.end_clearance = {0: float(clear[0]), 1: float(clear[1])}
    rm.approach_ring = np.array(
        [k for k, n in enumerate(nodes) if n.kind == NodeKind.APPROACH_RING], dtype=int
    )
    rm.set_candidate_pairs(pairs)
    return rm


def _locate(verts: np.ndarray, simp: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The triangle each point lies in (-1: none): the first whose barycentric signs all
    agree with its orientation (scipy's find_simplex builds its barycentric transforms through
    LAPACK, which took seconds on a loaded machine with OpenBLAS threads)."""
    return locate_triangles(np.ascontiguousarray(verts, dtype=float),
                            np.ascontiguousarray(simp, dtype=np.int64),
                            np.ascontiguousarray(points, dtype=float))  # fmt: skip


@_jit("int64[::1](float64[:, ::1], int64[:, ::1], float64[:, ::1])")
def locate_triangles(verts, simp, points):
    """`_locate`, compiled: per point, the triangles in order until one holds it (twice the
    signed areas of the sub-triangles opposite a, b, c all of the triangle's sign, with a
    relative tolerance of 1e-12 of its area)."""
    out = np.full(points.shape[0], -1, dtype=np.int64)
    for k in range(points.shape[0]):
        px, py = points[k, 0], points[k, 1]
        for t in range(simp.shape[0]):
            ax, ay = verts[simp[t, 0], 0], verts[simp[t, 0], 1]
            bx, by = verts[simp[t, 1], 0], verts[simp[t, 1], 1]
            cx, cy = verts[simp[t, 2], 0], verts[simp[t, 2], 1]
            area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
            sign = -1.0 if area < 0.0 else 1.0
            tol = 1e-12 * abs(area)
            l1 = (bx - px) * (cy - py) - (by - py) * (cx - px)
            l2 = (cx - px) * (ay - py) - (cy - py) * (ax - px)
            l3 = area - l1 - l2
            if l1 * sign >= -tol and l2 * sign >= -tol and l3 * sign >= -tol:
                out[k] = t
                break
    return out


def _frame_template() -> tuple[np.ndarray, np.ndarray]:
    """The frame's points as base + c x (hi - lo): which base (hi: True) and c per coordinate
    (bottom x0 + s dx, y0; right x1, y0 + s dy; top x1 - s dx, y1; left x0, y1 - s dy)."""
    s = np.linspace(0.0, 1.0, FRAME_PER_SIDE + 1)[:-1]
    zero, one = np.zeros_like(s), np.ones_like(s)
    use_hi = np.concatenate([np.stack(p, axis=1) for p in (
        (zero, zero), (one, zero), (one, one), (zero, one))]).astype(bool)  # fmt: skip
    c = np.concatenate([np.stack(p, axis=1) for p in ((s, zero), (zero, s), (-s, zero),
                                                      (zero, -s))])  # fmt: skip
    return use_hi, c


_FRAME_HI, _FRAME_C = _frame_template()


def _frame(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Points along the sides of the box lo..hi (corners included), from a template built once
    (the same floats as x1 - s (x1 - x0) and the rest: hi + (-s) d is hi - s d exactly)."""
    return np.where(_FRAME_HI, hi, lo) + _FRAME_C * (hi - lo)


def _kinds(si, sj, both, one, n_side, n_tri):
    # codes of roadmap.GENERATED_KINDS: 0 GMP, 1 beside an obstacle, 2 open
    kinds = np.full(n_side + n_tri, 2, dtype=np.int8)
    kinds[:n_side] = np.where(both, 0, np.where(one, 1, 2))
    owner_i = np.full(n_side + n_tri, -1)
    owner_j = np.full(n_side + n_tri, -1)
    owner_i[:n_side] = np.where(both | one, si, -1)
    owner_j[:n_side] = np.where(both, sj, -1)
    return kinds, owner_i, owner_j


__all__ = ["Node", "build_dual_roadmap"]
