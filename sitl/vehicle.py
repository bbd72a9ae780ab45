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
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.geodesy import GeodeticPoint, LocalFrame, model_for_autopilot
from genex_companion.mavlink.autopilot import (
    Autopilot,
    custom_mode_for,
)

from . import control, telemetry
from .commands import Commands
from .config import VehicleConfig
from .dynamics import (
    BodyState,
    ConstantSpeed,
    FeedForwardMultirotor,
    Multirotor,
    wrap_pi,
)
from .fence import FENCE_MESSAGES, FenceServer
from .flavors import (
    FLAVORS,
)
from .ground import GroundAndFailsafes
from .modes import Ctrl, Modes
from .outgoing import Out
from .params import ParamStore
from .setpoints import Setpoint, Setpoints

M = mavlink2
Msg = mavlink2.MAVLink_message


class Vehicle(Commands, Setpoints, Modes, GroundAndFailsafes):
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
        self.ctrl = Ctrl()
        self.setpoint: Setpoint | None = None
        self.last_setpoint_s = -math.inf
        self.stream_start_s = -math.inf  # PX4: start of the current > 2 Hz setpoint stream
        self.setpoints_dropped = 0
        self.input_errors = 0  # messages a handler could not use (see handle)
        self.ekf_ready = False
        self.home = (config.home.lat_deg, config.home.lon_deg, config.home.alt_m)
        self.home_local = (0.0, 0.0, 0.0)
        self.origin = self.home
        # The autopilot's own projection of GPS about its EKF origin (genex_companion.geodesy).
        self.frame = LocalFrame(GeodeticPoint(*self.origin), model_for_autopilot(autopilot.value))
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
        handler = HANDLERS.get(kind)
        if handler is not None:
            # Last line of defence: a field value no handler anticipated drops the message, but
            # is counted and logged (the fuzz test asserts none happen), never silently eaten.
            try:
                handler(self, msg, now_s, link, out)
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
        """Lat/lon (deg) of a local NED position, with the flavor's own flat-earth formula."""
        lat, lon, _ = self.frame.to_geodetic((north_m, east_m, 0.0))
        return float(lat), float(lon)

    def _local_from_latlon(self, lat: float, lon: float) -> tuple[float, float]:
        """Local north, east (m) of a lat/lon (deg): the inverse of _latlon."""
        ned = self.frame.to_ned(lat, lon, self.origin[2])
        return float(ned[0]), float(ned[1])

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

    @property
    def _ap(self) -> bool:
        return self.autopilot is Autopilot.ARDUPILOT

    # ----------------------------------------------------------------- physics + controllers

    # ----------------------------------------------------------------- modes and arming

    # ----------------------------------------------------------------- message handlers

    # parameters

    # fence (mission protocol, mission_type FENCE): genex_sitl.fence

    # misc


Handler = Callable[[Vehicle, Msg, float, int, list[Out]], None]
# Every message type the vehicle reacts to, and where (others are ignored, like an autopilot
# ignores what it does not implement).
HANDLERS: dict[str, Handler] = {
    "HEARTBEAT": Vehicle._on_heartbeat,
    "COMMAND_LONG": Vehicle._on_command_long,
    "COMMAND_INT": Vehicle._on_command_int,
    "REQUEST_DATA_STREAM": Vehicle._on_request_data_stream,
    "SET_POSITION_TARGET_LOCAL_NED": Vehicle._on_set_position_target_local_ned,
    "PARAM_REQUEST_READ": Vehicle._on_param_request_read,
    "PARAM_REQUEST_LIST": Vehicle._on_param_request_list,
    "PARAM_SET": Vehicle._on_param_set,
    "PING": Vehicle._on_ping,
    "TIMESYNC": Vehicle._on_timesync,
    **{kind: Vehicle._on_mission for kind in FENCE_MESSAGES},
}
