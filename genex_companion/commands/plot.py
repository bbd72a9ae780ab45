"""Draw a flown flight: the built-in vehicle's ground-truth CSV (--truth) or a .tlog.

The picture is the one `simulate --plot` draws (the map with obstacles, gates and path, the
acceleration and heading against time), here from what the vehicle really did: the part flown
under companion control (armed in OFFBOARD/GUIDED), positions and the achieved acceleration
(differentiated velocity) in the mission's math frame. The gates come from the daemon's
--summary JSON when given, else they are re-planned from where the flown part starts.

Exit status: 0 written; 1 the file holds no controlled flight or the PNG cannot be written;
2 bad mission or unreadable log.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

PROG = "genex-companion plot"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("flight", metavar="FLIGHT", help="truth CSV (genex-sitl --truth) or .tlog")
    parser.add_argument("--mission", required=True, metavar="MISSION", help="the mission flown")
    parser.add_argument("--out", required=True, metavar="PNG", help="picture to write")
    parser.add_argument("--summary", metavar="JSON", help="the daemon's --summary (its route)")
    parser.add_argument("--title", help="picture title (default: the mission name)")


def _error(message: str, code: int = 2) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def route_from_summary(path: str, dim: int):
    """The waypoints the daemon flew, from its summary JSON."""
    from genex_companion.core.guidance import Waypoint
    from genex_companion.files.jsonfile import load_json

    data = load_json(path)
    route = data.get("route") if isinstance(data, dict) else None
    if not route:
        raise ValueError(f"{path}: no route in the summary (the flight never started)")
    return tuple(Waypoint(tuple(w["position_m"][:dim]), tuple(w["direction"][:dim])) for w in route)


def run(args: argparse.Namespace) -> int:
    from genex_companion import flightlog
    from genex_companion.core.planner import NoRouteError, plan_route
    from genex_companion.mission import MissionError, load_mission
    from genex_companion.plotting import plot_flight

    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        return _error(str(exc))
    try:
        log = flightlog.read_flight_log(args.flight)
    except flightlog.FlightLogError as exc:  # the file itself: bad input
        return _error(str(exc), 2)
    try:
        window = flightlog.controlled_window(log)
    except flightlog.FlightLogError as exc:  # a readable log of no controlled flight
        return _error(str(exc), 1)
    dim = mission.dim
    from genex_companion import frames

    start3 = frames.ned_to_enu(log.position_ned_m[window.start])
    if args.summary:
        try:
            waypoints = route_from_summary(args.summary, dim)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            return _error(f"--summary {args.summary}: {exc}")
    else:
        v = frames.ned_to_enu(log.velocity_ned_m_s[window.start])[:dim]
        n = math.hypot(*v)
        direction = tuple(x / n for x in v) if n > 1e-6 else mission.start.direction
        try:
            waypoints = plan_route(
                tuple(start3[:dim]),
                direction,
                mission.destination.position_m,
                mission.destination.direction,
                mission.obstacles,
                mission.guidance,
                speed_m_s=max(n, 1.0),
                min_gap_m=mission.vehicle.min_gap_m,
            )
        except (NoRouteError, ValueError) as exc:
            return _error(f"cannot re-plan the route ({exc}); pass --summary", 1)
    try:
        flight = flightlog.to_flight(log, dim, waypoints, mission.obstacles, window=window)
    except flightlog.FlightLogError as exc:
        return _error(str(exc), 1)
    title = args.title or f"{mission.name} (flown: {Path(args.flight).name})"
    try:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        plot_flight(flight, mission.obstacles, tuple(start3[:dim]), args.out, title=title)
    except OSError as exc:
        return _error(f"--out {args.out}: {exc.strerror or exc}", 1)
    print(
        f"{PROG}: wrote {args.out}: miss {flight.miss_distance_m:.2f} m, min clearance "
        f"{flight.min_clearance_m:.2f} m, {flight.flight_time_s:.1f} s under control"
    )
    return 0
