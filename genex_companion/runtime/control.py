"""The per-tick flight logic: (phase, time, trusted state) in, setpoint and event out (pure).

Math frame inside (x east, y north, z up); setpoints leave in NED through genex_companion.frames.
Every phase has a time and a distance limit (PHASE_LIMIT), and every state goes through the
flight monitor (core/monitor.py: TRACKING_LOST, CLEARANCE_BREACH); each ends the flight in a
hold.

tracking.setpoint_mode `reference` (default, docs/guidance.md#setpoints):
- ACCELERATING and GUIDING fly the plan's reference path (core/reference.py): position = the
  path's point nearest the vehicle, velocity = v_ref · tangent, acceleration = v² · curvature
  + the speed ramp (tangent and curvature taken feedforward_lead_s ahead), in one
  SET_POSITION_TARGET_LOCAL_NED with position, velocity and acceleration (type_mask 3072).
  v_ref ramps at accelerate_m_s2 to the cruise speed and never runs more than speed_lead_m_s
  ahead of the vehicle's own speed along the path. AT_SPEED at the end of the speed-up line
  when faster than min_handover_speed_fraction · V (else PHASE_LIMIT);
  ARRIVED when the vehicle's foot point passes the destination. Over the final stretch
  (tracking.terminal_*) the loop across the path is closed on the track the reported positions
  draw, not on the reported velocity (`_terminal_*`).

tracking.setpoint_mode `accel` (acceleration-only setpoints, GENEX closed on the measured state):
- TAKING_OFF: climb at takeoff.climb_speed_m_s with velocity setpoints (PX4; ArduPilot climbs on
  its own NAV_TAKEOFF and the runtime sends nothing); AIRBORNE within the altitude tolerance.
  Reference mode adds the planned start as the horizontal position.
- ACCELERATING: from hover along the start direction: a = min(accelerate, k (V - v·d)) along d,
  a PD term toward the line, the altitude hold. From `handover_speed_fraction` of V the command
  is blended linearly into the GUIDING command over `handover_blend_s`: no jump at the handover.
- GUIDING: GENEX + barrier normal command (core.guidance) + tangential speed hold
  k (V - |v|) v̂ + (2D) altitude hold kp (h - z) - kd v_z. Saturation keeps the normal part first
  (it steers) and gives the speed hold what is left of the horizontal / vertical limits.
- BRAKING: velocity zero (type_mask 3527) until at rest.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from genex_companion import frames
from genex_companion.core.geometry import (
    clearance_m,
    heading_pitch_rad,
    segment_distance_m,
    wrap_angle_rad,
)
from genex_companion.core.guidance import Guidance, GuidanceCommand, faded_command
from genex_companion.core.monitor import TRACKING, FlightMonitor, Trip
from genex_companion.core.reference import PathPoint
from genex_companion.mavlink.autopilot import (
    TYPE_MASK_ACCEL_ONLY,
    TYPE_MASK_VELOCITY_ONLY,
    YAW_IGNORE_BIT,
    YAW_RATE_IGNORE_BIT,
)
from genex_companion.mission import Mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.flightplan import FlightPlan
from genex_companion.runtime.statemachine import Event, State
from genex_companion.runtime.telemetry import VehicleState

Vec3 = tuple[float, float, float]
# Position, velocity and acceleration all used, yaw and yaw rate ignored: PX4 runs its position
# and velocity loops with the acceleration as feed-forward (trace: mask 0-style combinations),
# ArduPilot GUIDED takes it as a position/velocity/acceleration target.
TYPE_MASK_POS_VEL_ACCEL = YAW_IGNORE_BIT | YAW_RATE_IGNORE_BIT
assert TYPE_MASK_POS_VEL_ACCEL == 3072
# A final stretch whose path asks for less than this curvature acceleration (v² κ) at the
# cruise speed is straight: the `own` law flies it (a straight final approach: 0).
TERMINAL_STRAIGHT_M_S2 = 0.05
TERMINAL_OWN_MIN_S = 1.5  # a shorter final straight is flown with the `bias` law


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One SET_POSITION_TARGET_LOCAL_NED in NED (x north, y east, z down), all three axes set.

    kind "accel": value_ned m/s², type_mask 3135. "velocity": value_ned m/s, 3527.
    "pva": value_ned = position m, velocity_ned m/s, accel_ned m/s², type_mask 3072.
    """

    kind: str
    value_ned: Vec3
    velocity_ned: Vec3 | None = None
    accel_ned: Vec3 | None = None

    def __post_init__(self) -> None:
        # The last gate before the wire: a NaN/inf (a guidance singularity, a bad state) raises
        # here, inside the per-tick step, so the runtime holds instead of sending it.
        parts = [self.value_ned, self.velocity_ned or (), self.accel_ned or ()]
        # a finite sum has no inf or NaN term: one test on every tick, the full one when it fails
        if not math.isfinite(sum(map(sum, parts))) and not all(
            math.isfinite(x) for part in parts for x in part
        ):
            raise ValueError(
                f"non-finite {self.kind} setpoint {self.value_ned} {self.velocity_ned or ''} "
                f"{self.accel_ned or ''} (NED)"
            )
        if self.kind == "pva" and (self.velocity_ned is None or self.accel_ned is None):
            raise ValueError("a pva setpoint needs position, velocity and acceleration")

    @property
    def type_mask(self) -> int:
        if self.kind == "pva":
            return TYPE_MASK_POS_VEL_ACCEL
        return TYPE_MASK_ACCEL_ONLY if self.kind == "accel" else TYPE_MASK_VELOCITY_ONLY

    @classmethod
    def pva_enu(cls, p_enu: Vec3, v_enu: Vec3, a_enu: Vec3) -> Setpoint:
        return cls(
            "pva",
            frames.enu_to_ned_xyz(*p_enu),
            frames.enu_to_ned_xyz(*v_enu),
            frames.enu_to_ned_xyz(*a_enu),
        )

    @classmethod
    def accel_enu(cls, a_enu: Vec3) -> Setpoint:
        return cls("accel", frames.enu_to_ned_xyz(*a_enu))

    @classmethod
    def velocity_enu(cls, v_enu: Vec3) -> Setpoint:
        return cls("velocity", frames.enu_to_ned_xyz(*v_enu))


HOLD_SETPOINT = Setpoint("velocity", (0.0, 0.0, 0.0))


@dataclass(frozen=True, slots=True)
class TickResult:
    """setpoint: what to send (None: nothing). event/reason: for the state machine (or None).
    command: the guidance output of this tick (None outside GUIDING / the blend).
    accel_enu_m_s2: the final acceleration command (math frame) when setpoint is accel."""

    setpoint: Setpoint | None
    event: Event | None = None
    reason: str = ""
    command: GuidanceCommand | None = None
    accel_enu_m_s2: Vec3 | None = None


