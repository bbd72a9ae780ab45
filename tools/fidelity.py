"""Replay the companion side of a real ArduCopter recording against the built-in vehicle.

    python -m tools.fidelity [TLOG]     # prints the fact table: trace value, built-in value
                                        # (no TLOG: then the PX4 recordings, tools.fidelity_px4)

The companion's (link 1) and the GCS's (link 3) messages are fed to an in-memory ArduPilot
`Vehicle` at their recorded times (an injected clock: 226 s of recording replay in seconds).
The same measuring functions then run on the recorded vehicle output and on the built-in
vehicle's output, so each fact is compared like for like. `tests/sitl/test_fidelity.py`
asserts every fact within its tolerance; docs/sitl-fidelity.md is this table with notes.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from genex_companion.mavlink.autopilot import Autopilot
from genex_sitl.config import VehicleConfig
from genex_sitl.tlog import (
    COMPANION_TO_VEHICLE,
    GCS_TO_VEHICLE,
    VEHICLE_TO_COMPANION,
    VEHICLE_TO_GCS,
    Record,
    read_tlog,
)
from genex_sitl.vehicle import Vehicle

# The recording ships with the tests (tests/data/, copied from shared/reference/traces/), so the
# replay runs on any checkout.
DEFAULT_TLOG = Path(__file__).resolve().parents[1] / "tests/data/ardupilot-copter-4.7-guided.tlog"


@dataclass(frozen=True)
class Event:
    t_s: float  # seconds from the start of the recording
    link: int  # trace numbering: 0 vehicle->companion, 2 vehicle->GCS
    msg: object


def _link_of(trace_link: int) -> int:
    return 0 if trace_link == COMPANION_TO_VEHICLE else 1


def replay_config(records: list[Record]) -> tuple[VehicleConfig, float]:
    """A config reproducing the recording's boot timing; returns it and the boot time (s)."""
    t0 = records[0].t_s
    first_hb = next(
        r.t_s for r in records if r.link == VEHICLE_TO_COMPANION and r.msg.get_type() == "HEARTBEAT"
    )
    boot = first_hb - t0 - 1.0  # our ArduPilot flavor sends its first HEARTBEAT 1 s after boot
    gps = next(
        r.t_s - t0
        for r in records
        if r.msg.get_type() == "STATUSTEXT" and "is using GPS" in r.msg.text
    )
    cfg = VehicleConfig()
    ap = replace(
        cfg.ardupilot,
        ekf_ready_s=gps - boot,
        attitude_ready_s=20.0,  # the real STABILIZE became armable ~23 s after launch
        rc_throttle="low",  # the SITL's default RC input: throttle stick low
    )
    # The recording's home (CMAC) and start heading.
    home = next(r.msg for r in records if r.msg.get_type() == "HOME_POSITION")
    cfg = replace(
        cfg,
        ardupilot=ap,
        home=replace(
            cfg.home,
            lat_deg=home.latitude / 1e7,
            lon_deg=home.longitude / 1e7,
            alt_m=home.altitude / 1000.0,
        ),
        heading_deg=353.0,
    )
    return cfg, boot


def replay(records: list[Record], cfg: VehicleConfig | None = None) -> list[Event]:
    """Feed the recording's inputs to a built-in ArduPilot vehicle; return what it sent."""
    t0 = records[0].t_s
    base_cfg, boot = replay_config(records)
    vehicle = Vehicle(Autopilot.ARDUPILOT, cfg or base_cfg, now_s=boot)
    vehicle.add_link(0)
    vehicle.add_link(1)
    out: list[Event] = []

    def collect(outs, now) -> None:
        for o in outs:
            if o.msg is None:
                continue
            links = (0, 1) if o.link is None else (o.link,)
            for link in links:
                if link != o.exclude_link:
                    out.append(
                        Event(now, VEHICLE_TO_COMPANION if link == 0 else VEHICLE_TO_GCS, o.msg)
                    )

    inputs = [r for r in records if r.link in (COMPANION_TO_VEHICLE, GCS_TO_VEHICLE)]
    now = boot
    step = 0.005
    for r in inputs:
        t = r.t_s - t0
        while now + step < t:
            now += step
            collect(vehicle.tick(now), now)
        collect(vehicle.handle(r.msg, t, _link_of(r.link)), t)
    end = records[-1].t_s - t0
    while now + step < end:
        now += step
        collect(vehicle.tick(now), now)
    return out


