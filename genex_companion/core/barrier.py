"""The barrier term (paper eq. 22), in the corrected form of the reference note §5.

Corrected (default), per obstacle i, with d_i = |p - C_i| - R_i the distance to its surface:

    a_i = w_i μ_i ρ ln(R_s,i / max(d_i, d_min)) · r̂_i,   r̂_i = (p - C_i)/|p - C_i|,   d_i < R_s,i

i.e. a push straight away from the obstacle that grows without bound (up to d_min) as the
surface nears, and is zero outside the safety radius R_s,i. The note's "while closing" is made
continuous by the closing weight w_i = clip(-r̂_i·v̂ / closing_ramp, 0, 1): 1 when closing at
more than asin(closing_ramp) from the tangent, down to 0 flying tangentially or away. A hard
on/off switch on the sign of the closing speed makes the command chatter at the step rate
along a wall (push -> moving away -> off -> GENEX turns back in -> push ...).
With `closing_weight=False`, w_i = 1.

Literal (option `literal_eq22`, kept only for comparison): eq. 22 as printed, per axis,
a_k = μ_i ρ ln(R_s,i / |Δ_k|) with Δ the vector from the vehicle to the nearest surface point,
active while d_i < R_s,i. It is broken: ln(...) >= 0 pushes +x/+y on whichever side the obstacle
is, and a component of Δ near zero gives a huge push far from any collision.

Both return the inertial-frame sum; the guidance projects it onto the velocity normal.
The corrected push of one obstacle is core/kernel.barrier_push, the function the guidance
step itself runs for every obstacle; barrier_accel is its inertial sum over the obstacles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from genex_companion.core.geometry import Obstacle
from genex_companion.core.kernel import barrier_push, literal_push


def barrier_accel(
    position_m: Sequence[float],
    velocity_m_s: Sequence[float],
    obstacles: Sequence[Obstacle],
    rho: float,
    default_safety_radius_m: float,
    default_mu: float,
    d_min_m: float,
    closing_weight: bool = True,
    closing_ramp: float = 0.25,
    literal_eq22: bool = False,
) -> tuple[float, ...]:
    """Sum of the barrier pushes [m/s²], inertial frame, same dimension as position_m."""
    dim = len(position_m)
    acc = [0.0] * dim
    px, py = position_m[0], position_m[1]
    pz = position_m[2] if dim == 3 else 0.0
    vx, vy = velocity_m_s[0], velocity_m_s[1]
    vz = velocity_m_s[2] if dim == 3 else 0.0
    for ob in obstacles:
        c = ob.center_m
        dx = px - c[0]
        dy = py - c[1]
        # a 2D obstacle seen from a 3D point is a vertical cylinder: no vertical push
        dz = pz - c[2] if (dim == 3 and len(c) == 3) else 0.0
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        rs = ob.safety_radius_m if ob.safety_radius_m is not None else default_safety_radius_m
        d = dist - ob.radius_m
        if d >= rs or rs <= 0.0:
            continue
        mu = ob.mu if ob.mu is not None else default_mu
        gain = mu * rho
        if literal_eq22:
            push = literal_push(dx, dy, dz, ob.radius_m, rs, gain, d_min_m)
            for k in range(dim):
                acc[k] += push[k]
            continue
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        inv_v = 1.0 / speed if speed > 0.0 else 0.0  # not moving: never closing
        mag = barrier_push(dx, dy, dz, ob.radius_m, rs, gain, d_min_m, vx * inv_v, vy * inv_v,
                           vz * inv_v, closing_weight, closing_ramp)  # fmt: skip
        if mag == 0.0:
            continue
        acc[0] += mag * dx
        acc[1] += mag * dy
        if dim == 3:
            acc[2] += mag * dz
    return tuple(acc)
