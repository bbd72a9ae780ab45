"""The built-in vehicle: a PX4 or ArduPilot Copter stand-in as a pure state machine (sans-I/O).

Messages and the time go in, messages come out:

    vehicle = Vehicle(Autopilot.ARDUPILOT, config, now_s=0.0)
    outs = vehicle.handle(msg, now_s, link=0)   # a decoded MAVLink message from link 0
    outs += vehicle.tick(now_s)                 # advance physics, failsafes, streams

Each `Out` carries a pymavlink message and the link it goes to (None: every link). No sockets,
no clocks, no logging here: `genex_sitl.server` owns those. Per-flavor differences are looked up in
`genex_sitl.flavors`; the autopilot-side controllers are in `genex_sitl.control`, the physics in
`genex_sitl.dynamics`, the telemetry messages in `genex_sitl.telemetry`, the fence in
`genex_sitl.fence`.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    ACC_IGNORE_BITS,
    FORCE_SET_BIT,
    POS_IGNORE_BITS,
    VEL_IGNORE_BITS,
    YAW_IGNORE_BIT,
    YAW_RATE_IGNORE_BIT,
    Autopilot,
    UnknownModeError,
    custom_mode_for,
    mode_from_set_mode_params,
)

from . import control, telemetry
from .config import FenceCircle, VehicleConfig
from .dynamics import (
    G_M_S2,
    BodyState,
    ConstantSpeed,
    FeedForwardMultirotor,
    Multirotor,
    wrap_pi,
)
from .fence import FenceItem, FenceServer
from .flavors import (
    ATTITUDE,
    AUTOPILOT_VERSION,
    EXTENDED_SYS_STATE,
    FLAVORS,
    GLOBAL_POSITION_INT,
    GPS_GLOBAL_ORIGIN,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    STREAMABLE,
    SYS_STATUS,
)
from .outgoing import Out
from .params import ParamStore, from_wire, wire_value

M = mavlink2
Msg = mavlink2.MAVLink_message

EARTH_RADIUS_M = 6378137.0
MAX_STREAM_HZ = 100.0
FORCE_MAGIC = 21196.0  # COMPONENT_ARM_DISARM param2: force arm/disarm
# Heading error -> yaw rate (trace: a 90 deg turn in 1.7 s at <= 71 deg/s).
YAW_GAIN_PER_S = 3.5
# Touchdown to "landed" (ArduCopter trace: ground hit at 20.4 s, disarmed in LAND at 22.5 s).
LAND_DETECT_S = {Autopilot.ARDUPILOT: 2.1, Autopilot.PX4: 1.0}


# REQUEST_DATA_STREAM groups (ArduPilot's SRx_ streams), for MAVProxy-style clients.
_DATA_STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, EXTENDED_SYS_STATE),
    M.MAV_DATA_STREAM_POSITION: (LOCAL_POSITION_NED, GLOBAL_POSITION_INT),
    M.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
}
_DATA_STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(x for v in _DATA_STREAMS.values() for x in v)


@dataclass(frozen=True)
class Setpoint:
    """A parsed SET_POSITION_TARGET_LOCAL_NED in absolute local NED (None: group ignored)."""

    pos_ned_m: tuple[float, float, float] | None
    vel_ned_m_s: tuple[float, float, float] | None
    acc_ned_m_s2: tuple[float, float, float] | None
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    received_s: float


@dataclass
class _Ctrl:
    """What the autopilot's controllers are doing."""

    kind: str = "idle"  # idle, hold, setpoint, takeoff, land, rtl, manual
    hold_pos: tuple[float, float, float] | None = None  # None while braking
    takeoff_alt_m: float = 0.0
    takeoff_cmd_s: float = 0.0
    takeoff_xy: tuple[float, float] = (0.0, 0.0)
    phase: str = ""
    yaw_target_rad: float | None = None