def _on_links(records: list[Record], links: tuple[int, ...]) -> list[Event]:
    """The records on `links`, timed in seconds from the start of the recording."""
    t0 = records[0].t_s
    return [Event(r.t_s - t0, r.link, r.msg) for r in records if r.link in links]


def trace_events(records: list[Record]) -> list[Event]:
    """What the real vehicle sent (to the companion and to the GCS)."""
    return _on_links(records, (VEHICLE_TO_COMPANION, VEHICLE_TO_GCS))


def trace_inputs(records: list[Record]) -> list[Event]:
    """What the companion and the GCS sent to the real vehicle."""
    return _on_links(records, (COMPANION_TO_VEHICLE, GCS_TO_VEHICLE))


# --------------------------------------------------------------------------- measurements
class Series:
    """LOCAL_POSITION_NED, ATTITUDE and HEARTBEAT of one vehicle as time series."""

    def __init__(self, events: list[Event]) -> None:
        companion = [e for e in events if e.link == VEHICLE_TO_COMPANION]
        self.lpn = [(e.t_s, e.msg) for e in companion if e.msg.get_type() == "LOCAL_POSITION_NED"]
        self.att = [(e.t_s, e.msg) for e in companion if e.msg.get_type() == "ATTITUDE"]
        self.hb = [
            (e.t_s, e.msg)
            for e in companion
            if e.msg.get_type() == "HEARTBEAT"
            and e.msg.get_srcSystem() in (0, 1)
            and e.msg.autopilot == 3
        ]
        self.ess = [(e.t_s, e.msg) for e in companion if e.msg.get_type() == "EXTENDED_SYS_STATE"]
        self.events = events

    def window(self, t_a: float, t_b: float) -> list:
        return [(t, m) for t, m in self.lpn if t_a <= t <= t_b]

    def at(self, t_s: float):
        for t, m in self.lpn:
            if t >= t_s:
                return m
        return self.lpn[-1][1]

    def speed_h(self, t_s: float) -> float:
        m = self.at(t_s)
        return math.hypot(m.vx, m.vy)

    def first_time(self, t_a: float, t_b: float, pred: Callable) -> float:
        for t, m in self.lpn:
            if t_a <= t <= t_b and pred(m):
                return t - t_a
        return math.nan


def lsq_slope(points: list[tuple[float, float]]) -> tuple[float, float]:
    """Least-squares slope and the time where the fitted line crosses 0 (intercept)."""
    n = len(points)
    if n < 2:
        return math.nan, math.nan
    mt = sum(p[0] for p in points) / n
    mv = sum(p[1] for p in points) / n
    sxx = sum((p[0] - mt) ** 2 for p in points)
    sxy = sum((p[0] - mt) * (p[1] - mv) for p in points)
    slope = sxy / sxx if sxx else math.nan
    return slope, mt - mv / slope if slope else math.nan


@dataclass(frozen=True)
class Fact:
    name: str
    trace: float | str
    builtin: float | str
    tolerance: str  # how close is close enough, in words and numbers
    ok: bool


def _segments(inputs: list[Event]) -> dict[str, tuple[float, float]]:
    """Start/end times of the recording's setpoint segments, found by their content."""
    segs: list[list] = []
    for e in inputs:
        m = e.msg
        if m.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
            continue
        key = (
            m.coordinate_frame,
            m.type_mask,
            round(m.vx, 2),
            round(m.vy, 2),
            round(m.afx, 2),
            round(m.afy, 2),
            round(m.yaw, 2),
        )
        if segs and segs[-1][0] == key and e.t_s - segs[-1][2] < 0.6:
            segs[-1][2] = e.t_s
        else:
            segs.append([key, e.t_s, e.t_s])
    found: dict[str, tuple[float, float]] = {}

    def first(name: str, pred: Callable, after: float = 0.0) -> None:
        for key, a, b in segs:
            if a >= after and pred(key):
                found[name] = (a, b)
                return

    first("accel_1p5", lambda k: k[:2] == (1, 3135) and k[4] == 1.5)
    first("accel_20", lambda k: k[:2] == (1, 3135) and k[4] == 20.0)
    first(
        "brake_zero_vel",
        lambda k: k[1] == 3527 and k[2:4] == (0.0, 0.0),
        after=found.get("accel_20", (0, 0))[1],
    )
    first("body_frame", lambda k: k[:2] == (8, 3135))
    first("vel_west", lambda k: k[1] == 3527 and k[3] == -2.0)
    first("vel_north", lambda k: k[1] == 3527 and k[2] == 2.0)
    first("frame6", lambda k: k[0] == 6)
    first("force_set", lambda k: k[1] == 3647)
    first("partial", lambda k: k[1] == 3199)
    first("pos", lambda k: k[1] == 3576)
    first("yaw90", lambda k: k[1] == 2503 and k[6] == 1.57)
    return found


