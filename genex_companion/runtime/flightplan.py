"""From a mission and the vehicle's live position to a flight the vehicle can fly (pure).

The flight starts where the vehicle is, not at the file's `start`: it takes off there, speeds up
from hover along the mission's start direction, and hands over to GENEX at the handover point;
the route (the gates) is planned from that point. Then the cruise speed is fitted to the limits:
with t_go = R/V the GENEX path does not depend on the speed and the command scales with V², so
the speed at which the fly-out's peak command equals `guidance_accel_budget_m_s2` is the fastest
speed that never saturates through a gate; one fly-out per planned route gives it, and the last
one, at the speed flown, is the pre-flight check. Policy `fit`
flies at min(mission speed, that speed, max speed); policy `refuse` stops with that number when
the mission's own speed is faster. The checked fly-out, with the speed-up line before it and a
run-out after it, is the reference path the vehicle is held to (core/reference.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core.gates import gate_final_direction
from genex_companion.core.geometry import (
    Obstacle,
    clearance_m,
    heading_pitch_rad,
    wrap_angle_rad,
)
from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint, faded_command
from genex_companion.core.planner import NoRouteError, plan
from genex_companion.core.reference import ReferencePath, build_reference
from genex_companion.core.response import Kinematic
from genex_companion.core.simulator import fly, scaled_speed_m_s
from genex_companion.mission import Mission
from genex_companion.runtime.config import CompanionConfig


class FlightPlanError(ValueError):
    """The mission cannot be flown from here within the limits; the message says why."""


@dataclass(frozen=True)
class FlightPlan:
    """What the daemon flies (math frame: x east, y north, z up).

    dim: 2 or 3 (the mission's). start_position_m: where the speed-up starts (3 components, at
    the takeoff altitude). direction: unit start direction (dim components). handover_position_m:
    where GENEX is planned to take over (dim). waypoints: GMPs then the destination.
    altitude_m: the height a 2D mission is held at (None in 3D). takeoff_altitude_m [m].
    cruise_speed_m_s: flown speed; mission_speed_m_s: the file's; fitted_speed_m_s: where the
    fly-out peak equals the budget (inf: no limit binds). predicted_peak_accel_m_s2: fly-out
    peak of the GENEX+barrier command at the cruise speed. gates: obstacle pairs (1-based).
    obstacles: the obstacles the route was planned against (after keep-out placement): the
    flight's guidance and clearance use these, never a second copy.
    """

    dim: int
    start_position_m: tuple[float, float, float]
    direction: tuple[float, ...]
    handover_position_m: tuple[float, ...]
    waypoints: tuple[Waypoint, ...]
    altitude_m: float | None
    takeoff_altitude_m: float
    cruise_speed_m_s: float
    mission_speed_m_s: float
    fitted_speed_m_s: float
    predicted_peak_accel_m_s2: float
    predicted_min_clearance_m: float
    gates: tuple[tuple[int, int], ...]
    guidance: GuidanceParams
    speed_limited: bool
    reference: ReferencePath
    speedup_time_s: float
    guided_time_s: float
    obstacles: tuple[Obstacle, ...] = ()  # what it was planned against (the flight's one set)


def takeoff_altitude_m(mission: Mission, cfg: CompanionConfig) -> float:
    """2D: the mission's altitude_m. 3D: the start's z, raised to takeoff.min_altitude_m (the
    paper's 3D scenarios start on the ground)."""
    if mission.dim == 2:
        return max(mission.altitude_m, cfg.takeoff.min_altitude_m)
    return max(mission.start.position_m[2], cfg.takeoff.min_altitude_m)


def check_altitudes(mission: Mission, cfg: CompanionConfig) -> None:
    """Every height the mission asks for (2D: altitude_m and the takeoff height; 3D: start,
    gates, destination and the takeoff height) within cfg.altitude's floor and ceiling [m up
    from the local origin]. Raises FlightPlanError `FIELD: expected ..., got ...`."""
    floor_m, ceiling_m = cfg.altitude.floor_m, cfg.altitude.ceiling_m
    heights: list[tuple[str, float]] = []
    if mission.dim == 2:
        heights.append(("altitude_m", mission.altitude_m))
    else:
        heights.append(("start.position_m[2]", mission.start.position_m[2]))
        heights += [(f"route[{k}] (gate middle point z)", g.gmp_m[2])
                    for k, g in enumerate(mission.route or ())]  # fmt: skip
        heights.append(("destination.position_m[2]", mission.destination.position_m[2]))
    heights.append(("the takeoff height (takeoff.min_altitude_m or more)",
                    takeoff_altitude_m(mission, cfg)))  # fmt: skip
    for fld, z in heights:
        if not floor_m <= z <= ceiling_m:
            raise FlightPlanError(
                f"{fld}: expected a height within altitude.floor_m..ceiling_m of {cfg.source} "
                f"({floor_m:g}..{ceiling_m:g} m up from the origin), got {z:g} m"
            )


def handover_distance_m(speed_m_s: float, cfg: CompanionConfig) -> float:
    """Length of the speed-up line from hover to the handover at `speed_m_s` [m].

    reference mode: the ramp to V at control.accelerate_m_s2, then tracking.speedup_settle_s at
    V (the autopilot's speed loop settles). accel mode: to the handover speed, then the blend.
    """
    c = cfg.control
    if cfg.tracking.setpoint_mode == "reference":
        v = speed_m_s
        return v * v / (2.0 * c.accelerate_m_s2) + v * cfg.tracking.speedup_settle_s
    v_h = c.handover_speed_fraction * speed_m_s
    return v_h * v_h / (2.0 * c.accelerate_m_s2) + v_h * c.handover_blend_s


def speedup_time_s(speed_m_s: float, cfg: CompanionConfig) -> float:
    """Planned duration of the speed-up from hover to the handover [s]."""
    c = cfg.control
    if cfg.tracking.setpoint_mode == "reference":
        return speed_m_s / c.accelerate_m_s2 + cfg.tracking.speedup_settle_s
    return c.handover_speed_fraction * speed_m_s / c.accelerate_m_s2 + c.handover_blend_s


# The straight final approach added to a route whose last leg is not straight (longest first)
# [m], and what it needs: its chord from the previous point within APPROACH_CONE_DEG of the
# destination's direction (the planner's entry cone) and at least half its length long. Entered
# 74-90 deg off (paper-2d-two at 2.7 m/s), real PX4 overshot the turn into it by 0.4 m and
# arrived 0.52-0.62 m from the destination: a sharp turn just before it costs more than the
# straight gains.
APPROACH_LENGTHS_M = (10.0, 5.0, 2.5)
APPROACH_CONE_DEG = 60.0
# A last leg already within this of the destination's direction (chord and start) is straight.
STRAIGHT_DEG = 1.0


def _with_final_approach(
    waypoints: tuple[Waypoint, ...],
    start: Sequence[float],
    mission: Mission,
    margin_m: float,
) -> tuple[Waypoint, ...]:
    """The route with a straight final approach: a point `L` before the destination along its
    direction, entered from the previous point within APPROACH_CONE_DEG (docs/planner.md's
    approach point, for fixed routes and for a planned last leg that ends in a curve).

    Real PX4 arrived 3-9 deg off the destination's heading where the path still curved in the
    last metres (paper-3d-eight: 17 deg of turn in the last 3 m): the autopilot's lag and its
    estimator's velocity error are still being corrected at the pass. Unchanged when the last
    leg is already straight or no approach fits (kept clear by `margin_m`).
    """
    dest = mission.destination
    d, u = dest.position_m, dest.direction
    prev_wp = waypoints[-2] if len(waypoints) >= 2 else None
    prev = prev_wp.position_m if prev_wp is not None else tuple(start)
    chord = [b - a for a, b in zip(prev, d, strict=True)]
    n = math.sqrt(sum(c * c for c in chord))
    if n <= 0.0:
        return waypoints
    cos_straight = math.cos(math.radians(STRAIGHT_DEG))
    along = sum(c * x for c, x in zip(chord, u, strict=True)) / n
    start_dir = prev_wp.direction if prev_wp is not None else mission.start.direction
    if along >= cos_straight and sum(a * b for a, b in zip(start_dir, u, strict=True)) >= (
        cos_straight
    ):
        return waypoints  # the last leg is a straight line along the destination's direction
    obstacles = mission.obstacles
    for length in APPROACH_LENGTHS_M:
        a = tuple(x - length * y for x, y in zip(d, u, strict=True))
        leg = [y - x for x, y in zip(prev, a, strict=True)]
        leg_n = math.sqrt(sum(c * c for c in leg))
        if leg_n < 0.5 * length:
            continue
        cos_in = sum(c * x for c, x in zip(leg, u, strict=True)) / leg_n
        if cos_in < math.cos(math.radians(APPROACH_CONE_DEG)):
            continue
        if not (_line_clear(a, d, obstacles, margin_m) and _line_clear(prev, a, obstacles,
                                                                        margin_m)):  # fmt: skip
            continue
        head = list(waypoints[:-1])
        if prev_wp is not None and prev_wp.gate is not None:
            before = waypoints[-3].position_m if len(waypoints) >= 3 else tuple(start)
            direction = gate_final_direction(prev_wp.gate, before, a)
            head[-1] = Waypoint(prev_wp.position_m, direction, prev_wp.gate)
        return (*head, Waypoint(a, tuple(u)), waypoints[-1])
    return waypoints


def _line_clear(a: Sequence[float], b: Sequence[float], obstacles, margin_m: float) -> bool:
    """The straight segment a-b keeps more than margin_m from every obstacle (sampled)."""
    steps = max(2, int(math.dist(a, b) / 0.1) + 1)
    for k in range(steps + 1):
        s = k / steps
        p = tuple(x + s * (y - x) for x, y in zip(a, b, strict=True))
        if clearance_m(p, obstacles) <= margin_m:
            return False
    return True


def _forced_waypoints(mission: Mission, start: Sequence[float]) -> tuple[Waypoint, ...]:
    gates = mission.route or ()
    points = [tuple(start), *(g.gmp_m for g in gates), mission.destination.position_m]
    wps = [
        Waypoint(g.gmp_m, gate_final_direction(g, points[k], points[k + 2]), g)
        for k, g in enumerate(gates)
    ]
    wps.append(Waypoint(mission.destination.position_m, mission.destination.direction))
    return tuple(wps)


def prepare_flight(
    mission: Mission, live_position_m: Sequence[float], cfg: CompanionConfig
) -> FlightPlan:
    """Plan the flight from the vehicle's live horizontal position (math frame, 3 components).

    The route gets a straight final approach where one fits (_with_final_approach); when the
    route with it fails a check that the route without it passes, the flight is planned
    without it. When both fail, the planner is asked once more (with and without the final
    approach) for a route whose peak command the speed fit can fly at the minimum speed
    (`min_turn_radius_m`): the shortest route may turn round its approach point in a hairpin
    that only a crawl fits, while a wider one flies faster.
    Raises FlightPlanError (no route, the speed-up line hits an obstacle, the mission does not
    fit the limits and the policy is `refuse`, or the fitted speed is below speed.min_speed_m_s)
    with the reason of the first two tries.
    """
    try:
        return _prepare_flight(mission, live_position_m, cfg, final_approach=True)
    except FlightPlanError:
        pass
    try:
        return _prepare_flight(mission, live_position_m, cfg, final_approach=False)
    except FlightPlanError as exc:
        first = exc
    # 1.5: the pre-flight check's 2 cm step peaks a little above the planner's 5 cm one
    turn = 1.5 * cfg.speed.min_speed_m_s**2 / cfg.speed.guidance_accel_budget_m_s2
    for final_approach in (True, False):
        try:
            return _prepare_flight(mission, live_position_m, cfg, final_approach=final_approach,
                                   min_turn_radius_m=turn)  # fmt: skip
        except FlightPlanError:
            pass
    raise first


def _prepare_flight(
    mission: Mission, live_position_m: Sequence[float], cfg: CompanionConfig,
    final_approach: bool, min_turn_radius_m: float = 0.0,
) -> FlightPlan:  # fmt: skip
    dim = mission.dim
    check_altitudes(mission, cfg)
    alt = takeoff_altitude_m(mission, cfg)
    p0 = (float(live_position_m[0]), float(live_position_m[1]), alt)
    d = mission.start.direction
    params = dataclasses.replace(
        mission.guidance, accel_limit_m_s2=cfg.vehicle.max_accel_horizontal_m_s2
    )
    budget = cfg.speed.guidance_accel_budget_m_s2
    mission_speed = mission.start.speed_m_s
    speed = min(mission_speed, cfg.vehicle.max_speed_m_s)
    margin = cfg.control.clearance_margin_m
    # Routes are planned and checked unsaturated: the speed fit is what keeps them in the limits.
    unsat = dataclasses.replace(params, accel_limit_m_s2=math.inf)
    fitted = math.inf
    waypoints: tuple[Waypoint, ...] = ()
    handover: tuple[float, ...] = ()
    route_speed = math.inf
    check = None
    for it in range(5):
        # First pass from p0 itself: a speed guess that keeps the speed-up short.
        s = handover_distance_m(speed, cfg) if it else 0.0
        handover = tuple(p + s * u for p, u in zip(p0[:dim], d, strict=False))
        _check_line(p0[:dim], handover, mission, margin)
        try:
            if mission.route is not None:
                waypoints = _forced_waypoints(mission, handover)
            else:
                report = plan(
                    handover,
                    d,
                    mission.destination.position_m,
                    mission.destination.direction,
                    mission.obstacles,
                    unsat,
                    speed_m_s=speed,
                    min_gap_m=mission.vehicle.min_gap_m,
                    clearance_margin_m=margin,
                    slower_ok=True,
                    min_turn_radius_m=min_turn_radius_m,
                )
                waypoints = report.waypoints
                # a route whose end-game the planner could fly exactly only slower
                route_speed = report.flyout_speed_m_s
        except NoRouteError as exc:
            raise FlightPlanError(f"no route from the vehicle's position: {exc}") from None
        if final_approach:
            waypoints = _with_final_approach(waypoints, handover, mission, margin)
        # One fly-out at this speed gives the speed fit: the path does not depend on V and the
        # command scales with V² (speed: in config/companion.yaml), so the peak equals the
        # budget at V sqrt(budget / peak). It is flown at the pre-flight check's 2 cm step, so
        # the flight of the last pass, at the speed flown, is that check.
        check = _fly_check(handover, speed, d, waypoints, mission.obstacles, unsat)
        # a route whose end-game the planner flew exactly only slower is not flown faster
        fitted = min(scaled_speed_m_s(speed, check.peak_accel_m_s2, budget), route_speed)
        if speed <= fitted * FIT_TOLERANCE:
            if it:
                break
            continue  # fits from p0: plan once more from the handover at this speed
        if cfg.speed.policy == "refuse":
            raise FlightPlanError(
                f"the mission's speed {mission_speed:.2f} m/s does not fit the vehicle's limits: "
                f"its peak guidance command would exceed {budget:g} m/s² above "
                f"{fitted:.2f} m/s (speed.policy: refuse; set start.speed_m_s <= {fitted:.2f} "
                f"or speed.policy: fit)"
            )
        # a little below the fit, so that the small departures from the V² scaling (the T
        # floor, the switching thresholds) do not ask for one more pass
        speed = fitted * FIT_AIM
    else:
        # five routes without settling: the last route, flown (and checked) at the new speed,
        # and once more lower if that still does not fit
        for _ in range(2):
            check = _fly_check(handover, speed, d, waypoints, mission.obstacles, unsat)
            fitted = min(scaled_speed_m_s(speed, check.peak_accel_m_s2, budget), route_speed)
            if speed <= fitted * FIT_TOLERANCE:
                break
            speed = fitted * FIT_AIM
        else:
            raise FlightPlanError(
                f"the route's peak guidance command does not settle within {budget:g} m/s² "
                f"(fly-out at {speed:.2f} m/s: {check.peak_accel_m_s2:.2f} m/s²)"
            )
    if cfg.tracking.setpoint_mode == "accel" and cfg.control.terminal_fade_s > 0.0:
        # The controller closes GENEX at the tick rate and fades it over the final leg's last
        # terminal_fade_s: the end-game it flies, not the fly-out's, must land the heading.
        # Slower, the fade covers less of the last turn (the path is the same at any speed).
        limit = END_GAME_SHARE * cfg.control.max_final_heading_error_deg
        for _ in range(END_GAME_SLOWER):
            err = _end_game_error_deg(check, waypoints, mission, params, cfg)
            if err <= limit or speed * END_GAME_STEP < cfg.speed.min_speed_m_s:
                break
            speed *= END_GAME_STEP
            check = _fly_check(handover, speed, d, waypoints, mission.obstacles, unsat)
    if speed < cfg.speed.min_speed_m_s:
        raise FlightPlanError(
            f"the mission fits the vehicle's limits only at {speed:.2f} m/s, below "
            f"speed.min_speed_m_s = {cfg.speed.min_speed_m_s:g} m/s"
        )
    if not check.reached or check.min_clearance_m <= 0.0:
        raise FlightPlanError(
            f"the route from the vehicle's position does not reach the destination clear of the "
            f"obstacles (fly-out: reached={check.reached}, "
            f"min clearance {check.min_clearance_m:.2f} m)"
        )
    if dim == 3:
        low_m, high_m = float(check.position_m[:, 2].min()), float(check.position_m[:, 2].max())
        if low_m < cfg.altitude.floor_m or high_m > cfg.altitude.ceiling_m:
            raise FlightPlanError(
                f"the route from the vehicle's position flies between {low_m:.1f} and "
                f"{high_m:.1f} m up, outside altitude.floor_m..ceiling_m "
                f"({cfg.altitude.floor_m:g}..{cfg.altitude.ceiling_m:g} m)"
            )
    # Arriving with the chosen heading is the point of the mission: a leg whose final direction
    # is far off its line of sight can reach the point pointing the wrong way.
    worst_deg = math.degrees(
        max(abs(check.final_heading_error_rad), abs(check.final_pitch_error_rad))
    )
    if worst_deg > cfg.control.max_final_heading_error_deg:
        raise FlightPlanError(
            f"the route from the vehicle's position arrives {worst_deg:.1f} deg off the "
            f"destination's heading/pitch (control.max_final_heading_error_deg = "
            f"{cfg.control.max_final_heading_error_deg:g}); change the destination heading or "
            f"the start"
        )
    gates = tuple((w.gate.i + 1, w.gate.j + 1) for w in waypoints if w.gate is not None)
    reference = build_reference(
        p0[:dim],
        handover,
        check.position_m,
        check.velocity_m_s,
        check.accel_m_s2,
        check.waypoint_index,
        mission.destination.position_m,
        runout_m=max(1.0, speed * cfg.tracking.runout_s),
    )
    return FlightPlan(
        dim=dim,
        start_position_m=p0,
        direction=tuple(d),
        handover_position_m=handover,
        waypoints=waypoints,
        altitude_m=alt if dim == 2 else None,
        takeoff_altitude_m=alt,
        cruise_speed_m_s=speed,
        mission_speed_m_s=mission_speed,
        fitted_speed_m_s=fitted,
        predicted_peak_accel_m_s2=check.peak_accel_m_s2,
        predicted_min_clearance_m=check.min_clearance_m,
        gates=gates,
        guidance=params,
        speed_limited=speed < mission_speed,
        obstacles=tuple(mission.obstacles),
        reference=reference,
        speedup_time_s=speedup_time_s(speed, cfg),
        guided_time_s=check.flight_time_s,
    )


# The fit is accepted when the fly-out's peak is within 0.5 % of the budget (speed within
# 0.25 % of the fitted one); a new speed aims 1 % below the budget (0.5 % in speed), because
# the route planned from the new handover point peaks a little differently.
FIT_TOLERANCE = 1.0025
FIT_AIM = 0.995


def _fly_check(handover, speed, direction, waypoints, obstacles, unsat):
    """The pre-flight fly-out: the route at `speed` [m/s], unsaturated, at 2 cm steps."""
    return fly(handover, tuple(speed * u for u in direction), waypoints, obstacles, unsat,
               dt_s=0.02 / max(speed, 1.0))  # fmt: skip


# The end-game as flown (accel mode): judged against this share of
# control.max_final_heading_error_deg (the controller's own flight of the whole route ends
# up to 0.28 deg from this check's on the campaign's worst maps), and flown slower by
# END_GAME_STEP at most END_GAME_SLOWER times until it passes.
END_GAME_SHARE = 0.6
END_GAME_STEP = 0.85
END_GAME_SLOWER = 8
# The end-game is flown from this long before the fade starts [s].
END_GAME_LEAD_S = 1.5


def _end_game_error_deg(check, waypoints, mission: Mission, params: GuidanceParams,
                        cfg: CompanionConfig) -> float:  # fmt: skip
    """The arrival error [deg] (the larger of heading and pitch) of the route's end-game flown
    as the controller flies it: from the fly-out's state END_GAME_LEAD_S before the terminal
    fade, GENEX (saturated) closed at tick.rate_hz on the paper's constant-speed vehicle, faded
    over the final leg's last control.terminal_fade_s."""
    dim = mission.dim
    t = check.t_s
    fade_s = cfg.control.terminal_fade_s
    k0 = int(np.searchsorted(t, t[-1] - fade_s - END_GAME_LEAD_S))
    k0 = min(max(k0, 0), len(t) - 1)
    guidance = Guidance(waypoints, mission.obstacles, params)
    guidance.reset(int(check.waypoint_index[k0]))
    pad = (0.0,) if dim == 2 else ()
    vehicle = Kinematic((*check.position_m[k0], *pad), (*check.velocity_m_s[k0], *pad), dim)
    dt = 1.0 / cfg.tick.rate_hz
    now = float(t[k0])
    last = len(waypoints) - 1
    v = tuple(check.velocity_m_s[k0])
    steps = int(4.0 * (t[-1] - now) / dt) + 10  # the leg's time, with room
    for _ in range(steps):
        v = vehicle.velocity_m_s[:dim]
        cmd = guidance.step(now, vehicle.position_m[:dim], v)
        if cmd.complete:
            break
        a, _ = faded_command(cmd, fade_s if guidance.waypoint_index >= last else 0.0)
        vehicle.step(dt, (*a, *pad))
        now += dt
    h, pitch = heading_pitch_rad(v)
    fh, fpitch = heading_pitch_rad(mission.destination.direction)
    err = abs(math.degrees(wrap_angle_rad(h - fh)))
    if dim == 3:
        err = max(err, abs(math.degrees(pitch - fpitch)))
    return err


def _check_line(a: Sequence[float], b: Sequence[float], mission: Mission, margin: float) -> None:
    """The straight speed-up from a to b keeps more than `margin` from every obstacle."""
    for k in range(21):
        s = k / 20.0
        p = tuple(x + s * (y - x) for x, y in zip(a, b, strict=True))
        if clearance_m(p, mission.obstacles) <= margin:
            raise FlightPlanError(
                f"the speed-up from the vehicle's position {_fmt(a)} along the start direction "
                f"to {_fmt(b)} passes within {margin:g} m of an obstacle; move the vehicle or "
                "change start.heading_deg"
            )


def _fmt(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:.1f}" for x in p) + ")"
