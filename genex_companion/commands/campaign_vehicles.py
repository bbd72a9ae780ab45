"""The campaign's autopilot models: the built-in vehicle's own loops and dynamics, driven by the
daemon's setpoints in memory (no MAVLink, no clock).

`AutopilotVehicle(Autopilot.PX4 | Autopilot.ARDUPILOT, position_enu_m)` is the part of
`genex_sitl.Vehicle` that answers a SET_POSITION_TARGET_LOCAL_NED once the vehicle is airborne
in OFFBOARD / GUIDED: the same functions with the same default parameters, so a refit of the
built-in vehicle moves the campaign with it.

* PX4: mc_pos_control's P position loop and PID velocity loop with the setpoint's velocity and
  acceleration fed forward (`genex_sitl.control.Px4Control`, PX4 1.17 default gains; an
  acceleration-only setpoint is passed on as the thrust direction), over the feed-forward
  dynamics fitted to PX4 1.17 SIH (`genex_sitl.dynamics.FeedForwardMultirotor`: linear drag
  1.2 m/s² per m/s nobody cancels, 0.14 s dead time, 0.08 s lag, the MPC_TILTMAX_AIR limit).
* ArduPilot: GUIDED's position -> velocity square-root controller, velocity P loop and jerk
  limit with the acceleration as feed-forward (`genex_sitl.control.position_demand`), jerk-
  limited acceleration targets, over the closed-loop multirotor (`genex_sitl.dynamics.
  Multirotor`: drag learned and cancelled after 0.1 s, ANGLE_MAX, tilt-rate limit).

`KinematicUnderLoops` puts the paper's constant-speed vehicle under PX4's loops, for flying the
reference setpoints on the kinematic model (`--model kinematic --setpoint-mode reference`).

This mirrors `genex_sitl.setpoints.Setpoints._setpoint_demand` and `genex_sitl.modes.Modes.
_physics` for the setpoint controller; tests/core/test_response.py flies both on one setpoint
stream and checks that they agree. Math frame outside (x east, y north, z up), NED inside.
"""

from __future__ import annotations

import functools
import math

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.runtime.control import HOLD_SETPOINT as HOLD
from genex_companion.runtime.control import Setpoint
from genex_sitl import control as ap
from genex_sitl.config import VehicleConfig
from genex_sitl.dynamics import BodyState, FeedForwardMultirotor, Multirotor
from genex_sitl.flavors import FLAVORS
from genex_sitl.vehicle import Vehicle

G_M_S2 = 9.80665
Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


@functools.cache
def flavor_limits(autopilot: Autopilot) -> ap.Limits:
    """The autopilot's controller limits from its default parameters (the built-in vehicle's)."""
    return Vehicle(autopilot, VehicleConfig(), now_s=0.0).limits()