def _cmd_times(
    inputs: list[Event],
    command: int,
    p1: float | None = None,
    p2: float | None = None,
    link: int | None = None,
) -> list[float]:
    return [
        e.t_s
        for e in inputs
        if e.msg.get_type() == "COMMAND_LONG"
        and e.msg.command == command
        and (p1 is None or e.msg.param1 == p1)
        and (p2 is None or e.msg.param2 == p2)
        and (link is None or e.link == link)
    ]


def _acks(inputs: list[Event], events: list[Event]) -> list[tuple[int, int, int]]:
    """(trace link, command, result) answering each command, in order; -1 = no ACK in 0.5 s."""
    acks = [e for e in events if e.msg.get_type() == "COMMAND_ACK"]
    out = []
    for c in inputs:
        if c.msg.get_type() != "COMMAND_LONG":
            continue
        want = VEHICLE_TO_COMPANION if c.link == COMPANION_TO_VEHICLE else VEHICLE_TO_GCS
        hit = next(
            (
                a
                for a in acks
                if a.link == want
                and a.msg.command == c.msg.command
                and c.t_s <= a.t_s <= c.t_s + 0.5
            ),
            None,
        )
        out.append((want, c.msg.command, -1 if hit is None else hit.msg.result))
    return out


def _hb_states(s: Series) -> list[tuple[int, int, int]]:
    seq: list[tuple[int, int, int]] = []
    for _, m in s.hb:
        k = (m.custom_mode, m.base_mode, m.system_status)
        if not seq or seq[-1] != k:
            seq.append(k)
    return seq


def _params(inputs: list[Event], events: list[Event]) -> list[tuple[str, float | None]]:
    vals = [e for e in events if e.msg.get_type() == "PARAM_VALUE" and e.link == 0]
    out = []
    for r in inputs:
        if r.msg.get_type() != "PARAM_REQUEST_READ":
            continue
        hit = next(
            (v for v in vals if v.msg.param_id == r.msg.param_id and r.t_s <= v.t_s <= r.t_s + 0.5),
            None,
        )
        out.append((r.msg.param_id, None if hit is None else round(hit.msg.param_value, 3)))
    return out


def _rate(s: Series, mtype: str, t_a: float, t_b: float) -> float:
    n = sum(1 for e in s.events if e.link == 0 and e.msg.get_type() == mtype and t_a <= e.t_s < t_b)
    return n / (t_b - t_a)