@dataclass
class FlightRecord:
    """What the flight did, for the status lines and the end summary (math frame)."""

    accelerating_started_s: float | None = None
    guiding_started_s: float | None = None
    arrived_s: float | None = None
    min_clearance_m: float = math.inf
    miss_distance_m: float = math.inf
    final_heading_error_deg: float | None = None
    final_pitch_error_deg: float | None = None
    peak_accel_m_s2: float = 0.0
    saturated_ticks: int = 0
    ticks: int = 0
    waypoint_index: int = 0
    range_m: float = math.nan
    last_position_m: Vec3 | None = None
    reached_at_s: list[float | None] = field(default_factory=list)
    stop_reason: str | None = None  # the bound that stopped the flight (PHASE_LIMIT, monitor)


def saturate(normal: Vec3, extra: Vec3, max_h: float, max_v: float) -> tuple[Vec3, bool]:
    """normal + s·extra with the largest s in [0, 1] inside the limits, normal clipped first.

    max_h bounds the horizontal norm, max_v the vertical magnitude [m/s²]. Returns the command
    and whether anything was clipped.
    """
    nx, ny, nz = normal
    clipped = False
    h = math.hypot(nx, ny)
    if h > max_h:
        nx, ny = nx * max_h / h, ny * max_h / h
        clipped = True
    if abs(nz) > max_v:
        nz = math.copysign(max_v, nz)
        clipped = True
    ex, ey, ez = extra
    s = 1.0
    # |(nx + s ex, ny + s ey)| <= max_h: quadratic a s² + b s + c <= 0
    a = ex * ex + ey * ey
    if a > 0.0:
        b = 2.0 * (nx * ex + ny * ey)
        c = nx * nx + ny * ny - max_h * max_h
        if a + b + c > 0.0:  # s = 1 does not fit
            disc = max(b * b - 4.0 * a * c, 0.0)
            s = min(s, max(0.0, (-b + math.sqrt(disc)) / (2.0 * a)))
            clipped = True
    if ez != 0.0:
        bound = (max_v - nz) / ez if ez > 0.0 else (-max_v - nz) / ez
        if bound < s:
            s = max(0.0, bound)
            clipped = True
    return (nx + s * ex, ny + s * ey, nz + s * ez), clipped


