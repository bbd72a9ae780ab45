"""Fly a mission offline with the GENEX guidance and the paper's constant-speed model.

Loads and validates MISSION (YAML, see docs/missions.md), picks the gates with the planner
(or uses the mission's `route`), flies it with a fixed-step RK4 and prints a short summary.
Optional outputs: --json (summary), --csv (one row per step), --plot (PNG to compare with the
paper's figures). Outputs are in the mission file's frame.

Exit status: 0 reached the destination without touching an obstacle; 1 flown but failed
(missed, timed out or went inside an obstacle) or an output could not be written; 2 bad
mission (one line on stderr naming the file, the field and what was expected) or no route.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from genex_companion.core.guidance import GuidanceParams, Waypoint, waypoints_through_gates
from genex_companion.core.simulator import Flight, clearance_along, default_t_max_s, fly
from genex_companion.mission import (
    Mission,
    MissionError,
    heading_to_file_frame_rad,
    load_mission,
    vectors_to_file_frame,
)

PROG = "genex-companion simulate"
# The sampled flight is kept in memory (~0.5 kB a step): refuse what would not fit.
MAX_STEPS = 2_000_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mission", metavar="MISSION", help="mission file (YAML)")
    parser.add_argument("--plot", metavar="PNG", help="write a picture of the flight")
    parser.add_argument("--json", metavar="FILE", help="write the summary as JSON")
    parser.add_argument("--csv", metavar="FILE", help="write the sampled flight as CSV")
    parser.add_argument("--no-barrier", action="store_true",
                        help="fly without the barrier term (to compare)")  # fmt: skip
    parser.add_argument("--dt", type=float, metavar="S",
                        help="RK4 step [s] (default: the mission's simulation.dt_s)")  # fmt: skip


def _error(message: str) -> None:
    print(f"{PROG}: error: {message}", file=sys.stderr)


def plan_waypoints(mission: Mission, params: GuidanceParams) -> tuple[tuple[Waypoint, ...], str]:
    """The waypoints to fly and where they came from ("mission route" or "planner").

    Raises the planner's NoRouteError when no route exists."""
    if mission.route is not None:
        wps = waypoints_through_gates(mission.start.position_m, mission.route,
                                      mission.destination.position_m,
                                      mission.destination.direction)  # fmt: skip
        return wps, "mission route"
    from genex_companion.core.planner import plan_route

    wps = plan_route(
        mission.start.position_m, mission.start.direction,
        mission.destination.position_m, mission.destination.direction,
        mission.obstacles, params,
        speed_m_s=mission.start.speed_m_s, min_gap_m=mission.vehicle.min_gap_m,
    )  # fmt: skip
    return tuple(wps), "planner"


def run(args: argparse.Namespace) -> int:
    from genex_companion.core.planner import NoRouteError

    try:
        mission = load_mission(args.mission)
    except MissionError as exc:
        _error(str(exc))
        return 2
    params = mission.guidance
    if args.no_barrier:
        params = dataclasses.replace(params, barrier_enabled=False)
    dt_s = mission.simulation.dt_s if args.dt is None else args.dt
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.1):
        _error(f"--dt: expected a step in (0, 0.1] s, got {args.dt!r}")
        return 2
    try:
        waypoints, route_source = plan_waypoints(mission, params)
    except NoRouteError as exc:
        # name the obstacles only when they are what stops it (not e.g. an unflyable heading)
        report = exc.report
        blocked = report is None or report.wall or any(
            c.hit_obstacle is not None for c in report.candidates
        )
        fld = "obstacles" if blocked else "destination"
        _error(f"{mission.source}: {fld}: expected a flyable way to the destination, "
               f"found {exc}")  # fmt: skip
        return 2
    t_max_s = mission.simulation.t_max_s
    if t_max_s is None:
        t_max_s = default_t_max_s(mission.start.position_m, waypoints, mission.start.speed_m_s)
    if t_max_s / dt_s > MAX_STEPS:
        _error(f"{mission.source}: simulation: expected at most {MAX_STEPS} steps, found "
               f"t_max_s {t_max_s:g} s / dt_s {dt_s:g} s = {t_max_s / dt_s:.3g} "
               "(set simulation.t_max_s or a larger dt_s)")  # fmt: skip
        return 2
    flight = fly(mission.start.position_m, mission.start.velocity_m_s, waypoints,
                 mission.obstacles, params, dt_s=dt_s, t_max_s=mission.simulation.t_max_s,
                 reach_tolerance_m=mission.simulation.reach_tolerance_m)  # fmt: skip
    summary = summarize(mission, flight, params, route_source, dt_s)
    _print_summary(_summary_text(summary))
    try:
        if args.json:
            Path(args.json).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        if args.csv:
            write_csv(args.csv, mission, flight)
        if args.plot:
            from genex_companion.plotting import plot_flight

            label = mission.name + (" (no barrier)" if args.no_barrier else "")
            plot_flight(flight, mission.obstacles, mission.start.position_m, args.plot,
                        title=label, accel_limit_m_s2=params.accel_limit_m_s2)  # fmt: skip
    except OSError as exc:
        _error(f"cannot write output: {exc}")
        return 1
    return 0 if summary["ok"] else 1