def _measure(s: Series, inputs: list[Event]) -> dict[str, float]:
    seg = _segments(inputs)
    m: dict[str, float] = {}
    # Take-off: NAV_TAKEOFF to 9.5 m, altitude at +5 s, peak climb rate.
    t_to = _cmd_times(inputs, 22)[0]
    m["takeoff_to_9p5m_s"] = s.first_time(t_to, t_to + 30, lambda x: -x.z >= 9.5)
    m["takeoff_alt_at_5s_m"] = -s.at(t_to + 5.0).z
    m["takeoff_alt_at_7s_m"] = -s.at(t_to + 7.0).z
    m["takeoff_peak_climb_m_s"] = max(-x.vz for _, x in s.window(t_to, t_to + 12))
    m["takeoff_liftoff_s"] = s.first_time(t_to, t_to + 10, lambda x: -x.z > 0.1)
    m["takeoff_max_alt_m"] = max(-x.z for _, x in s.window(t_to, t_to + 15))
    # Accel 1.5 m/s^2 north for 4 s.
    a, b = seg["accel_1p5"]
    slope, icpt = lsq_slope([(t - a, x.vx) for t, x in s.window(a + 0.5, b)])
    m["accel_1p5_fit_m_s2"] = slope
    m["accel_1p5_intercept_s"] = icpt
    m["accel_1p5_v_end_m_s"] = s.at(b + 0.05).vx
    m["accel_1p5_dx_m"] = s.at(b + 0.05).x - s.at(a).x
    # GUID_TIMEOUT after that stream.
    peak_t, peak_v = max(((t, x.vx) for t, x in s.window(b, b + 6)), key=lambda p: p[1])
    m["guid_timeout_peak_speed_m_s"] = peak_v
    m["guid_timeout_peak_time_s"] = peak_t - b
    m["guid_timeout_stop_s"] = s.first_time(peak_t, b + 12, lambda x: abs(x.vx) < 0.1) + (
        peak_t - b
    )
    pts = [(t, x.vx) for t, x in s.window(peak_t, b + 12) if 0.2 * peak_v < x.vx < 0.8 * peak_v]
    m["guid_timeout_decel_m_s2"] = -lsq_slope(pts)[0]
    # Saturation: 20 m/s^2 for 2 s.
    a, b = seg["accel_20"]
    m["accel_20_fit_m_s2"] = lsq_slope([(t - a, x.vx) for t, x in s.window(a + 0.5, b)])[0]
    m["accel_20_v_end_m_s"] = s.at(b + 0.05).vx
    pitch = [p.pitch for t, p in s.att if a <= t <= b + 0.05]
    m["accel_20_min_pitch_deg"] = math.degrees(min(pitch))
    # Braking with zero-velocity setpoints right after.
    a, b = seg["brake_zero_vel"]
    v0 = s.speed_h(a)
    m["brake_v0_m_s"] = v0
    m["brake_stop_s"] = s.first_time(a, b, lambda x: math.hypot(x.vx, x.vy) < 0.1)
    # Body frame accel (1, 0, 0) with the nose east: direction of the achieved accel.
    a, b = seg["body_frame"]
    sx = lsq_slope([(t, x.vx) for t, x in s.window(a + 0.5, b)])[0]
    sy = lsq_slope([(t, x.vy) for t, x in s.window(a + 0.5, b)])[0]
    yaw = next(math.degrees(p.yaw) for t, p in s.att if t >= a)
    m["body_accel_dir_minus_heading_deg"] = (
        math.degrees(math.atan2(sy, sx)) - yaw + 180
    ) % 360 - 180
    m["body_accel_mag_m_s2"] = math.hypot(sx, sy)
    # Yaw setpoint 90 deg (mask 2503) from north, and turning to face a westward velocity.
    a, b = seg["yaw90"]
    yaws = [(t - a, math.degrees(p.yaw)) for t, p in s.att if a <= t <= b]
    m["yaw90_to_89deg_s"] = next((t for t, y in yaws if y >= 89.0), math.nan)
    m["yaw90_peak_rate_deg_s"] = max(math.degrees(p.yawspeed) for t, p in s.att if a <= t <= b)
    a, b = seg["vel_west"]
    m["vel_west_turn_to_minus_80deg_s"] = next(
        (t - a for t, p in s.att if a <= t <= b + 3 and -100 < math.degrees(p.yaw) < -80), math.nan
    )
    # Velocity step (2, 0, 0) from hover.
    a, b = seg["vel_north"]
    m["vel_step_at_0p75s_m_s"] = s.at(a + 0.75).vx
    m["vel_step_at_1p95s_m_s"] = s.at(a + 1.95).vx
    m["vel_step_at_3s_m_s"] = s.at(a + 3.0).vx
    # Odd frames and masks: time to a stop, from ~2 m/s.
    for name in ("frame6", "force_set", "partial"):
        a, b = seg[name]
        m[f"{name}_stop_s"] = s.first_time(a, a + 4, lambda x: math.hypot(x.vx, x.vy) < 0.1)
        m[f"{name}_stop_dist_m"] = math.hypot(s.at(a + 3).x - s.at(a).x, s.at(a + 3).y - s.at(a).y)
        m[f"{name}_max_east_m_s"] = max(abs(x.vy) for _, x in s.window(a, a + 2))
    # GCS LOITER while streaming velocity: stop time and altitude lost.
    t_gcs = _cmd_times(inputs, 176, link=GCS_TO_VEHICLE)[0]
    m["gcs_loiter_stop_s"] = s.first_time(t_gcs, t_gcs + 3, lambda x: math.hypot(x.vx, x.vy) < 0.1)
    m["gcs_loiter_alt_drop_m"] = -s.at(t_gcs).z - (-s.at(t_gcs + 2.85).z)
    # Position setpoint climb after GUIDED again.
    a, _ = seg["pos"]
    m["pos_climb_peak_m_s"] = max(-x.vz for _, x in s.window(a, a + 8))
    # Landing.
    t_land = _cmd_times(inputs, 176, p2=9.0)[0]
    m["land_descent_m_s"] = -lsq_slope([(t, -x.z) for t, x in s.window(t_land + 3, t_land + 15)])[0]
    m["land_touchdown_s"] = s.first_time(t_land, t_land + 40, lambda x: -x.z < 0.05)
    disarm = next((t for t, h in s.hb if t > t_land and not h.base_mode & 128), math.nan)
    m["land_disarm_heartbeat_s"] = disarm - t_land
    # Streams.
    t_ekf = s.lpn[0][0]
    m["first_lpn_s"] = t_ekf
    for mtype in (
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "GLOBAL_POSITION_INT",
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "ODOMETRY",
    ):
        m[f"rate_pre_ekf_{mtype}"] = _rate(s, mtype, 4.6, 9.6)
        m[f"rate_hover_{mtype}"] = _rate(s, mtype, t_to + 12, t_to + 17)
    m["timesync_requests"] = sum(
        1 for e in s.events if e.link == 0 and e.msg.get_type() == "TIMESYNC" and e.msg.tc1 == 0
    )
    hbt = [t for t, _ in s.hb if t_to + 12 < t < t_to + 100]
    m["heartbeat_interval_s"] = (hbt[-1] - hbt[0]) / max(1, len(hbt) - 1)
    # Extra HEARTBEAT on a GCS mode change: delay until the companion link shows LOITER.
    m["gcs_mode_heartbeat_delay_s"] = next(
        (t - t_gcs for t, h in s.hb if t >= t_gcs and h.custom_mode == 5), math.nan
    )
    return m


