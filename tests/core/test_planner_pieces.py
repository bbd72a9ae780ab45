"""The planner's pieces one by one: obstacle index, gates, roadmap, shaping, fly-out check,
enclosure proof (core/planner/, docs/planner.md)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial import Delaunay

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner import inputs
from genex_companion.core.planner.boxedin import destination_boxed_in, start_boxed_in
from genex_companion.core.planner.dualmap import _locate, build_dual_roadmap
from genex_companion.core.planner.enclosure import enclosure
from genex_companion.core.planner.endgame import end_games
from genex_companion.core.planner.flyout import FlyOutCheck
from genex_companion.core.planner.gategraph import GateFinder
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.planner.roadmap import NodeKind, arc_approaches, build_roadmap
from genex_companion.core.planner.shaping import bisector, split_leg
from genex_companion.core.simulator import fly

PARAMS = GuidanceParams()


def index_of(obstacles):
    centres, radii = inputs.obstacle_arrays(obstacles, len(obstacles[0].center_m))
    return ObstacleIndex(centres, radii)


def random_obstacles(rng, n, dim, side=60.0):
    return [Obstacle(tuple(rng.uniform(0, side, dim)), float(rng.uniform(0.5, 6.0)))
            for _ in range(n)]  # fmt: skip


@pytest.mark.parametrize("dim", [2, 3])
def test_index_clearance_is_the_brute_force_nearest_surface(dim):
    # GIVEN 40 obstacles of very different radii (a big one behind the nearest centres)
    rng = np.random.default_rng(3)
    obstacles = random_obstacles(rng, 40, dim)
    index = index_of(obstacles)
    points = rng.uniform(-10, 70, (500, dim))
    # WHEN the index answers the nearest surface
    value, which = index.clearance(points)
    # THEN it is exactly the brute-force minimum over all obstacles, and names that obstacle
    brute = np.linalg.norm(points[:, None, :] - index.centres[None], axis=2) - index.radii
    assert_allclose(value, brute.min(axis=1), atol=1e-12)
    assert (brute[np.arange(len(points)), which] == brute.min(axis=1)).all()


def test_segment_clearance_is_exact_below_the_reach():
    # GIVEN a circle of radius 2 at (10, 3) and the segment (0, 0) -> (20, 0)
    index = index_of([Obstacle((10.0, 3.0), 2.0), Obstacle((50.0, 50.0), 1.0)])
    p0, p1 = np.array([0.0, 0.0]), np.array([20.0, 0.0])
    # WHEN its clearance is asked with a reach of 5 m / THEN 3 - 2 = 1 m (closest at x = 10)
    assert index.segment_clearance(p0, p1, 5.0) == pytest.approx(1.0)
    # and an end outside the segment's span counts from the end point
    assert index.segment_clearance(p0, np.array([5.0, 0.0]), 10.0) == pytest.approx(
        math.hypot(5.0, 3.0) - 2.0
    )


def test_gate_finder_inserts_the_gmp_of_a_gap_the_segment_passes_through():
    # GIVEN two circles 6 m apart centre to centre (gap 4 m) across a segment going between them
    obstacles = [Obstacle((10.0, -4.0), 1.0), Obstacle((10.0, 2.0), 1.0)]
    finder = GateFinder(obstacles, index_of(obstacles), min_gap_m=1.0, max_gap_m=6.0)
    # WHEN the gates crossed by a segment through the gap, and by one passing outside, are found
    through = finder.crossed(np.array([0.0, 0.0]), np.array([20.0, 0.0]))
    outside = finder.crossed(np.array([0.0, 8.0]), np.array([20.0, 8.0]))
    # THEN the first crosses the one gate, whose GMP is the gap's middle (10, -1); not the second
    assert [(g.i, g.j) for _, g in through] == [(0, 1)]
    assert_allclose(through[0][1].gmp_m, (10.0, -1.0), atol=1e-12)
    assert 0.0 < through[0][0] < 1.0
    assert outside == []
    # and a gap narrower than the vehicle is no gate at all
    narrow = GateFinder(obstacles, index_of(obstacles), min_gap_m=4.5, max_gap_m=6.0)
    assert narrow.crossed(np.array([0.0, 0.0]), np.array([20.0, 0.0])) == []


def test_roadmap_goes_round_a_wall_and_obeys_the_entry_rule():
    # GIVEN a wall of touching circles across the straight line, open at its ends
    wall = [Obstacle((20.0, float(y)), 1.6) for y in range(-9, 10, 3)]
    index = index_of(wall)
    start, dest = np.array([0.0, 0.0]), np.array([40.0, 0.0])
    east = np.array([1.0, 0.0])
    # WHEN the roadmap is searched
    rm = build_roadmap(index, start, east, dest, east, min_gap_m=1.0, need_m=0.5,
                       standoff_m=np.full(index.n, 1.5), approach_m=5.0, start_cone_deg=45.0,
                       entry_cone_deg=60.0, direct_cone_deg=15.0, neighbours=10)  # fmt: skip
    path = rm.search()
    # THEN a path exists, every segment of it is free, it passes beyond the wall's end, and
    # it enters the destination along its direction (through the approach point)
    assert path is not None and path[0] == rm.start and path[-1] == rm.destination
    pts = rm.points[path]
    for a, b in itertools.pairwise(pts):
        assert index.segment_clearance(a, b, 1.0) > 0.5
    assert np.abs(pts[:, 1]).max() > 9.0 + 1.6
    assert rm.nodes[path[-2]].kind == NodeKind.APPROACH
    # WHEN the segment into the approach point is blocked, the next search avoids it
    rm.blocked.update({(path[-3], path[-2]), (path[-2], path[-3])})
    again = rm.search()
    assert again is not None and again[-3:-1] != path[-3:-1]


def test_bisector_and_split():
    # GIVEN a right-angle corner / THEN the tangent there is at 45 deg
    assert_allclose(bisector(np.array([1.0, 0.0]), np.array([0.0, 2.0])),
                    (math.sqrt(0.5), math.sqrt(0.5)))  # fmt: skip
    # a U-turn gets the left normal of the incoming direction (never NaN)
    assert_allclose(bisector(np.array([1.0, 0.0]), np.array([-1.0, 0.0])), (0.0, 1.0))
    # GIVEN a two-point route / WHEN its first leg is split / THEN the middle is inserted with
    # the chord's direction; a leg shorter than the minimum is not split
    from genex_companion.core.planner.shaping import RoutePoint

    pts = [RoutePoint(np.array([10.0, 0.0]), NodeKind.OPEN, (0, 2)),
           RoutePoint(np.array([10.0, 10.0]), NodeKind.DESTINATION, (2, 1))]  # fmt: skip
    finer = split_leg(pts, np.array([0.0, 0.0]), 0)
    assert finer is not None and len(finer) == 3
    assert_allclose(finer[0].position_m, (5.0, 0.0))
    assert_allclose(finer[0].direction, (1.0, 0.0))
    assert split_leg(pts, np.array([8.0, 0.0]), 0) is None


def test_flyout_check_names_the_leg_and_obstacle_it_hits():
    # GIVEN a circle on the straight line and a route straight through it
    ob = [Obstacle((20.0, 0.0), 3.0)]
    check = FlyOutCheck(np.array([0.0, 0.0]), np.array([1.0, 0.0]), ob, index_of(ob), PARAMS,
                        speed_m_s=10.0, step_m=0.2, verify_step_m=0.05, margin_m=0.2,
                        tolerance_rad=math.radians(0.5))  # fmt: skip
    result = check.fly((Waypoint((40.0, 0.0), (1.0, 0.0)),))
    # THEN it fails on leg 0 at obstacle 0 with a clearance below the margin
    assert not result.ok and result.hit_leg == 0 and result.hit_obstacle == 0
    assert result.min_clearance_m <= 0.2
    # GIVEN a route round it / THEN it passes, clear and within the heading tolerance
    ok = check.fly((Waypoint((20.0, 8.0), (1.0, 0.0)), Waypoint((40.0, 0.0), (1.0, 0.0))))
    assert ok.ok and ok.reached and ok.min_clearance_m > 0.2
    assert ok.end_error_rad <= math.radians(0.5)


@pytest.mark.parametrize("dim", [2, 3])
def test_flyout_check_flies_the_same_flight_as_the_simulator(dim):
    # GIVEN 40 obstacles (some custom safety radii) and a three-leg route through them
    rng = np.random.default_rng(11)
    obs = [Obstacle(tuple(float(x) for x in rng.uniform(5.0, 45.0, dim)),
                    float(rng.uniform(0.5, 2.0)), safety_radius_m=(1.5 if k % 3 == 0 else None))
           for k in range(40)]  # fmt: skip
    start, sdir = np.zeros(dim), np.eye(dim)[0]
    wps = tuple(Waypoint(tuple(float(x) for x in p), tuple(float(x) for x in d))
                for p, d in ((np.full(dim, 15.0), np.eye(dim)[1]),
                             (np.r_[30.0, 20.0, 5.0][:dim], np.eye(dim)[0]),
                             (np.full(dim, 50.0), np.ones(dim) / math.sqrt(dim))))  # fmt: skip
    check = FlyOutCheck(start, sdir, obs, index_of(obs), PARAMS, speed_m_s=8.0, step_m=0.2,
                        verify_step_m=None, margin_m=-100.0,
                        tolerance_rad=math.pi)  # fmt: skip
    # WHEN the check flies it twice (the barrier table is built on the first flight) and the
    # simulator flies it with the same step and time limit
    dt = 0.2 / 8.0
    for _ in range(2):
        got = check._flight(wps, dt, 4000)
    ref = fly(tuple(start), tuple(8.0 * sdir), wps, obs, PARAMS, dt, t_max_s=4000 * dt)
    # THEN the flights are the same, bit for bit
    assert np.array_equal(got.position_m, ref.position_m)
    assert np.array_equal(got.waypoint_index, ref.waypoint_index)
    assert (got.complete, got.reached) == (ref.complete, ref.reached)
    assert got.final_heading_error_rad == ref.final_heading_error_rad
    assert got.final_pitch_error_rad == ref.final_pitch_error_rad
    assert got.peak_accel_m_s2 == ref.peak_accel_m_s2


@pytest.mark.parametrize("dim", [2, 3])
def test_enclosure_proves_a_shell_walled_off_and_not_an_open_map(dim):
    # GIVEN a destination inside a closed shell of overlapping circles / spheres
    if dim == 2:
        shell = [Obstacle((30 + 8 * math.cos(a), 30 + 8 * math.sin(a)), 2.5)
                 for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)]  # fmt: skip
    else:
        golden = math.pi * (3.0 - math.sqrt(5.0))
        shell = []
        for k in range(80):
            z = 1 - 2 * (k + 0.5) / 80
            r = math.sqrt(1 - z * z)
            a = golden * k
            shell.append(Obstacle((30 + 8 * r * math.cos(a), 30 + 8 * r * math.sin(a), 30 + 8 * z),
                                  3.0))  # fmt: skip
    index = index_of(shell)
    start, inside = np.full(dim, 15.0), np.full(dim, 30.0)
    # WHEN the enclosure check runs / THEN it names shell obstacles as the wall
    wall = enclosure(index, start, inside, min_gap_m=1.0)
    assert wall is not None and len(wall) >= 4 and set(wall) <= set(range(len(shell)))
    # and with half the shell removed there is no proof
    open_index = index_of(shell[: len(shell) // 2])
    assert enclosure(open_index, start, inside, min_gap_m=1.0) is None


def _brute_segment(index, a, b):
    """Smallest surface distance along a-b over every obstacle (each centre's closest point)."""
    d = b - a
    s = np.clip((index.centres - a) @ d / float(d @ d), 0.0, 1.0)
    closest = a + s[:, None] * d
    return float((np.linalg.norm(index.centres - closest, axis=1) - index.radii).min())


@pytest.mark.parametrize("dim", [2, 3])
def test_batched_segment_clearances_are_the_brute_force_ones_below_the_reach(dim):
    # GIVEN 120 obstacles of very different radii and 2000 random segments, short and long
    rng = np.random.default_rng(11)
    obstacles = random_obstacles(rng, 120, dim, side=100.0)
    index = index_of(obstacles)
    p0 = rng.uniform(-10, 110, (2000, dim))
    p1 = p0 + rng.normal(0.0, 12.0, (2000, dim))
    brute = np.array([_brute_segment(index, a, b) for a, b in zip(p0, p1, strict=True)])
    reach = 1.5
    # WHEN they are asked all at once (roadmap edges) and as one fan from a point
    batched = index.segments_clearance(p0, p1, reach)
    fan = index.fan_clearance(p0[0], p1[:300], reach)
    fan_brute = np.array([_brute_segment(index, p0[0], b) for b in p1[:300]])
    # THEN below the reach each is the exact smallest surface distance, and above it never
    # says less than the reach (a segment reported blocked is blocked, one reported free is)
    for got, want in ((batched, brute), (fan, fan_brute)):
        low = want < reach
        assert low.any() and (~low).any()
        assert_allclose(got[low], want[low], atol=1e-9)
        assert (got[~low] >= reach - 1e-9).all()


def test_dual_roadmap_goes_round_a_wall_through_gaps_and_obeys_the_entry_rule():
    # GIVEN a wall of touching circles across the straight line, open at its ends, with one
    # gap of 3 m in the middle, and the destination 20 m behind it
    wall = [Obstacle((20.0, float(y)), 1.6) for y in range(-15, 16, 3) if abs(y) > 2]
    index = index_of(wall)
    finder = GateFinder(wall, index, min_gap_m=1.0, max_gap_m=6.0)
    start, dest = np.array([0.0, 0.0]), np.array([40.0, 0.0])
    east = np.array([1.0, 0.0])
    # WHEN the triangulation's dual roadmap is built and searched
    rm = build_dual_roadmap(index, finder, start, east, dest, east, min_gap_m=1.0, need_m=0.5,
                            standoff_m=1.5, approach_m=10.0, start_cone_deg=45.0,
                            entry_cone_deg=60.0, direct_cone_deg=15.0)  # fmt: skip
    assert rm is not None
    path = rm.search()
    # THEN a path exists, every segment of it keeps the need from every surface, it crosses
    # the wall through the gap (the shortest way) and enters the destination through an
    # approach point or within the direct cone of its direction
    assert path is not None and path[0] == rm.start and path[-1] == rm.destination
    pts = rm.points[path]
    for a, b in itertools.pairwise(pts):
        assert index.segment_clearance(a, b, 1.0) > 0.5
    crossing = [k for k in range(len(pts) - 1)
                if (pts[k][0] - 20.0) * (pts[k + 1][0] - 20.0) <= 0]  # fmt: skip
    assert crossing and abs(pts[crossing[0]][1]) < 3.0
    last = pts[-1] - pts[-2]
    assert rm.nodes[path[-2]].kind == NodeKind.APPROACH or (
        math.degrees(math.acos(float(last @ east) / float(np.linalg.norm(last)))) <= 15.0
    )
    # WHEN the gap is closed (a wider wall with no opening) the path goes round an end
    closed = [Obstacle((20.0, float(y)), 1.6) for y in range(-15, 16, 3)]
    index2 = index_of(closed)
    rm2 = build_dual_roadmap(index2, GateFinder(closed, index2, 1.0, 6.0), start, east, dest,
                             east, min_gap_m=1.0, need_m=0.5, standoff_m=1.5, approach_m=10.0,
                             start_cone_deg=45.0, entry_cone_deg=60.0,
                             direct_cone_deg=15.0)  # fmt: skip
    path2 = rm2.search()
    assert path2 is not None and np.abs(rm2.points[path2][:, 1]).max() > 15.0 + 1.6


def test_arc_approaches_fit_where_an_obstacle_is_just_behind_the_destination():
    # GIVEN a destination heading east with an obstacle 2.5 m behind its surface (no straight
    # approach of 2.5 m or more is free)
    ob = [Obstacle((37.5, 45.0), 5.0)]
    index = index_of(ob)
    dest, east = np.array([45.0, 45.0]), np.array([1.0, 0.0])
    assert index.clearance((dest - 2.5 * east)[None])[0][0] < 0.4
    # WHEN the arc approaches are built / THEN some exist, each arc (sampled) keeps the need,
    # ends at the destination along its direction, and starts along its tangent
    arcs = arc_approaches(index, dest, east, need=0.4, approach_m=10.0,
                          dest_clear=float(index.clearance(dest[None])[0][0]))  # fmt: skip
    assert arcs
    for node in arcs:
        assert index.clearance(node.position_m[None])[0][0] > 0.4
        assert math.isclose(float(np.linalg.norm(node.direction)), 1.0)
        # the chord to the destination is as far off the tangent as off the destination's
        # direction (a circular arc)
        chord = dest - node.position_m
        off_start = math.acos(float(chord @ node.direction) / float(np.linalg.norm(chord)))
        off_end = math.acos(float(chord @ east) / float(np.linalg.norm(chord)))
        assert off_start == pytest.approx(off_end, abs=1e-9)


def test_end_games_are_clear_arcs_of_nearly_straight_legs_into_the_destination():
    # GIVEN a destination heading east with a 5 m obstacle 2.5 m behind its surface
    ob = [Obstacle((37.5, 45.0), 5.0)]
    index = index_of(ob)
    dest, east = np.array([45.0, 45.0]), np.array([1.0, 0.0])
    dest_clear = float(index.clearance(dest[None])[0][0])
    # WHEN the end-games are built for a margin of 0.2 m and a tightest turn of 2.4 m
    games = end_games(index, dest, east, need_m=0.2, dest_clear_m=dest_clear, min_radius_m=2.4)
    # THEN there are some
    assert games
    for g in games:
        assert math.isclose(float(np.linalg.norm(g.lead_dir)), 1.0)
        assert index.clearance(g.lead_m[None])[0][0] > 0.2
        for tail in g.tails:
            # each tail starts on the lead-in line and its points keep the need
            first, first_dir = tail[0]
            lead = first - g.lead_m
            assert float(lead @ g.lead_dir) > 0.0
            assert np.allclose(lead / np.linalg.norm(lead), g.lead_dir)
            assert np.allclose(first_dir, g.lead_dir)
            for p, d in tail:
                assert index.clearance(p[None])[0][0] > 0.2
                assert math.isclose(float(np.linalg.norm(d)), 1.0)
            # the last leg's chord is at most half the widest sweep (150 deg) off the
            # destination's direction, and along it after a straight piece
            chord = dest - tail[-1][0]
            off_deg = math.degrees(math.acos(min(1.0, float(chord @ east) / np.linalg.norm(chord))))
            assert off_deg <= 75.0 + 1e-6
            # the tail's points lie on one arc at equal angles: equal chords between them
            chords = [float(np.linalg.norm(b - a)) for (a, _), (b, _) in itertools.pairwise(tail)]
            assert not chords or np.allclose(chords, chords[0])
    # and WHEN the tightest turn is larger than every radius of the family THEN there is none
    assert end_games(index, dest, east, need_m=0.2, dest_clear_m=dest_clear,
                     min_radius_m=50.0) == []  # fmt: skip


def test_points_are_located_in_the_triangle_that_contains_them():
    # GIVEN random triangulations of 300 points and 200 query points, some outside the hull
    rng = np.random.default_rng(1)
    for _ in range(5):
        verts = rng.uniform(0.0, 100.0, (300, 2))
        tri = Delaunay(verts)
        query = rng.uniform(-10.0, 110.0, (200, 2))
        # WHEN located
        found = _locate(verts, tri.simplices, query)
        # THEN inside the hull exactly where scipy says so, and in a triangle containing it
        assert ((found >= 0) == (tri.find_simplex(query) >= 0)).all()
        for p, t in zip(query, found, strict=True):
            if t >= 0:
                bary = tri.transform[t, :2] @ (p - tri.transform[t, 2])
                assert min(*bary, 1.0 - bary.sum()) >= -1e-9


@pytest.mark.parametrize("dim", [2, 3])
def test_clearance_within_a_reach_is_exact_below_it(dim):
    # GIVEN 200 random obstacles and 500 random points (some inside obstacles)
    rng = np.random.default_rng(7)
    centres = rng.uniform(0.0, 60.0, (200, dim))
    radii = rng.uniform(0.5, 3.0, 200)
    index = ObstacleIndex(centres, radii)
    points = rng.uniform(-5.0, 65.0, (500, dim))
    # WHEN asked within a reach of 1.5 m
    got = index.clearance_within(points, 1.5)
    # THEN below the reach it is the brute-force nearest surface distance, above it at least
    # the reach
    truth = (np.linalg.norm(points[:, None, :] - centres[None], axis=2) - radii).min(axis=1)
    below = truth < 1.5
    assert below.any() and (~below).any()
    assert_allclose(got[below], truth[below], atol=1e-12)
    assert (got[~below] >= 1.5).all()


def _random_sector_roadmap(rng):
    """25 random spheres between (5, 5, 5) and (35, 35, 35) m and the sector roadmap from the
    origin to (40, 40, 40) (26 sectors, 40 nearest nodes looked at): (index, roadmap)."""
    obs = [Obstacle(tuple(float(x) for x in rng.uniform(5.0, 35.0, 3)), float(rng.uniform(1, 3)))
           for _ in range(25)]  # fmt: skip
    index = index_of(obs)
    start, dest, d = np.zeros(3), np.full(3, 40.0), np.ones(3) / math.sqrt(3.0)
    rm = build_roadmap(index, start, d, dest, d, min_gap_m=1.0, need_m=0.5,
                       standoff_m=np.full(index.n, 1.5), approach_m=10.0, start_cone_deg=45.0,
                       entry_cone_deg=60.0, direct_cone_deg=15.0, neighbours=40)  # fmt: skip
    return index, rm


def test_sector_roadmap_keeps_the_nearest_free_node_of_every_direction_sector():
    # GIVEN a random 3D map and its sector roadmap (26 sectors, 40 nearest nodes looked at)
    rng = np.random.default_rng(5)
    index, rm = _random_sector_roadmap(rng)
    # WHEN its edges are built (the nearest free node per sector found round by round)
    src, dst, _ = rm._edges()
    edges = set(zip(src.tolist(), dst.tolist(), strict=True))
    # THEN for a sample of plain nodes, the edges out of it into plain nodes are exactly the
    # nearest free node of each sector among its 40 nearest (brute force, one by one)
    special = {rm.destination, *rm.approaches, *rm.approach_ring.tolist()}
    n = len(rm.points)
    for a in rng.choice(np.arange(n), 40, replace=False).tolist():
        if a in special or a == rm.start:
            continue
        _, near = rm.tree.query(rm.points[a], k=41)
        best: dict[int, int] = {}
        for b in near.tolist():
            if b == a or b >= n or b in special or b == rm.start:
                continue
            sector = int(np.argmax(rm.sectors @ (rm.points[b] - rm.points[a])))
            if sector in best:
                continue
            need = rm._need(a, b)
            if index.segment_clearance(rm.points[a], rm.points[b], need) > need:
                best[sector] = b
        got = {b for (x, b) in edges if x == a and b not in special and b != rm.start}
        assert set(best.values()) == got


def test_lazy_sector_edges_are_the_full_edge_set():
    """GIVEN a random 3D map's sector roadmap (an approach point, its ring, a start cone)
    WHEN every node's edges are found one node at a time (as the lazy A* expands them)
    THEN they are exactly the edges, with the same costs, of the full build for every node,
    and the A* path costs what Dijkstra's shortest path over the full build costs."""
    _, rm = _random_sector_roadmap(np.random.default_rng(11))
    src, dst, w = rm._edges()
    full = {(a, b): c for a, b, c in zip(src.tolist(), dst.tolist(), w.tolist(), strict=True)}
    lazy = {}
    for a in range(len(rm.points)):
        out, cost = rm._out_edges(a)
        lazy.update({(a, b): c for b, c in zip(out.tolist(), cost.tolist(), strict=True)})
    assert lazy.keys() == full.keys()
    assert all(math.isclose(lazy[e], full[e], rel_tol=1e-12) for e in full)
    path = rm.search()
    assert path is not None and path[0] == rm.start and path[-1] == rm.destination
    dist, _ = rm.distances()
    assert math.isclose(sum(full[(a, b)] for a, b in itertools.pairwise(path)),
                        float(dist[rm.destination]), rel_tol=1e-9)  # fmt: skip


def _curvature_bounded_paths(heading_rad: float, radius_m: float, count: int, seed: int):
    """Random paths from the origin at heading_rad with curvature within 1/radius_m (held for
    a tenth of the radius at a time; the two tightest turns and the straight line first),
    each pi/2 x 1.05 tightest radii long: (count + 3, samples, 2) points."""
    rng = np.random.default_rng(seed)
    steps, ds = 200, 1.05 * 0.5 * math.pi * radius_m / 200
    kappa = rng.uniform(-1.0, 1.0, (count, steps // 20)).repeat(20, axis=1) / radius_m
    kappa = np.concatenate([np.full((1, steps), 1 / radius_m), np.full((1, steps), -1 / radius_m),
                            np.zeros((1, steps)), kappa])  # fmt: skip
    theta = heading_rad + np.cumsum(kappa * ds, axis=1) - kappa * ds * 0.5
    step = np.stack([np.cos(theta), np.sin(theta)], axis=-1) * ds
    return np.concatenate([np.zeros((len(kappa), 1, 2)), np.cumsum(step, axis=1)], axis=1)


@pytest.mark.parametrize("speed_m_s", [12.0, 14.0])
def test_a_start_boxed_in_is_proved_and_every_turn_within_the_limit_loses_the_margin(speed_m_s):
    """GIVEN a start heading straight at a 5 m obstacle whose surface is 1.4 m ahead, at
    12 / 14 m/s with a 60 m/s² limit (tightest turn radius 2.4 / 3.3 m)
    WHEN the kinematic proof is asked (planner/boxedin.py)
    THEN it proves the start boxed in by that obstacle, and (a check of the argument, not the
    proof) every one of 2000 random paths within that curvature, the two tightest turns and the
    straight line, comes within the 0.2 m margin of the obstacle in its first quarter turn."""
    centre, radius, margin = np.array([6.4, 0.0]), 5.0, 0.2
    index = index_of([Obstacle(tuple(centre), radius)])
    turn = speed_m_s**2 / 60.0
    got = start_boxed_in(index, np.zeros(2), np.array([1.0, 0.0]), np.array([45.0, 45.0]), turn,
                         margin)  # fmt: skip
    assert got == (0,)
    paths = _curvature_bounded_paths(0.0, turn, 2000, seed=3)
    clearance = np.linalg.norm(paths - centre, axis=-1).min(axis=1) - radius
    assert (clearance <= margin).all()


def test_no_boxed_in_proof_where_a_turn_gets_out():
    """GIVEN the same obstacle 1.4 m ahead
    WHEN the proof is asked at 4 m/s (tightest turn 0.27 m), or at 14 m/s with the start turned
    40 deg off the obstacle's centre, or at 14 m/s with the destination inside the wedge the
    turns sweep (a route may end before it has come a tightest radius ahead), or outside it but
    within the 0.5 m reach tolerance (0.29 m inside the left turn circle: a flight passing
    that close counts as arrived)
    THEN there is no proof, and at 4 m/s the tightest left turn (a quarter circle, then
    straight on for 10 m) does keep the margin: there is a way out."""
    centre, radius, margin = np.array([6.4, 0.0]), 5.0, 0.2
    index = index_of([Obstacle(tuple(centre), radius)])
    ahead, far = np.array([1.0, 0.0]), np.array([45.0, 45.0])
    slow, fast = 4.0**2 / 60.0, 14.0**2 / 60.0
    assert start_boxed_in(index, np.zeros(2), ahead, far, slow, margin) is None
    off = np.array([math.cos(math.radians(40.0)), math.sin(math.radians(40.0))])
    assert start_boxed_in(index, np.zeros(2), off, far, fast, margin) is None
    assert start_boxed_in(index, np.zeros(2), ahead, np.array([0.8, 0.05]), fast, margin) is None
    assert start_boxed_in(index, np.zeros(2), ahead, np.array([0.3, 0.3]), fast, margin) is None
    arc = np.linspace(0.0, 0.5 * math.pi, 50)
    way_out = np.concatenate([slow * np.stack([np.sin(arc), 1.0 - np.cos(arc)], axis=1),
                              np.stack([np.full(50, slow), np.linspace(slow, 10.0, 50)], axis=1)])
    assert float(np.linalg.norm(way_out - centre, axis=1).min()) - radius > margin


@pytest.mark.parametrize("speed_m_s", [14.0, 15.0])
def test_a_destination_boxed_in_is_proved_and_every_arrival_within_the_limit_loses_the_margin(
    speed_m_s,
):
    """GIVEN a destination at (45, 45) heading east with a 6 m obstacle whose surface is 1.5 m
    behind it, at 14 / 15 m/s (tightest turn radius 3.3 / 3.75 m)
    WHEN the proof flown backwards is asked (0.5 deg arrival tolerance, 0.2 m fly-out step)
    THEN it proves the destination boxed in by that obstacle, and (a check of the argument)
    every one of 2000 random curvature-bounded paths flown backwards from last-sample states
    within the 0.5 m reach tolerance plus a step and 0.5 deg of east comes within the 0.2 m
    margin of the obstacle in its last quarter turn; at 4 m/s (0.27 m) there is no proof, nor
    at 12 m/s (2.4 m: the obstacle shrunk by the tolerances leaves a way out)."""
    centre, radius, margin = np.array([37.5, 45.0]), 6.0, 0.2
    index = index_of([Obstacle(tuple(centre), radius)])
    dest, east = np.array([45.0, 45.0]), np.array([1.0, 0.0])
    turn = speed_m_s**2 / 60.0
    tol = math.radians(0.5)
    got = destination_boxed_in(index, np.zeros(2), dest, east, turn, margin, tol, 0.2)
    assert got == (0,)
    rng = np.random.default_rng(4)
    for k in range(8):
        # backwards = heading west (pi) from an arrival point within 0.5 m, 0.5 deg off
        off = rng.uniform(-1.0, 1.0, 2) * 0.7 / math.sqrt(2.0)
        paths = _curvature_bounded_paths(math.pi + rng.uniform(-tol, tol), turn, 250, seed=k)
        clearance = np.linalg.norm(paths + dest + off - centre, axis=-1).min(axis=1) - radius
        assert (clearance <= margin).all()
    for slow in (4.0, 12.0):
        assert destination_boxed_in(index, np.zeros(2), dest, east, slow**2 / 60.0, margin, tol,
                                    0.2) is None  # fmt: skip


def test_a_destination_boxed_in_is_refused_with_the_proof():
    """GIVEN the same destination and obstacle, the start at the origin heading east, 15 m/s
    WHEN planned
    THEN NoRouteError saying the destination is boxed in and naming obstacle 1, with the proof
    in the report (before: "too tight for the guidance", no proof)."""
    from genex_companion.core.planner import NoRouteError, plan

    said = r"it is boxed in: every arrival .* obstacle\(s\) 1"
    with pytest.raises(NoRouteError, match=said) as e:
        plan((0.0, 0.0), (1.0, 0.0), (45.0, 45.0), (1.0, 0.0), [Obstacle((37.5, 45.0), 6.0)],
             GuidanceParams(), speed_m_s=15.0)  # fmt: skip
    assert e.value.report.boxed_in == (0,) and e.value.report.boxed_in_at == "destination"


def test_sorted_unique_is_numpys_unique():
    """GIVEN integer arrays with repeats (empty, one value, random codes)
    WHEN deduplicated by the roadmap's one-sort form
    THEN the result is np.unique's, value for value."""
    from genex_companion.core.planner.roadmap import sorted_unique

    rng = np.random.default_rng(2)
    for values in (np.zeros(0, dtype=np.int64), np.array([7]), rng.integers(0, 50, 400),
                   rng.integers(0, 10**9, 3000)):  # fmt: skip
        assert np.array_equal(sorted_unique(values), np.unique(values))


def test_the_compiled_dijkstra_finds_scipys_shortest_paths():
    """GIVEN random directed graphs in CSR form (400 nodes, 0-3000 edges, some nodes
    unreachable, duplicate lengths)
    WHEN gridkernel.dijkstra_csr runs from node 0
    THEN its lengths are scipy's dijkstra's (to 1e-12, inf where unreachable), and every
    predecessor is on a shortest path (its length plus the edge's is the node's; -9999 at the
    source and where unreachable)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    from genex_companion.core.planner.gridkernel import dijkstra_csr

    rng = np.random.default_rng(5)
    n = 400
    for m in (0, 50, 800, 3000):
        src, dst = rng.integers(0, n, m), rng.integers(0, n, m)
        w = np.round(rng.uniform(0.1, 5.0, m), 1)  # repeated lengths: ties
        codes = np.unique(src.astype(np.int64) * n + dst)
        src, dst = codes // n, codes % n
        keep = src != dst
        src, dst = src[keep], dst[keep]
        w = w[: src.size] if src.size <= w.size else np.ones(src.size)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
        got, pred = dijkstra_csr(indptr, dst.astype(np.int64), w.astype(float), 0)
        want = dijkstra(csr_matrix((w, dst, indptr), shape=(n, n)), directed=True, indices=0)
        assert np.allclose(got, want, rtol=0.0, atol=1e-12, equal_nan=False)
        assert np.array_equal(np.isinf(got), np.isinf(want))
        weight = {(int(a), int(b)): float(x) for a, b, x in zip(src, dst, w, strict=True)}
        assert pred[0] == -9999
        for v in range(1, n):
            if np.isinf(got[v]):
                assert pred[v] == -9999
            else:
                u = int(pred[v])
                assert got[u] + weight[(u, v)] == pytest.approx(got[v], abs=1e-12)


def test_sorted_unique_inverse_is_numpys_unique_with_inverse():
    """GIVEN integer arrays with repeats (empty, one value, random codes)
    WHEN deduplicated by the roadmap's one-argsort form with the inverse
    THEN the values and the inverse are np.unique's (values[inverse] gives the input back)."""
    from genex_companion.core.planner.roadmap import sorted_unique_inverse

    rng = np.random.default_rng(6)
    for values in (np.zeros(0, dtype=np.int64), np.array([7]), rng.integers(0, 50, 400),
                   rng.integers(0, 10**9, 3000)):  # fmt: skip
        got, inverse = sorted_unique_inverse(values)
        want, want_inverse = np.unique(values, return_inverse=True)
        assert np.array_equal(got, want)
        assert np.array_equal(inverse, want_inverse.reshape(-1))
        assert np.array_equal(got[inverse], values)


def test_gates_crossed_by_many_segments_at_once_are_those_crossed_one_by_one():
    """GIVEN 120 random obstacles (gaps of all widths) and 300 random segments of 0-40 m
    WHEN the gates they cross are found in one call (GateFinder.crossed_many)
    THEN each segment's list is the one-segment query's: the same gates at the same fractions,
    in the same order."""
    rng = np.random.default_rng(7)
    obstacles, centres = [], []
    while len(obstacles) < 120:
        c, r = rng.uniform(0.0, 100.0, 2), float(rng.uniform(1.0, 3.0))
        if all(np.linalg.norm(c - q) > r + rq + 0.2 for q, rq in centres):
            obstacles.append(Obstacle(tuple(c), r))
            centres.append((c, r))
    index = index_of(obstacles)
    finder = GateFinder(obstacles, index, 1.0, 6.0)
    p0 = rng.uniform(0.0, 100.0, (300, 2))
    p1 = p0 + rng.uniform(-20.0, 20.0, (300, 2))
    many = finder.crossed_many(p0, p1)
    assert sum(len(x) for x in many) > 50  # the case is not empty
    for k in range(300):
        one = finder.crossed(p0[k], p1[k])
        assert [g for _, g in many[k]] == [g for _, g in one]
        assert np.allclose([t for t, _ in many[k]], [t for t, _ in one], rtol=0.0, atol=1e-12)


def test_the_dual_roadmaps_frame_is_the_direct_formula_bit_for_bit():
    """GIVEN 2000 random boxes lo..hi
    WHEN the dual roadmap's frame points are made from its template
    THEN they are the direct formula's (x0 + s dx on the bottom, x1 on the right, x1 - s dx on
    the top, ...), bit for bit: the triangulation sees the same points."""
    from genex_companion.core.planner import dualmap

    s = np.linspace(0.0, 1.0, dualmap.FRAME_PER_SIDE + 1)[:-1]
    rng = np.random.default_rng(9)
    for _ in range(2000):
        (x0, y0) = lo = rng.uniform(-500.0, 500.0, 2)
        (x1, y1) = hi = lo + rng.uniform(0.1, 900.0, 2)
        want = np.concatenate([
            np.stack([x0 + s * (x1 - x0), np.full_like(s, y0)], axis=1),
            np.stack([np.full_like(s, x1), y0 + s * (y1 - y0)], axis=1),
            np.stack([x1 - s * (x1 - x0), np.full_like(s, y1)], axis=1),
            np.stack([np.full_like(s, x0), y1 - s * (y1 - y0)], axis=1),
        ])  # fmt: skip
        assert np.array_equal(dualmap._frame(lo, hi), want)
