"""Validate and plan a mission as the daemon would, and say whether it is flyable.

Loads MISSION and the daemon's configuration (--config, default config/companion.yaml),
plans the flight the way `genex-companion run` does when the vehicle stands at the mission's
start (take off there, speed up along the start heading, GENEX from the handover point) and
prints the route: each gate with its obstacle pair, GAP width, GMP and final heading (and
pitch in 3D), then the destination. Then the speed: with t_go = R/V the path does not depend
on the speed and the command scales with V², so it prints the fastest speed at which the
route's peak guidance command fits the configured budget, the speed that would be flown
(speed.policy fit) or the refusal (speed.policy refuse), the predicted peak command and the
predicted clearance. On the vehicle the route is planned again from its live position.

Positions and headings are printed in the mission file's frame (ned: compass headings).
Geodetic fields (`*_lla`, docs/keep-out-zones.md) are placed about the mission's origin_lla on
the WGS84 ellipsoid; --origin places them about another point (required for `origin_lla:
vehicle`) and --projection with an autopilot's own formula, as the daemon will on the vehicle.

Exit status: 0 flyable; 2 bad mission or config, no route, or not flyable within the limits
(one line on stderr naming what to fix).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from genex_companion.geodesy import LocalFrame, parse_lla
from genex_companion.mission import (
    Mission,
    MissionError,
    heading_to_file_frame_rad,
    load_mission,
    vectors_to_file_frame,
)
from genex_companion.runtime.config import CompanionConfig, ConfigError, load_config
from genex_companion.runtime.flightplan import (
    FlightPlan,
    FlightPlanError,
    check_altitudes,
    prepare_flight,
)

PROG = "genex-companion check"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", metavar="MISSION", help="mission file (YAML)")
    parser.add_argument(
        "--config",
        metavar="FILE",
        help="daemon configuration with the vehicle's limits (default: config/companion.yaml)",
    )
    parser.add_argument(
        "--origin",
        metavar="LAT,LON,ALT",
        help="place geodetic fields about this point (e.g. the vehicle's EKF origin)",
    )
    parser.add_argument(
        "--projection",
        choices=("wgs84", "px4", "ardupilot"),
        default="wgs84",
        help="formula for geodetic fields: the ellipsoid, or an autopilot's own (default wgs84)",
    )


def _fmt(point: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in point) + ")"


def _angles(mission: Mission, direction: Sequence[float]) -> str:
    """'heading H°' (+ ', pitch P°' in 3D) of a math-frame unit direction, in the file's frame."""
    heading_rad = math.atan2(direction[1], direction[0])
    heading_deg = math.degrees(heading_to_file_frame_rad(mission, heading_rad)) % 360.0
    text = f"final heading {heading_deg:.2f}°"
    if mission.dim == 3:
        pitch_deg = math.degrees(math.asin(max(-1.0, min(1.0, direction[2]))))
        text += f", pitch {pitch_deg:.2f}°"
    return text


def _file_point(mission: Mission, point_m: Sequence[float]) -> str:
    return _fmt([float(x) for x in vectors_to_file_frame(mission, list(point_m))])


def describe(mission: Mission, cfg: CompanionConfig, plan: FlightPlan) -> list[str]:
    """The report's lines (everything but the verdict)."""
    v = cfg.vehicle
    lines = [
        f"mission  {mission.name} ({mission.source}): {mission.dim}D, frame {mission.frame}, "
        f"{len(mission.obstacles)} obstacle(s)",
        f"limits   {cfg.source}: accel {v.max_accel_horizontal_m_s2:g} m/s² horizontal, "
        f"guidance budget {cfg.speed.guidance_accel_budget_m_s2:g} m/s², max speed "
        f"{v.max_speed_m_s:g} m/s, speed.policy {cfg.speed.policy}",
    ]
    start_xy = mission.start.position_m[: mission.dim]
    where = f"altitude {plan.altitude_m:g} m" if plan.altitude_m is not None else "3D start"
    lines.append(
        f"start    {_file_point(mission, start_xy)} ({where}): take off, speed up along the start "
        f"heading, GENEX from {_file_point(mission, plan.handover_position_m)}"
    )
    source = "mission route" if mission.route is not None else "planner"
    gates = [w for w in plan.waypoints if w.gate is not None]
    lines.append(
        f"route    {source}: {len(gates)} gate(s)"
        if gates
        else f"route    {source}: no gate needed (straight to the destination)"
    )
    for k, wp in enumerate(plan.waypoints, start=1):
        if wp.gate is not None:
            g = wp.gate
            lines.append(
                f"  {k}. gate between obstacles {g.i + 1} and {g.j + 1}: GAP {g.gap_m:.3f} m, "
                f"GMP {_file_point(mission, g.gmp_m)}, {_angles(mission, wp.direction)}"
            )
        else:
            what = "destination" if k == len(plan.waypoints) else "detour point"
            lines.append(
                f"  {k}. {what} {_file_point(mission, wp.position_m)}, "
                f"{_angles(mission, wp.direction)}"
            )
    fitted = (
        "any speed" if math.isinf(plan.fitted_speed_m_s) else f"{plan.fitted_speed_m_s:.2f} m/s"
    )
    lines.append(
        f"speed    mission {plan.mission_speed_m_s:.2f} m/s; the route's guidance command fits "
        f"the budget up to {fitted}"
    )
    lines.append(
        f"predicted peak guidance command {plan.predicted_peak_accel_m_s2:.2f} m/s², "
        f"min clearance {plan.predicted_min_clearance_m:.2f} m at {plan.cruise_speed_m_s:.2f} m/s"
    )
    return lines


def run(args: argparse.Namespace) -> int:
    try:
        frame = None
        if args.origin is not None:
            try:
                frame = LocalFrame(parse_lla(args.origin), args.projection)
            except ValueError as exc:
                raise MissionError(f"--origin {exc}") from None
        elif args.projection != "wgs84":
            raise MissionError("--projection needs --origin (the vehicle's EKF origin)")
        mission = load_mission(args.mission, local_frame=frame)
        cfg = load_config(args.config)
        check_altitudes(mission, cfg)
    except (MissionError, ConfigError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except FlightPlanError as exc:
        print(f"{PROG}: error: {mission.source}: {exc}", file=sys.stderr)
        return 2
    start = mission.start.position_m
    live = (start[0], start[1], start[2] if mission.dim == 3 else 0.0)
    print(f"{PROG}: planning {mission.name} ...", file=sys.stderr, flush=True)
    try:
        plan = prepare_flight(mission, live, cfg)
    except FlightPlanError as exc:
        print(f"{PROG}: not flyable: {mission.source}: {exc}", file=sys.stderr)
        return 2
    for line in describe(mission, cfg, plan):
        print(line)
    if plan.speed_limited:
        print(
            f"flyable: yes, at {plan.cruise_speed_m_s:.2f} m/s (slower than the mission's "
            f"{plan.mission_speed_m_s:.2f} m/s: speed.policy fit)"
        )
    else:
        print(f"flyable: yes, at the mission's {plan.cruise_speed_m_s:.2f} m/s")
    return 0