# (name, tolerance description, check(trace, builtin) -> bool)
def _abs(tol: float) -> tuple[str, Callable[[float, float], bool]]:
    return f"± {tol:g}", lambda a, b: abs(a - b) <= tol


def _rel(frac: float) -> tuple[str, Callable[[float, float], bool]]:
    return f"± {frac:.0%}", lambda a, b: abs(a - b) <= frac * abs(a)


TOLERANCES: dict[str, tuple[str, Callable[[float, float], bool]]] = {
    "takeoff_liftoff_s": _abs(0.3),
    "takeoff_to_9p5m_s": _abs(1.0),
    "takeoff_alt_at_5s_m": _abs(1.0),
    "takeoff_alt_at_7s_m": _abs(1.0),
    "takeoff_peak_climb_m_s": _abs(0.2),
    "takeoff_max_alt_m": _abs(0.2),
    "accel_1p5_fit_m_s2": _abs(0.1),
    "accel_1p5_intercept_s": _abs(0.1),
    "accel_1p5_v_end_m_s": _rel(0.05),
    "accel_1p5_dx_m": _rel(0.08),
    "guid_timeout_peak_speed_m_s": _rel(0.1),
    "guid_timeout_peak_time_s": _abs(0.5),
    "guid_timeout_stop_s": _abs(1.0),
    "guid_timeout_decel_m_s2": _abs(0.3),
    "accel_20_fit_m_s2": _abs(0.4),
    "accel_20_v_end_m_s": _rel(0.1),
    "accel_20_min_pitch_deg": _abs(1.0),
    "brake_v0_m_s": _rel(0.1),
    "brake_stop_s": _abs(1.0),
    "body_accel_dir_minus_heading_deg": _abs(5.0),
    "body_accel_mag_m_s2": _abs(0.1),
    "yaw90_to_89deg_s": _abs(0.4),
    "yaw90_peak_rate_deg_s": _abs(5.0),
    "vel_west_turn_to_minus_80deg_s": _abs(1.0),
    "vel_step_at_0p75s_m_s": _abs(0.3),
    "vel_step_at_1p95s_m_s": _abs(0.2),
    "vel_step_at_3s_m_s": _abs(0.1),
    "frame6_stop_s": _abs(0.5),
    "frame6_stop_dist_m": _abs(0.6),
    "frame6_max_east_m_s": _abs(0.1),
    "force_set_stop_s": _abs(0.5),
    "force_set_stop_dist_m": _abs(0.6),
    "force_set_max_east_m_s": _abs(0.1),
    "partial_stop_s": _abs(0.5),
    "partial_stop_dist_m": _abs(0.6),
    "partial_max_east_m_s": _abs(0.1),
    "gcs_loiter_stop_s": _abs(0.5),
    "gcs_loiter_alt_drop_m": _abs(1.5),
    "pos_climb_peak_m_s": _abs(0.4),
    "land_descent_m_s": _abs(0.05),
    "land_touchdown_s": _abs(1.5),
    "land_disarm_heartbeat_s": _abs(1.5),
    "first_lpn_s": _abs(0.5),
    "heartbeat_interval_s": _abs(0.01),
    "timesync_requests": _abs(1),
    "gcs_mode_heartbeat_delay_s": _abs(0.05),
}
for _t in (
    "LOCAL_POSITION_NED",
    "ATTITUDE",
    "GLOBAL_POSITION_INT",
    "SYS_STATUS",
    "EXTENDED_SYS_STATE",
    "ODOMETRY",
):
    TOLERANCES[f"rate_pre_ekf_{_t}"] = _abs(0.25)
    TOLERANCES[f"rate_hover_{_t}"] = _abs(0.25)