class Vehicle:
    """A PX4 or ArduPilot multirotor: MAVLink in, MAVLink out, time passed in."""

    def __init__(
        self,
        autopilot: Autopilot,
        config: VehicleConfig,
        *,
        now_s: float,
        unix_time_offset_s: float = 0.0,
    ) -> None:
        self.autopilot = autopilot
        self.flavor = FLAVORS[autopilot]
        self.cfg = config
        self.fcfg = config.flavor(autopilot)
        self.params = ParamStore(self.flavor.params, self.fcfg.params)
        self.boot_s = now_s
        self.unix_offset_s = unix_time_offset_s
        self.sim_s = now_s
        self.dt_s = 1.0 / config.physics_rate_hz
        heading = math.radians(config.heading_deg)
        self.body = BodyState(yaw_rad=wrap_pi(heading))
        self.model: Multirotor | FeedForwardMultirotor
        if self.flavor.feedforward_dynamics:
            self.model = FeedForwardMultirotor(config.feedforward, self.body)
            self.pid: control.Px4Control | None = control.Px4Control()
        else:
            self.model = Multirotor(config.multirotor, self.body)
            self.pid = None
        self.cspeed: ConstantSpeed | None = None
        if config.model != "multirotor":
            dims = 2 if config.model.endswith("2d") else 3
            self.cspeed = ConstantSpeed(self.body, config.constant_speed_m_s, dims)
        self.cspeed_active = False
        self.rng = random.Random(config.noise.seed)
        self.mode = self.flavor.boot_mode
        self.armed = False
        self.failsafe = False
        self.ctrl = _Ctrl()
        self.setpoint: Setpoint | None = None
        self.last_setpoint_s = -math.inf
        self.stream_start_s = -math.inf  # PX4: start of the current > 2 Hz setpoint stream
        self.setpoints_dropped = 0
        self.input_errors = 0  # messages a handler could not use (see handle)
        self.ekf_ready = False
        self.home = (config.home.lat_deg, config.home.lon_deg, config.home.alt_m)
        self.home_local = (0.0, 0.0, 0.0)
        self.origin = self.home
        self.landed_state = M.MAV_LANDED_STATE_ON_GROUND
        self.flown = False
        self.ground_since_s = now_s
        self.touchdown_s: float | None = None
        self.last_pos_ctrl_s = -math.inf
        self.prev_demand = (0.0, 0.0, 0.0)
        self.streams: dict[int, dict[int, list[float]]] = {}
        self.next_heartbeat_s = now_s + (1.0 if autopilot is Autopilot.ARDUPILOT else 0.0)
        self.next_timesync_s = now_s + 10.0
        self.fence_server = FenceServer(config.fence)
        self.pending: list[Out] = []
        self.events: list[str] = []  # for the runner's log (mode changes, failsafes)
        self._sync_fence_param()

    # ----------------------------------------------------------------- time and links
    def time_boot_ms(self, now_s: float) -> int:
        return max(0, int((now_s - self.boot_s) * 1000.0))

    def time_usec(self, now_s: float) -> int:
        return max(0, int((now_s - self.boot_s) * 1e6))

    def add_link(self, link: int) -> None:
        """Declare a link; it gets the flavor's default streams (PX4: LOCAL_POSITION_NED ...)."""
        if link in self.streams:
            return
        self.streams[link] = {
            mid: [1.0 / hz, self.sim_s] for mid, hz in self.flavor.default_streams_hz.items()
        }

    # ----------------------------------------------------------------- main entry points
    def handle(self, msg: Msg, now_s: float, link: int = 0) -> list[Out]:
        """React to one decoded message from `link`. Never raises on odd content."""
        self.add_link(link)
        out: list[Out] = []
        kind = msg.get_type()
        handler = (
            self._on_mission
            if kind.startswith("MISSION_")
            else getattr(self, "_on_" + kind.lower(), None)
        )
        if handler is not None:
            # Last line of defence: a field value no handler anticipated drops the message, but
            # is counted and logged (the fuzz test asserts none happen), never silently eaten.
            try:
                handler(msg, now_s, link, out)
            except (ValueError, TypeError, OverflowError, IndexError, KeyError) as exc:
                self.input_errors += 1
                self.events.append(f"dropped {kind}: {exc!r}")
        out.extend(self.pending)
        self.pending.clear()
        return out

    def tick(self, now_s: float) -> list[Out]:
        """Advance the physics and the rules to now_s; emit due heartbeats and streams."""
        while self.sim_s + self.dt_s <= now_s + 1e-9:
            self.sim_s += self.dt_s
            self._rules(self.sim_s)
            self._physics(self.sim_s)
        out = list(self.pending)
        self.pending.clear()
        if now_s >= self.next_heartbeat_s:
            out.append(Out(self._heartbeat(now_s)))
            self.next_heartbeat_s += 1.0
            if self.next_heartbeat_s < now_s:
                self.next_heartbeat_s = now_s + 1.0
        if self.autopilot is Autopilot.ARDUPILOT and now_s >= self.next_timesync_s:
            out.append(Out(M.MAVLink_timesync_message(0, int((now_s - self.boot_s) * 1e9))))
            self.next_timesync_s += 10.0
        for link, table in self.streams.items():
            for mid, entry in table.items():
                interval, due = entry
                if now_s < due:
                    continue
                entry[1] = due + interval if due + interval > now_s else now_s + interval
                m = telemetry.build(self, mid, now_s)
                if m is not None:
                    out.append(Out(m, link))
        self.fence_server.tick(now_s, out)
        return out

    def truth_row(self) -> tuple:
        s = self.body
        return (
            round(self.sim_s - self.boot_s, 4),
            s.north_m,
            s.east_m,
            s.down_m,
            s.vn_m_s,
            s.ve_m_s,
            s.vd_m_s,
            self.mode,
            int(self.armed),
        )

    # ----------------------------------------------------------------- small helpers
    @property
    def airborne(self) -> bool:
        return not self.body.on_ground

    def _text(self, severity: int, text: str, link: int | None = None) -> None:
        self.pending.append(Out(M.MAVLink_statustext_message(severity, text.encode()[:50]), link))

    def _ack(self, out: list[Out], msg: Msg, link: int, command: int, result: int) -> None:
        ack = M.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        out.append(Out(ack, link))

    def _p(self, name: str) -> float:
        return self.params[name]

    def limits(self) -> control.Limits:
        """The autopilot's controller limits from its live parameters."""
        if self.autopilot is Autopilot.ARDUPILOT:
            return control.Limits(
                accel_h_m_s2=self._p("WPNAV_ACCEL") / 100.0,
                accel_z_m_s2=self._p("PILOT_ACCEL_Z") / 100.0,
                decel_z_m_s2=0.6 * self._p("WPNAV_ACCEL_Z") / 100.0,
                speed_h_m_s=self._p("WPNAV_SPEED") / 100.0,
                speed_up_m_s=self._p("WPNAV_SPEED_UP") / 100.0,
                speed_dn_m_s=self._p("WPNAV_SPEED_DN") / 100.0,
                jerk_m_s3=self._p("PSC_JERK_XY"),
                tilt_max_rad=math.radians(self._p("ANGLE_MAX") / 100.0),
                yaw_rate_max_rad_s=math.radians(70.0),
            )
        return control.Limits(
            accel_h_m_s2=self._p("MPC_ACC_HOR_MAX"),
            accel_z_m_s2=self._p("MPC_ACC_UP_MAX"),
            decel_z_m_s2=0.5 * self._p("MPC_ACC_DOWN_MAX"),
            speed_h_m_s=self._p("MPC_XY_VEL_MAX"),
            speed_up_m_s=self._p("MPC_Z_VEL_MAX_UP"),
            speed_dn_m_s=self._p("MPC_Z_VEL_MAX_DN"),
            jerk_m_s3=self._p("MPC_JERK_MAX"),
            tilt_max_rad=math.radians(self._p("MPC_TILTMAX_AIR")),
            yaw_rate_max_rad_s=math.radians(self._p("MPC_YAWRAUTO_MAX")),
        )

    # ----------------------------------------------------------------- HEARTBEAT, streams
    def _booting(self, now_s: float) -> bool:
        return now_s - self.boot_s < self.flavor.boot_status_s

    def _heartbeat(self, now_s: float) -> Msg:
        booting = self._booting(now_s)
        pos_ctrl = now_s - self.last_pos_ctrl_s < 0.2
        base = self.flavor.base_mode(self.mode, self.armed, pos_ctrl, booting)
        if booting:
            status = M.MAV_STATE_BOOT
        elif self.autopilot is Autopilot.PX4:
            if self.armed:
                status = M.MAV_STATE_CRITICAL if self.failsafe else M.MAV_STATE_ACTIVE
            else:
                status = M.MAV_STATE_STANDBY
        else:
            # STANDBY whenever the land detector says landed (trace), ACTIVE otherwise.
            flying = self.armed and self.landed_state != M.MAV_LANDED_STATE_ON_GROUND
            status = M.MAV_STATE_ACTIVE if flying else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR,
            self.autopilot.mav_autopilot,
            base,
            custom_mode_for(self.autopilot, self.mode),
            status,
            3,
        )

    def _latlon(self, north_m: float, east_m: float) -> tuple[float, float]:
        lat0, lon0, _ = self.origin
        lat = lat0 + math.degrees(north_m / EARTH_RADIUS_M)
        lon = lon0 + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon

    def _local_from_latlon(self, lat: float, lon: float) -> tuple[float, float]:
        lat0, lon0, _ = self.origin
        north = math.radians(lat - lat0) * EARTH_RADIUS_M
        east = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        return north, east

    def _noisy(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        s, n = self.body, self.cfg.noise
        pos, vel = [s.north_m, s.east_m, s.down_m], [s.vn_m_s, s.ve_m_s, s.vd_m_s]
        att = [s.roll_rad, s.pitch_rad, s.yaw_rad]
        if n.enabled:
            pos = [x + self.rng.gauss(0.0, n.position_std_m) for x in pos]
            vel = [x + self.rng.gauss(0.0, n.velocity_std_m_s) for x in vel]
            att = [x + self.rng.gauss(0.0, n.attitude_std_rad) for x in att]
            att[2] = wrap_pi(att[2])
        return tuple(pos), tuple(vel), tuple(att)

    # ----------------------------------------------------------------- rules (per physics step)
    def _armable_now(self, now_s: float, mode: str | None = None) -> bool:
        return self._arm_refusal(now_s, mode or self.mode) is None

    def _arm_refusal(self, now_s: float, mode: str) -> str | None:
        """The STATUSTEXT of the first failing arming check, or None when arming is allowed."""
        f, up_s = self.flavor, now_s - self.boot_s
        ap = self.autopilot is Autopilot.ARDUPILOT
        if ap and self._p("ARMING_CHECK") == 0:
            return None
        if up_s < self.fcfg.attitude_ready_s:
            return (
                "Arm: AHRS: EKF3 still initialising"
                if ap
                else ("Arming denied: Resolve system health failures first")
            )
        if not f.mode_allows_arming(mode):
            return "Arm: Mode not armable" if ap else "Arming denied: mode not armable"
        if f.needs_position(mode) and not self.ekf_ready:
            return (
                "Arm: Need Position Estimate"
                if ap
                else ("Preflight Fail: No valid global position")
            )
        if not ap and mode == "OFFBOARD" and not self._offboard_available(now_s):
            return "Arming denied: offboard signal lost"
        return None

    def _offboard_available(self, now_s: float) -> bool:
        """PX4: setpoints have streamed at > 2 Hz for offboard_min_stream_s (1 s, the PX4 docs'
        rule) and are still coming (0: PX4 Commander's own check, any fresh setpoint)."""
        fresh = now_s - self.last_setpoint_s <= 0.5
        return fresh and now_s - self.stream_start_s >= self.fcfg.offboard_min_stream_s

    def _rules(self, now_s: float) -> None:
        if self.flavor.position_controlled(self.mode):
            self.last_pos_ctrl_s = now_s  # HEARTBEAT GUIDED_ENABLED lags a mode change (trace)
        if not self.ekf_ready and now_s - self.boot_s >= self.fcfg.ekf_ready_s:
            self.ekf_ready = True
            self._home_set(now_s, text="EKF3 IMU0 is using GPS" if self._ap else None)
        if self.armed and self.mode == self.flavor.offboard_mode:
            self._setpoint_loss(now_s)
        self._ground_rules(now_s)

    @property
    def _ap(self) -> bool:
        return self.autopilot is Autopilot.ARDUPILOT

    def _home_set(self, now_s: float, text: str | None) -> None:
        if text:
            self._text(M.MAV_SEVERITY_INFO, text)
        for mid in (HOME_POSITION, GPS_GLOBAL_ORIGIN) if self._ap else (HOME_POSITION,):
            m = telemetry.build(self, mid, now_s)
            if m is not None:
                self.pending.append(Out(m))

    def _setpoint_loss(self, now_s: float) -> None:
        if self._ap:
            sp = self.setpoint
            if (
                self.ctrl.kind == "setpoint"
                and sp is not None
                and now_s - sp.received_s > self._p("GUID_TIMEOUT")
                and (sp.vel_ned_m_s is not None or sp.acc_ned_m_s2 is not None)
            ):
                if sp.pos_ned_m is None:
                    self._start_hold()  # GUIDED stays; velocity/accel targets zeroed: brake
                else:
                    self.setpoint = Setpoint(sp.pos_ned_m, None, None, sp.yaw_rad, None, now_s)
                self.events.append(
                    f"GUID_TIMEOUT: stopping at t={now_s - self.boot_s:.3f}s, "
                    f"last setpoint t={sp.received_s - self.boot_s:.3f}s"
                )
        elif now_s - self.last_setpoint_s > self._p("COM_OF_LOSS_T"):
            self.failsafe = True
            self._enter_mode(self.flavor.hold_mode, now_s)
            self._text(M.MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self.events.append(
                f"offboard loss: failsafe to AUTO.LOITER at t={now_s - self.boot_s:.3f}s, "
                f"last setpoint t={self.last_setpoint_s - self.boot_s:.3f}s"
            )

    def _ground_rules(self, now_s: float) -> None:
        s = self.body
        if not self.armed:
            self.landed_state = (
                M.MAV_LANDED_STATE_ON_GROUND if s.on_ground else M.MAV_LANDED_STATE_IN_AIR
            )
            return
        if not s.on_ground:
            self.flown = True
            self.ground_since_s = now_s
            self.touchdown_s = None
            if self.ctrl.kind == "land" or (self.ctrl.kind == "rtl" and self.ctrl.phase == "land"):
                self.landed_state = M.MAV_LANDED_STATE_LANDING
            elif self.ctrl.kind == "takeoff":
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            else:
                self.landed_state = M.MAV_LANDED_STATE_IN_AIR
            return
        # On the ground and armed.
        if self.touchdown_s is None and self.flown:
            self.touchdown_s = now_s
            if self._ap:
                speed = s.touchdown_speed_m_s
                self._text(M.MAV_SEVERITY_INFO, f"SIM Hit ground at {speed:.6f} m/s")
        if self.ctrl.kind == "takeoff":
            spool_end = self.ctrl.takeoff_cmd_s + self.fcfg.takeoff_spool_s
            if now_s >= spool_end - 0.1:
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            return
        landing = self.ctrl.kind == "land" or (
            self.ctrl.kind == "rtl" and self.ctrl.phase == "land"
        )
        if self.touchdown_s is None:  # armed and never flown: the pre-flight auto-disarm
            delay = self._p("DISARM_DELAY") if self._ap else self._p("COM_DISARM_PRFLT")
            if delay > 0 and now_s - self.ground_since_s >= delay:
                self._disarm(now_s, reason="auto")
            return
        # Landed after a flight: the land detector needs a moment, then the flavor's disarm.
        detect_s = LAND_DETECT_S[self.autopilot]
        if now_s - self.touchdown_s < detect_s:
            return
        self.landed_state = M.MAV_LANDED_STATE_ON_GROUND
        if self._ap:  # LAND disarms at once; elsewhere DISARM_DELAY (0: never)
            delay = 0.0 if landing else (self._p("DISARM_DELAY") or None)
        else:  # COM_DISARM_LAND (negative: never)
            delay = self._p("COM_DISARM_LAND") if self._p("COM_DISARM_LAND") >= 0 else None
        if delay is not None and now_s - self.touchdown_s - detect_s >= delay:
            self._disarm(now_s, reason="auto")

    # ----------------------------------------------------------------- physics + controllers
    def _physics(self, now_s: float) -> None:
        lim = self.limits()
        if self.pid is not None:
            s = self.body
            self.pid.measured_acc = (s.an_m_s2, s.ae_m_s2, s.ad_m_s2)
            if s.on_ground or not self.armed:
                self.pid.reset()  # PX4 resets its integrators while landed
        demand, yaw_rate, motors = self._demand(now_s, lim)
        if self.cspeed is not None and self.cspeed_active:
            self.cspeed.step(self.dt_s, demand)
            self.prev_demand = demand
            return
        self.model.step(
            self.dt_s,
            demand,
            yaw_rate,
            motors_on=motors,
            tilt_max_rad=lim.tilt_max_rad,
            wind_ned_m_s=self.cfg.wind_ned_m_s,
        )
        # Controllers slew from their last demand clipped to what the tilt limit can deliver,
        # so leaving a saturated accel setpoint does not wind the jerk limiter up.
        h_max = (G_M_S2 - demand[2]) * math.tan(lim.tilt_max_rad)
        h = math.hypot(demand[0], demand[1])
        k = h_max / h if h > h_max > 0 else 1.0
        self.prev_demand = (demand[0] * k, demand[1] * k, demand[2]) if motors else (0.0, 0.0, 0.0)

    def _demand(
        self, now_s: float, lim: control.Limits
    ) -> tuple[tuple[float, float, float], float, bool]:
        """The autopilot's acceleration demand (NED, gravity excluded), yaw rate, motors on."""
        s, c = self.body, self.ctrl
        if not self.armed:
            return (0.0, 0.0, 0.0), 0.0, False
        pos = (s.north_m, s.east_m, s.down_m)
        vel = (s.vn_m_s, s.ve_m_s, s.vd_m_s)
        if c.kind == "setpoint" and self.setpoint is not None:
            demand = self._setpoint_demand(now_s, lim, pos, vel)
        elif c.kind == "takeoff":
            if now_s < c.takeoff_cmd_s + self.fcfg.takeoff_spool_s:
                return (0.0, 0.0, 0.0), 0.0, True
            target = (c.takeoff_xy[0], c.takeoff_xy[1], -c.takeoff_alt_m)
            up = lim.speed_up_m_s if self._ap else self._p("MPC_TKO_SPEED")
            demand = control.position_demand(
                target,
                None,
                pos,
                vel,
                lim,
                self.prev_demand,
                self.dt_s,
                speed_up_m_s=up,
                pid=self.pid,
            )
            if -s.down_m >= c.takeoff_alt_m - 0.1:
                self._takeoff_done(now_s)
        elif c.kind == "land" or (c.kind == "rtl" and c.phase == "land"):
            demand = self._land_demand(lim, pos, vel)
        elif c.kind == "rtl":
            demand = self._rtl_demand(now_s, lim, pos, vel)
        elif c.kind == "hold":
            if c.hold_pos is None:
                demand = control.velocity_demand(
                    (0.0, 0.0, 0.0), None, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
                )
                if math.hypot(vel[0], vel[1]) < 0.2 and abs(vel[2]) < 0.3:
                    c.hold_pos = pos
            else:
                demand = control.position_demand(
                    c.hold_pos, None, pos, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
                )
            if self._throttle_low() and self.mode in ("LOITER", "POSHOLD"):
                # SITL default RC: throttle stick low, LOITER descends at the pilot's rate.
                demand = (demand[0], demand[1], self._pilot_vertical(vel, s.on_ground))
                if c.hold_pos is not None:
                    c.hold_pos = (c.hold_pos[0], c.hold_pos[1], pos[2])
        elif c.kind == "manual":
            demand = (0.0, 0.0, self._pilot_vertical(vel, s.on_ground))
        else:
            demand = (0.0, 0.0, 0.0)
        return demand, self._yaw_rate(lim, vel), True

    def _yaw_rate(self, lim: control.Limits, vel: tuple[float, float, float]) -> float:
        """Yaw rate demand: a yaw or yaw-rate setpoint if one is obeyed, else the auto yaw."""
        sp = self.setpoint if self.ctrl.kind == "setpoint" else None
        max_rate = lim.yaw_rate_max_rad_s
        if sp is not None and sp.yaw_rad is not None:
            err = wrap_pi(sp.yaw_rad - self.body.yaw_rad)
            return control.clamp(YAW_GAIN_PER_S * err, -max_rate, max_rate)
        if sp is not None and sp.yaw_rate_rad_s is not None:
            return control.clamp(sp.yaw_rate_rad_s, -max_rate, max_rate)
        return self._auto_yaw(lim, vel)

    def _throttle_low(self) -> bool:
        return self._ap and self.fcfg.rc_throttle == "low"

    def _pilot_vertical(self, vel: tuple[float, float, float], on_ground: bool) -> float:
        """Vertical accel demand of a manual-throttle mode: hold, or sink with the stick low."""
        if on_ground and self._throttle_low():
            return 0.0
        vz = self._pilot_dn() if self._throttle_low() else 0.0
        a_max = self._p("PILOT_ACCEL_Z") / 100.0 if self._ap else self._p("MPC_ACC_DOWN_MAX")
        return control.clamp(control.VEL_GAIN_Z_PER_S * (vz - vel[2]), -a_max, a_max)

    def _pilot_dn(self) -> float:
        if not self._ap:
            return self._p("MPC_Z_VEL_MAX_DN")
        dn = self._p("PILOT_SPEED_DN") or self._p("PILOT_SPEED_UP")
        return dn / 100.0

    def _auto_yaw(self, lim: control.Limits, vel: tuple[float, float, float]) -> float:
        """ArduPilot WP_YAW_BEHAVIOR 2: face the direction of travel; PX4 holds its heading."""
        if not self._ap or self._p("WP_YAW_BEHAVIOR") == 0 or self.body.on_ground:
            return 0.0
        if math.hypot(vel[0], vel[1]) < 1.0:
            return 0.0
        err = wrap_pi(math.atan2(vel[1], vel[0]) - self.body.yaw_rad)
        return max(-lim.yaw_rate_max_rad_s, min(lim.yaw_rate_max_rad_s, YAW_GAIN_PER_S * err))

    def _setpoint_demand(self, now_s, lim, pos, vel):
        sp = self.setpoint
        assert sp is not None
        if self.pid is not None and (sp.pos_ned_m is not None or sp.vel_ned_m_s is not None):
            # PX4: position P + velocity PID with the setpoint's velocity and accel fed forward.
            if self.cspeed_active:
                self._stop_cspeed()
            return self.pid.demand(
                sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, pos, vel, None, lim, self.dt_s
            )
        if sp.pos_ned_m is not None:
            if self.cspeed_active:
                self._stop_cspeed()
            return control.position_demand(
                sp.pos_ned_m,
                sp.vel_ned_m_s,
                pos,
                vel,
                lim,
                self.prev_demand,
                self.dt_s,
                accel_ff=sp.acc_ned_m_s2,
            )
        if sp.vel_ned_m_s is not None:
            if self.cspeed_active:
                self._stop_cspeed()
            return control.velocity_demand(
                sp.vel_ned_m_s, sp.acc_ned_m_s2, vel, lim, self.prev_demand, self.dt_s
            )
        acc = sp.acc_ned_m_s2 or (0.0, 0.0, 0.0)
        if self.cspeed is not None and not self.cspeed_active and self.airborne:
            self.cspeed.start()
            self.cspeed_active = True
        if self.flavor.jerk_limits_accel_setpoints:
            # ArduCopter shapes accel targets with PSC_JERK_XY (trace: 27 deg of tilt in 0.96 s).
            acc = control.slew(acc, self.prev_demand, lim.jerk_m_s3 * self.dt_s)
        return acc

    def _stop_cspeed(self) -> None:
        self.cspeed_active = False
        s = self.body
        self.model.reset_lag((0.0, 0.0, 0.0))
        s.on_ground = s.down_m >= 0.0

    def _land_demand(self, lim, pos, vel):
        c = self.ctrl
        if c.hold_pos is None:
            c.hold_pos = pos
        alt = -pos[2]
        if self._ap:
            if alt > self._p("LAND_ALT_LOW") / 100.0:
                speed = (self._p("LAND_SPEED_HIGH") or self._p("WPNAV_SPEED_DN")) / 100.0
            else:
                speed = self._p("LAND_SPEED") / 100.0
        else:
            speed = self._p("MPC_LAND_SPEED")
        if self.pid is not None:
            # PX4: the descent speed is a velocity setpoint of its PID loop (drag is not
            # compensated by the dynamics, the integrator does it).
            g = self.pid.g
            vn, ve = g.xy_p * (c.hold_pos[0] - pos[0]), g.xy_p * (c.hold_pos[1] - pos[1])
            return self.pid.demand(None, (vn, ve, speed), None, pos, vel, None, lim, self.dt_s)
        h = control.position_demand(
            (c.hold_pos[0], c.hold_pos[1], pos[2]),
            None,
            pos,
            vel,
            lim,
            self.prev_demand,
            self.dt_s,
        )
        az = control.clamp(2.0 * (speed - vel[2]), -lim.accel_z_m_s2, lim.accel_z_m_s2)
        return (h[0], h[1], az)

    def _rtl_demand(self, now_s, lim, pos, vel):
        c = self.ctrl
        rtl_alt = (self._p("RTL_ALT") / 100.0) if self._ap else self._p("RTL_RETURN_ALT")
        alt = max(rtl_alt, c.takeoff_alt_m)
        hn, he, _ = self.home_local
        if c.phase == "climb":
            target = (
                pos[0] if c.hold_pos is None else c.hold_pos[0],
                pos[1] if c.hold_pos is None else c.hold_pos[1],
                -alt,
            )
            if c.hold_pos is None:
                c.hold_pos = pos
            if -pos[2] >= alt - 0.3:
                c.phase = "return"
        else:
            target = (hn, he, -alt)
            if math.hypot(pos[0] - hn, pos[1] - he) < 1.0 and math.hypot(vel[0], vel[1]) < 0.5:
                c.phase, c.hold_pos = "land", (hn, he, pos[2])
                self.landed_state = M.MAV_LANDED_STATE_LANDING
        return control.position_demand(
            target, None, pos, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
        )

    def _takeoff_done(self, now_s: float) -> None:
        c = self.ctrl
        target = (c.takeoff_xy[0], c.takeoff_xy[1], -c.takeoff_alt_m)
        self.landed_state = M.MAV_LANDED_STATE_IN_AIR
        if self.flavor.takeoff_mode is not None and self.mode == self.flavor.takeoff_mode:
            self._enter_mode(self.flavor.hold_mode, now_s)  # PX4: AUTO.TAKEOFF -> AUTO.LOITER
        else:
            self.ctrl = _Ctrl(kind="hold", hold_pos=target)
        if self.ctrl.kind == "hold":
            self.ctrl.hold_pos = target

    # ----------------------------------------------------------------- modes and arming
    def _start_hold(self) -> None:
        self.ctrl = _Ctrl(kind="hold")
        if self.cspeed_active:
            self._stop_cspeed()

    def _enter_mode(self, mode: str, now_s: float) -> None:
        """Switch mode (already validated) and set up its controller."""
        prev = self.mode
        self.mode = mode
        f = self.flavor
        if f.position_controlled(mode):
            # GUIDED_ENABLED shows at once on entering a position mode; it clears ~1 s late.
            self.last_pos_ctrl_s = now_s
        kind = f.controller(mode)
        if kind == "offboard":  # ArduPilot holds until a setpoint; PX4 flies the last one
            if not self._ap:
                self._set_ctrl("setpoint")
            elif self.airborne:
                self._start_hold()
            else:
                self._set_ctrl("idle")
        elif kind == "takeoff":
            self._start_takeoff(now_s, self._p("MIS_TAKEOFF_ALT"))
        elif kind == "hold":
            self._start_hold()
        else:
            self._set_ctrl(kind)
            self.ctrl.phase = "climb" if kind == "rtl" else ""
        if mode != prev:
            self.events.append(f"mode {prev} -> {mode}")
            if f.extra_heartbeat_on_mode_change:
                self.pending.append(Out(self._heartbeat(now_s)))

    def _set_ctrl(self, kind: str) -> None:
        self.ctrl = _Ctrl(kind=kind)
        if kind != "setpoint" and self.cspeed_active:
            self._stop_cspeed()

    def _start_takeoff(self, now_s: float, alt_m: float) -> None:
        s = self.body
        self.ctrl = _Ctrl(
            kind="takeoff",
            takeoff_alt_m=max(alt_m, 0.5),
            takeoff_cmd_s=now_s,
            takeoff_xy=(s.north_m, s.east_m),
        )
        if self.airborne:
            self.ctrl.takeoff_cmd_s = now_s - self.fcfg.takeoff_spool_s

    def _request_mode(self, mode: str, now_s: float) -> str | None:
        """Validate and enter a mode; returns the refusal text or None when done."""
        ap = self._ap
        if self.armed and self.flavor.needs_position(mode) and not self.ekf_ready:
            return (
                f"Mode change to {mode} failed: requires position"
                if ap
                else (f"Switching to {mode} is currently not available")
            )
        if not ap and mode == "OFFBOARD" and not self._offboard_available(now_s):
            return "Switching to Offboard is currently not available"
        if not ap and mode in ("AUTO.MISSION",):
            return "Switching to Mission is currently not available"
        if ap and mode in ("AUTO", "SMART_RTL") and self.armed:
            return f"Mode change to {mode} failed: no mission"
        self.failsafe = False
        self._enter_mode(mode, now_s)
        return None

    def _arm(self, now_s: float, force: bool) -> tuple[int, str | None]:
        if self.armed:
            return M.MAV_RESULT_ACCEPTED, None
        refusal = None if force else self._arm_refusal(now_s, self.mode)
        if refusal is not None:
            return self.flavor.arm_refused_result, refusal
        self.armed = True
        self.flown = False
        self.ground_since_s = now_s
        self.touchdown_s = None
        self.events.append("armed")
        self._text(
            M.MAV_SEVERITY_INFO, "Arming motors" if self._ap else "Armed by external command"
        )
        if self.ekf_ready:  # home is reset at arming (both autopilots)
            s = self.body
            lat, lon = self._latlon(s.north_m, s.east_m)
            self.home = (lat, lon, self.origin[2] - s.down_m)
            self.home_local = (s.north_m, s.east_m, s.down_m)
            self._home_set(now_s, text=None)
        self._enter_mode(self.mode, now_s)  # re-initialise the mode's controller
        return M.MAV_RESULT_ACCEPTED, None

    def _disarm(self, now_s: float, reason: str) -> None:
        self.armed = False
        self.failsafe = False
        self.ctrl = _Ctrl()
        if self.cspeed_active:
            self._stop_cspeed()
        self.events.append(f"disarmed ({reason})")
        self._text(
            M.MAV_SEVERITY_INFO,
            "Disarming motors"
            if self._ap
            else (
                "Disarmed by auto-disarm on land"
                if reason == "auto"
                else "Disarmed by external command"
            ),
        )

    # ----------------------------------------------------------------- message handlers
    def _for_us(self, msg: Msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, 1) and tc in (0, 1)

    def _on_heartbeat(self, msg, now_s, link, out) -> None:
        # ArduPilot routes other systems' HEARTBEATs to its other links (the GCS's, per trace).
        if self._ap and msg.get_srcSystem() != 1 and len(self.streams) > 1:
            out.append(Out(None, None, raw=bytes(msg.get_msgbuf()), exclude_link=link))

    def _on_command_long(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        self._command(msg, msg.command, params, now_s, link, out)

    def _on_command_int(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(msg, msg.command, params, now_s, link, out)

    def _command(self, msg, cmd: int, p: tuple[float, ...], now_s, link, out) -> None:
        ack = lambda result: self._ack(out, msg, link, cmd, result)  # noqa: E731
        accepted, ap = M.MAV_RESULT_ACCEPTED, self._ap
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isclose(_f(p[1]), FORCE_MAGIC)
            if _f(p[0]) == 1.0:
                result, text = self._arm(now_s, force)
                ack(result)
                if text:
                    self._text(M.MAV_SEVERITY_CRITICAL, text, link if ap else None)
            elif _f(p[0]) == 0.0:
                if not self.armed:
                    ack(accepted)
                elif self.airborne and not force:
                    ack(self.flavor.arm_refused_result)
                    self._text(
                        M.MAV_SEVERITY_CRITICAL,
                        "Disarm: vehicle is flying" if ap else "Disarming denied: not landed",
                    )
                else:
                    self._disarm(now_s, "command")
                    ack(accepted)
            else:
                ack(M.MAV_RESULT_DENIED)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            try:
                mode = mode_from_set_mode_params(self.autopilot, _f(p[0]), _f(p[1]), p[2])
            except (UnknownModeError, ValueError, OverflowError):
                ack(M.MAV_RESULT_DENIED if not ap else M.MAV_RESULT_FAILED)
                return
            refusal = self._request_mode(mode, now_s)
            ack(accepted if refusal is None else self.flavor.mode_refused_result)
            if refusal:
                self._text(M.MAV_SEVERITY_WARNING if ap else M.MAV_SEVERITY_CRITICAL, refusal, link)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            self._cmd_takeoff(p, now_s, link, ack)
        elif cmd == M.MAV_CMD_NAV_LAND:
            refusal = self._request_mode(self.flavor.land_mode, now_s)
            ack(accepted if refusal is None else M.MAV_RESULT_FAILED)
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            refusal = self._request_mode(self.flavor.rtl_mode, now_s)
            ack(accepted if refusal is None else M.MAV_RESULT_FAILED)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._cmd_interval(p, now_s, link, ack)
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            self._cmd_request_message(_msg_id(p[0]), now_s, link, ack, out)
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            ack(accepted)
            out.append(Out(telemetry.build(self, AUTOPILOT_VERSION, now_s), link))
        elif cmd == M.MAV_CMD_GET_HOME_POSITION:
            ack(accepted)
            m = telemetry.build(self, HOME_POSITION, now_s)
            if m is not None:
                out.append(Out(m, link))
        else:
            ack(M.MAV_RESULT_UNSUPPORTED)

    def _cmd_takeoff(self, p, now_s, link, ack) -> None:
        if self._ap:
            # Copter do_user_takeoff: GUIDED (or a takeoff-capable mode), armed, still landed.
            alt = _f(p[6])
            # inf would be a climb that never ends: refused like a negative altitude.
            ok = self.mode == "GUIDED" and self.armed and not self.airborne
            ok = ok and math.isfinite(alt) and alt > 0
            if not ok:
                ack(M.MAV_RESULT_FAILED)
                return
            self._start_takeoff(now_s, alt)
            ack(M.MAV_RESULT_ACCEPTED)
            return
        # PX4: param7 is the AMSL altitude (NaN: MIS_TAKEOFF_ALT above home).
        alt_amsl = p[6]
        if alt_amsl is None or not math.isfinite(alt_amsl):
            rel = self._p("MIS_TAKEOFF_ALT")
        else:
            rel = alt_amsl - self.home[2]
        if not self.ekf_ready:
            ack(M.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        self.failsafe = False
        self._enter_mode("AUTO.TAKEOFF", now_s)
        self._start_takeoff(now_s, max(rel, 1.0))
        ack(M.MAV_RESULT_ACCEPTED)

    def _cmd_interval(self, p, now_s, link, ack) -> None:
        mid, interval_us = _msg_id(p[0]), _f(p[1])
        if mid not in STREAMABLE or mid in self.flavor.denied_streams:
            ack(M.MAV_RESULT_DENIED)
            if self._ap:
                self._text(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({mid})", link)
            return
        table = self.streams.setdefault(link, {})
        if interval_us < 0:
            table.pop(mid, None)
        else:
            if interval_us == 0:
                hz = self.flavor.default_rate_hz.get(mid, 1.0)
                if hz <= 0:
                    table.pop(mid, None)
                    ack(M.MAV_RESULT_ACCEPTED)
                    return
                interval_s = 1.0 / hz
            else:
                interval_s = max(interval_us / 1e6, 1.0 / MAX_STREAM_HZ)
            table[mid] = [interval_s, now_s]
        ack(M.MAV_RESULT_ACCEPTED)

    def _cmd_request_message(self, mid, now_s, link, ack, out) -> None:
        if mid == AUTOPILOT_VERSION or (
            mid in STREAMABLE and mid not in self.flavor.denied_streams
        ):
            ack(M.MAV_RESULT_ACCEPTED)
            m = telemetry.build(self, mid, now_s)
            if m is not None:  # HOME_POSITION before home is set: accepted, nothing sent (trace)
                out.append(Out(m, link))
            return
        if mid == 0:
            ack(M.MAV_RESULT_ACCEPTED)
            out.append(Out(self._heartbeat(now_s), link))
            return
        ack(M.MAV_RESULT_DENIED)
        if self._ap:
            self._text(M.MAV_SEVERITY_INFO, f"No ap_message for mavlink id ({mid})", link)

    def _on_request_data_stream(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg) or msg.req_stream_id not in _DATA_STREAMS:
            return
        table = self.streams.setdefault(link, {})
        for mid in _DATA_STREAMS[msg.req_stream_id]:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                table.pop(mid, None)
            else:
                table[mid] = [1.0 / min(msg.req_message_rate, MAX_STREAM_HZ), now_s]

    def _on_set_position_target_local_ned(self, msg, now_s, link, out) -> None:
        if msg.target_system not in (0, 1):
            return
        sp = self._parse_setpoint(msg, now_s)
        f = self.flavor
        if sp is None:
            self.setpoints_dropped += 1
            if (
                f.bad_setpoint_stops
                and self.mode == f.offboard_mode
                and self.airborne
                and self.armed
            ):
                self._start_hold()  # ArduPilot: GUIDED re-inits to a stop; no ACK (trace)
            return
        if not self._ap and now_s - self.last_setpoint_s > 0.5:
            self.stream_start_s = now_s
        self.last_setpoint_s = now_s
        if self.mode != f.offboard_mode or not self.armed:
            if not self._ap:
                self.setpoint = sp  # PX4 keeps the latest for when OFFBOARD engages
            return
        if f.setpoints_need_airborne and not self.airborne:
            return  # ArduPilot: ignored on the ground (use NAV_TAKEOFF)
        prev, self.setpoint = self.setpoint, sp
        if self.ctrl.kind != "setpoint":
            self.ctrl = _Ctrl(kind="setpoint")
        if prev is None or _kind(prev) != _kind(sp):
            self.prev_demand = (0.0, 0.0, 0.0)  # a new sub-mode starts its shaping afresh

    def _parse_setpoint(self, msg, now_s: float) -> Setpoint | None:
        """Apply the flavor's frame and type_mask rules; None means rejected."""
        f, mask, frame = self.flavor, msg.type_mask, msg.coordinate_frame
        if frame not in f.accepted_frames or mask & FORCE_SET_BIT:
            return None
        groups = []
        for bits, vals in (
            (POS_IGNORE_BITS, (msg.x, msg.y, msg.z)),
            (VEL_IGNORE_BITS, (msg.vx, msg.vy, msg.vz)),
            (ACC_IGNORE_BITS, (msg.afx, msg.afy, msg.afz)),
        ):
            used = mask & bits
            if used == bits:
                groups.append(None)
            elif used == 0:
                if not all(math.isfinite(v) for v in vals):
                    return None  # NaN in a used field: never a wrong setpoint
                groups.append(tuple(float(v) for v in vals))
            else:
                # Partial group: ArduPilot drops the whole group; PX4 drops the message.
                if not self._ap:
                    return None
                groups.append(None)
        pos, vel, acc = groups
        if pos is None and vel is None and acc is None:
            return None
        s = self.body
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
            rot = lambda v: (v[0] * cy - v[1] * sy, v[0] * sy + v[1] * cy, v[2])  # noqa: E731
            vel = rot(vel) if vel else None
            acc = rot(acc) if acc else None
            if pos:
                r = rot(pos)
                pos = (s.north_m + r[0], s.east_m + r[1], s.down_m + r[2])
        elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED and pos:
            pos = (s.north_m + pos[0], s.east_m + pos[1], s.down_m + pos[2])
        yaw = None if mask & YAW_IGNORE_BIT or not math.isfinite(msg.yaw) else float(msg.yaw)
        yaw_rate = (
            None
            if mask & YAW_RATE_IGNORE_BIT or not math.isfinite(msg.yaw_rate)
            else float(msg.yaw_rate)
        )
        return Setpoint(pos, vel, acc, yaw, yaw_rate, now_s)

    # parameters
    def _param_value(self, name: str, index: int) -> Msg:
        spec = self.params.specs[name]
        value = wire_value(self.params[name], spec.mav_type, bytewise=self.flavor.params_bytewise)
        return M.MAVLink_param_value_message(
            name.encode(), value, spec.mav_type, len(self.params.names), index
        )

    def _on_param_request_read(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        name = _name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params.names):
                return
            name = self.params.names[msg.param_index]
        if name not in self.params:
            return  # no reply at all (ArduCopter 4.7, per trace)
        index = 65535 if self._ap and msg.param_index < 0 else self.params.names.index(name)
        out.append(Out(self._param_value(name, index), link))

    def _on_param_request_list(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        for i, name in enumerate(self.params.names):
            out.append(Out(self._param_value(name, i), link))

    def _on_param_set(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        name = _name(msg.param_id)
        if name not in self.params or name in ("MAV_SYSID", "MAV_SYS_ID", "FENCE_TOTAL"):
            if name in self.params:  # read-only here: answer with the unchanged value
                out.append(Out(self._param_value(name, self.params.names.index(name)), link))
            return
        spec = self.params.specs[name]
        value = from_wire(msg.param_value, spec.mav_type, bytewise=self.flavor.params_bytewise)
        self.params.set(name, value)
        # Both autopilots broadcast the new value on every link.
        out.append(Out(self._param_value(name, self.params.names.index(name))))

    # fence (mission protocol, mission_type FENCE): genex_sitl.fence
    @property
    def fence(self) -> list[FenceItem]:
        return self.fence_server.items

    def fence_circles(self) -> list[FenceCircle]:
        return self.fence_server.circles()

    def _sync_fence_param(self) -> None:
        if "FENCE_TOTAL" in self.params:
            self.params.values["FENCE_TOTAL"] = float(len(self.fence_server.items))

    def _on_mission(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        event = self.fence_server.handle(msg, now_s, link, out)
        if event:
            self.events.append(event)
        self._sync_fence_param()

    # misc
    def _on_ping(self, msg, now_s, link, out) -> None:
        if msg.target_system == 0:
            out.append(
                Out(
                    M.MAVLink_ping_message(
                        msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                    ),
                    link,
                )
            )

    def _on_timesync(self, msg, now_s, link, out) -> None:
        if msg.tc1 == 0:
            out.append(
                Out(M.MAVLink_timesync_message(int((now_s - self.boot_s) * 1e9), msg.ts1), link)
            )


def _kind(sp: Setpoint) -> str:
    if sp.pos_ned_m is not None:
        return "pos"
    return "vel" if sp.vel_ned_m_s is not None else "acc"


def _f(value: float) -> float:
    """A command parameter as a float, NaN replaced by 0 (PX4 sends NaN for unused params)."""
    return 0.0 if value is None or value != value else float(value)


def _msg_id(value: float) -> int:
    """A message-id command parameter as an int; -1 (no such message) when it cannot be one.

    A peer may send inf or 1e38 here: the command must still get its DENIED ack.
    """
    v = _f(value)
    return int(v) if 0.0 <= v < 1 << 24 else -1


def _name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode(errors="replace")
    return str(param_id).split("\x00", 1)[0]
