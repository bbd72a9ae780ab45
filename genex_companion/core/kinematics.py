"""The paper's constant-speed vehicle models and a fixed-step RK4 (deterministic, pure floats).

2D (eqs 24-26): state (x_m, y_m, heading_rad); ẋ = V cos ψ, ẏ = V sin ψ, ψ̇ = u/V, with u the
normal acceleration a·n̂, n̂ = (-sin ψ, cos ψ).
3D (eqs 27-29): instead of (ψ, γ), whose rates are singular at γ = ±90° (eq. 29 divides by
cos γ), the state is (x_m, y_m, z_m, ux, uy, uz) with û the unit velocity: ṙ = V û,
dû/dt = a⊥/V with a⊥ = a - (a·û)û. Heading and pitch are read back with eq. 28 (atan2).
The control is held constant over a step (zero-order hold, as a flight controller sees a
setpoint).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

State = tuple[float, ...]
RatesFn = Callable[[float, State, Sequence[float]], State]


def planar_rates(t_s: float, state: State, control: Sequence[float]) -> State:
    """Eqs 24-26. state (x_m, y_m, heading_rad); control (speed_m_s, accel_normal_m_s2)."""
    speed, u = control[0], control[1]
    psi = state[2]
    return (speed * math.cos(psi), speed * math.sin(psi), u / speed)


def spatial_rates(t_s: float, state: State, control: Sequence[float]) -> State:
    """Eqs 27-29 on the unit velocity vector. state (x, y, z [m], ux, uy, uz);
    control (speed_m_s, ax, ay, az [m/s²]); only the part of a normal to û acts."""
    speed = control[0]
    ax, ay, az = control[1], control[2], control[3]
    ux, uy, uz = state[3], state[4], state[5]
    s = ax * ux + ay * uy + az * uz
    k = 1.0 / speed
    return (
        speed * ux, speed * uy, speed * uz,
        (ax - s * ux) * k, (ay - s * uy) * k, (az - s * uz) * k,
    )  # fmt: skip


def rk4_step(f: RatesFn, t_s: float, x: State, u: Sequence[float], dt_s: float) -> State:
    """One classical Runge-Kutta step of ẋ = f(t, x, u) with u held over [t, t + dt]."""
    h2 = 0.5 * dt_s
    k1 = f(t_s, x, u)
    k2 = f(t_s + h2, tuple(a + h2 * b for a, b in zip(x, k1, strict=True)), u)
    k3 = f(t_s + h2, tuple(a + h2 * b for a, b in zip(x, k2, strict=True)), u)
    k4 = f(t_s + dt_s, tuple(a + dt_s * b for a, b in zip(x, k3, strict=True)), u)
    h6 = dt_s / 6.0
    return tuple(
        a + h6 * (b + 2.0 * c + 2.0 * d + e)
        for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True)
    )


def planar_step(
    position_m: Sequence[float], heading_rad: float, speed_m_s: float,
    accel_m_s2: Sequence[float], dt_s: float, t_s: float = 0.0,
) -> tuple[tuple[float, float], float]:
    """Advance the 2D model one RK4 step under an inertial accel command (its normal part acts,
    held as the normal component u over the step). Returns ((x_m, y_m), heading_rad).

    Same arithmetic as rk4_step(planar_rates, ...), written out in scalars for speed.
    """  # fmt: skip
    cos, sin = math.cos, math.sin
    psi = heading_rad
    u = -sin(psi) * accel_m_s2[0] + cos(psi) * accel_m_s2[1]
    w = u / speed_m_s  # ψ̇, constant over the step
    h2 = 0.5 * dt_s
    # the heading rate does not depend on the state, so the four stages only need ψ
    c1, s1 = cos(psi), sin(psi)
    c2, s2 = cos(psi + h2 * w), sin(psi + h2 * w)
    c4, s4 = cos(psi + dt_s * w), sin(psi + dt_s * w)
    k = speed_m_s * dt_s / 6.0
    x = position_m[0] + k * (c1 + 4.0 * c2 + c4)
    y = position_m[1] + k * (s1 + 4.0 * s2 + s4)
    return (x, y), psi + dt_s * w


def spatial_step(
    position_m: Sequence[float], unit_velocity: Sequence[float], speed_m_s: float,
    accel_m_s2: Sequence[float], dt_s: float, t_s: float = 0.0,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Advance the 3D model one RK4 step; the unit velocity is renormalised after the step.
    Returns ((x, y, z) [m], (ux, uy, uz)).

    Same arithmetic as rk4_step(spatial_rates, ...), written out in scalars for speed.
    """  # fmt: skip
    ax, ay, az = accel_m_s2[0], accel_m_s2[1], accel_m_s2[2]
    inv_v = 1.0 / speed_m_s
    h2 = 0.5 * dt_s

    def du(ux: float, uy: float, uz: float) -> tuple[float, float, float]:
        s = ax * ux + ay * uy + az * uz
        return (ax - s * ux) * inv_v, (ay - s * uy) * inv_v, (az - s * uz) * inv_v

    u1x, u1y, u1z = unit_velocity[0], unit_velocity[1], unit_velocity[2]
    d1x, d1y, d1z = du(u1x, u1y, u1z)
    u2x, u2y, u2z = u1x + h2 * d1x, u1y + h2 * d1y, u1z + h2 * d1z
    d2x, d2y, d2z = du(u2x, u2y, u2z)
    u3x, u3y, u3z = u1x + h2 * d2x, u1y + h2 * d2y, u1z + h2 * d2z
    d3x, d3y, d3z = du(u3x, u3y, u3z)
    u4x, u4y, u4z = u1x + dt_s * d3x, u1y + dt_s * d3y, u1z + dt_s * d3z
    d4x, d4y, d4z = du(u4x, u4y, u4z)
    kp = speed_m_s * dt_s / 6.0
    x = position_m[0] + kp * (u1x + 2.0 * u2x + 2.0 * u3x + u4x)
    y = position_m[1] + kp * (u1y + 2.0 * u2y + 2.0 * u3y + u4y)
    z = position_m[2] + kp * (u1z + 2.0 * u2z + 2.0 * u3z + u4z)
    ku = dt_s / 6.0
    nx = u1x + ku * (d1x + 2.0 * d2x + 2.0 * d3x + d4x)
    ny = u1y + ku * (d1y + 2.0 * d2y + 2.0 * d3y + d4y)
    nz = u1z + ku * (d1z + 2.0 * d2z + 2.0 * d3z + d4z)
    n = math.sqrt(nx * nx + ny * ny + nz * nz)
    return (x, y, z), (nx / n, ny / n, nz / n)
