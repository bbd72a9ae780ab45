"""Waypoint switching of Algorithm 1, with a rule that cannot hang on an overshoot.

The paper loops `while tgo > 0.01`, which never ends if the vehicle passes the waypoint a little
off (t_go = R/V then grows again). We switch to the next waypoint when ANY of:

- "capture":   the range is below `capture_radius_m`;
- "t_go":      the raw time-to-go R/V is below `t_switch_s` (the paper's 0.01 s test);
- "overshoot": inside `switch_radius_m`, the closing speed is <= 0 (closest approach passed);
- "plane":     inside `switch_radius_m`, the vehicle is past the waypoint's plane (the plane
               through the waypoint normal to its final direction; for a gate it contains the
               gate's axis, so this is "flew through the gate").

The last two are limited to `switch_radius_m` so that a waypoint behind the vehicle at the start
of a leg is flown to, not skipped. The rule is memoryless (only the waypoint index is state), so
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
) -> str | None:
    """Why to leave the current waypoint now, or None to keep flying to it.

    range_m: distance to the waypoint [m]; closing_speed_m_s: -dR/dt [m/s];
    t_go_s: raw R/V [s]; past_plane_m: (r - r_wp)·v̂_f [m], >= 0 once past the waypoint's plane.
    """
    if range_m <= capture_radius_m:
        return "capture"
    if t_go_s <= t_switch_s:
        return "t_go"
    if range_m <= switch_radius_m:
        if closing_speed_m_s <= 0.0:
            return "overshoot"
        if past_plane_m >= 0.0:
            return "plane"
    return None
