"""The planner on many random maps like tests/core/test_planner_properties.py's 2D property
(drawn with numpy's seeded generator instead of hypothesis, so that hundreds can be run): how
many are planned and fly as accepted, and why the others are refused.

Run: .venv/bin/python bench/bench_property_maps.py [--maps 300] [--first-seed 0]

Each map: 1-10 obstacles of radius 1-7 m near the line (0, 0) -> (45, 45) (none within 1 m of
the start or the destination), start and destination headings uniform, speed 4-15 m/s,
GuidanceParams() (accel limit 60 m/s²). A planned route is flown with `fly` (its default time
limit) at 0.2 m and 5 cm steps and must arrive clear of every obstacle within 0.5 deg. A refusal
is "walled off" when the enclosure check proves it, "start boxed in" when the planner's
kinematic proof does (planner/boxedin.py: no turn within the acceleration limit keeps the
margin), "start boxed in (classified)" when both tightest-turn circles at the start (radius
V²/accel limit) cut an obstacle grown by the 0.2 m margin but there is no proof, else "open"
(a planner failure); the seeds are listed.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np

from genex_companion.core.geometry import Obstacle, direction_from_angles
from genex_companion.core.guidance import GuidanceParams
from genex_companion.core.planner import NoRouteError, plan
from genex_companion.core.simulator import fly

PARAMS = GuidanceParams()
MARGIN_M = 0.2


def random_map(seed: int):
    """(obstacles, start heading [rad], destination heading [rad], speed [m/s])."""
    rng = np.random.default_rng(seed)
    p0, p1 = np.zeros(2), np.array([45.0, 45.0])
    obstacles = []
    for _ in range(int(rng.integers(1, 11))):
        t, offset, r = rng.uniform(0.1, 0.9), rng.uniform(-12.0, 12.0, 2), rng.uniform(1.0, 7.0)
        c = p0 + t * (p1 - p0) + offset
        if min(np.linalg.norm(c - p0), np.linalg.norm(c - p1)) > r + 1.0:
            obstacles.append(Obstacle(tuple(float(x) for x in c), float(r)))
    heading0, heading1 = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, 2.0 * math.pi)
    return obstacles, heading0, heading1, float(rng.uniform(4.0, 15.0))


def start_boxed_in(obstacles, heading: float, speed: float) -> bool:
    """Both tightest-turn circles at the start (the origin) cut an obstacle grown by the
    margin."""
    radius = speed * speed / PARAMS.accel_limit_m_s2
    left = np.array([-math.sin(heading), math.cos(heading)])
    for side in (1.0, -1.0):
        centre = side * radius * left
        if not any(abs(float(np.linalg.norm(np.asarray(o.center_m) - centre)) - radius)
                   < o.radius_m + MARGIN_M for o in obstacles):  # fmt: skip
            return False
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--maps", type=int, default=300)
    parser.add_argument("--first-seed", type=int, default=0)
    args = parser.parse_args()
    out = {"maps": args.maps, "flown_ok": 0, "flown_bad": [], "walled_off": 0,
           "start_boxed_in": [], "start_boxed_in_classified": [],
           "open_refused": []}  # fmt: skip
    times = []
    for seed in range(args.first_seed, args.first_seed + args.maps):
        obstacles, h0, h1, speed = random_map(seed)
        sdir, ddir = direction_from_angles(2, h0), direction_from_angles(2, h1)
        t0 = time.perf_counter()
        try:
            report = plan((0.0, 0.0), sdir, (45.0, 45.0), ddir, obstacles, PARAMS,
                          speed_m_s=speed)  # fmt: skip
        except NoRouteError as err:
            times.append(time.perf_counter() - t0)
            if err.report is not None and err.report.wall:
                out["walled_off"] += 1
            elif err.report is not None and err.report.boxed_in:
                out["start_boxed_in"].append(seed)
            elif start_boxed_in(obstacles, h0, speed):
                out["start_boxed_in_classified"].append(seed)
            else:
                out["open_refused"].append(seed)
            continue
        times.append(time.perf_counter() - t0)
        good = True
        for step_m in (0.2, 0.05):
            f = fly((0.0, 0.0), tuple(speed * x for x in sdir), report.waypoints, obstacles,
                    PARAMS, step_m / speed)  # fmt: skip
            err_deg = math.degrees(abs(f.final_heading_error_rad))
            good &= bool(f.reached and f.min_clearance_m > 0.0 and err_deg <= 0.5 + 1e-6)
        if good:
            out["flown_ok"] += 1
        else:
            out["flown_bad"].append(seed)
    out["plan_median_ms"] = round(1e3 * statistics.median(times), 1)
    out["plan_max_ms"] = round(1e3 * max(times), 1)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
