"""Turn a QGroundControl .plan's keep-out zones into a mission file.

Each exclusion circle of the plan's geofence becomes an obstacle (`center_lla`, `radius_m`);
the last mission item with a position becomes the destination (its altitude above home becomes
the 2D mission's `altitude_m`; its yaw, or else the bearing of the last leg, the final heading).
The mission is written in geodetic form (`origin_lla`, `*_lla` fields, frame: ned so headings
are compass degrees) and checked by loading it before it is written.

Inclusion circles, polygons (inclusion or exclusion) and complex items (surveys, ...) are not
supported: each is listed on stderr as not imported, never dropped silently (--strict makes
that an error).

Origin: the local frame's origin for the geodetic fields. Default: the plan's planned home.
On the vehicle the daemon always places them about the autopilot's own EKF origin, with the
autopilot's projection (docs/keep-out-zones.md); `--origin vehicle` writes `origin_lla: vehicle`.

Exit status: 0 written; 2 malformed .plan, nothing to import or a mission that would not load
(one line on stderr naming the file and what to fix).
"""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pyproj
import yaml

from genex_companion.geodesy import GeodeticPoint, LocalFrame, parse_lla
from genex_companion.qgc_plan import PlanError, QgcPlan, load_plan

PROG = "genex-companion import-plan"
DEFAULT_SPEED_M_S = 5.0

_WGS84 = pyproj.Geod(ellps="WGS84")


class PlanImportError(ValueError):
    """The plan cannot become a mission; str() is one line saying what to fix."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("plan", metavar="PLAN.plan", help="QGroundControl plan file (JSON)")
    parser.add_argument(
        "-o",
        "--output",
        metavar="MISSION.yaml",
        help="mission file to write (default: standard output)",
    )
    parser.add_argument(
        "--origin",
        metavar="LAT,LON,ALT|vehicle",
        help="origin of the local frame (default: the plan's planned home; "
        "'vehicle': the autopilot's EKF origin, resolved at start-up)",
    )
    parser.add_argument(
        "--start",
        metavar="LAT,LON",
        help="start position for offline checks (default: the planned home)",
    )
    parser.add_argument(
        "--destination",
        metavar="LAT,LON",
        help="destination (default: the plan's last positioned item)",
    )
    parser.add_argument(
        "--heading-deg",
        type=float,
        metavar="DEG",
        help="final compass heading (default: the item's yaw, else the last leg's bearing)",
    )
    parser.add_argument(
        "--altitude-m",
        type=float,
        metavar="M",
        help="flight altitude above the origin (default: the destination item's "
        "altitude above home)",
    )
    parser.add_argument(
        "--speed-m-s",
        type=float,
        metavar="M_S",
        help="start speed for offline checks (default: the plan's hover/cruise "
        f"speed, else {DEFAULT_SPEED_M_S:g})",
    )
    parser.add_argument("--name", help="mission name (default: the plan file's name)")
    parser.add_argument(
        "--strict",
        action="store_true",
        help="fail (exit 2) when any zone or item cannot be imported",
    )


def _bearing_deg(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Compass bearing (deg, 0 = north, clockwise) of the geodesic from a to b (lat, lon)."""
    azimuth, _, _ = _WGS84.inv(a[1], a[0], b[1], b[0])
    return azimuth % 360.0


def _lat_lon(text: str, option: str) -> tuple[float, float]:
    try:
        point = parse_lla(text)
    except ValueError as exc:
        raise PlanImportError(f"{option} {exc}") from None
    return point.lat_deg, point.lon_deg


def not_imported(plan: QgcPlan) -> list[str]:
    """One line per zone or item of the plan that the mission will not contain."""
    lines = []
    for c in plan.circles:
        if c.inclusion:
            lines.append(
                f"{c.field}: inclusion circle (centre {c.center.lat_deg:.7f}, "
                f"{c.center.lon_deg:.7f}, radius {c.radius_m:g} m): keep-in zones are "
                "not supported"
            )
    for p in plan.polygons:
        kind = "inclusion" if p.inclusion else "exclusion"
        lines.append(
            f"{p.field}: {kind} polygon ({len(p.vertices)} vertices): polygons are not "
            "supported (draw exclusion circles instead)"
        )
    for item in plan.complex_items:
        lines.append(f"{item}: complex items are not supported (not used for the destination)")
    return lines


