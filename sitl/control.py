"""The autopilot-side controllers of the built-in vehicle (pure functions, NED, SI units).

Position -> velocity with a square-root controller (ArduPilot's `sqrt_controller`: linear near
the target, constant-deceleration far from it), velocity -> acceleration with a P loop, both
limited by the autopilot's speed/acceleration parameters, and the acceleration demand slewed
by a jerk limit. The output is the acceleration demand the dynamics follow.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]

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
    vel_sp: Vec3, accel_ff: Vec3 | None, vel: Vec3, lim: Limits, prev_demand: Vec3, dt_s: float
) -> Vec3:
    """Acceleration demand (NED) that drives velocity `vel` to `vel_sp`, jerk-limited."""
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
    return velocity_demand((vn, ve, vd), accel_ff, vel, lim2, prev_demand, dt_s)
