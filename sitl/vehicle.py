"""The built-in vehicle: a PX4 or ArduPilot Copter stand-in as a pure state machine (sans-I/O).

Messages and the time go in, messages come out:

    vehicle = Vehicle(Autopilot.ARDUPILOT, config, now_s=0.0)
    outs = vehicle.handle(msg, now_s, link=0)   # a decoded MAVLink message from link 0
    outs += vehicle.tick(now_s)                 # advance physics, failsafes, streams

Each `Out` carries a pymavlink message and the link it goes to (None: every link). No sockets,
no clocks, no logging here: `genex_sitl.server` owns those. This module holds the state, the
entry points and `HANDLERS` (message type -> handler); the handlers and rules live in
`genex_sitl.commands` (COMMAND_LONG/INT, parameters, fence, PING/TIMESYNC),
`genex_sitl.setpoints` (SET_POSITION_TARGET_LOCAL_NED), `genex_sitl.modes` (modes, arming, the
per-mode controllers) and `genex_sitl.ground` (per-step rules and failsafes). Per-flavor
differences are fields of `genex_sitl.flavors.Flavor` (its `policy` is the row of
`genex_companion.mavlink.autopilot.POLICIES` the companion uses too); the autopilot-side
controllers are in `genex_sitl.control`, the physics in `genex_sitl.dynamics`, the telemetry
messages in `genex_sitl.telemetry`, the fence in `genex_sitl.fence`.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.geodesy import GeodeticPoint, LocalFrame, model_for_autopilot
from genex_companion.mavlink.autopilot import (
    Autopilot,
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
        system_id: int = 1,
    ) -> None:
        if not 1 <= system_id <= 250:
            raise ValueError(f"system id {system_id}: expected 1..250")
        self.autopilot = autopilot
        self.system_id = system_id
        self.flavor = FLAVORS[autopilot]
        self.cfg = config
        self.fcfg = config.flavor(autopilot)
        self.params = ParamStore(self.flavor.params, self.fcfg.params)
        for name in ("MAV_SYS_ID", "MAV_SYSID"):  # read only: the id the vehicle sends with
            if name in self.params:
                self.params.values[name] = float(system_id)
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
        self.mode = self.flavor.boot_mode  # what the HEARTBEAT shows (PX4 nav_state)
        self.user_mode = self.mode  # what a user last chose (PX4 nav_state_user_intention)
        self.mode_after_disarm: str | None = None
        self.land_detected = False
        self.text_id = 0  # STATUSTEXT.id of the last chunked text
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
        self.next_heartbeat_s = now_s + self.flavor.first_heartbeat_s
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
        period = self.flavor.timesync_period_s
        if period is not None and now_s >= self.next_timesync_s:
            out.append(Out(M.MAVLink_timesync_message(0, int((now_s - self.boot_s) * 1e9))))
            self.next_timesync_s += period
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
        """A STATUSTEXT; longer than 50 bytes: MAVLink 2 chunks with one id, as PX4 sends."""
        data = text.encode()
        if len(data) <= 50:
            self.pending.append(Out(M.MAVLink_statustext_message(severity, data), link))
            return
        self.text_id = self.text_id % 65535 + 1
        for seq, i in enumerate(range(0, len(data), 50)):
            chunk = M.MAVLink_statustext_message(severity, data[i : i + 50], self.text_id, seq)
            self.pending.append(Out(chunk, link))

    def _ack(self, out: list[Out], msg: Msg, link: int, command: int, result: int) -> None:
        ack = M.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        out.append(Out(ack, link))

    def _p(self, name: str) -> float:
        return self.params[name]

    def _named(self, entry: tuple[str | None, float]) -> float:
        """A limit from the flavor's ParamNames: parameter × scale (no parameter: the scale)."""
        name, scale = entry
        return scale if name is None else self._p(name) * scale

    def limits(self) -> control.Limits:
        """The autopilot's controller limits from its live parameters."""
        n = self.flavor.names
        return control.Limits(
            accel_h_m_s2=self._named(n.accel_h),
            accel_z_m_s2=self._named(n.accel_z),
            decel_z_m_s2=self._named(n.decel_z),
            speed_h_m_s=self._named(n.speed_h),
            speed_up_m_s=self._named(n.speed_up),
            speed_dn_m_s=self._named(n.speed_dn),
            jerk_m_s3=self._named(n.jerk),
            tilt_max_rad=math.radians(self._named(n.tilt_max_deg)),
            yaw_rate_max_rad_s=math.radians(self._named(n.yaw_rate_deg_s)),
        )

    # ----------------------------------------------------------------- HEARTBEAT, streams
    def _booting(self, now_s: float) -> bool:
        return now_s - self.boot_s < self.flavor.boot_status_s

    def _heartbeat(self, now_s: float) -> Msg:
        f = self.flavor
        booting = self._booting(now_s)
        pos_ctrl = now_s - self.last_pos_ctrl_s < 0.2
        seen = self.last_setpoint_s > -math.inf
        base = f.base_mode(self.mode, self.armed, pos_ctrl, booting, seen)
        if booting:
            status = f.boot_status
        elif self.armed and self.failsafe and f.failsafe_status is not None:
            status = f.failsafe_status
        elif self.armed and not (
            f.active_only_when_flying and self.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        ):
            status = M.MAV_STATE_ACTIVE
        elif (
            not self.armed
            and f.offboard_lost_status is not None
            and self.mode == f.offboard_mode
            and not self._offboard_signal(now_s)
        ):
            status = f.offboard_lost_status  # PX4: disarmed in OFFBOARD with no setpoint
        else:
            status = M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR,
            self.autopilot.mav_autopilot,
            base,
            f.policy.custom_mode(self.mode),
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