class AutopilotVehicle:
    """An airborne multirotor under PX4's or ArduPilot's setpoint controller.

    `command(setpoint)` is a SET_POSITION_TARGET_LOCAL_NED arriving (the daemon's Setpoint, NED);
    `step(wind_enu_m_s)` advances one physics step of `dt_s` (the built-in vehicle's rate).
    `position_m`, `velocity_m_s` (math frame) read the true state, `demand_enu_m_s2` the last
    acceleration demand of the autopilot's loops (gravity excluded).
    """

    def __init__(
        self, autopilot: Autopilot, position_m: Vec3, config: VehicleConfig | None = None
    ) -> None:
        cfg = config or VehicleConfig()
        self.autopilot = autopilot
        self.name = f"{autopilot.value}-like"
        flavor = FLAVORS[autopilot]
        self.lim = flavor_limits(autopilot)
        self.dt_s = 1.0 / cfg.physics_rate_hz
        self.body = BodyState(
            north_m=position_m[1], east_m=position_m[0], down_m=-position_m[2], on_ground=False
        )
        self.model: FeedForwardMultirotor | Multirotor
        if flavor.feedforward_dynamics:
            self.model = FeedForwardMultirotor(cfg.feedforward, self.body)
            self.pid: ap.Px4Control | None = ap.Px4Control()
        else:
            self.model = Multirotor(cfg.multirotor, self.body)
            self.pid = None
        self.jerk_limits_accel = flavor.jerk_limits_accel_setpoints
        self._groups: tuple[Vec3 | None, Vec3 | None, Vec3 | None] = (None, ZERO, None)
        self._kind = "vel"
        self._holding = False
        self.prev_demand: Vec3 = ZERO
        self.demand_ned_m_s2: Vec3 = ZERO

    @property
    def position_m(self) -> Vec3:
        s = self.body
        return (s.east_m, s.north_m, -s.down_m)

    @property
    def velocity_m_s(self) -> Vec3:
        s = self.body
        return (s.ve_m_s, s.vn_m_s, -s.vd_m_s)

    @property
    def demand_enu_m_s2(self) -> Vec3:
        d = self.demand_ned_m_s2
        return (d[1], d[0], -d[2])

    def command(self, sp: Setpoint) -> None:
        """A new setpoint (type_mask groups as the daemon sends them: pva, accel, velocity)."""
        if sp.kind == "pva":
            groups = (sp.value_ned, sp.velocity_ned, sp.accel_ned)
            kind = "pos"
        elif sp.kind == "accel":
            groups, kind = (None, None, sp.value_ned), "acc"
        else:
            groups, kind = (None, sp.value_ned, None), "vel"
        if kind != self._kind:
            self.prev_demand = ZERO  # a new sub-mode starts its shaping afresh (genex_sitl)
        self._groups, self._kind = groups, kind

    def hold(self) -> None:
        """The flavor's hold mode (AUTO.LOITER, BRAKE), as the built-in vehicle flies it
        (genex_sitl.modes, kind "hold"): velocity zero until slower than 0.2 m/s horizontally
        and 0.3 m/s vertically, then a position hold where it is."""
        self.command(HOLD)
        self._holding = True

    def _demand(self, pos: Vec3, vel: Vec3) -> Vec3:
        slow = math.hypot(vel[0], vel[1]) < 0.2 and abs(vel[2]) < 0.3
        if self._holding and self._kind == "vel" and slow:
            self._groups, self._kind = (pos, None, None), "pos"
        pos_sp, vel_sp, acc_sp = self._groups
        lim, dt = self.lim, self.dt_s
        if self.pid is not None and (pos_sp is not None or vel_sp is not None):
            return self.pid.demand(pos_sp, vel_sp, acc_sp, pos, vel, None, lim, dt)
        if pos_sp is not None:
            return ap.position_demand(
                pos_sp, vel_sp, pos, vel, lim, self.prev_demand, dt, accel_ff=acc_sp
            )
        if vel_sp is not None:
            return ap.velocity_demand(vel_sp, acc_sp, vel, lim, self.prev_demand, dt)
        acc = acc_sp or ZERO
        if self.jerk_limits_accel:
            acc = ap.slew(acc, self.prev_demand, lim.jerk_m_s3 * dt)
        return acc

    def step(self, wind_m_s: Vec3 = ZERO) -> None:
        """One physics step in wind `wind_m_s` (math frame) [m/s]."""
        s, lim = self.body, self.lim
        if self.pid is not None:
            self.pid.measured_acc = (s.an_m_s2, s.ae_m_s2, s.ad_m_s2)
        demand = self._demand((s.north_m, s.east_m, s.down_m), (s.vn_m_s, s.ve_m_s, s.vd_m_s))
        self.model.step(
            self.dt_s,
            demand,
            0.0,
            motors_on=True,
            tilt_max_rad=lim.tilt_max_rad,
            wind_ned_m_s=(wind_m_s[1], wind_m_s[0], -wind_m_s[2]),
        )
        self.demand_ned_m_s2 = demand
        # the controllers slew from the last demand clipped to what the tilt can deliver
        h_max = (G_M_S2 - demand[2]) * math.tan(lim.tilt_max_rad)
        h = math.hypot(demand[0], demand[1])
        k = h_max / h if h > h_max > 0 else 1.0
        self.prev_demand = (demand[0] * k, demand[1] * k, demand[2])


class KinematicUnderLoops:
    """The paper's constant-speed vehicle (core.response.Kinematic) under PX4's position and
    velocity loops (no lag, no drag): the autopilot's acceleration demand from the setpoint, of
    which the vehicle follows the part normal to its velocity."""

    def __init__(self, kinematic, autopilot: Autopilot = Autopilot.PX4) -> None:
        self.k = kinematic
        self.lim = flavor_limits(autopilot)
        self.pid = ap.Px4Control()
        self._groups: tuple[Vec3 | None, Vec3 | None, Vec3 | None] = (None, None, ZERO)
        self.demand_enu_m_s2: Vec3 = ZERO
        self._prev_v: Vec3 | None = None

    @property
    def position_m(self) -> Vec3:
        return self.k.position_m

    @property
    def velocity_m_s(self) -> Vec3:
        return self.k.velocity_m_s

    def command(self, sp: Setpoint) -> None:
        if sp.kind == "pva":
            self._groups = (sp.value_ned, sp.velocity_ned, sp.accel_ned)
        elif sp.kind == "accel":
            self._groups = (None, None, sp.value_ned)
        else:
            self._groups = (None, sp.value_ned, None)

    def step(self, dt_s: float) -> None:
        p, v = self.k.position_m, self.k.velocity_m_s
        pos, vel = (p[1], p[0], -p[2]), (v[1], v[0], -v[2])
        if self._prev_v is not None:
            pv = self._prev_v
            self.pid.measured_acc = tuple((a - b) / dt_s for a, b in zip(vel, pv, strict=True))
        self._prev_v = vel
        d = self.pid.demand(*self._groups, pos, vel, None, self.lim, dt_s)
        a = (d[1], d[0], -d[2])
        self.demand_enu_m_s2 = a
        self.k.step(dt_s, a)
