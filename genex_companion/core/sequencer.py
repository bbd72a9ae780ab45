"""Waypoint switching of Algorithm 1, with a rule that cannot hang on an overshoot.

The paper loops `while tgo > 0.01`, which never ends if the vehicle passes the waypoint a little
off (t_go = R/V then grows again). We switch to the next waypoint when ANY of:

- "capture":   the range is below `capture_radius_m`;
- "t_go":      the raw time-to-go R/V is below `t_switch_s` (the paper's 0.01 s test);
- "overshoot": inside the overshoot radius, the closing speed is <= 0 (closest approach
               passed). That radius is max(switch_radius_m, V²/a_limit): a vehicle that passes
               the waypoint within its tightest turn radius cannot reach it without a full loop,
               and looping back just misses it again (saturated, it orbits the waypoint
               forever). With only switch_radius_m, a miss of more than 2 m never switched;
- "plane":     inside `switch_radius_m`, the vehicle is past the waypoint's plane (the plane
               through the waypoint normal to its final direction; for a gate it contains the
               gate's axis, so this is "flew through the gate").

The last two are limited to a radius so that a waypoint behind the vehicle at the start of a
leg is flown to, not skipped. The rule is memoryless (only the waypoint index is state), so
the daemon can call it at any rate.
"""

from __future__ import annotations

SWITCH_REASONS = ("capture", "t_go", "overshoot", "plane")


def switch_reason(
    range_m: float,
    closing_speed_m_s: float,
    t_go_s: float,
    past_plane_m: float,
    capture_radius_m: float,
    t_switch_s: float,
    switch_radius_m: float,
    overshoot_radius_m: float | None = None,
) -> str | None:
    """Why to leave the current waypoint now, or None to keep flying to it.

    range_m: distance to the waypoint [m]; closing_speed_m_s: -dR/dt [m/s];
    t_go_s: raw R/V [s]; past_plane_m: (r - r_wp)·v̂_f [m], >= 0 once past the waypoint's plane.
    overshoot_radius_m: where a passed closest approach switches [m] (None: switch_radius_m;
    the guidance passes overshoot_radius_m(...)).
    """
    if range_m <= capture_radius_m:
        return "capture"
    if t_go_s <= t_switch_s:
        return "t_go"
    if overshoot_radius_m is None:
        overshoot_radius_m = switch_radius_m
    if range_m <= max(overshoot_radius_m, switch_radius_m) and closing_speed_m_s <= 0.0:
        return "overshoot"
    if range_m <= switch_radius_m and past_plane_m >= 0.0:
        return "plane"
    return None


def overshoot_radius_m(switch_radius_m: float, speed_m_s: float, accel_limit_m_s2: float) -> float:
    """max(switch_radius_m, V²/a_limit) [m]: the tightest turn radius at this speed."""
    return max(switch_radius_m, speed_m_s * speed_m_s / accel_limit_m_s2)