def compare(tlog: str | Path = DEFAULT_TLOG) -> list[Fact]:
    """Every fact: trace value, built-in value, tolerance, within tolerance or not."""
    records = read_tlog(tlog)
    inputs = trace_inputs(records)
    real, ours = trace_events(records), replay(records)
    facts: list[Fact] = []
    ra, oa = _acks(inputs, real), _acks(inputs, ours)
    facts.append(
        Fact(
            "ACK (link, command, result) for every command", str(ra), str(oa), "identical", ra == oa
        )
    )
    rh, oh = _hb_states(Series(real)), _hb_states(Series(ours))
    facts.append(
        Fact(
            "HEARTBEAT (custom_mode, base_mode, system_status) sequence",
            str(rh),
            str(oh),
            "identical",
            rh == oh,
        )
    )
    rp, op = _params(inputs, real), _params(inputs, ours)
    # Requests lost to the unrecorded truncated junk frame (a name answered elsewhere in the
    # recording but not this time) are left out: their cause is not in the recording.
    known = {n for n, v in rp if v is not None}
    keep = [i for i, (n, v) in enumerate(rp) if v is not None or n not in known]
    rp, op = [rp[i] for i in keep], [op[i] for i in keep]
    facts.append(
        Fact(
            "PARAM_VALUE per PARAM_REQUEST_READ (None: no reply)",
            str(rp),
            str(op),
            "identical",
            rp == op,
        )
    )
    rm, om = _measure(Series(real), inputs), _measure(Series(ours), inputs)
    for name, (desc, check) in TOLERANCES.items():
        a, b = rm[name], om[name]
        facts.append(Fact(name, round(a, 3), round(b, 3), desc, bool(check(a, b))))
    return facts


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    facts = compare(args[0] if args else DEFAULT_TLOG)
    print("| Fact | Trace | Built-in | Tolerance | OK |")
    print("|---|---|---|---|---|")
    for f in facts:
        print(f"| {f.name} | {f.trace} | {f.builtin} | {f.tolerance} | {'yes' if f.ok else 'NO'} |")
    bad = [f for f in facts if not f.ok]
    print(f"\n{len(facts) - len(bad)}/{len(facts)} facts within tolerance")
    if not args:
        from tools import fidelity_px4

        return max(1 if bad else 0, fidelity_px4.main([]))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