class FlightController:
    """Per-tick logic for one engagement. Only `step` changes it; time is passed in."""

    def __init__(self, mission: Mission, plan: FlightPlan, cfg: CompanionConfig) -> None:
        self.mission = mission
        self.plan = plan
        self.cfg = cfg
        self.mode = cfg.tracking.setpoint_mode
        self.guidance = Guidance(plan.waypoints, mission.obstacles, plan.guidance)
        self.record = FlightRecord(reached_at_s=[None] * len(plan.waypoints))
        # the monitor section is a MonitorLimits (runtime/config.MonitorConfig extends it)
        self.monitor = FlightMonitor(plan.reference, mission.obstacles, plan.dim, cfg.monitor)
        d = plan.direction
        self._dir3: Vec3 = (d[0], d[1], 0.0) if plan.dim == 2 else (d[0], d[1], d[2])
        self._line_origin: Vec3 | None = None
        self._blend_start_s: float | None = None
        self._rest_since_s: float | None = None
        self._phase_start: dict[State, float] = {}
        self._prev_pos: Vec3 | None = None
        self._last_accel: Vec3 = (0.0, 0.0, 0.0)  # the last acceleration sent (monitor)
        self._v_ref_m_s: float | None = None  # reference mode: the speed along the path
        self._drag_1_s = 0.0  # reference mode: the drag learned from the speed error
        self._xt_int: list[float] = [0.0] * plan.dim  # reference mode: cross-track integral
        self._samples: deque[tuple[float, Vec3, Vec3]] = deque()  # (sample s, position, velocity)
        self._sample_v_sum = [0.0, 0.0, 0.0]  # the velocities in _samples, summed
        self.velocity_bias_m_s: Vec3 = (0.0, 0.0, 0.0)  # reported velocity - the track's
        self._b_eff: Vec3 = (0.0, 0.0, 0.0)  # the correction applied to this tick's velocity
        self.max_velocity_bias_m_s = 0.0
        self._last_now_s: float | None = None
        self._off_alt_since_s: float | None = None
        self._straight_from_m: float | None = None  # where the path's final straight begins
        self._stop: _Stop | None = None  # reference mode: the stop flown after a clearance trip

    # --- per phase -------------------------------------------------------------------------

    def step(self, phase: State, now_s: float, state: VehicleState) -> TickResult:
        """The setpoint for `phase` at now_s [s] from a trusted state (math frame)."""
        self._phase_start.setdefault(phase, now_s)
        flying = phase in (State.ACCELERATING, State.GUIDING)
        v, b = state.velocity_m_s, self.velocity_bias_m_s
        trip = self.monitor.update(
            now_s,
            state.position_m,
            v,
            self._last_accel,
            sample_time_s=state.time_boot_ms / 1000.0,
            check_path=flying,
            track_velocity_m_s=(v[0] - b[0], v[1] - b[1], v[2] - b[2]),
        )
        self._track(state)
        self._observe_velocity_bias(state)
        if self._stop is not None:
            return self._stop_step(now_s, state)
        if trip is None and flying and self.plan.dim == 2:
            trip = self._altitude_bound(now_s, state)
        if trip is not None:
            event = Event.TRACKING_LOST if trip.kind == TRACKING else Event.CLEARANCE_BREACH
            if event is Event.CLEARANCE_BREACH and flying and self.mode == "reference":
                return self._start_stop(now_s, state, trip.reason)
            return self._hold(event, trip.reason + "; braking and holding")
        limit = self._phase_limit(phase, now_s, state)
        if limit is not None:
            return self._hold(Event.PHASE_LIMIT, limit)
        result = self._phase_step(phase, now_s, state)
        self._last_now_s = now_s
        return result

    def _phase_step(self, phase: State, now_s: float, state: VehicleState) -> TickResult:
        if phase is State.TAKING_OFF:
            return self._takeoff(state)
        if self.mode == "reference" and phase in (State.ACCELERATING, State.GUIDING):
            b = self.velocity_bias_m_s
            v = state.velocity_m_s
            self._b_eff = b
            corrected = VehicleState(
                state.position_m,
                (v[0] - b[0], v[1] - b[1], v[2] - b[2]),
                state.received_s,
                state.time_boot_ms,
            )
            if phase is State.ACCELERATING:
                return self._ref_accelerate(now_s, corrected)
            return self._ref_guide(now_s, corrected)
        if phase is State.ACCELERATING:
            return self._accelerate(now_s, state)
        if phase is State.GUIDING:
            return self._guide(now_s, state)
        if phase is State.BRAKING:
            return self._brake(now_s, state)
        return TickResult(HOLD_SETPOINT)

    def _hold(self, event: Event, reason: str) -> TickResult:
        self._last_accel = (0.0, 0.0, 0.0)
        self.record.stop_reason = reason
        return TickResult(HOLD_SETPOINT, event, reason)

    # --- limits ----------------------------------------------------------------------------

    def phase_time_limit_s(self, phase: State) -> float:
        """How long `phase` may last [s]: factor × its planned time + margin (inf: unbounded
        here; the take-off's time limit is takeoff.timeout_s, kept by the runtime)."""
        m = self.cfg.monitor
        if phase is State.ACCELERATING:
            planned = self.plan.speedup_time_s
        elif phase is State.GUIDING:
            planned = self.plan.guided_time_s
        else:
            return math.inf
        return m.phase_time_factor * planned + m.phase_time_margin_s

    def _phase_limit(self, phase: State, now_s: float, state: VehicleState) -> str | None:
        """Why the phase is beyond its time or distance limit, or None."""
        m = self.cfg.monitor
        p = state.position_m
        if phase is State.TAKING_OFF:
            # measured from the planned start: the speed-up line begins there
            o = self.plan.start_position_m
            drift = math.hypot(p[0] - o[0], p[1] - o[1])
            if drift > m.takeoff_max_drift_m:
                return (
                    f"take-off: {drift:.2f} m horizontally from the planned start "
                    f"{_fmt(o[:2])} while climbing (limit {m.takeoff_max_drift_m:g} m); holding"
                )
            over = p[2] - self.plan.takeoff_altitude_m
            if over > m.takeoff_max_overshoot_m:
                return (
                    f"take-off: {over:.2f} m above the take-off altitude "
                    f"{self.plan.takeoff_altitude_m:.1f} m (limit {m.takeoff_max_overshoot_m:g} m)"
                    "; holding"
                )
            return None
        if phase not in (State.ACCELERATING, State.GUIDING):
            return None
        elapsed = now_s - self._phase_start[phase]
        limit_s = self.phase_time_limit_s(phase)
        name = "speed-up" if phase is State.ACCELERATING else "GENEX phase"
        ref = self.plan.reference
        s = self.monitor.s_m
        if elapsed > limit_s:
            return (
                f"{name}: {elapsed:.1f} s, beyond its limit of {limit_s:.1f} s (planned "
                f"{self._planned_s(phase):.1f} s) at {state.speed_m_s:.2f} m/s, "
                f"{s:.1f} m along the path; holding"
            )
        end = ref.s_handover_m if phase is State.ACCELERATING else ref.s_destination_m
        if phase is State.ACCELERATING and self.mode == "accel":
            # the handover comes by speed, where the vehicle's response puts it
            end *= m.phase_time_factor
        if s > end + m.phase_distance_margin_m:
            where = "the destination"
            if phase is State.ACCELERATING:
                where = "the handover point" if self.mode == "reference" else "its limit"
            return (
                f"{name}: {s - end:.2f} m past {where} along the path (limit "
                f"{m.phase_distance_margin_m:g} m) at {state.speed_m_s:.2f} m/s, the cruise "
                f"speed is {self.plan.cruise_speed_m_s:.2f} m/s; holding"
            )
        return None

    def _planned_s(self, phase: State) -> float:
        if phase is State.ACCELERATING:
            return self.plan.speedup_time_s
        return self.plan.guided_time_s

    def _altitude_bound(self, now_s: float, state: VehicleState) -> Trip | None:
        """2D missions: the path is horizontal, the altitude is held to the same bound."""
        alt = self.plan.altitude_m
        bound = self.cfg.monitor.max_path_distance_m
        z = state.position_m[2]
        if alt is None or abs(z - alt) <= bound:
            self._off_alt_since_s = None
            return None
        if self._off_alt_since_s is None:
            self._off_alt_since_s = now_s
        if now_s - self._off_alt_since_s >= self.cfg.monitor.tracking_confirm_s:
            return Trip(
                TRACKING,
                f"the vehicle is at {z:.2f} m, {abs(z - alt):.2f} m off the mission altitude "
                f"{alt:g} m (bound {bound:g} m)",
                now_s,
            )
        return None

    # --- reference mode --------------------------------------------------------------------

    def _ref_accelerate(self, now_s: float, state: VehicleState) -> TickResult:
        if self.record.accelerating_started_s is None:
            self.record.accelerating_started_s = now_s
        ref = self.plan.reference
        s = self.monitor.s_m
        if s >= ref.s_handover_m:
            v_along = self._along(state, s)
            need = self.cfg.tracking.min_handover_speed_fraction * self.plan.cruise_speed_m_s
            if v_along < need:
                return self._hold(
                    Event.PHASE_LIMIT,
                    f"speed-up: {v_along:.2f} m/s at the handover point, below "
                    f"{self.cfg.tracking.min_handover_speed_fraction:g} x the cruise speed "
                    f"{self.plan.cruise_speed_m_s:.2f} m/s: the vehicle cannot reach the cruise "
                    "speed (drag, tilt limit?); holding",
                )
            self.record.guiding_started_s = now_s
            res = self._ref_setpoint(now_s, state, s)
            return TickResult(
                res.setpoint,
                Event.AT_SPEED,
                f"{v_along:.2f} m/s at the handover point, on the GENEX path",
                accel_enu_m_s2=res.accel_enu_m_s2,
            )
        return self._ref_setpoint(now_s, state, s)

    def _ref_guide(self, now_s: float, state: VehicleState) -> TickResult:
        ref = self.plan.reference
        s = self.monitor.s_m
        if s >= ref.s_destination_m:
            self._arrive(now_s, state)
            return TickResult(
                HOLD_SETPOINT,
                Event.ARRIVED,
                f"destination passed {self.record.miss_distance_m:.2f} m away",
            )
        return self._ref_setpoint(now_s, state, s)

    def _along(self, state: VehicleState, s_m: float) -> float:
        t = self.plan.reference.at(s_m).tangent
        return _dot(state.velocity_m_s, t)

    def _ref_setpoint(self, now_s: float, state: VehicleState, s_m: float) -> TickResult:
        """Position + velocity + acceleration at the vehicle's foot point on the path."""
        tr, lim, c = self.cfg.tracking, self.cfg.vehicle, self.cfg.control
        ref = self.plan.reference
        speed = self.plan.cruise_speed_m_s
        pt = ref.at(s_m)
        t = pt.tangent
        v_along = _dot(state.velocity_m_s, t)
        dt = 0.0 if self._last_now_s is None else min(max(now_s - self._last_now_s, 0.0), 0.1)
        if self._v_ref_m_s is None:
            self._v_ref_m_s = min(max(v_along, 0.0), speed)
        # the reference speed ramps to the cruise speed and waits for the vehicle
        ramp = min(speed, self._v_ref_m_s + c.accelerate_m_s2 * dt)
        v_ref = max(0.0, min(ramp, max(v_along, 0.0) + tr.speed_lead_m_s))
        a_along = (v_ref - self._v_ref_m_s) / dt if dt > 0.0 else 0.0
        a_along = min(max(a_along, 0.0), c.accelerate_m_s2)
        self._v_ref_m_s = v_ref
        if v_ref > 0.3 and dt > 0.0:
            # Drag the autopilot leaves to its velocity integrator (PX4 + SIH: ~1 m/s² per m/s)
            # is learned here and fed forward along the path's tangent: an integrator fixed in
            # the local frame needs seconds to follow a turn, this one turns with the path. Its
            # rate in m/s² per s is gain × the speed error at every speed, several times PX4's
            # integrator (MPC_XY_VEL_I_ACC 0.4), so it takes the drag from the start of the
            # speed-up instead of leaving it to the frame-fixed integrator.
            err = v_ref - v_along
            self._drag_1_s = min(
                tr.max_drag_estimate_1_s,
                max(0.0, self._drag_1_s + tr.drag_estimate_gain_1_s2 * err / v_ref * dt),
            )
        # The speed loop is ours, along the tangent: the velocity setpoint carries the measured
        # speed, so the autopilot's velocity integrator (fixed in the local frame) sees no
        # along-path error to integrate; two integrators on one error split the drag
        # arbitrarily, and the autopilot's share points the wrong way after a turn (real PX4:
        # 0.55 m inside the curves).
        v_cmd = min(max(v_along, 0.0), 1.5 * speed)
        a_speed = tr.speed_kp_1_s * (v_ref - v_along)
        # curvature taken lead_s ahead: the autopilot's response lags
        curv = ref.curvature_at(s_m + max(v_along, 0.0) * tr.feedforward_lead_s)
        tv = ref.tangent_at(s_m + max(v_along, 0.0) * tr.velocity_lead_s)
        v_n = min(max(v_along, 0.0), 1.2 * speed)
        normal = tuple([v_n * v_n * k for k in curv])
        b_now = self._terminal_bias(s_m)
        if b_now is None:
            normal = self._cross_track(normal, state, pt, dt)
        else:
            # the track's velocity of now: the reported (the corrected + the slow bias) - b_now
            vb = self._b_eff
            vc = state.velocity_m_s
            v_track = tuple(vc[k] + vb[k] - b_now[k] for k in range(len(b_now)))
            normal = self._terminal_cross_track(normal, state, pt, dt, v_track)
        along = tuple((a_along + a_speed) * u for u in t)
        # k × v_ref, not × the measured speed: fed back, an over-estimate would push the speed
        # up. Along the path, not the reported velocity (PX4 SIH's is rotated by up to 10° from
        # its own track: 3 m/s² turned by that is 0.5 m/s² sideways). It cancels drag, so it
        # is not part of the manoeuvre's acceleration budget.
        drag = tuple(self._drag_1_s * v_ref * u for u in tv)
        dim = self.plan.dim
        if dim == 2:
            alt = self.plan.altitude_m if self.plan.altitude_m is not None else state.position_m[2]
            pos: Vec3 = (pt.position_m[0], pt.position_m[1], alt)
            vel: Vec3 = (v_cmd * tv[0], v_cmd * tv[1], 0.0)
            n3: Vec3 = (normal[0], normal[1], 0.0)
            e3: Vec3 = (along[0], along[1], 0.0)
        else:
            pos = (pt.position_m[0], pt.position_m[1], pt.position_m[2])
            vel = (v_cmd * tv[0], v_cmd * tv[1], v_cmd * tv[2])
            n3 = (normal[0], normal[1], normal[2])
            e3 = (along[0], along[1], along[2])
        a, clipped = saturate(n3, e3, lim.max_accel_horizontal_m_s2, lim.max_accel_vertical_m_s2)
        a = (a[0] + drag[0], a[1] + drag[1], a[2] + (drag[2] if dim == 3 else 0.0))
        b = self.velocity_bias_m_s
        # the autopilot flies its own velocity estimate to the setpoint: carry its bias
        vel = (vel[0] + b[0], vel[1] + b[1], vel[2] + (b[2] if dim == 3 else 0.0))
        if b_now is not None:
            if self._terminal_law(s_m) == "own":
                pos, vel = self._terminal_own(pos, vel, state, t)
            else:
                vel = self._terminal_velocity(vel, t, b_now)
        rec = self.record
        if pt.waypoint_index > rec.waypoint_index:
            for i in range(rec.waypoint_index, min(pt.waypoint_index, len(rec.reached_at_s))):
                rec.reached_at_s[i] = now_s
        rec.waypoint_index = pt.waypoint_index
        wps = self.plan.waypoints
        if pt.waypoint_index < len(wps):
            rec.range_m = math.dist(state.position_m[:dim], wps[pt.waypoint_index].position_m)
        rec.ticks += 1
        rec.saturated_ticks += int(clipped)
        rec.peak_accel_m_s2 = max(rec.peak_accel_m_s2, math.hypot(*a))
        self._last_accel = a
        return TickResult(Setpoint.pva_enu(pos, vel, a), accel_enu_m_s2=a)

    def _observe_velocity_bias(self, state: VehicleState) -> None:
        """Reported velocity minus the velocity of the track the reported positions draw.

        An estimator can report a velocity inconsistent with its own positions: PX4 SIH's
        LOCAL_POSITION_NED velocity was rotated by up to 10° from its track (measured), and the
        autopilot's velocity loop then flies the true track 10° off the setpoint. The bias is
        low-passed (tracking.velocity_bias_tau_s) from windows of at least 0.4 s of fresh
        samples, bounded by tracking.max_velocity_bias_m_s; the speed and cross-track terms use
        the corrected velocity and the velocity setpoint carries the bias back.
        """
        tr = self.cfg.tracking
        t_s = state.time_boot_ms / 1000.0
        q = self._samples
        if q and t_s <= q[-1][0]:
            return  # not a new sample (an extrapolated state between telemetry)
        v = state.velocity_m_s
        q.append((t_s, state.position_m, v))
        vs = self._sample_v_sum
        vs[0] += v[0]
        vs[1] += v[1]
        vs[2] += v[2]
        window = tr.velocity_bias_window_s
        while len(q) > 2 and t_s - q[1][0] >= window:
            old = q.popleft()[2]
            vs[0] -= old[0]
            vs[1] -= old[1]
            vs[2] -= old[2]
        t0, p0, _ = q[0]
        span = t_s - t0
        if span < window or span > window + 0.6 or tr.velocity_bias_tau_s <= 0.0:
            return
        # plain floats (this runs on every sample): the bias moves toward mean - track velocity
        n = len(q)
        p = state.position_m
        k = min(1.0, (t_s - q[-2][0]) / tr.velocity_bias_tau_s)
        b0, b1, b2 = self.velocity_bias_m_s
        b0 += k * ((vs[0] / n - (p[0] - p0[0]) / span) - b0)
        b1 += k * ((vs[1] / n - (p[1] - p0[1]) / span) - b1)
        b2 += k * ((vs[2] / n - (p[2] - p0[2]) / span) - b2)
        norm = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        if norm > tr.max_velocity_bias_m_s:
            f = tr.max_velocity_bias_m_s
            b0, b1, b2 = b0 * f / norm, b1 * f / norm, b2 * f / norm
        self.velocity_bias_m_s = (b0, b1, b2)
        self.max_velocity_bias_m_s = max(self.max_velocity_bias_m_s, min(norm, 1e9))

    def _terminal_bias(self, s_m: float) -> tuple[float, ...] | None:
        """The reported velocity minus the track's over the final stretch, without the slow
        observer's low-pass (None before the stretch, or too few samples) [m/s, dim].

        Both at the middle of the last tracking.terminal_velocity_window_s of samples (their
        own clock): the mean reported velocity minus the least-squares slope of the reported
        positions. The bias is what is delayed (by half the window), not the track's velocity:
        the reported velocity of now minus it is the track's of now, so the autopilot's
        velocity loop (PX4: 4 1/s vertically) sees no added delay. The final stretch is the
        last tracking.terminal_s × the cruise speed of the path before the destination.
        """
        tr = self.cfg.tracking
        ref = self.plan.reference
        if tr.terminal_s <= 0.0 or s_m < ref.s_destination_m - tr.terminal_s * (
            self.plan.cruise_speed_m_s
        ):
            return None
        q = self._samples
        if len(q) < 3:
            return None
        t_end = q[-1][0]
        window = tr.terminal_velocity_window_s
        dim = self.plan.dim
        ts: list[float] = []
        ps: list[Vec3] = []
        vs: list[Vec3] = []
        for k in range(len(q) - 1, -1, -1):
            t_k, p_k, v_k = q[k]
            if t_end - t_k > window + 1e-9:
                break
            ts.append(t_k)
            ps.append(p_k)
            vs.append(v_k)
        if len(ts) < 3 or ts[0] - ts[-1] < 0.5 * window:
            return None
        n = len(ts)
        t_mean = sum(ts) / n
        den = sum((x - t_mean) ** 2 for x in ts)
        return tuple(
            sum(v[i] for v in vs) / n
            - sum((x - t_mean) * p[i] for x, p in zip(ts, ps, strict=True)) / den
            for i in range(dim)
        )

    def _terminal_law(self, s_m: float) -> str:
        """The final stretch's law at s_m: `own` on the straight part of the path before the
        destination when it is at least TERMINAL_OWN_MIN_S long at the cruise speed (its
        curvature asks for less than TERMINAL_STRAIGHT_M_S2), `bias` before it and through a
        curved end: there the autopilot's position loop is part of the tracking (real PX4,
        paper-2d-two flown `own` through its last turn: 0.26 m off the destination, -4.0°)."""
        if self.cfg.tracking.terminal_mode != "own":
            return "bias"
        if self._straight_from_m is None:
            ref = self.plan.reference
            v = self.plan.cruise_speed_m_s
            s = end = ref.s_destination_m
            while s - 0.25 >= 0.0 and v * v * math.hypot(*ref.curvature_at(s - 0.25)) <= (
                TERMINAL_STRAIGHT_M_S2
            ):
                s -= 0.25
            self._straight_from_m = s if end - s >= TERMINAL_OWN_MIN_S * v else math.inf
        return "own" if s_m >= self._straight_from_m else "bias"

    def _terminal_axes(self, t) -> list[tuple[float, ...]]:
        """The unit directions across the path the final stretch's law acts on: 2D, the path's
        normal; 3D, its horizontal normal, and the rest of the normal plane too when
        tracking.terminal_vertical (a vertical path: the whole plane, or nothing)."""
        if self.plan.dim == 2:
            return [(-t[1], t[0])]
        h = math.hypot(t[0], t[1])
        if h < 0.1:
            return [] if not self.cfg.tracking.terminal_vertical else [
                (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]  # fmt: skip
        n = (-t[1] / h, t[0] / h, 0.0)
        if not self.cfg.tracking.terminal_vertical:
            return [n]
        w = (t[1] * n[2] - t[2] * n[1], t[2] * n[0] - t[0] * n[2], t[0] * n[1] - t[1] * n[0])
        return [n, w]

    def _terminal_cross_track(self, normal, state: VehicleState, pt, dt: float, v_track) -> tuple:
        """The final stretch's cross-track law along `_terminal_axes`: kp e - kd v_track and
        the integral, which fades there (tracking.terminal_integral_tau_s) instead of growing;
        across the rest of the normal plane the path-wide PI(D) of `_cross_track`.

        Damped on the track's own velocity across the path, not the reported one: the arrival
        is judged on that track, and PX4 SIH reports only 0.4-0.8 of it (real tlogs).
        """
        tr = self.cfg.tracking
        dim = self.plan.dim
        t = pt.tangent
        axes = self._terminal_axes(t)
        p, vc = state.position_m[:dim], state.velocity_m_s[:dim]
        e = [f - x for f, x in zip(pt.position_m, p, strict=True)]

        def split(x):  # (the part along the axes, the rest across the path)
            x_t = _dot(x, t)
            x = [a - x_t * b for a, b in zip(x, t, strict=True)]
            on = [0.0] * dim
            for d in axes:
                c = _dot(x, d)
                on = [a + c * b for a, b in zip(on, d, strict=True)]
            return on, [a - b for a, b in zip(x, on, strict=True)]

        i_on, i_rest = split(self._xt_int)
        e_on, e_rest = split(e)
        vt_on, _ = split(v_track)
        _, vc_rest = split(vc)
        if dt > 0.0:
            tau = tr.terminal_integral_tau_s
            f = math.exp(-dt / tau) if tau > 0.0 else 0.0
            i_on = [a * f for a in i_on]
            ki = tr.cross_track_ki_1_s3
            i_rest = [a + ki * b * dt for a, b in zip(i_rest, e_rest, strict=True)]
        i = [a + b for a, b in zip(i_on, i_rest, strict=True)]
        n = math.hypot(*i)
        if n > tr.cross_track_max_int_m_s2:
            i = [a * tr.cross_track_max_int_m_s2 / n for a in i]
        self._xt_int = i
        e_on, _ = split(e)
        if self._terminal_law(self.monitor.s_m) == "own":
            kp, kd = tr.terminal_own_kp_1_s2, tr.terminal_own_kd_1_s
        else:
            kp, kd = 0.0, tr.terminal_kd_1_s
        return tuple(
            a + tr.cross_track_kp_1_s2 * b + kp * eo - kd * c - tr.cross_track_kd_1_s * d + g
            for a, b, eo, c, d, g in zip(normal, e, e_on, vt_on, vc_rest, i, strict=True)
        )

    def _terminal_own(self, pos: Vec3, vel: Vec3, state: VehicleState, t) -> tuple[Vec3, Vec3]:
        """terminal_mode `own`: along `_terminal_axes` the position setpoint is the vehicle's
        own position and the velocity setpoint its own reported velocity, so the autopilot's
        position and velocity loops add nothing across the path there and the daemon's
        acceleration (kp e - kd v_track, on the track the positions draw) closes that loop
        alone: the reported velocity's wander does not reach the track."""
        p = state.position_m
        b = self._b_eff
        v = state.velocity_m_s
        raw = (v[0] + b[0], v[1] + b[1], v[2] + b[2])
        op, ov = list(pos), list(vel)
        for d in self._terminal_axes(t):
            cp = sum((p[k] - op[k]) * d[k] for k in range(len(d)))
            cv = sum((raw[k] - ov[k]) * d[k] for k in range(len(d)))
            for k in range(len(d)):
                op[k] += cp * d[k]
                ov[k] += cv * d[k]
        return (op[0], op[1], op[2]), (ov[0], ov[1], ov[2])

    def _terminal_velocity(self, vel: Vec3, t, b_now) -> Vec3:
        """The velocity setpoint over the final stretch: along `_terminal_axes` it carries the
        bias of now (`_terminal_bias`) instead of the low-passed one, which lags PX4 SIH's by
        0.1-0.2 m/s there: the autopilot's velocity loop, closed on its reported velocity,
        then holds the track's velocity across the path at the setpoint's (zero on the path)."""
        b = self.velocity_bias_m_s
        out = list(vel)
        for d in self._terminal_axes(t):
            c = _dot(b_now, d) - _dot(b, d)
            for k in range(len(d)):
                out[k] += c * d[k]
        return (out[0], out[1], out[2])

    def _cross_track(self, normal, state: VehicleState, pt, dt: float) -> tuple:
        """normal + a PI(D) on the cross-track error, in the plane normal to the path.

        The autopilot's own position loop is soft (PX4 MPC_XY_P 0.95) and a shortfall of the
        delivered acceleration in a long turn (real PX4 SIH: 0.4 m off in the turns) is a
        steady error to it. The integral lives in the path's normal plane and is re-projected
        every tick, so it turns with the path instead of staying fixed in the local frame.
        """
        tr = self.cfg.tracking
        dim = self.plan.dim
        t = pt.tangent
        p, v = state.position_m[:dim], state.velocity_m_s[:dim]
        e = [f - x for f, x in zip(pt.position_m, p, strict=True)]
        ve = _dot(v, t)
        v_perp = [a - ve * b for a, b in zip(v, t, strict=True)]
        i = self._xt_int
        along_i = _dot(i, t)
        i = [a - along_i * b for a, b in zip(i, t, strict=True)]
        if dt > 0.0:
            i = [a + tr.cross_track_ki_1_s3 * b * dt for a, b in zip(i, e, strict=True)]
            n = math.hypot(*i)
            if n > tr.cross_track_max_int_m_s2:
                i = [a * tr.cross_track_max_int_m_s2 / n for a in i]
        self._xt_int = i
        return tuple(
            a + tr.cross_track_kp_1_s2 * b - tr.cross_track_kd_1_s * c + d
            for a, b, c, d in zip(normal, e, v_perp, i, strict=True)
        )

    # --- accel mode ------------------------------------------------------------------------

    def _takeoff(self, state: VehicleState) -> TickResult:
        c = self.cfg.takeoff
        err = self.plan.takeoff_altitude_m - state.position_m[2]
        if abs(err) <= c.altitude_tolerance_m and abs(state.velocity_m_s[2]) < 0.5:
            return TickResult(
                HOLD_SETPOINT,
                Event.AIRBORNE,
                f"at {state.position_m[2]:.1f} m (target {self.plan.takeoff_altitude_m:.1f} m)",
            )
        vz = max(-c.climb_speed_m_s, min(c.climb_speed_m_s, 1.0 * err))
        if self.mode == "reference":
            # climb on the planned start: a velocity-only climb drifts (1.7 m on PX4 SIH), and
            # the speed-up line begins there
            o = self.plan.start_position_m
            return TickResult(
                Setpoint.pva_enu((o[0], o[1], state.position_m[2]), (0.0, 0.0, vz), (0.0, 0.0, 0.0))
            )
        return TickResult(Setpoint.velocity_enu((0.0, 0.0, vz)))

    def _accelerate(self, now_s: float, state: VehicleState) -> TickResult:
        c = self.cfg.control
        lim = self.cfg.vehicle
        if self._line_origin is None:
            self._line_origin = state.position_m
            self.record.accelerating_started_s = now_s
        o, u, p, v = self._line_origin, self._dir3, state.position_m, state.velocity_m_s
        e = tuple(pi - oi for pi, oi in zip(p, o, strict=True))
        along_e = sum(x * y for x, y in zip(e, u, strict=True))
        along_v = sum(x * y for x, y in zip(v, u, strict=True))
        perp_e = [x - along_e * y for x, y in zip(e, u, strict=True)]
        perp_v = [x - along_v * y for x, y in zip(v, u, strict=True)]
        speed = self.plan.cruise_speed_m_s
        a_along = max(
            -c.accelerate_m_s2, min(c.accelerate_m_s2, c.speed_hold_gain_1_s * (speed - along_v))
        )
        lateral = [
            -c.cross_track_kp_1_s2 * pe - c.cross_track_kd_1_s * pv
            for pe, pv in zip(perp_e, perp_v, strict=True)
        ]
        if self.plan.dim == 2:
            lateral[2] = self._altitude_hold(state)
        a_acc, clipped = saturate(
            tuple(lateral),
            tuple(a_along * x for x in u),
            lim.max_accel_horizontal_m_s2,
            lim.max_accel_vertical_m_s2,
        )
        if self._blend_start_s is None and along_v >= c.handover_speed_fraction * speed:
            self._blend_start_s = now_s
        if self._blend_start_s is None:
            return self._accel_result(a_acc, clipped, None)
        w = 1.0 if c.handover_blend_s <= 0.0 else (now_s - self._blend_start_s) / c.handover_blend_s
        a_gen, gclipped, cmd = self._guided_accel(now_s, state)
        if w >= 1.0 or cmd.complete:
            self.record.guiding_started_s = now_s
            self._last_accel = a_gen
            return TickResult(
                Setpoint.accel_enu(a_gen),
                Event.AT_SPEED,
                f"{along_v:.2f} m/s along the start direction, GENEX in control",
                cmd,
                a_gen,
            )
        w = max(0.0, w)
        a = tuple((1.0 - w) * x + w * y for x, y in zip(a_acc, a_gen, strict=True))
        return self._accel_result(a, clipped or gclipped, cmd)

    def _guide(self, now_s: float, state: VehicleState) -> TickResult:
        a, clipped, cmd = self._guided_accel(now_s, state)
        if cmd.complete:
            self._arrive(now_s, state)
            return TickResult(
                HOLD_SETPOINT,
                Event.ARRIVED,
                f"destination passed {self.record.miss_distance_m:.2f} m away",
                cmd,
            )
        return self._accel_result(a, clipped, cmd)

    def _brake(self, now_s: float, state: VehicleState) -> TickResult:
        c = self.cfg.brake
        if state.speed_m_s < c.stop_speed_m_s:
            if self._rest_since_s is None:
                self._rest_since_s = now_s
            if now_s - self._rest_since_s >= c.settle_s:
                return TickResult(
                    HOLD_SETPOINT,
                    Event.AT_REST,
                    f"below {c.stop_speed_m_s:g} m/s for {c.settle_s:g} s",
                )
        else:
            self._rest_since_s = None
        if now_s - self._phase_start[State.BRAKING] > c.timeout_s:
            return TickResult(
                HOLD_SETPOINT,
                Event.AT_REST,
                f"still {state.speed_m_s:.2f} m/s after {c.timeout_s:g} s of "
                "braking; handing over to the autopilot's hold",
            )
        return TickResult(HOLD_SETPOINT)

    # --- the stop after a clearance trip (reference mode) ------------------------------------

    def _start_stop(self, now_s: float, state: VehicleState, reason: str) -> TickResult:
        """A clearance trip while flying the reference path: stop along the path, then hold.

        A velocity-zero hold stops on a straight line from where the trip found the vehicle: on
        the approach to an obstacle the planned path curves around, that line runs into it (PX4
        in 2 m/s of wind: up to 1 m inside), and the drag feed-forward dropped at once leaves the
        wind to the autopilot's slow integrator. The stop instead decelerates along the planned
        (clear) path from the vehicle's foot point with position + velocity + acceleration
        setpoints (the curvature and the learned drag fed forward, both fading with the speed),
        and the position setpoint then holds the stop point. The trip's event follows once the
        vehicle is at rest there (or the stop's limits are reached): the flight still ends in
        the hold and is never complete.
        """
        s0 = self.monitor.s_m
        v0 = max(self._along(state, s0), 0.0)
        self._stop = _Stop(now_s, s0, v0, self._stop_decel(s0, v0), reason)
        self.record.stop_reason = reason
        return self._stop_step(now_s, state)

    def _stop_decel(self, s0_m: float, v0_m_s: float) -> float:
        """The stop's deceleration [m/s²]: the smaller acceleration limit (it fits along any
        direction of the path), harder (up to the horizontal limit) when the path itself comes
        within the flight's margin of an obstacle before that stop's end (an obstacle the route
        was not planned around): the stop then ends before it."""
        lim = self.cfg.vehicle
        decel = min(lim.max_accel_horizontal_m_s2, lim.max_accel_vertical_m_s2)
        if v0_m_s <= 0.0:
            return decel
        ref, margin = self.plan.reference, self.cfg.monitor.min_clearance_m
        length = v0_m_s * v0_m_s / (2.0 * decel)
        steps = max(2, int(length / 0.05) + 1)
        for k in range(1, steps + 1):
            ds = length * k / steps
            if clearance_m(ref.at(s0_m + ds).position_m, self.mission.obstacles) <= margin:
                need = v0_m_s * v0_m_s / (2.0 * max(ds - 0.05, 1e-3))
                return min(max(decel, need), lim.max_accel_horizontal_m_s2)
        return decel

    def _stop_setpoint(self, now_s: float, state: VehicleState) -> tuple[Setpoint, Vec3]:
        """The stopping trajectory at now_s: s(τ) = s0 + v0 τ - d τ²/2 until v = 0; the pva
        setpoint and its position (math frame). The cross-track PI of the flight goes on (its
        integral holds the wind across the path the autopilot's integrator has not taken)."""
        st = self._stop
        assert st is not None
        ref = self.plan.reference
        tau = min(now_s - st.t0_s, st.v0_m_s / st.decel_m_s2)
        v = max(st.v0_m_s - st.decel_m_s2 * tau, 0.0)
        pt = ref.at(st.s0_m + st.v0_m_s * tau - 0.5 * st.decel_m_s2 * tau * tau)
        t, k = pt.tangent, pt.curvature_1_m
        a_t = (-st.decel_m_s2 if v > 0.0 else 0.0) + self._drag_1_s * v
        # the turn at the vehicle's own speed along the path (it lags the stop's): fed the
        # stop's, a vehicle still faster than it would run wide of the curve
        vc = min(max(_dot(state.velocity_m_s, t), 0.0), 1.2 * st.v0_m_s) if v > 0.0 else 0.0
        acc = [a_t * ti + vc * vc * ki for ti, ki in zip(t, k, strict=True)]
        # the cross-track PI toward the path's line through the stop point (not along it: the
        # autopilot's position loop takes the along-path gap)
        q = state.position_m[: self.plan.dim]
        along = _dot([a - b for a, b in zip(q, pt.position_m, strict=True)], t)
        line = tuple(a + along * b for a, b in zip(pt.position_m, t, strict=True))
        foot = PathPoint(pt.s_m, line, t, k, pt.waypoint_index)
        dt = 0.0 if self._last_now_s is None else min(max(now_s - self._last_now_s, 0.0), 0.1)
        self._last_now_s = now_s
        acc = list(self._cross_track(acc, state, foot, dt))
        vel = [v * ti for ti in t]
        b = self.velocity_bias_m_s
        if self.plan.dim == 2:
            alt = self.plan.altitude_m if self.plan.altitude_m is not None else 0.0
            p3: Vec3 = (pt.position_m[0], pt.position_m[1], alt)
            v3: Vec3 = (vel[0] + b[0], vel[1] + b[1], 0.0)
            a3: Vec3 = (acc[0], acc[1], 0.0)
        else:
            p3 = (pt.position_m[0], pt.position_m[1], pt.position_m[2])
            v3 = (vel[0] + b[0], vel[1] + b[1], vel[2] + b[2])
            a3 = (acc[0], acc[1], acc[2])
        return Setpoint.pva_enu(p3, v3, a3), p3

    def _stop_step(self, now_s: float, state: VehicleState) -> TickResult:
        """One tick of the stop: its setpoint, or the trip's event once at rest or at a limit
        (brake.timeout_s; the vehicle more than twice monitor.max_path_distance_m from the stop's
        setpoint: it does not follow it)."""
        st = self._stop
        assert st is not None
        c = self.cfg.brake
        sp, p = self._stop_setpoint(now_s, state)
        gap = math.dist(state.position_m, p)
        ended = now_s - st.t0_s >= st.v0_m_s / st.decel_m_s2
        if ended and state.speed_m_s < c.stop_speed_m_s:
            if st.rest_since_s is None:
                st.rest_since_s = now_s
        else:
            st.rest_since_s = None
        why = None
        if st.rest_since_s is not None and now_s - st.rest_since_s >= c.settle_s:
            why = f"stopped along the path {gap:.2f} m from its stop point"
        elif now_s - st.t0_s > c.timeout_s:
            why = (
                f"still {state.speed_m_s:.2f} m/s after {c.timeout_s:g} s of stopping along "
                "the path"
            )
        elif gap > 2.0 * self.cfg.monitor.max_path_distance_m:
            why = f"{gap:.2f} m from the stop along the path: not following it"
        if why is None:
            self._last_accel = (0.0, 0.0, 0.0)
            return TickResult(sp)
        reason = f"{st.reason}; {why}; holding"
        self.record.stop_reason = reason
        return TickResult(HOLD_SETPOINT, Event.CLEARANCE_BREACH, reason)

    # --- pieces ----------------------------------------------------------------------------

    def _altitude_hold(self, state: VehicleState) -> float:
        c = self.cfg.control
        alt = self.plan.altitude_m if self.plan.altitude_m is not None else state.position_m[2]
        return (
            c.altitude_kp_1_s2 * (alt - state.position_m[2])
            - c.altitude_kd_1_s * (state.velocity_m_s[2])
        )

    def _guided_accel(
        self, now_s: float, state: VehicleState
    ) -> tuple[Vec3, bool, GuidanceCommand]:
        c = self.cfg.control
        lim = self.cfg.vehicle
        speed_ref = self.plan.cruise_speed_m_s
        p, v = state.position_m, state.velocity_m_s
        prev_index = self.guidance.waypoint_index
        # only on the last leg: at a gate the next leg's command follows at once, a faded
        # approach would only make that switching spike larger
        last_leg = self.guidance.waypoint_index >= len(self.plan.waypoints) - 1
        fade_s = c.terminal_fade_s if last_leg else 0.0
        if self.plan.dim == 2:
            cmd = self.guidance.step(now_s, (p[0], p[1]), (v[0], v[1]))
            an, faded = _faded(cmd, fade_s)
            normal: Vec3 = (an[0], an[1], 0.0)
            sp = math.hypot(v[0], v[1])
            uh = (v[0] / sp, v[1] / sp) if sp > 0.1 else (self._dir3[0], self._dir3[1])
            at = c.speed_hold_gain_1_s * (speed_ref - sp)
            extra: Vec3 = (at * uh[0], at * uh[1], 0.0)
            normal = (normal[0], normal[1], self._altitude_hold(state))
        else:
            cmd = self.guidance.step(now_s, p, v)
            an, faded = _faded(cmd, fade_s)
            normal = (an[0], an[1], an[2])
            sp = math.hypot(*v)
            u = tuple(x / sp for x in v) if sp > 0.1 else self._dir3
            at = c.speed_hold_gain_1_s * (speed_ref - sp)
            extra = (at * u[0], at * u[1], at * u[2])
        a, clipped = saturate(
            normal, extra, lim.max_accel_horizontal_m_s2, lim.max_accel_vertical_m_s2
        )
        if cmd.switched:
            for i in range(prev_index, min(cmd.waypoint_index, len(self.record.reached_at_s))):
                self.record.reached_at_s[i] = now_s
        self.record.waypoint_index = cmd.waypoint_index
        self.record.range_m = cmd.range_m
        # the guidance's own clip counts unless the fade brought the command back down
        return a, clipped or (cmd.saturated and not faded), cmd

    def _accel_result(self, a: Vec3, clipped: bool, cmd: GuidanceCommand | None) -> TickResult:
        rec = self.record
        rec.ticks += 1
        rec.saturated_ticks += int(clipped)
        rec.peak_accel_m_s2 = max(rec.peak_accel_m_s2, math.hypot(*a))
        self._last_accel = a
        return TickResult(Setpoint.accel_enu(a), command=cmd, accel_enu_m_s2=a)

    def _track(self, state: VehicleState) -> None:
        """Clearance and closest approach to the destination, from every trusted state."""
        dim = self.plan.dim
        p = state.position_m
        pd = p[:dim]
        rec = self.record
        # the monitor measured it from the same state and obstacles a moment ago
        rec.min_clearance_m = min(rec.min_clearance_m, self.monitor.clearance_m)
        rec.last_position_m = p
        if self.mode == "reference":
            last_leg = self.plan.reference.waypoint_index_at(self.monitor.s_m) >= len(
                self.plan.waypoints
            ) - 1 and self.monitor.s_m > self.plan.reference.s_handover_m
        else:
            last_leg = self.guidance.waypoint_index >= len(self.plan.waypoints) - 1
        if last_leg and rec.arrived_s is None:
            dest = self.plan.waypoints[-1].position_m
            prev = self._prev_pos[:dim] if self._prev_pos is not None else pd
            rec.miss_distance_m = min(rec.miss_distance_m, segment_distance_m(dest, prev, pd))
        self._prev_pos = p

    def _arrive(self, now_s: float, state: VehicleState) -> None:
        rec = self.record
        rec.arrived_s = now_s
        dest_dir = self.plan.waypoints[-1].direction
        v = state.velocity_m_s[: self.plan.dim]
        h, pch = heading_pitch_rad(v)
        fh, fp = heading_pitch_rad(dest_dir)
        rec.final_heading_error_deg = math.degrees(wrap_angle_rad(h - fh))
        if self.plan.dim == 3:
            rec.final_pitch_error_deg = math.degrees(pch - fp)

    def summary_fields(self) -> dict:
        """The monitor's part of the end summary: commanded and achieved peak acceleration,
        path tracking, the closest obstacle (1-based) and what stopped the flight."""
        mon, rec = self.monitor, self.record
        c = mon.closest

        def r(x: float) -> float | None:
            return round(x, 3) if math.isfinite(x) else None

        return {
            "setpoint_mode": self.mode,
            "commanded_peak_accel_m_s2": r(rec.peak_accel_m_s2),
            "achieved_peak_accel_m_s2": r(mon.peak_achieved_accel_m_s2),
            "max_path_distance_m": r(mon.max_path_distance_m),
            "min_predicted_clearance_m": r(mon.min_predicted_clearance_m),
            "closest_obstacle": c.obstacle,
            "closest_obstacle_clearance_m": r(c.clearance_m),
            "closest_obstacle_at_m": [round(x, 2) for x in c.position_m] if c.position_m else None,
            "clearance_breached": mon.breached,
            "clearance": mon.clearance_line(),
            "stop_reason": rec.stop_reason,
            "max_velocity_bias_m_s": r(self.max_velocity_bias_m_s),
        }

    @property
    def distance_to_go_m(self) -> float:
        """Range to the current waypoint plus the remaining legs [m]."""
        rec = self.record
        wps = self.plan.waypoints
        k = min(rec.waypoint_index, len(wps))
        if k >= len(wps) or rec.last_position_m is None:
            return 0.0
        total = math.dist(rec.last_position_m[: self.plan.dim], wps[k].position_m)
        for a, b in zip(wps[k:], wps[k + 1 :], strict=False):
            total += math.dist(a.position_m, b.position_m)
        return total


@dataclass(slots=True)
class _Stop:
    """The stop along the path after a clearance trip: started at t0_s [s] from arc length s0_m
    [m] at v0_m_s [m/s] along the path, decelerating at decel_m_s2; the trip's reason."""

    t0_s: float
    s0_m: float
    v0_m_s: float
    decel_m_s2: float
    reason: str
    rest_since_s: float | None = None


def _dot(v, u) -> float:
    """v · u over u's 2 or 3 components (v may be longer: a 3D state on a 2D path)."""
    if len(u) == 2:
        return v[0] * u[0] + v[1] * u[1]
    return v[0] * u[0] + v[1] * u[1] + v[2] * u[2]


def _faded(cmd: GuidanceCommand, fade_s: float) -> tuple[tuple[float, ...], bool]:
    """The normal command, faded linearly to zero over the last fade_s of the final leg
    (core.guidance.faded_command: the pre-flight check flies the same fade)."""
    return faded_command(cmd, fade_s)


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in p) + ")"