def plan_to_mission(plan: QgcPlan, args: argparse.Namespace) -> dict[str, Any]:
    """The mission mapping (geodetic form) for ``plan``; PlanImportError says what is missing."""
    home = plan.planned_home
    if args.origin is None:
        if home is None:
            raise PlanImportError(
                f"{plan.source}: mission.plannedHomePosition: missing; give "
                "--origin LAT,LON,ALT or --origin vehicle"
            )
        origin: GeodeticPoint | str = home
    elif args.origin.strip().lower() == "vehicle":
        origin = "vehicle"
    else:
        try:
            origin = parse_lla(args.origin)
        except ValueError as exc:
            raise PlanImportError(f"--origin {exc}") from None

    if args.start is not None:
        start = _lat_lon(args.start, "--start")
    elif home is not None:
        start = (home.lat_deg, home.lon_deg)
    elif isinstance(origin, GeodeticPoint):
        start = (origin.lat_deg, origin.lon_deg)
    else:
        raise PlanImportError(
            f"{plan.source}: mission.plannedHomePosition: missing; give --start LAT,LON"
        )

    last = plan.destination
    if args.destination is not None:
        dest = _lat_lon(args.destination, "--destination")
    elif last is not None:
        dest = (last.lat_deg, last.lon_deg)
    else:
        raise PlanImportError(
            f"{plan.source}: mission.items: no item with a position to use as "
            "the destination; give --destination LAT,LON"
        )

    if args.heading_deg is not None:
        heading = args.heading_deg
    elif args.destination is None and last is not None and last.yaw_deg is not None:
        heading = last.yaw_deg
    elif args.destination is None and len(plan.positions) >= 2:
        before = plan.positions[-2]
        heading = _bearing_deg((before.lat_deg, before.lon_deg), dest)
    else:
        heading = _bearing_deg(start, dest)

    if args.altitude_m is not None:
        altitude = args.altitude_m
    else:
        above = None
        if args.destination is None and last is not None:
            above = last.altitude_above_home_m(home.alt_m if home else None)
        if above is None:
            raise PlanImportError(
                f"{plan.source}: the destination's altitude above home is unknown "
                "(no item, or a terrain-relative frame); give --altitude-m"
            )
        altitude = above

    speed = args.speed_m_s or plan.planned_speed_m_s or DEFAULT_SPEED_M_S
    name = args.name or Path(plan.source).stem
    mission: dict[str, Any] = {
        "name": name,
        "frame": "ned",
        "origin_lla": origin
        if origin == "vehicle"
        else [origin.lat_deg, origin.lon_deg, origin.alt_m],
        "altitude_m": round(altitude, 3),
        "start": {
            "position_lla": list(start),
            "speed_m_s": speed,
            "heading_deg": round(_bearing_deg(start, dest), 3),
        },
        "destination": {"position_lla": list(dest), "heading_deg": round(heading % 360.0, 3)},
        "obstacles": [
            {
                "center_lla": [c.center.lat_deg, c.center.lon_deg],
                "radius_m": c.radius_m,
                "name": c.field,
            }
            for c in plan.exclusion_circles
        ],
    }
    return mission


def mission_yaml(mission: dict[str, Any], plan: QgcPlan, skipped: list[str]) -> str:
    """Readable YAML with a header saying where it came from and what was left out."""
    stamp = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    header = [
        f"# Imported from {Path(plan.source).name} by genex-companion import-plan, {stamp}.",
        "# Geodetic fields (*_lla) are placed about origin_lla offline, and about the vehicle's",
        "# EKF origin with the autopilot's projection on the vehicle (docs/keep-out-zones.md).",
    ]
    header += [f"# NOT IMPORTED: {line}" for line in skipped]
    body = []
    for key, value in mission.items():
        if key == "obstacles":
            body.append("obstacles:" + (" []" if not value else ""))
            body += [f"  - {_flow(ob)}" for ob in value]
        else:
            body.append(f"{key}: {_flow(value)}")
    return "\n".join(header + body) + "\n"


def _flow(value: Any) -> str:
    """One value as YAML on one line (collections in flow style)."""
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=1000)
    return text.removesuffix("\n...\n").strip()


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    try:
        plan = load_plan(args.plan)
        mission = plan_to_mission(plan, args)
    except (PlanError, PlanImportError) as exc:
        return _error(str(exc))
    skipped = not_imported(plan)
    for line in skipped:
        print(f"{PROG}: not imported: {line}", file=sys.stderr)
    if plan.rally_points:
        print(
            f"{PROG}: ignored: {plan.rally_points} rally point(s) (not keep-out zones)",
            file=sys.stderr,
        )
    if skipped and args.strict:
        return _error(
            f"{args.plan}: {len(skipped)} zone(s)/item(s) cannot be imported "
            "(listed above); remove them or drop --strict"
        )

    text = mission_yaml(mission, plan, skipped)
    check_error = _check_loads(text, args, plan)
    if check_error:
        return _error(check_error)
    if args.output:
        try:
            Path(args.output).write_text(text, encoding="utf-8")
        except OSError as exc:
            return _error(f"{args.output}: cannot write ({exc.strerror or exc})")
    else:
        sys.stdout.write(text)
    where = args.output or "standard output"
    dest = mission["destination"]["position_lla"]
    print(
        f"{PROG}: {len(mission['obstacles'])} exclusion circle(s) and the destination "
        f"({dest[0]:.7f}, {dest[1]:.7f}) written to {where}",
        file=sys.stderr,
    )
    return 0


def _check_loads(text: str, args: argparse.Namespace, plan: QgcPlan) -> str | None:
    """Load the mission as the tools will; None if fine, else the one-line reason.

    An `origin_lla: vehicle` mission is checked about the planned home (the usual EKF origin).
    """
    from genex_companion.mission import MissionError, parse_mission_text

    source = args.output or f"{Path(args.plan).stem}.yaml"
    vehicle_origin = bool(args.origin) and args.origin.strip().lower() == "vehicle"
    if vehicle_origin and plan.planned_home is None:
        print(
            f"{PROG}: note: not checked offline (origin: vehicle and no planned home)",
            file=sys.stderr,
        )
        return None
    frame = LocalFrame(plan.planned_home, "wgs84") if vehicle_origin else None
    try:
        parse_mission_text(text, source, local_frame=frame)
    except MissionError as exc:
        return f"the imported mission would not load: {exc}"
    return None
