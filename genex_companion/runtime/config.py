"""The daemon's configuration: `config/companion.yaml`, validated once into frozen dataclasses.

Every tunable of the runtime lives here with its unit in its name; the YAML file documents each
one. A bad file gives one ConfigError naming the file, the field and what was expected.
Sections: connection, engage, tick, telemetry, vehicle, speed, control, takeoff, brake, keepout,
altitude, planning, tracking, monitor. Values that would switch a safety check off (a telemetry
staleness of hours, jump limits of kilometres, ...) are bounded (_SAFETY_BOUNDS; the table is in
docs/daemon.md).
The file is read by genex_companion.files (YAML 1.2, size and nesting bounded).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from genex_companion.core.monitor import MonitorLimits
from genex_companion.files.errors import FileError
from genex_companion.files.fields import Fields
from genex_companion.files.yaml12 import load_yaml
from genex_companion.mavlink.transport import AllowList, LinkUrlError

DEFAULT_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "companion.yaml"
ENGAGE_MODES = ("auto", "operator")
SPEED_POLICIES = ("fit", "refuse")
OBSTACLES_FROM = ("mission", "fence", "both")
SETPOINT_MODES = ("reference", "accel")
TICK_TIMERS = ("timerfd", "sleep")
TICK_RECEIVE = ("tick", "arrival")


class ConfigError(FileError):
    """A configuration that cannot be used; str() names the file, the field and the expectation."""


@dataclass(frozen=True)
class ConnectionConfig:
    """MAVLink link and identities.

    url: pymavlink-style URL (udpin:127.0.0.1:14540, tcp:127.0.0.1:5760, serial:/dev/ttyACM0).
    system_id / component_id: our own ids (191 = MAV_COMP_ID_ONBOARD_COMPUTER... range).
    target_system_id / target_component_id: the autopilot we fly; telemetry from anyone else is
    rejected and counted. target_system_id: auto flies the first PX4/ArduPilot autopilot heard
    (with target_component_id).
    heartbeat_period_s: our HEARTBEAT period. link_timeout_s: no autopilot HEARTBEAT for this
    long = link lost. reconnect_period_s: wait between reconnection attempts.
    signing_key_hex: 64 hex digits (32 bytes) to sign MAVLink 2 traffic, or null.
    allow_from: addresses or networks (`127.0.0.1`, `10.0.0.0/24`) a listening URL accepts
    datagrams from; empty: any (the autopilot is still told apart by its HEARTBEAT).
    setpoint_loss_timeout_s: null (leave it) or a time to set the autopilot's setpoint-loss
    timeout to at start-up (ArduPilot GUID_TIMEOUT, PX4 COM_OF_LOSS_T).
    """

    url: str = "udpin:127.0.0.1:14540"
    system_id: int = 1
    component_id: int = 191
    target_system_id: int | str = 1
    target_component_id: int = 1
    heartbeat_period_s: float = 1.0
    link_timeout_s: float = 3.0
    reconnect_period_s: float = 1.0
    signing_key_hex: str | None = None
    allow_from: tuple[str, ...] = ()
    setpoint_loss_timeout_s: float | None = None

    @property
    def signing_key(self) -> bytes | None:
        return bytes.fromhex(self.signing_key_hex) if self.signing_key_hex else None


@dataclass(frozen=True)
class EngageConfig:
    """mode: auto (arm, take off, switch mode, fly: SITL/CI) or operator (wait for the pilot).
    prestream_s: PX4 setpoint stream before OFFBOARD is asked for (PX4 needs > 1 s at > 2 Hz).
    timeout_s: give up an auto engagement (arming refused, no ack) after this long.
    command_timeout_s / command_retries: wait for a COMMAND_ACK, resend this many times.
    arm_retry_period_s: resend a refused arm (pre-arm checks still failing) this often.
    """

    mode: str = "operator"
    prestream_s: float = 1.5
    timeout_s: float = 60.0
    command_timeout_s: float = 1.0
    command_retries: int = 3
    arm_retry_period_s: float = 2.0


@dataclass(frozen=True)
class TickConfig:
    """rate_hz: the fixed guidance tick (50 default, 200 sustainable). timer: timerfd (default;
    Linux: a timerfd armed for each deadline wakes the event loop on the kernel's
    high-resolution timer and the tick runs in that callback; falls back to sleep where there
    is none) or sleep (portable: the two sleeps below); docs/benchmarks.md#daemon compares them.
    precise_sleep_s (sleep): asyncio timers have 1 ms granularity, so the tick's asyncio sleep
    ends this much before the deadline and one high-resolution OS sleep covers the rest (no
    busy-wait); 0 disables. max_sleep_s (sleep): the asyncio part of the wait is cut into
    sleeps of at most this (each piece is a wake-up: CPU; 1.0 = one per tick).
    receive: arrival (default: each datagram wakes the process and is handled at once; TCP
    always) or tick (UDP and serial: the link is read at each tick, every message queued
    since the previous one handled in arrival order, then the tick: one wake-up per tick,
    about 9 % less CPU, but a sample waits up to a tick: p99 telemetry-to-setpoint latency
    19.5 ms against the 2 ms target; docs/benchmarks.md).
    status_period_s: periodic status log."""

    rate_hz: float = 50.0
    timer: str = "timerfd"
    receive: str = "arrival"
    precise_sleep_s: float = 0.002
    max_sleep_s: float = 1.0
    status_period_s: float = 1.0

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class TelemetryConfig:
    """rate_hz: LOCAL_POSITION_NED / ATTITUDE rate asked for with SET_MESSAGE_INTERVAL (0 = the
    tick rate). stale_s: a state older than this counts as absent. max_position_jump_m /
    max_velocity_jump_m_s: allowed deviation of a sample from the prediction of the previous one
    (beyond what max_accel_m_s2 explains), judged on the arrival time. max_accel_m_s2: bound on
    real acceleration. trust_samples: after link-up, this many consecutive samples must agree
    (within the jump bounds) before the first is trusted. area_margin_m: samples further than
    this outside the mission's box (start, destination, obstacles) are rejected. trust_timeout_s:
    samples arriving but none trusted for this long ends the run (exit 1)."""

    rate_hz: float = 0.0
    stale_s: float = 0.5
    max_position_jump_m: float = 1.0
    max_velocity_jump_m_s: float = 1.5
    max_accel_m_s2: float = 12.0
    trust_samples: int = 3
    area_margin_m: float = 100.0
    trust_timeout_s: float = 10.0


@dataclass(frozen=True)
class VehicleLimits:
    """The vehicle's real limits (a multirotor: ~4 m/s² horizontally at a 30° lean, see the
    ArduCopter trace). Commands are saturated to max_accel_horizontal_m_s2 /
    max_accel_vertical_m_s2; max_speed_m_s caps the cruise speed."""

    max_accel_horizontal_m_s2: float = 4.0
    max_accel_vertical_m_s2: float = 2.5
    max_speed_m_s: float = 10.0


@dataclass(frozen=True)
class SpeedConfig:
    """policy: fit (fly at the speed where the mission fits the limits, logged) or refuse (exit 2
    with that number when the mission's own speed does not fit). guidance_accel_budget_m_s2:
    peak GENEX+barrier command allowed by the fit (the rest of the limit is left to speed hold,
    altitude hold and the switching spikes). min_speed_m_s: refuse below this cruise speed."""

    policy: str = "fit"
    guidance_accel_budget_m_s2: float = 2.0
    min_speed_m_s: float = 0.5


@dataclass(frozen=True)
class ControlConfig:
    """Per-tick terms added to the GENEX normal command.

    speed_hold_gain_1_s: tangential a = k (V_cruise - |v|). altitude_kp_1_s2 / altitude_kd_1_s:
    2D altitude hold a_z = kp (h - z) - kd v_z. accelerate_m_s2: the speed-up from hover.
    cross_track_kp_1_s2 / cross_track_kd_1_s: keep the speed-up on its line.
    handover_speed_fraction: GENEX starts blending in at this fraction of cruise speed.
    handover_blend_s: the blend from the speed-up command to GENEX (no jump in the command).
    clearance_margin_m: route and speed-up line keep this from every obstacle surface.
    reach_tolerance_m: the destination counts as reached when passed at most this far away
    (docs/daemon.md derives it from the multirotor's dynamics).
    terminal_fade_s: the GENEX normal command fades to zero over the last this-many seconds of
    time-to-go to the destination (its 1/t_go² gain would turn telemetry noise into saturation).
    max_final_heading_error_deg: the pre-flight fly-out must arrive within this of the
    destination's heading (and pitch), or the mission is refused before arming.
    """

    speed_hold_gain_1_s: float = 1.0
    altitude_kp_1_s2: float = 1.0
    altitude_kd_1_s: float = 1.6
    accelerate_m_s2: float = 1.5
    cross_track_kp_1_s2: float = 1.0
    cross_track_kd_1_s: float = 1.6
    handover_speed_fraction: float = 0.9
    handover_blend_s: float = 0.5
    clearance_margin_m: float = 0.2
    reach_tolerance_m: float = 1.0
    terminal_fade_s: float = 0.5
    max_final_heading_error_deg: float = 0.5


@dataclass(frozen=True)
class TakeoffConfig:
    """min_altitude_m: 3D missions start from the ground in the paper; the vehicle takes off to
    max(start z, this). climb_speed_m_s: PX4 climbs with velocity setpoints at this rate.
    altitude_tolerance_m: airborne when within this of the target. timeout_s: give up."""

    min_altitude_m: float = 3.0
    climb_speed_m_s: float = 1.5
    altitude_tolerance_m: float = 0.3
    timeout_s: float = 40.0


@dataclass(frozen=True)
class BrakeConfig:
    """At the destination: velocity-zero setpoints until slower than stop_speed_m_s for settle_s
    (or timeout_s), then the flavor's hold mode and the stream stops. The same bounds end the
    stop along the path after a clearance trip in reference mode (runtime/control.py)."""

    stop_speed_m_s: float = 0.2
    settle_s: float = 0.5
    timeout_s: float = 10.0


@dataclass(frozen=True)
class KeepoutConfig:
    """Where the obstacles come from (docs/keep-out-zones.md; runtime/keepout.py).

    obstacles_from: mission (the mission file's), fence (the exclusion circles of the
    autopilot's fence, downloaded at start-up), or both. origin_timeout_s: wait this long for
    the vehicle's GPS_GLOBAL_ORIGIN / HOME_POSITION (needed for the fence and for geodetic
    missions). fence_timeout_s / fence_retries: a fence request is sent again after this long
    without an answer, at most this many times."""

    obstacles_from: str = "mission"
    origin_timeout_s: float = 15.0
    fence_timeout_s: float = 1.5
    fence_retries: int = 5


@dataclass(frozen=True)
class PlanningConfig:
    """timeout_s: the keep-out set-up and the route planning from the live state together end
    (cancelled, exit 1) when they take longer than this."""

    timeout_s: float = 30.0


@dataclass(frozen=True)
class AltitudeConfig:
    """The heights the vehicle may be sent to, metres up from the local origin (the EKF origin;
    the mission's z and a 2D mission's altitude_m are measured from it). floor_m: nothing is
    planned below it (a destination underground is refused); ceiling_m: nor above it (120 m is
    the usual limit for small drones). Checked by `check` and `run` before anything flies."""

    floor_m: float = 0.0
    ceiling_m: float = 120.0


@dataclass(frozen=True)
class TrackingConfig:
    """How the planned path is flown (docs/guidance.md#setpoints).

    setpoint_mode: reference (position + velocity + acceleration setpoints along the planned
    path: the autopilot's loops close the tracking, GENEX's acceleration is the feed-forward)
    or accel (acceleration-only setpoints, GENEX closed on the measured state: the paper's
    loop; needs an autopilot that delivers the acceleration it is asked for).
    speedup_settle_s: reference mode: the speed-up line is V²/(2 accelerate) + V · this long.
    speed_lead_m_s: the reference speed never runs more than this ahead of the vehicle's.
    speed_kp_1_s: the daemon's speed loop along the path (acceleration per m/s of error); the
    velocity setpoint carries the measured speed, so the autopilot's own loop does not act along
    the path.
    drag_estimate_gain_1_s2 / max_drag_estimate_1_s: the drag the autopilot does not cancel
    (PX4 + SIH: ~1 m/s² per m/s) is learned from the speed error, d(k v_ref)/dt ≈ gain
    (v_ref - v), and k v_ref fed forward along the path's tangent; k is kept in [0, max].
    feedforward_lead_s / velocity_lead_s: the curvature / the velocity direction are taken this
    far ahead on the path (the autopilot's response lags; too much lead pulls the vehicle inside
    every steady turn).
    cross_track_kp_1_s2 / cross_track_ki_1_s3 / cross_track_kd_1_s: a PI(D) on the cross-track
    error added to the feed-forward, in the path's normal plane (the integral turns with the
    path, at most cross_track_max_int_m_s2). No D by default: the autopilot's velocity loop
    damps, and PX4 SIH's reported velocity is rotated by up to 8° from its track.
    min_handover_speed_fraction: at the end of the speed-up line the vehicle must be this fast
    (fraction of the cruise speed), or it holds: it cannot reach the cruise speed.
    runout_s: the path goes on this long past the destination along its final direction.
    velocity_bias_tau_s / max_velocity_bias_m_s: the reported velocity minus the velocity of the
    track the reported positions draw (PX4 SIH: up to 10° of rotation), low-passed with this
    time constant (0: off) and bounded; the controller uses the corrected velocity.
    velocity_bias_window_s: both velocities are means over windows of at least this.
    terminal_s: the final stretch, the last terminal_s × the cruise speed of the path before
    the destination (0: none), where the arrival is judged on the track the reported positions
    draw. PX4 SIH's reported velocity wanders 0.1-0.9 m/s from that track and PX4's velocity
    loop flies it (real tlogs: the arrival 2.5-4.5° off). terminal_mode own: across the path
    the position and velocity setpoints are the vehicle's own (the autopilot's loops add
    nothing there) and the acceleration is -(cross_track_kp_1_s2 + terminal_own_kp_1_s2) ×
    offset - terminal_own_kd_1_s × the track's velocity across; bias: the autopilot's loops
    stay, the velocity setpoint carries the bias of now across the path and terminal_kd_1_s ×
    the track's velocity across is subtracted. The bias of now: the mean reported velocity
    minus the positions' least-squares slope over the last terminal_velocity_window_s; the
    track's velocity: the reported one minus it. The cross-track integral fades there with
    terminal_integral_tau_s. 3D: the horizontal normal only unless terminal_vertical (on
    the vertical both left real PX4 SIH's pitch 2.1-4.9° off).
    """

    setpoint_mode: str = "reference"
    speedup_settle_s: float = 1.0
    speed_lead_m_s: float = 1.0
    speed_kp_1_s: float = 1.0
    drag_estimate_gain_1_s2: float = 2.0
    max_drag_estimate_1_s: float = 2.0
    feedforward_lead_s: float = 0.15
    velocity_lead_s: float = 0.07
    cross_track_kp_1_s2: float = 1.0
    cross_track_ki_1_s3: float = 0.5
    cross_track_kd_1_s: float = 0.0
    cross_track_max_int_m_s2: float = 1.5
    min_handover_speed_fraction: float = 0.5
    runout_s: float = 1.0
    velocity_bias_tau_s: float = 1.0
    velocity_bias_window_s: float = 0.4
    max_velocity_bias_m_s: float = 1.0
    terminal_s: float = 4.0
    terminal_velocity_window_s: float = 0.25
    terminal_kd_1_s: float = 0.8
    terminal_integral_tau_s: float = 1.0
    terminal_vertical: bool = False
    terminal_mode: str = "own"
    terminal_own_kp_1_s2: float = 1.5
    terminal_own_kd_1_s: float = 2.5


@dataclass(frozen=True)
class MonitorConfig(MonitorLimits):
    """Bounds of every phase and of the flight (core/monitor.py; docs/safety.md).

    The flight monitor's own bounds are MonitorLimits' fields (core/monitor.py), inherited
    here so the core takes this section as it is: max_path_distance_m, min_clearance_m,
    min_predicted_clearance_m, horizon_s, accel_window_s and tracking_confirm_s (the daemon
    confirms a path bound for 1.5 s: a disarm or a take-over shows in the next 1 Hz HEARTBEAT
    and is the better reason). The route is planned with control.clearance_margin_m, larger
    than min_clearance_m. The phases' bounds, read by runtime/control.py:
    phase_time_factor / phase_time_margin_s: a phase may last factor × its planned time +
    margin. phase_distance_margin_m: the speed-up may run this far past its planned length,
    the GENEX phase this far past the destination. takeoff_max_drift_m: horizontal drift
    allowed while climbing; takeoff_max_overshoot_m: above the take-off altitude.
    max_arrival_heading_error_deg: a flight whose track (the displacement over the
    arrival_window_s before the pass) arrives further than this off the destination's heading
    (or pitch, 3D) is not "complete" and exits 1 (core/arrival.py). arrival_max_se_deg: that
    direction is a least-squares fit of the positions over the shortest span around the pass
    whose standard error is within this (noisy telemetry takes a longer span).
    """

    tracking_confirm_s: float = 1.5
    phase_time_factor: float = 2.0
    phase_time_margin_s: float = 10.0
    phase_distance_margin_m: float = 2.0
    takeoff_max_drift_m: float = 2.0
    takeoff_max_overshoot_m: float = 1.5
    max_arrival_heading_error_deg: float = 2.0
    arrival_window_s: float = 0.5
    arrival_max_se_deg: float = 0.35


@dataclass(frozen=True)
class CompanionConfig:
    connection: ConnectionConfig = field(default_factory=ConnectionConfig)
    engage: EngageConfig = field(default_factory=EngageConfig)
    tick: TickConfig = field(default_factory=TickConfig)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    vehicle: VehicleLimits = field(default_factory=VehicleLimits)
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    takeoff: TakeoffConfig = field(default_factory=TakeoffConfig)
    brake: BrakeConfig = field(default_factory=BrakeConfig)
    keepout: KeepoutConfig = field(default_factory=KeepoutConfig)
    altitude: AltitudeConfig = field(default_factory=AltitudeConfig)
    planning: PlanningConfig = field(default_factory=PlanningConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    monitor: MonitorConfig = field(default_factory=MonitorConfig)
    source: str = field(default="<defaults>", compare=False)

    def with_overrides(
        self, *, url: str | None = None, engage: str | None = None, rate_hz: float | None = None
    ) -> CompanionConfig:
        """The command line's --connect / --engage / --rate-hz applied on top of the file."""
        cfg = self
        if url is not None:
            cfg = replace(cfg, connection=replace(cfg.connection, url=url))
        if engage is not None:
            if engage not in ENGAGE_MODES:
                raise ConfigError(f"--engage: expected one of {', '.join(ENGAGE_MODES)}")
            cfg = replace(cfg, engage=replace(cfg.engage, mode=engage))
        if rate_hz is not None:
            if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
                raise ConfigError("--rate-hz: expected a rate between 1 and 1000 Hz")
            cfg = replace(cfg, tick=replace(cfg.tick, rate_hz=rate_hz))
        return cfg


_SECTIONS: dict[str, type] = {
    "connection": ConnectionConfig,
    "engage": EngageConfig,
    "tick": TickConfig,
    "telemetry": TelemetryConfig,
    "vehicle": VehicleLimits,
    "speed": SpeedConfig,
    "control": ControlConfig,
    "takeoff": TakeoffConfig,
    "brake": BrakeConfig,
    "keepout": KeepoutConfig,
    "altitude": AltitudeConfig,
    "planning": PlanningConfig,
    "tracking": TrackingConfig,
    "monitor": MonitorConfig,
}

# (section.field) -> (test, what was expected). Numbers are also checked finite.
_POSITIVE = "a number > 0"
_NONNEG = "a number >= 0"
_RULES: dict[str, tuple[Any, str]] = {
    "connection.system_id": (lambda v: 1 <= v <= 255, "an integer 1-255"),
    "connection.component_id": (lambda v: 1 <= v <= 255, "an integer 1-255"),
    "connection.target_system_id": (
        lambda v: v == "auto" or (isinstance(v, int) and 1 <= v <= 255),
        "an integer 1-255 or auto",
    ),
    "connection.setpoint_loss_timeout_s": (
        lambda v: v is None or 0.1 <= v <= 60.0,
        "null or a time between 0.1 and 60 s",
    ),
    "connection.target_component_id": (lambda v: 1 <= v <= 255, "an integer 1-255"),
    "engage.mode": (lambda v: v in ENGAGE_MODES, f"one of {', '.join(ENGAGE_MODES)}"),
    "engage.command_retries": (lambda v: v >= 0, "an integer >= 0"),
    "tick.rate_hz": (lambda v: 1.0 <= v <= 1000.0, "a rate between 1 and 1000 Hz"),
    "tick.timer": (lambda v: v in TICK_TIMERS, f"one of {', '.join(TICK_TIMERS)}"),
    "tick.receive": (lambda v: v in TICK_RECEIVE, f"one of {', '.join(TICK_RECEIVE)}"),
    "tick.precise_sleep_s": (lambda v: 0.0 <= v <= 0.005, "a number between 0 and 0.005"),
    "tick.max_sleep_s": (lambda v: 0.001 <= v <= 1.0, "a number between 0.001 and 1"),
    "telemetry.rate_hz": (lambda v: 0.0 <= v <= 1000.0, "a rate between 0 and 1000 Hz"),
    "speed.policy": (lambda v: v in SPEED_POLICIES, f"one of {', '.join(SPEED_POLICIES)}"),
    "control.handover_speed_fraction": (lambda v: 0.3 <= v <= 1.0, "a fraction in [0.3, 1]"),
    "control.clearance_margin_m": (lambda v: v >= 0.0, _NONNEG),
    "control.handover_blend_s": (lambda v: v >= 0.0, _NONNEG),
    "control.terminal_fade_s": (lambda v: 0.0 <= v <= 5.0, "a number between 0 and 5"),
    "control.max_final_heading_error_deg": (
        lambda v: 0.0 < v <= 180.0,
        "an angle in (0, 180] degrees",
    ),
    "takeoff.min_altitude_m": (lambda v: v >= 1.0, "a height >= 1 m"),
    "keepout.obstacles_from": (
        lambda v: v in OBSTACLES_FROM,
        f"one of {', '.join(OBSTACLES_FROM)}",
    ),
    "keepout.fence_retries": (lambda v: v >= 0, "an integer >= 0"),
    "telemetry.trust_samples": (lambda v: 1 <= v <= 50, "an integer 1-50"),
    "telemetry.area_margin_m": (lambda v: 1.0 <= v <= 10_000.0, "a distance 1-10000 m"),
    "telemetry.trust_timeout_s": (lambda v: 1.0 <= v <= 600.0, "a number between 1 and 600"),
    "planning.timeout_s": (lambda v: 1.0 <= v <= 600.0, "a number between 1 and 600"),
    "tracking.setpoint_mode": (
        lambda v: v in SETPOINT_MODES,
        f"one of {', '.join(SETPOINT_MODES)}",
    ),
    "tracking.speedup_settle_s": (lambda v: v >= 0.0, _NONNEG),
    "tracking.drag_estimate_gain_1_s2": (lambda v: v >= 0.0, _NONNEG),
    "tracking.max_drag_estimate_1_s": (lambda v: v >= 0.0, _NONNEG),
    "tracking.feedforward_lead_s": (lambda v: 0.0 <= v <= 2.0, "a number between 0 and 2"),
    "tracking.velocity_lead_s": (lambda v: 0.0 <= v <= 2.0, "a number between 0 and 2"),
    "tracking.velocity_bias_tau_s": (lambda v: v >= 0.0, _NONNEG),
    "tracking.cross_track_kp_1_s2": (lambda v: v >= 0.0, _NONNEG),
    "tracking.cross_track_ki_1_s3": (lambda v: v >= 0.0, _NONNEG),
    "tracking.cross_track_kd_1_s": (lambda v: v >= 0.0, _NONNEG),
    "tracking.min_handover_speed_fraction": (lambda v: 0.0 <= v <= 1.0, "a fraction in [0, 1]"),
    "tracking.velocity_bias_window_s": (lambda v: 0.05 <= v <= 2.0, "a time between 0.05 and 2 s"),
    "tracking.terminal_mode": (lambda v: v in ("bias", "own"), "one of bias, own"),
    "tracking.terminal_own_kp_1_s2": (lambda v: 0.0 <= v <= 10.0, "a number between 0 and 10"),
    "tracking.terminal_own_kd_1_s": (lambda v: 0.0 <= v <= 10.0, "a number between 0 and 10"),
    "tracking.terminal_s": (lambda v: 0.0 <= v <= 60.0, "a time between 0 and 60 s"),
    "tracking.terminal_velocity_window_s": (
        lambda v: 0.05 <= v <= 0.4, "a time between 0.05 and 0.4 s"
    ),
    "tracking.terminal_kd_1_s": (lambda v: 0.0 <= v <= 5.0, "a number between 0 and 5"),
    "tracking.terminal_integral_tau_s": (lambda v: 0.0 <= v <= 60.0, "a time between 0 and 60 s"),
    "monitor.min_clearance_m": (lambda v: v >= 0.0, _NONNEG),
    "monitor.tracking_confirm_s": (lambda v: v >= 0.0, _NONNEG),
    "monitor.min_predicted_clearance_m": (lambda v: math.isfinite(v), "a number"),
    "monitor.phase_time_factor": (lambda v: v >= 1.0, "a number >= 1"),
    "monitor.phase_time_margin_s": (lambda v: v >= 0.0, _NONNEG),
    "monitor.phase_distance_margin_m": (lambda v: v >= 0.0, _NONNEG),
    "monitor.max_arrival_heading_error_deg": (
        lambda v: 0.0 < v <= 180.0,
        "an angle in (0, 180] degrees",
    ),
    "monitor.arrival_window_s": (lambda v: 0.1 <= v <= 5.0, "a time between 0.1 and 5 s"),
    "monitor.arrival_max_se_deg": (lambda v: 0.0 < v <= 10.0, "an angle in (0, 10] degrees"),
}


# (section.field) -> (lowest, highest, lowest allowed): values beyond these would switch a safety
# check off (a stale_s of 1e9 never calls telemetry stale, jump limits of 1e9 accept any
# sample). docs/daemon.md lists them with the reasons.
_SAFETY_BOUNDS: dict[str, tuple[float, float, bool]] = {
    "connection.heartbeat_period_s": (0.0, 5.0, False),
    "connection.link_timeout_s": (0.0, 30.0, False),
    "engage.timeout_s": (0.0, 600.0, False),
    "engage.command_timeout_s": (0.0, 10.0, False),
    "engage.command_retries": (0, 20, True),
    "tick.status_period_s": (0.0, 60.0, False),
    "telemetry.stale_s": (0.0, 2.0, False),
    "telemetry.max_position_jump_m": (0.0, 20.0, False),
    "telemetry.max_velocity_jump_m_s": (0.0, 20.0, False),
    "telemetry.max_accel_m_s2": (0.0, 50.0, False),
    "vehicle.max_accel_horizontal_m_s2": (0.0, 30.0, False),
    "vehicle.max_accel_vertical_m_s2": (0.0, 30.0, False),
    "vehicle.max_speed_m_s": (0.0, 50.0, False),
    "speed.guidance_accel_budget_m_s2": (0.0, 30.0, False),
    "control.clearance_margin_m": (0.0, 50.0, True),
    "control.reach_tolerance_m": (0.0, 10.0, False),
    "takeoff.min_altitude_m": (1.0, 500.0, True),
    "takeoff.timeout_s": (0.0, 600.0, False),
    "brake.stop_speed_m_s": (0.0, 2.0, False),
    "brake.settle_s": (0.0, 10.0, False),
    "brake.timeout_s": (0.0, 60.0, False),
    "keepout.origin_timeout_s": (0.0, 120.0, False),
    "keepout.fence_timeout_s": (0.0, 10.0, False),
    "keepout.fence_retries": (0, 20, True),
    "altitude.floor_m": (-1000.0, 10000.0, True),
    "altitude.ceiling_m": (0.0, 10000.0, False),
}


def _check_bounds(F: Fields, fld: str, v: Any) -> None:
    bounds = _SAFETY_BOUNDS.get(fld)
    if bounds is None:
        return
    lo, hi, lo_allowed = bounds
    if not ((v >= lo if lo_allowed else v > lo) and v <= hi):
        kind = "an integer" if isinstance(v, int) else "a number"
        F.fail(fld, f"{kind} {'>=' if lo_allowed else '>'} {lo:g} and <= {hi:g} (beyond, a "
               "safety check would be disabled: docs/daemon.md)", v)  # fmt: skip


def _check_signing_key(value: Any) -> bool:
    return value is None or (isinstance(value, str) and re.fullmatch(r"[0-9a-fA-F]{64}", value))


def _value(F: Fields, fld: str, key: str, v: Any, default: Any) -> Any:
    """`v` checked against the type of the field's default (through the shared checker)."""
    if key == "signing_key_hex":
        if not _check_signing_key(v):
            F.fail(fld, "64 hex digits or null")  # never echo a key, even a malformed one
        return v
    if key == "allow_from":
        want = "a list of IP addresses or networks (e.g. 10.0.0.0/24)"
        F.sequence(v, fld, want)
        try:
            AllowList(v)
        except (LinkUrlError, TypeError, ValueError):
            F.fail(fld, want, v)
        return tuple(str(a) for a in v)
    if key == "target_system_id":
        return v if v == "auto" else F.integer(v, fld, what="an integer 1-255 or auto")
    if key == "setpoint_loss_timeout_s":
        return None if v is None else F.number(v, fld)
    if isinstance(v, bool) and not isinstance(default, bool):
        F.fail(fld, "a string" if isinstance(default, str) else "a number", v)
    if isinstance(default, bool):
        return F.boolean(v, fld)
    if isinstance(default, str):
        return F.string(v, fld)
    if isinstance(default, int):
        return F.integer(v, fld)
    return F.number(v, fld)  # finite, as a float


def parse_config(data: Any, source: str = "<config>") -> CompanionConfig:
    """Validate an already-parsed mapping (missing keys keep their documented defaults)."""
    F = Fields(source, ConfigError)
    if data is None:
        data = {}
    F.mapping(data, "(top level)", what="a mapping of sections")
    sections: dict[str, Any] = {}
    for name, value in data.items():
        if name not in _SECTIONS:
            F.fail(str(name), f"a known section (one of: {', '.join(_SECTIONS)})")
        cls = _SECTIONS[name]
        defaults = cls()
        value = F.mapping({} if value is None else value, name,
                          sorted(f.name for f in fields(cls)))  # fmt: skip
        values: dict[str, Any] = {}
        for key, raw in value.items():
            fld = f"{name}.{key}"
            v = _value(F, fld, key, raw, getattr(defaults, key))
            rule = _RULES.get(fld)
            if rule is not None:
                if not rule[0](v):
                    F.fail(fld, rule[1], v)
            elif fld not in _SAFETY_BOUNDS and isinstance(v, float) and not v > 0.0:
                F.fail(fld, _POSITIVE, v)
            _check_bounds(F, fld, v)
            values[key] = v
        sections[name] = cls(**values)
    altitude = sections.get("altitude", AltitudeConfig())
    if not altitude.floor_m < altitude.ceiling_m:
        F.fail("altitude.ceiling_m", f"a ceiling above altitude.floor_m "
               f"({altitude.floor_m:g} m)", altitude.ceiling_m)  # fmt: skip
    return CompanionConfig(**sections, source=source)


def load_config(path: str | Path | None = None) -> CompanionConfig:
    """Read and validate a config file (default: config/companion.yaml; built-in defaults when
    that file is absent). Raises ConfigError (also for a missing, unreadable, oversized or
    non-regular file, or YAML beyond genex_companion.files' bounds)."""
    if path is None:
        if not DEFAULT_CONFIG_PATH.exists():
            return CompanionConfig()
        path = DEFAULT_CONFIG_PATH
    return parse_config(load_yaml(path, ConfigError), str(path))
