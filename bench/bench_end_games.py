"""How many members of the planner's tight end-game family (core/planner/endgame.py) land the
destination's heading within 0.5 deg at each speed, on the planner property map that chose it.

Run: .venv/bin/python bench/bench_end_games.py [--speeds 4 5.5 7 8.5 10 12 15]

The map (tests/core/test_planner.py, test_an_obstacle_just_behind_the_destination...): one 7 m
obstacle whose surface is 2.9 m behind the destination (45, 45), the destination heading 1 rad,
the start (0, 0) heading east. Each member (lead-in point, waypoints on the arc for each number
of legs, the destination) is flown from the start with GuidanceParams() at the planner's 0.2 m
step and, when that passes (reached, clearance above the 0.2 m margin, heading within 0.5 deg),
again at its 5 cm verification step. For comparison the same arcs without the straight piece
and one curved leg (the roadmap's arc approach points) are counted as "one leg, no straight".
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner.endgame import end_games
from genex_companion.core.planner.obstacle_index import ObstacleIndex
from genex_companion.core.simulator import fly

OBSTACLES = [Obstacle((37.96875, 37.96875), 7.0)]
DEST = np.array([45.0, 45.0])
DEST_DIR = np.array([math.cos(1.0), math.sin(1.0)])
MARGIN_M = 0.2
TOLERANCE_DEG = 0.5


def passes(wps: tuple[Waypoint, ...], speed: float, params: GuidanceParams) -> bool:
    for step_m in (0.2, 0.05):
        f = fly((0.0, 0.0), (speed, 0.0), wps, OBSTACLES, params, step_m / speed)
        err = math.degrees(abs(f.final_heading_error_rad))
        if not (f.reached and f.min_clearance_m > MARGIN_M and err <= TOLERANCE_DEG):
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[4, 5.5, 7, 8.5, 10, 12, 15])
    args = parser.parse_args()
    params = GuidanceParams()
    index = ObstacleIndex(np.array([o.center_m for o in OBSTACLES]),
                          np.array([o.radius_m for o in OBSTACLES]))  # fmt: skip
    dest_clear = float(index.clearance(DEST[None])[0][0])
    games = end_games(index, DEST, DEST_DIR, need_m=MARGIN_M, dest_clear_m=dest_clear)
    print(f"end-game family on the property map: {len(games)} clear members x "
          f"{len(games[0].tails) if games else 0} leg counts")  # fmt: skip
    print("speed m/s  flown  passed  passed (one leg, no straight piece)")
    dest_wp = Waypoint(tuple(DEST.tolist()), tuple(DEST_DIR.tolist()))
    for speed in args.speeds:
        flown = ok = flown_one = ok_one = 0
        for g in games:
            lead = Waypoint(tuple(g.lead_m.tolist()), tuple(g.lead_dir.tolist()))
            for tail in g.tails:
                wps = (lead, *(Waypoint(tuple(p.tolist()), tuple(d.tolist())) for p, d in tail),
                       dest_wp)  # fmt: skip
                good = passes(wps, speed, params)
                flown += 1
                ok += good
                # one waypoint after the lead-in: the arc's start, one curved leg to the end
                one_leg_no_straight = len(tail) == 1
                if one_leg_no_straight:
                    flown_one += 1
                    ok_one += good
        print(f"{speed:9.1f}  {flown:5d}  {ok:6d}  {ok_one:6d} of {flown_one}")


if __name__ == "__main__":
    main()