def _print_summary(text: str) -> None:
    """Print, surviving a closed pipe (`simulate ... | head`): no traceback for the user."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _num(x: float) -> float | None:
    """JSON-safe number (no Infinity/NaN in JSON): None when not finite."""
    return float(x) if math.isfinite(x) else None


def summarize(
    mission: Mission, flight: Flight, params: GuidanceParams, route_source: str, dt_s: float
) -> dict:
    """The JSON summary (field list: docs/missions.md)."""
    wps = []
    for wp, t in zip(flight.waypoints, flight.reached_at_s, strict=True):
        entry = {
            "position_m": [round(float(x), 6) for x in vectors_to_file_frame(mission,
                                                                             wp.position_m)],
            "reached_at_s": None if t is None else round(float(t), 6),
            "gate": None if wp.gate is None else [wp.gate.i + 1, wp.gate.j + 1],
        }  # fmt: skip
        if wp.gate is not None:
            entry["gap_m"] = round(wp.gate.gap_m, 6)
        d = wp.direction
        entry["heading_deg"] = round(math.degrees(float(
            heading_to_file_frame_rad(mission, math.atan2(d[1], d[0])))), 6)  # fmt: skip
        if mission.dim == 3:
            entry["pitch_deg"] = round(math.degrees(math.atan2(d[2], math.hypot(d[0], d[1]))), 6)
        wps.append(entry)
    closest = None
    if mission.obstacles:
        per = [float(np.min(clearance_along(flight.position_m, [ob]))) for ob in mission.obstacles]
        closest = int(np.argmin(per)) + 1
    ok = bool(flight.reached and flight.min_clearance_m > 0.0)
    out = {
        "mission": mission.name,
        "file": mission.source,
        "frame": mission.frame,
        "dim": mission.dim,
        "ok": ok,
        "reached": bool(flight.reached),
        "complete": bool(flight.complete),
        "flight_time_s": round(flight.flight_time_s, 6),
        "miss_distance_m": round(flight.miss_distance_m, 6),
        "final_heading_error_deg": round(math.degrees(flight.final_heading_error_rad), 6),
    }
    if mission.dim == 3:
        out["final_pitch_error_deg"] = round(math.degrees(flight.final_pitch_error_rad), 6)
    out.update({
        "min_clearance_m": _num(round(flight.min_clearance_m, 6)),
        "closest_obstacle": closest,
        "peak_accel_m_s2": round(flight.peak_accel_m_s2, 6),
        "speed_m_s": mission.start.speed_m_s,
        "route_source": route_source,
        "barrier_enabled": params.barrier_enabled,
        "n": params.n,
        "t_go_mode": params.t_go_mode,
        "accel_limit_m_s2": _num(params.accel_limit_m_s2),
        "dt_s": dt_s,
        "waypoints": wps,
    })  # fmt: skip
    return out


def _summary_text(s: dict) -> str:
    gates = [w["gate"] for w in s["waypoints"] if w["gate"] is not None]
    route = " -> ".join(f"gate {a}-{b}" for a, b in gates) or "direct"
    clr = s["min_clearance_m"]
    lines = [
        f"{s['mission']}: {'OK' if s['ok'] else 'FAILED'}  ({s['dim']}D, {s['speed_m_s']:g} m/s, "
        f"barrier {'on' if s['barrier_enabled'] else 'off'})",
        f"  route ({s['route_source']}): {route} -> destination",
        f"  reached: {s['reached']}  flight time {s['flight_time_s']:.2f} s  "
        f"miss {s['miss_distance_m']:.3f} m",
        f"  final heading error {s['final_heading_error_deg']:.2f} deg"
        + (f", pitch error {s['final_pitch_error_deg']:.2f} deg" if s["dim"] == 3 else ""),
        "  min clearance " + ("n/a (no obstacles)" if clr is None else
                              f"{clr:.3f} m (obstacle {s['closest_obstacle']})"
                              + ("  INSIDE AN OBSTACLE" if clr <= 0 else "")),
        f"  peak |a| {s['peak_accel_m_s2']:.1f} m/s²",
    ]  # fmt: skip
    return "\n".join(lines)


def write_csv(path: str, mission: Mission, flight: Flight) -> None:
    """One row per step: t_s, position, velocity, commanded accel (saturated) and its GENEX and
    barrier parts, the normal components u_h (u in 2D) / u_v, heading/pitch, waypoint index."""
    axes = "xyz"[: mission.dim]
    header = ["t_s", *[f"{a}_m" for a in axes], *[f"v{a}_m_s" for a in axes],
              *[f"a{a}_m_s2" for a in axes], *[f"genex_a{a}_m_s2" for a in axes],
              *[f"barrier_a{a}_m_s2" for a in axes], "u_h_m_s2"]  # fmt: skip
    cols = [flight.t_s[:, None],
            vectors_to_file_frame(mission, flight.position_m),
            vectors_to_file_frame(mission, flight.velocity_m_s),
            vectors_to_file_frame(mission, flight.accel_m_s2),
            vectors_to_file_frame(mission, flight.genex_accel_m_s2),
            vectors_to_file_frame(mission, flight.barrier_accel_m_s2),
            flight.accel_horizontal_m_s2[:, None]]  # fmt: skip
    if mission.dim == 3:
        header.append("u_v_m_s2")
        cols.append(flight.accel_vertical_m_s2[:, None])
    header.append("heading_deg")
    cols.append(np.degrees(heading_to_file_frame_rad(mission, flight.heading_rad))[:, None])
    if mission.dim == 3:
        header.append("pitch_deg")
        cols.append(np.degrees(flight.pitch_rad)[:, None])
    header.append("waypoint_index")
    cols.append(flight.waypoint_index[:, None])
    table = np.hstack(cols)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        n_int = len(header) - 1
        for row in table:
            w.writerow([f"{x:.6g}" if k < n_int else str(int(x)) for k, x in enumerate(row)])
