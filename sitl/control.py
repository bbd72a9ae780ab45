"""The autopilot-side controllers of the built-in vehicle (pure functions, NED, SI units).

ArduCopter: position -> velocity with a square-root controller (ArduPilot's
`sqrt_controller`: linear near the target, constant-deceleration far from it), velocity ->
acceleration with a P loop, both limited by the autopilot's speed/acceleration parameters, and
the acceleration demand slewed by a jerk limit. PX4 (`Px4Control`): mc_pos_control's P
position loop and PID velocity loop with feed-forward; its auto modes use the same position
shaping with PX4's velocity loop. The output is the acceleration demand the dynamics follow.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
G_M_S2 = 9.80665

VEL_GAIN_H_PER_S = 2.0
VEL_GAIN_Z_PER_S = 3.0
POS_GAIN_H_PER_S = 1.0
POS_GAIN_Z_PER_S = 1.5


@dataclass(frozen=True)
class Limits:
    accel_h_m_s2: float
    accel_z_m_s2: float
    decel_z_m_s2: float  # the vertical position shaping's planned deceleration
    speed_h_m_s: float
    speed_up_m_s: float
    speed_dn_m_s: float
    jerk_m_s3: float
    tilt_max_rad: float
    yaw_rate_max_rad_s: float


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def sqrt_controller(error: float, gain: float, accel_max: float) -> float:
    """Velocity toward a target `error` metres away that can still stop at accel_max."""
    if accel_max <= 0 or gain <= 0:
        return error * gain
    linear = accel_max / (gain * gain)
    if abs(error) <= linear:
        return error * gain
    return math.copysign(math.sqrt(2.0 * accel_max * (abs(error) - linear / 2.0)), error)


def _limit_h(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > limit > 0:
        return x * limit / n, y * limit / n
    return x, y


def slew(target: Vec3, prev: Vec3, max_step: float) -> Vec3:
    dx, dy, dz = (t - p for t, p in zip(target, prev, strict=True))
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    if n > max_step > 0:
        k = max_step / n
        return (prev[0] + dx * k, prev[1] + dy * k, prev[2] + dz * k)
    return target


def velocity_demand(
    vel_sp: Vec3,
    accel_ff: Vec3 | None,
    vel: Vec3,
    lim: Limits,
    prev_demand: Vec3,
    dt_s: float,
    *,
    pid: Px4Control | None = None,
) -> Vec3:
    """Acceleration demand (NED) that drives velocity `vel` to `vel_sp`, jerk-limited.

    With `pid` (PX4) the velocity loop is PX4's PID instead of the P loop and jerk limit."""
    if pid is not None:
        return pid.demand(None, vel_sp, accel_ff, vel, vel, None, lim, dt_s)
    vn, ve = _limit_h(vel_sp[0], vel_sp[1], lim.speed_h_m_s)
    vd = clamp(vel_sp[2], -lim.speed_up_m_s, lim.speed_dn_m_s)
    ff = accel_ff or (0.0, 0.0, 0.0)
    an = VEL_GAIN_H_PER_S * (vn - vel[0]) + ff[0]
    ae = VEL_GAIN_H_PER_S * (ve - vel[1]) + ff[1]
    an, ae = _limit_h(an, ae, lim.accel_h_m_s2)
    ad = clamp(VEL_GAIN_Z_PER_S * (vd - vel[2]) + ff[2], -lim.accel_z_m_s2, lim.accel_z_m_s2)
    return slew((an, ae, ad), prev_demand, lim.jerk_m_s3 * dt_s)


def position_demand(
    pos_sp: Vec3,
    vel_ff: Vec3 | None,
    pos: Vec3,
    vel: Vec3,
    lim: Limits,
    prev_demand: Vec3,
    dt_s: float,
    *,
    accel_ff: Vec3 | None = None,
    speed_up_m_s: float | None = None,
    speed_dn_m_s: float | None = None,
    pid: Px4Control | None = None,
) -> Vec3:
    """Acceleration demand that brings `pos` to `pos_sp` within the speed and accel limits."""
    en, ee, ed = pos_sp[0] - pos[0], pos_sp[1] - pos[1], pos_sp[2] - pos[2]
    dist = math.hypot(en, ee)
    speed = sqrt_controller(dist, POS_GAIN_H_PER_S, lim.accel_h_m_s2)
    speed = min(speed, lim.speed_h_m_s)
    vn, ve = (en / dist * speed, ee / dist * speed) if dist > 1e-6 else (0.0, 0.0)
    up = lim.speed_up_m_s if speed_up_m_s is None else speed_up_m_s
    dn = lim.speed_dn_m_s if speed_dn_m_s is None else speed_dn_m_s
    vd = clamp(sqrt_controller(ed, POS_GAIN_Z_PER_S, lim.decel_z_m_s2), -up, dn)
    if vel_ff is not None:
        vn, ve, vd = vn + vel_ff[0], ve + vel_ff[1], vd + vel_ff[2]
    lim2 = dataclasses.replace(lim, speed_up_m_s=up, speed_dn_m_s=dn)
    return velocity_demand((vn, ve, vd), accel_ff, vel, lim2, prev_demand, dt_s, pid=pid)


