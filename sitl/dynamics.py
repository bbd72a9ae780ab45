"""Vehicle dynamics of the built-in vehicle (pure floats, time step passed in, no I/O).

Two models, both in the local NED frame of MAVLink (x north, y east, z down, origin at home on
the ground):

* `Multirotor` (ArduCopter): a point mass. The autopilot's acceleration demand (NED, gravity
  excluded: a demand of 0 hovers) is followed through a first-order lag; the autopilot
  compensates the drag it sees (with a short lag: GUIDED closes the loop on acceleration), and
  the horizontal thrust is limited by the tilt limit, so at the limit the achieved acceleration
  is g·tan(tilt) minus drag, as on the ArduCopter trace.
* `FeedForwardMultirotor` (PX4 with SIH): the demand only sets the thrust direction, after a
  dead time and a first-order lag, clipped to the tilt limit; nothing cancels the drag, so the
  achieved acceleration is the demand minus k·v (SIH_KDV), as on the PX4 1.17 recording.
  Ground contact: the vehicle rests on z = 0 until the demand lifts it; touching down stops it.
  Optional wind (changes the air-relative velocity that drag acts on) and a seeded noise source
  for what the sensors report live in the vehicle, not here.
* `ConstantSpeed`: the paper's constant-speed kinematic model (2D or 3D, from
  `genex_companion.core.kinematics`): speed fixed, only the part of the demand normal to the
  velocity turns it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from genex_companion.core.kinematics import planar_step, spatial_step

G_M_S2 = 9.80665


@dataclass(frozen=True)
class MultirotorParams:
    """Physical model constants (the autopilot's limits come from its parameters)."""

    accel_lag_s: float = 0.05  # first-order lag of the thrust response
    drag_linear_per_s: float = 0.3  # drag accel = k1·v + k2·v·|v| (air-relative)
    drag_quadratic_per_m: float = 0.03
    drag_comp_lag_s: float = 0.1  # how fast the autopilot's loops pick up a drag change
    climb_accel_max_m_s2: float = 8.0  # thrust headroom above hover
    descent_accel_max_m_s2: float = 8.0  # below hover thrust (never more than g)
    yaw_accel_max_rad_s2: float = 10.0
    tilt_rate_max_rad_s: float = 2.0  # attitude rate limit when tilting


@dataclass
class BodyState:
    """Ground truth: position m, velocity m/s (NED), attitude rad, and ground contact."""

    north_m: float = 0.0
    east_m: float = 0.0
    down_m: float = 0.0
    vn_m_s: float = 0.0
    ve_m_s: float = 0.0
    vd_m_s: float = 0.0
    an_m_s2: float = 0.0  # achieved acceleration (for the IMU, and tests)
    ae_m_s2: float = 0.0
    ad_m_s2: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    yaw_rate_rad_s: float = 0.0
    on_ground: bool = True
    touchdown_speed_m_s: float = 0.0


def wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class FeedForwardParams:
    """PX4 + SIH: acceleration setpoints are feed-forward (thrust direction = demand).

    Fitted to the PX4 1.17 SIH recording (docs/sitl-fidelity.md; `python -m tools.fit_px4`):
    1.5 m/s² north for 2 s reaches 50 % of the demand at 0.24 s, peaks at 1.12 m/s² and gains
    1.08 m/s; 20 m/s² tilts to the 45° limit and peaks at 7.5 m/s². Setting `drag_per_s` to 0
    gives a vehicle without drag (SIH_KDV = 0), a larger value a draggier one.
    """

    drag_per_s: float = 1.2  # linear drag, m/s² per m/s of air-relative speed (SIH_KDV / mass)
    lag_s: float = 0.08  # first-order lag of the thrust direction (attitude loop)
    delay_s: float = 0.14  # dead time from setpoint to thrust (MAVLink, EKF, attitude start)
    climb_accel_max_m_s2: float = 8.0
    descent_accel_max_m_s2: float = 8.0
    yaw_accel_max_rad_s2: float = 10.0


class Multirotor:
    """Point-mass multirotor under an autopilot's acceleration demand (drag compensated)."""

    def __init__(self, params: MultirotorParams, state: BodyState | None = None) -> None:
        self.p = params
        self.s = state or BodyState()
        self._lag = [0.0, 0.0, 0.0]  # lagged demand
        self._comp = [0.0, 0.0, 0.0]  # drag the autopilot has learned to cancel
        self._thrust_h = (0.0, 0.0)  # horizontal thrust actually produced (tilt)
        self.achieved_demand = (0.0, 0.0, 0.0)  # the part of the demand the thrust delivers

    def reset_lag(self, accel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self._lag = list(accel_ned)

    def drag(self, v_air: float) -> float:
        return self.p.drag_linear_per_s * v_air + self.p.drag_quadratic_per_m * v_air * abs(v_air)

    def step(
        self,
        dt_s: float,
        accel_demand_ned: tuple[float, float, float],
        yaw_rate_demand_rad_s: float,
        *,
        motors_on: bool,
        tilt_max_rad: float,
        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Advance dt_s seconds (semi-implicit Euler; call with dt <= 0.01 s)."""
        s, p = self.s, self.p
        alpha = min(1.0, dt_s / p.accel_lag_s) if p.accel_lag_s > 0 else 1.0
        for i in range(3):
            self._lag[i] += alpha * (accel_demand_ned[i] - self._lag[i])
        v = (s.vn_m_s, s.ve_m_s, s.vd_m_s)
        drag = [-self.drag(v[i] - wind_ned_m_s[i]) for i in range(3)]
        if not motors_on:
            self._comp = [0.0, 0.0, 0.0]
            thrust = [0.0, 0.0, 0.0]
            self._thrust_h = (0.0, 0.0)
            net = [drag[0], drag[1], G_M_S2 + drag[2]]
        else:
            beta = min(1.0, dt_s / p.drag_comp_lag_s) if p.drag_comp_lag_s > 0 else 1.0
            for i in range(3):
                self._comp[i] += beta * (-drag[i] - self._comp[i])
            # Thrust (specific force, NED, gravity excluded) the autopilot asks the motors for.
            td = self._lag[2] + self._comp[2]
            td = min(max(td, -p.climb_accel_max_m_s2), min(p.descent_accel_max_m_s2, G_M_S2))
            tn, te = self._lag[0] + self._comp[0], self._lag[1] + self._comp[1]
            lift = G_M_S2 - td  # vertical thrust per unit mass, > 0
            h_max = lift * math.tan(tilt_max_rad)
            h = math.hypot(tn, te)
            if h > h_max > 0:
                tn, te = tn * h_max / h, te * h_max / h
            # The attitude controller tilts at a limited rate (ArduPilot input shaping).
            pn, pe = self._thrust_h
            tan_now = math.hypot(pn, pe) / lift
            step = lift * (1.0 + tan_now * tan_now) * p.tilt_rate_max_rad_s * dt_s
            dn, de = tn - pn, te - pe
            dh = math.hypot(dn, de)
            if dh > step > 0:
                tn, te = pn + dn * step / dh, pe + de * step / dh
            self._thrust_h = (tn, te)
            thrust = [tn, te, td]
            net = [tn + drag[0], te + drag[1], td + drag[2]]
        _integrate(s, net, dt_s, motors_on)
        self.achieved_demand = (
            thrust[0] - self._comp[0],
            thrust[1] - self._comp[1],
            thrust[2] - self._comp[2],
        )
        self._attitude(thrust, dt_s, yaw_rate_demand_rad_s)

    def _attitude(self, thrust: list[float], dt_s: float, yaw_rate_demand: float) -> None:
        _attitude(self.s, thrust, dt_s, yaw_rate_demand, self.p.yaw_accel_max_rad_s2)


def _integrate(s: BodyState, net: list[float], dt_s: float, motors_on: bool) -> None:
    """Ground contact, then semi-implicit Euler of the net acceleration `net` (NED, m/s²)."""
    if s.on_ground:
        if motors_on and net[2] < -1e-3:
            s.on_ground = False
        else:
            net = [0.0, 0.0, 0.0]
            s.vn_m_s = s.ve_m_s = s.vd_m_s = 0.0
            s.down_m = 0.0
    s.an_m_s2, s.ae_m_s2, s.ad_m_s2 = net
    s.vn_m_s += net[0] * dt_s
    s.ve_m_s += net[1] * dt_s
    s.vd_m_s += net[2] * dt_s
    s.north_m += s.vn_m_s * dt_s
    s.east_m += s.ve_m_s * dt_s
    s.down_m += s.vd_m_s * dt_s
    if not s.on_ground and s.down_m >= 0.0 and s.vd_m_s >= 0.0:
        s.touchdown_speed_m_s = s.vd_m_s
        s.on_ground = True
        s.down_m = 0.0
        s.vn_m_s = s.ve_m_s = s.vd_m_s = 0.0


def _attitude(
    s: BodyState, thrust: list[float], dt_s: float, yaw_rate_demand: float, yaw_accel_max: float
) -> None:
    """Yaw follows its rate demand (accel limited); roll/pitch are the thrust direction's."""
    rate_err = yaw_rate_demand - s.yaw_rate_rad_s
    max_step = yaw_accel_max * dt_s
    s.yaw_rate_rad_s += min(max(rate_err, -max_step), max_step)
    s.yaw_rad = wrap_pi(s.yaw_rad + s.yaw_rate_rad_s * dt_s)
    cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
    fwd = thrust[0] * cy + thrust[1] * sy
    right = -thrust[0] * sy + thrust[1] * cy
    lift = G_M_S2 - thrust[2]
    pitch = -math.atan2(fwd, lift)
    roll = math.atan2(right, math.hypot(fwd, lift))
    if s.on_ground:
        pitch = roll = 0.0
    s.pitch_rate_rad_s = (pitch - s.pitch_rad) / dt_s if dt_s > 0 else 0.0
    s.roll_rate_rad_s = (roll - s.roll_rad) / dt_s if dt_s > 0 else 0.0
    s.pitch_rad, s.roll_rad = pitch, roll


class FeedForwardMultirotor:
    """Point mass whose thrust direction follows the demand, with linear drag (PX4 + SIH).

    The horizontal demand is delayed by `delay_s`, clipped to g·tan(tilt), and followed through a
    first-order lag of `lag_s`; the vertical demand the same without the clip. The net
    acceleration is thrust minus `drag_per_s`·(v - wind) on every axis: nothing learns or
    cancels the drag (PX4's velocity loop does that with its integrator, see control.Px4Control).
    Same interface as `Multirotor`.
    """

    def __init__(self, params: FeedForwardParams, state: BodyState | None = None) -> None:
        self.p = params
        self.s = state or BodyState()
        self._queue: list[tuple[float, float, float]] = []  # the dead time, one entry per step
        self._thrust = [0.0, 0.0, 0.0]  # lagged thrust (specific force, gravity excluded)
        self.achieved_demand = (0.0, 0.0, 0.0)

    def reset_lag(self, accel_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        self._queue.clear()
        self._thrust = list(accel_ned)

    def step(
        self,
        dt_s: float,
        accel_demand_ned: tuple[float, float, float],
        yaw_rate_demand_rad_s: float,
        *,
        motors_on: bool,
        tilt_max_rad: float,
        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Advance dt_s seconds (semi-implicit Euler; call with dt <= 0.01 s)."""
        s, p = self.s, self.p
        k = p.drag_per_s
        drag = [
            -k * (v - w) for v, w in zip((s.vn_m_s, s.ve_m_s, s.vd_m_s), wind_ned_m_s, strict=True)
        ]
        if not motors_on:
            self.reset_lag()
            thrust = [0.0, 0.0, 0.0]
            net = [drag[0], drag[1], G_M_S2 + drag[2]]
        else:
            self._queue.append(tuple(accel_demand_ned))
            n_delay = max(0, round(p.delay_s / dt_s)) if dt_s > 0 else 0
            while len(self._queue) > n_delay + 1:
                self._queue.pop(0)
            dn, de, dd = self._queue[0] if len(self._queue) > n_delay else (0.0, 0.0, 0.0)
            dd = min(max(dd, -p.climb_accel_max_m_s2), min(p.descent_accel_max_m_s2, G_M_S2))
            h_max = (G_M_S2 - dd) * math.tan(tilt_max_rad)
            h = math.hypot(dn, de)
            if h > h_max > 0:
                dn, de = dn * h_max / h, de * h_max / h
            alpha = min(1.0, dt_s / p.lag_s) if p.lag_s > 0 else 1.0
            for i, target in enumerate((dn, de, dd)):
                self._thrust[i] += alpha * (target - self._thrust[i])
            thrust = list(self._thrust)
            net = [thrust[i] + drag[i] for i in range(3)]
        _integrate(s, net, dt_s, motors_on)
        self.achieved_demand = (thrust[0], thrust[1], thrust[2])
        _attitude(s, thrust, dt_s, yaw_rate_demand_rad_s, p.yaw_accel_max_rad_s2)


class ConstantSpeed:
    """The paper's constant-speed model driving a BodyState (2D: altitude held; 3D: free).

    `speed_m_s` is V. `start()` puts the vehicle at speed V along its velocity (or its heading
    when slower than 0.5 m/s), the paper's initial condition; `step()` turns it by the normal
    part of the demand. Attitude is reported as for a coordinated turn (bank = atan(a_n/g)).
    """

    def __init__(self, state: BodyState, speed_m_s: float, dims: int) -> None:
        if dims not in (2, 3):
            raise ValueError("constant-speed model: dims must be 2 or 3")
        self.s, self.speed, self.dims = state, speed_m_s, dims

    def start(self) -> None:
        s = self.s
        if self.dims == 2:
            h = math.hypot(s.vn_m_s, s.ve_m_s)
            psi = math.atan2(s.ve_m_s, s.vn_m_s) if h > 0.5 else s.yaw_rad
            s.vn_m_s, s.ve_m_s, s.vd_m_s = self.speed * math.cos(psi), self.speed * math.sin(psi), 0
        else:
            n = math.sqrt(s.vn_m_s**2 + s.ve_m_s**2 + s.vd_m_s**2)
            if n > 0.5:
                u = (s.vn_m_s / n, s.ve_m_s / n, s.vd_m_s / n)
            else:
                u = (math.cos(s.yaw_rad), math.sin(s.yaw_rad), 0.0)
            s.vn_m_s, s.ve_m_s, s.vd_m_s = (self.speed * c for c in u)

    def step(self, dt_s: float, accel_demand_ned: tuple[float, float, float]) -> None:
        s = self.s
        v0 = (s.vn_m_s, s.ve_m_s, s.vd_m_s)
        if self.dims == 2:
            psi = math.atan2(s.ve_m_s, s.vn_m_s)
            (n, e), psi = planar_step(
                (s.north_m, s.east_m), psi, self.speed, accel_demand_ned[:2], dt_s
            )
            s.north_m, s.east_m = n, e
            s.vn_m_s, s.ve_m_s, s.vd_m_s = (
                self.speed * math.cos(psi),
                self.speed * math.sin(psi),
                0.0,
            )
        else:
            unit = tuple(c / self.speed for c in v0)
            pos, unit = spatial_step(
                (s.north_m, s.east_m, s.down_m), unit, self.speed, accel_demand_ned, dt_s
            )
            s.north_m, s.east_m, s.down_m = pos
            s.vn_m_s, s.ve_m_s, s.vd_m_s = (self.speed * c for c in unit)
        s.an_m_s2 = (s.vn_m_s - v0[0]) / dt_s
        s.ae_m_s2 = (s.ve_m_s - v0[1]) / dt_s
        s.ad_m_s2 = (s.vd_m_s - v0[2]) / dt_s
        yaw = math.atan2(s.ve_m_s, s.vn_m_s)
        s.yaw_rate_rad_s = wrap_pi(yaw - s.yaw_rad) / dt_s
        s.yaw_rad = yaw
        lateral = -s.an_m_s2 * math.sin(yaw) + s.ae_m_s2 * math.cos(yaw)
        s.roll_rad = math.atan2(lateral, G_M_S2)
        s.pitch_rad = 0.0
        s.on_ground = False
