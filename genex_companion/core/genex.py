"""The GENEX law (paper eq. 1, Ohlmeyer & Phillips 2006) in vector form, 2D and 3D.

    a = [ K1 (r_f - r - v T) + K2 (v_f - v) T ] / T²,   K1 = (n+2)(n+3),  K2 = -(n+1)(n+2)

minimises J = 1/2 ∫ |a|² / t_go^n dt with r(t_f) = r_f and v(t_f) = v_f. The paper's vehicle
keeps its speed (eqs 24-29), so only the part normal to v acts: a⊥ = a - (a·v̂) v̂ (note §2),
and v_f = |v| v̂_f. These are the reference forms of the law, vector by vector; the guidance
runs core/kernel.py's scalar form, which tests/core checks against them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

T_GO_MODES = ("range_over_speed", "path_corrected")


def gains(n: float) -> tuple[float, float]:
    """(K1, K2) for the weighting exponent n >= 0 (n = 0: 6 ZEM/T² - 2 ΔV/T)."""
    return (n + 2.0) * (n + 3.0), -(n + 1.0) * (n + 2.0)


def path_length_factor(n: float, theta0_rad: float, thetaf_rad: float, cos_phi: float) -> float:
    """Path-length correction of T = R/V for general n (reference note §1).

    theta0_rad, thetaf_rad: angles of v̂ and v̂_f from the line of sight [rad] (>= 0);
    cos_phi: cosine of the angle between the two deviation directions (±1 in 2D, where the
    product θ0θf of the signed angles is θ0 θf cos φ).
    """
    num = (
        (n + 2.0) * theta0_rad * theta0_rad
        - (n + 1.0) * theta0_rad * thetaf_rad * cos_phi
        + (n + 1.0) ** 2 * (n + 2.0) * thetaf_rad * thetaf_rad
    )
    return 1.0 + num / (2.0 * (2.0 * n + 3.0) * (2.0 * n + 5.0))


def los_angles(
    los_unit: Sequence[float], v_unit: Sequence[float], vf_unit: Sequence[float]
) -> tuple[float, float, float]:
    """(θ0, θf, cos φ) for path_length_factor, from unit LOS, velocity and final direction."""
    c0 = sum(a * b for a, b in zip(v_unit, los_unit, strict=True))
    cf = sum(a * b for a, b in zip(vf_unit, los_unit, strict=True))
    d0 = [a - c0 * b for a, b in zip(v_unit, los_unit, strict=True)]
    df = [a - cf * b for a, b in zip(vf_unit, los_unit, strict=True)]
    n0 = math.hypot(*d0)
    nf = math.hypot(*df)
    theta0 = math.atan2(n0, c0)
    thetaf = math.atan2(nf, cf)
    den = n0 * nf
    cos_phi = sum(a * b for a, b in zip(d0, df, strict=True)) / den if den > 1e-18 else 0.0
    return theta0, thetaf, cos_phi


def time_to_go_s(
    range_m: float,
    speed_m_s: float,
    mode: str = "range_over_speed",
    n: float = 1.0,
    los_unit: Sequence[float] | None = None,
    v_unit: Sequence[float] | None = None,
    vf_unit: Sequence[float] | None = None,
) -> float:
    """Time-to-go [s]: R/V, or R/V times the path-length factor (mode "path_corrected")."""
    t = range_m / speed_m_s
    if mode == "range_over_speed":
        return t
    if mode != "path_corrected":
        raise ValueError(f"unknown t_go mode {mode!r}; expected one of {T_GO_MODES}")
    if los_unit is None or v_unit is None or vf_unit is None:
        raise ValueError("path_corrected t_go needs los_unit, v_unit and vf_unit")
    return t * path_length_factor(n, *los_angles(los_unit, v_unit, vf_unit))


def genex_accel(
    relative_m: Sequence[float],
    velocity_m_s: Sequence[float],
    final_velocity_m_s: Sequence[float],
    t_go_s: float,
    k1: float,
    k2: float,
) -> tuple[float, ...]:
    """Eq. 1: the full GENEX acceleration [m/s²] (before the normal projection).

    relative_m = r_f - r [m]; velocities [m/s]; t_go_s > 0 [s].
    """
    inv_t2 = 1.0 / (t_go_s * t_go_s)
    return tuple(
        (k1 * (dr - v * t_go_s) + k2 * (vf - v) * t_go_s) * inv_t2
        for dr, v, vf in zip(relative_m, velocity_m_s, final_velocity_m_s, strict=True)
    )


def normal_part(a: Sequence[float], v_unit: Sequence[float]) -> tuple[float, ...]:
    """a⊥ = a - (a·v̂) v̂ (note §2): the part a constant-speed vehicle can follow."""
    s = sum(x * u for x, u in zip(a, v_unit, strict=True))
    return tuple(x - s * u for x, u in zip(a, v_unit, strict=True))


def normal_command_2d(
    range_m: float,
    los_minus_heading_rad: float,
    speed_m_s: float,
    final_minus_heading_rad: float,
    t_go_s: float,
    k1: float,
    k2: float,
) -> float:
    """Closed-form 2D normal command u = a·n̂ [m/s²] (note §2), for tests and documentation:
    u = K1 R sin(σ-ψ)/T² + K2 V sin(ψ_f-ψ)/T."""
    return (
        k1 * range_m * math.sin(los_minus_heading_rad) / (t_go_s * t_go_s)
        + k2 * speed_m_s * math.sin(final_minus_heading_rad) / t_go_s
    )