@dataclass(frozen=True)
class Px4Gains:
    """PX4 mc_pos_control gains (parameter defaults of PX4 1.17)."""

    xy_p: float = 0.95  # MPC_XY_P, 1/s
    z_p: float = 1.0  # MPC_Z_P
    xy_vel_p: float = 1.8  # MPC_XY_VEL_P_ACC, 1/s
    xy_vel_i: float = 0.4  # MPC_XY_VEL_I_ACC, 1/s²
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC, s⁰
    z_vel_p: float = 4.0  # MPC_Z_VEL_P_ACC
    z_vel_i: float = 2.0  # MPC_Z_VEL_I_ACC
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC


class Px4Control:
    """PX4's PositionControl: P position loop, PID velocity loop, feed-forward of the setpoint's
    velocity and acceleration (each group None = not given, like PX4's NaN).

    Position error × P (+ the velocity setpoint) -> velocity setpoint, limited to MPC_XY_VEL_MAX
    and the vertical limits; velocity error × P + integral - D × measured acceleration (+ the
    acceleration setpoint) -> acceleration demand. No velocity setpoint: the acceleration
    setpoint is passed on as it is (feed-forward, no loop). The horizontal integrator uses
    PX4's tracking anti-windup against the tilt limit. Stateful (the integrator): one per vehicle.
    """

    def __init__(self, gains: Px4Gains | None = None) -> None:
        self.g = gains or Px4Gains()
        self.vel_int = [0.0, 0.0, 0.0]
        self.measured_acc: Vec3 = (0.0, 0.0, 0.0)  # the D term's input, set by the vehicle

    def reset(self) -> None:
        self.vel_int = [0.0, 0.0, 0.0]

    def demand(
        self,
        pos_sp: Vec3 | None,
        vel_sp: Vec3 | None,
        acc_sp: Vec3 | None,
        pos: Vec3,
        vel: Vec3,
        acc: Vec3 | None,
        lim: Limits,
        dt_s: float,
    ) -> Vec3:
        """Acceleration demand (NED, m/s², gravity excluded); acc None: `measured_acc`."""
        g = self.g
        acc = self.measured_acc if acc is None else acc
        if pos_sp is not None:
            vp = (
                g.xy_p * (pos_sp[0] - pos[0]),
                g.xy_p * (pos_sp[1] - pos[1]),
                g.z_p * (pos_sp[2] - pos[2]),
            )
            vel_sp = vp if vel_sp is None else tuple(a + b for a, b in zip(vp, vel_sp, strict=True))
        ff = acc_sp or (0.0, 0.0, 0.0)
        if vel_sp is None:
            return (ff[0], ff[1], ff[2])
        vn, ve = _limit_h(vel_sp[0], vel_sp[1], lim.speed_h_m_s)
        vd = clamp(vel_sp[2], -lim.speed_up_m_s, lim.speed_dn_m_s)
        err = [vn - vel[0], ve - vel[1], vd - vel[2]]
        p = (g.xy_vel_p, g.xy_vel_p, g.z_vel_p)
        d = (g.xy_vel_d, g.xy_vel_d, g.z_vel_d)
        out = [ff[i] + p[i] * err[i] + self.vel_int[i] - d[i] * acc[i] for i in range(3)]
        # Tracking anti-windup (Rundqwist): the part of the demand the tilt cannot deliver
        # is taken off the error the horizontal integrator sees.
        h_max = (G_M_S2 - out[2]) * math.tan(lim.tilt_max_rad)
        ln, le = _limit_h(out[0], out[1], h_max)
        arw = 2.0 / g.xy_vel_p if g.xy_vel_p > 0 else 0.0
        err[0] -= arw * (out[0] - ln)
        err[1] -= arw * (out[1] - le)
        i_gain = (g.xy_vel_i, g.xy_vel_i, g.z_vel_i)
        for i in range(3):
            self.vel_int[i] += err[i] * i_gain[i] * dt_s
        self.vel_int[2] = clamp(self.vel_int[2], -G_M_S2, G_M_S2)
        return (ln, le, out[2])
