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

from genex_companion.core.kernel import planar_rk4, spatial_rk4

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

    Same arithmetic as rk4_step(planar_rates, ...), written out in scalars (core/kernel.py).
    """  # fmt: skip
    x, y, psi = planar_rk4(position_m[0], position_m[1], heading_rad, speed_m_s,
                           accel_m_s2[0], accel_m_s2[1], dt_s)  # fmt: skip
    return (x, y), psi


def spatial_step(
    position_m: Sequence[float], unit_velocity: Sequence[float], speed_m_s: float,
    accel_m_s2: Sequence[float], dt_s: float, t_s: float = 0.0,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Advance the 3D model one RK4 step; the unit velocity is renormalised after the step.
    Returns ((x, y, z) [m], (ux, uy, uz)).

    Same arithmetic as rk4_step(spatial_rates, ...), written out in scalars (core/kernel.py).
    """  # fmt: skip
    x, y, z, ux, uy, uz = spatial_rk4(
        position_m[0], position_m[1], position_m[2], unit_velocity[0], unit_velocity[1],
        unit_velocity[2], speed_m_s, accel_m_s2[0], accel_m_s2[1], accel_m_s2[2], dt_s,
    )  # fmt: skip
    return (x, y, z), (ux, uy, uz)
