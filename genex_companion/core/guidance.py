"""GENEX + barrier + waypoint sequencing: one guidance command from the current state.

`Guidance.step(t_s, position_m, velocity_m_s)` is the hot path (the daemon calls it at 50-200 Hz):
plain float math on tuples, no numpy, no allocation beyond the returned command. The only state
is the waypoint index; time is passed in. Vectors are in the mission's math frame (x east,
y north, z up), 2 components for 2D missions and 3 for 3D ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from genex_companion.core.barrier import barrier_accel
from genex_companion.core.gates import Gate, gate_final_direction
from genex_companion.core.genex import T_GO_MODES, gains
from genex_companion.core.geometry import Obstacle


@dataclass(frozen=True, slots=True)
class GuidanceParams:
    """Guidance, switching and barrier settings (defaults and their reasons: docs/guidance.md).

    n: weighting exponent of the cost ∫|a|²/t_go^n (gains K1, K2) [-].
    t_go_mode: "range_over_speed" (T = R/V) or "path_corrected" (R/V times the path factor).
    t_go_floor_s: T used in the law never goes below this [s] (1/T² singularity).
    accel_limit_m_s2: saturation of the total normal command |a| [m/s²].
    t_switch_s, capture_radius_m, switch_radius_m: switching rule (core/sequencer.py).
    min_speed_m_s: below this speed the velocity normal is undefined: zero command, `low_speed`.
    barrier_*: the barrier term (core/barrier.py); safety radius and mu are defaults that an
    obstacle may override. barrier_tie_sin: inside the cone of half-angle asin(this) around
    the velocity the projected barrier push is raised to this fraction of its magnitude
    (an obstacle dead ahead needs a turn, and the projection alone vanishes there).
    barrier_reference_speed_m_s: the barrier push is scaled by (V / this)², so that it bends
    the path the same way at any speed, as GENEX does (its command scales with V², the turn
    radius is V²/a); the paper's gains (eq. 23) are for its 10 m/s. None: no scaling.
    literal_eq22: use the paper's eq. 22 as printed (comparison only; broken, see barrier.py;
    not speed-scaled).
    """

    n: float = 1.0
    t_go_mode: str = "path_corrected"
    t_go_floor_s: float = 0.05
    accel_limit_m_s2: float = 60.0
    t_switch_s: float = 0.01
    capture_radius_m: float = 0.05
    switch_radius_m: float = 2.0
    min_speed_m_s: float = 0.1
    barrier_enabled: bool = True
    barrier_rho: float = 2.0
    barrier_safety_radius_m: float = 1.0
    barrier_mu: float = 1.0
    barrier_d_min_m: float = 0.05
    barrier_closing_weight: bool = True
    barrier_closing_ramp: float = 0.25
    barrier_reference_speed_m_s: float | None = 10.0
    barrier_tie_sin: float = 0.25
    literal_eq22: bool = False

    def __post_init__(self) -> None:
        checks = (
            # n > 10 gives no different behaviour worth having, and gains ~n³ that overflow
            ("n", 0.0 <= self.n <= 10.0, "a number in [0, 10]"),
            ("t_go_mode", self.t_go_mode in T_GO_MODES, f"one of {', '.join(T_GO_MODES)}"),
            # a floor of seconds would scale down the whole terminal phase, not just the 1/T²
            ("t_go_floor_s", 0.0 < self.t_go_floor_s <= 10.0, "a number in (0, 10]"),
            ("accel_limit_m_s2", self.accel_limit_m_s2 > 0.0, "a number > 0"),
            ("t_switch_s", self.t_switch_s >= 0.0, "a number >= 0"),
            ("capture_radius_m", self.capture_radius_m >= 0.0, "a number >= 0"),
            ("switch_radius_m", self.switch_radius_m >= 0.0, "a number >= 0"),
            ("min_speed_m_s", self.min_speed_m_s > 0.0, "a number > 0"),
            ("barrier_rho", self.barrier_rho >= 0.0, "a number >= 0"),
            ("barrier_safety_radius_m", self.barrier_safety_radius_m >= 0.0, "a number >= 0"),
            ("barrier_mu", self.barrier_mu >= 0.0, "a number >= 0"),
            ("barrier_d_min_m", self.barrier_d_min_m > 0.0, "a number > 0"),
            ("barrier_closing_ramp", 0.0 < self.barrier_closing_ramp <= 1.0, "a number in (0, 1]"),
            ("barrier_reference_speed_m_s",
             self.barrier_reference_speed_m_s is None or self.barrier_reference_speed_m_s > 0.0,
             "a speed > 0 or null"),
            ("barrier_tie_sin", 0.0 <= self.barrier_tie_sin <= 1.0, "a number in [0, 1]"),
        )
        for name, ok, expected in checks:
            value = getattr(self, name)
            if isinstance(value, float) and not math.isfinite(value) and name != "accel_limit_m_s2":
                ok = False
            if not ok:
                raise ValueError(f"{name}: expected {expected}, got {value!r}")

    @property
    def gains(self) -> tuple[float, float]:
        return gains(self.n)


@dataclass(frozen=True, slots=True)
class Waypoint:
    """A point to pass with a final unit velocity direction; gate = the gate it is the GMP of."""

    position_m: tuple[float, ...]
    direction: tuple[float, ...]
    gate: Gate | None = None


@dataclass(frozen=True, slots=True)
class GuidanceCommand:
    """One guidance output (math frame).

    accel_m_s2: GENEX + barrier, normal to the velocity, saturated to accel_limit_m_s2 [m/s²].
    genex_accel_m_s2 / barrier_accel_m_s2: the two parts before saturation [m/s²].
    waypoint_index: index of the waypoint being flown to (== len(waypoints) when complete).
    t_go_s: time-to-go used by the law (after the floor) [s]; range_m: distance to it [m].
    switched: a waypoint was passed during this step. complete: the destination was passed.
    saturated: |a| was clipped. tie_break: a head-on/dead-ahead tie-break acted.
    low_speed: speed below min_speed_m_s, no usable velocity normal, zero command.
    """

    accel_m_s2: tuple[float, ...]
    genex_accel_m_s2: tuple[float, ...]
    barrier_accel_m_s2: tuple[float, ...]
    waypoint_index: int
    t_go_s: float
    range_m: float
    switched: bool
    complete: bool
    saturated: bool = False
    tie_break: bool = False
    low_speed: bool = False


class Guidance:
    """Sequenced GENEX guidance through `waypoints` (GMPs, then the destination).

    Internally every vector has 3 components (2D missions: z = 0 and 2D obstacles are vertical
    cylinders, which is the same thing), written out as scalars: per-call numpy or generator
    overhead would dominate at this size.
    """

    __slots__ = ("_bar", "_dim", "_index", "_k1", "_k2", "_obstacles", "_params", "_pf1", "_pf2",
                 "_pf3", "_waypoints", "_wp3", "_zero")  # fmt: skip

    def __init__(
        self,
        waypoints: Sequence[Waypoint],
        obstacles: Sequence[Obstacle],
        params: GuidanceParams,
    ) -> None:
        if not waypoints:
            raise ValueError("at least one waypoint (the destination) is needed")
        dim = len(waypoints[0].position_m)
        if dim not in (2, 3):
            raise ValueError(f"waypoints must have 2 or 3 components, got {dim}")
        for k, wp in enumerate(waypoints):
            if len(wp.position_m) != dim or len(wp.direction) != dim:
                raise ValueError(f"waypoint {k}: expected {dim} components")
            if not all(math.isfinite(x) for x in (*wp.position_m, *wp.direction)):
                raise ValueError(f"waypoint {k}: non-finite position or direction")
            if abs(math.hypot(*wp.direction) - 1.0) > 1e-6:
                raise ValueError(f"waypoint {k}: direction must be a unit vector")
        for k, ob in enumerate(obstacles):
            if ob.dim not in (2, dim):
                raise ValueError(f"obstacle {k}: {ob.dim} components in a {dim}D guidance")
        self._dim = dim
        self._waypoints = tuple(waypoints)
        self._obstacles = tuple(obstacles)
        self._params = params
        self._k1, self._k2 = gains(params.n)
        # path_length_factor(n, θ0, θf, cos φ) = 1 + pf1 θ0² - pf2 θ0 θf cos φ + pf3 θf²
        n = params.n
        den = 2.0 * (2.0 * n + 3.0) * (2.0 * n + 5.0)
        self._pf1 = (n + 2.0) / den
        self._pf2 = (n + 1.0) / den
        self._pf3 = (n + 1.0) ** 2 * (n + 2.0) / den
        self._index = 0
        self._zero = (0.0,) * dim
        pad = (0.0,) if dim == 2 else ()
        self._wp3 = tuple((*wp.position_m, *pad, *wp.direction, *pad) for wp in self._waypoints)
        # barrier table: (cx, cy, cz, z_on, radius, safety radius, mu*rho); z_on = 0 makes a 2D
        # obstacle a vertical cylinder. Obstacles whose push is identically zero are left out.
        bar = []
        for ob in self._obstacles:
            rs = ob.safety_radius_m
            rs = params.barrier_safety_radius_m if rs is None else rs
            mu = params.barrier_mu if ob.mu is None else ob.mu
            gain = mu * params.barrier_rho
            if rs > 0.0 and gain > 0.0:
                c = ob.center_m
                cz, z_on = (c[2], 1.0) if len(c) == 3 else (0.0, 0.0)
                bar.append((c[0], c[1], cz, z_on, ob.radius_m, rs, gain))
        self._bar = tuple(bar)

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        return self._waypoints

    @property
    def waypoint_index(self) -> int:
        return self._index

    @property
    def complete(self) -> bool:
        return self._index >= len(self._waypoints)

    def reset(self, waypoint_index: int = 0) -> None:
        """Restart the sequence at `waypoint_index` (e.g. when a pilot hands control back)."""
        if not 0 <= waypoint_index <= len(self._waypoints):
            raise ValueError(f"waypoint_index {waypoint_index} out of range")
        self._index = waypoint_index

    def step(
        self, t_s: float, position_m: Sequence[float], velocity_m_s: Sequence[float]
    ) -> GuidanceCommand:
        """The guidance command for the state at time t_s [s] (position [m], velocity [m/s]).

        Raises ValueError for a wrong dimension or a non-finite input (never a NaN setpoint).
        """
        dim = self._dim
        if len(position_m) != dim or len(velocity_m_s) != dim:
            raise ValueError(f"expected {dim}-component position and velocity")
        sqrt = math.sqrt
        if dim == 2:
            px, py = position_m
            vx, vy = velocity_m_s
            pz = vz = 0.0
        else:
            px, py, pz = position_m
            vx, vy, vz = velocity_m_s
        # NaN/inf check in one go: any non-finite term makes the sum non-finite
        if not math.isfinite(px + py + pz + vx + vy + vz):
            raise ValueError("non-finite (or absurdly large) position or velocity")
        p = self._params
        zero = self._zero
        speed = sqrt(vx * vx + vy * vy + vz * vz)
        wp3 = self._wp3
        n_wp = len(wp3)
        idx = self._index
        if speed < p.min_speed_m_s:
            rng = math.dist(self._waypoints[idx].position_m, position_m) if idx < n_wp else 0.0
            return GuidanceCommand(
                zero, zero, zero, idx, math.inf, rng, False, idx >= n_wp, low_speed=True
            )
        inv_v = 1.0 / speed
        ux, uy, uz = vx * inv_v, vy * inv_v, vz * inv_v

        # --- sequencing (Algorithm 1 with the non-hanging rule of core/sequencer.py) ---
        switched = False
        rx = ry = rz = fx = fy = fz = rng = 0.0
        cap, t_sw, sw_r = p.capture_radius_m, p.t_switch_s, p.switch_radius_m
        # sequencer.overshoot_radius_m, inlined: within the tightest turn radius a passed
        # closest approach cannot be recovered without a loop (saturated, it would orbit)
        ov_r = speed * speed / p.accel_limit_m_s2
        if ov_r < sw_r:
            ov_r = sw_r
        while idx < n_wp:
            wx, wy, wz, fx, fy, fz = wp3[idx]
            rx, ry, rz = wx - px, wy - py, wz - pz
            rng = sqrt(rx * rx + ry * ry + rz * rz)
            if (
                rng > cap
                and rng * inv_v > t_sw
                and (rng > ov_r or (rx * vx + ry * vy + rz * vz) > 0.0)
                and (rng > sw_r or (rx * fx + ry * fy + rz * fz) > 0.0)
            ):
                break  # same rule as sequencer.switch_reason(...) is None, inlined
            idx += 1
            switched = True
        self._index = idx
        if idx >= n_wp:
            return GuidanceCommand(zero, zero, zero, idx, 0.0, rng, switched, True)

        # --- GENEX (eq. 1), projected on the velocity normal (note §2) ---
        t_go = rng * inv_v
        if p.t_go_mode == "path_corrected":
            # genex.los_angles + path_length_factor, written out in scalars for speed
            inv_r = 1.0 / rng
            lx, ly, lz = rx * inv_r, ry * inv_r, rz * inv_r
            c0 = ux * lx + uy * ly + uz * lz
            cf = fx * lx + fy * ly + fz * lz
            d0x, d0y, d0z = ux - c0 * lx, uy - c0 * ly, uz - c0 * lz
            dfx, dfy, dfz = fx - cf * lx, fy - cf * ly, fz - cf * lz
            n0 = sqrt(d0x * d0x + d0y * d0y + d0z * d0z)
            nf = sqrt(dfx * dfx + dfy * dfy + dfz * dfz)
            th0 = math.atan2(n0, c0)
            thf = math.atan2(nf, cf)
            den = n0 * nf
            cphi = (d0x * dfx + d0y * dfy + d0z * dfz) / den if den > 1e-18 else 0.0
            t_go *= 1.0 + (
                self._pf1 * th0 * th0 - self._pf2 * th0 * thf * cphi + self._pf3 * thf * thf
            )
        t = t_go if t_go > p.t_go_floor_s else p.t_go_floor_s
        k1, k2 = self._k1, self._k2
        inv_t2 = 1.0 / (t * t)
        k2t = k2 * t
        ax = (k1 * (rx - vx * t) + k2t * (speed * fx - vx)) * inv_t2
        ay = (k1 * (ry - vy * t) + k2t * (speed * fy - vy)) * inv_t2
        az = (k1 * (rz - vz * t) + k2t * (speed * fz - vz)) * inv_t2
        s = ax * ux + ay * uy + az * uz
        gx, gy, gz = ax - s * ux, ay - s * uy, az - s * uz
        gen_mag = sqrt(gx * gx + gy * gy + gz * gz)
        tie = False
        scale = -k2 * speed / t  # what a 90° velocity error would command
        if gen_mag <= 1e-9 * scale and (
            rx * ux + ry * uy + rz * uz < 0.0 or fx * ux + fy * uy + fz * uz < 0.0
        ):
            # head-on tie (note §2): LOS along v̂ with v̂_f = -v̂ (or the waypoint dead astern)
            # gives no normal command at all; pick the left turn explicitly.
            ex, ey, ez = _left_normal3(ux, uy, uz)
            gx, gy, gz = scale * ex, scale * ey, scale * ez
            gen_mag = scale
            tie = True

        # --- barrier (eq. 22, corrected form; core/barrier.py), on the velocity normal ---
        bx = by = bz = 0.0
        if p.barrier_enabled and self._bar:
            if p.literal_eq22:
                b = barrier_accel(
                    position_m, velocity_m_s, self._obstacles,
                    p.barrier_rho, p.barrier_safety_radius_m, p.barrier_mu, p.barrier_d_min_m,
                    literal_eq22=True,
                )  # fmt: skip
                bx, by = b[0], b[1]
                bz = b[2] if dim == 3 else 0.0
            else:
                d_min = p.barrier_d_min_m
                weight = p.barrier_closing_weight
                ramp = p.barrier_closing_ramp
                log = math.log
                for cx, cy, cz, z_on, radius, rs, gain in self._bar:
                    dx, dy, dz = px - cx, py - cy, (pz - cz) * z_on
                    dist = sqrt(dx * dx + dy * dy + dz * dz)
                    d = dist - radius
                    if d >= rs or dist < 1e-12:
                        continue
                    mag = gain * log(rs / (d if d > d_min else d_min)) / dist
                    if weight:
                        w = -(dx * ux + dy * uy + dz * uz) / dist
                        if w <= 0.0:
                            continue
                        if w < ramp:
                            mag *= w / ramp
                    bx += mag * dx
                    by += mag * dy
                    bz += mag * dz
                v_ref = p.barrier_reference_speed_m_s
                if v_ref is not None:
                    k = (speed / v_ref) ** 2  # same path bend at any speed (see params)
                    bx, by, bz = bx * k, by * k, bz * k
            b_mag = sqrt(bx * bx + by * by + bz * bz)
            if b_mag > 0.0:
                sb = bx * ux + by * uy + bz * uz
                bx, by, bz = bx - sb * ux, by - sb * uy, bz - sb * uz
                bp_mag = sqrt(bx * bx + by * by + bz * bz)
                floor = p.barrier_tie_sin * b_mag
                if not p.literal_eq22 and bp_mag < floor and sb < 0.0:
                    # obstacle (nearly) dead ahead: the projection alone vanishes; turn, on the
                    # side it already pushes to, else the side GENEX turns to, else left.
                    if bp_mag > 1e-9 * b_mag:
                        k = floor / bp_mag
                        bx, by, bz = bx * k, by * k, bz * k
                    elif gen_mag > 0.0:
                        k = floor / gen_mag
                        bx, by, bz = gx * k, gy * k, gz * k
                    else:
                        ex, ey, ez = _left_normal3(ux, uy, uz)
                        bx, by, bz = floor * ex, floor * ey, floor * ez
                    tie = True

        # --- sum and saturation ---
        tx, ty, tz = gx + bx, gy + by, gz + bz
        mag = sqrt(tx * tx + ty * ty + tz * tz)
        limit = p.accel_limit_m_s2
        saturated = mag > limit
        if saturated:
            k = limit / mag
            tx, ty, tz = tx * k, ty * k, tz * k
        if dim == 2:
            return GuidanceCommand((tx, ty), (gx, gy), (bx, by), idx, t, rng, switched, False,
                                   saturated, tie)  # fmt: skip
        return GuidanceCommand((tx, ty, tz), (gx, gy, gz), (bx, by, bz), idx, t, rng, switched,
                               False, saturated, tie)  # fmt: skip


def _left_normal3(ux: float, uy: float, uz: float) -> tuple[float, float, float]:
    """A deterministic unit normal to the unit vector u: the horizontal left one
    (counter-clockwise seen from above); for a vertical u, +x made normal to u."""
    h = math.sqrt(ux * ux + uy * uy)
    if h > 1e-6:
        return (-uy / h, ux / h, 0.0)
    qx, qy, qz = 1.0 - ux * ux, -ux * uy, -ux * uz
    m = math.sqrt(qx * qx + qy * qy + qz * qz)
    return (qx / m, qy / m, qz / m)


def waypoints_through_gates(
    start_position_m: Sequence[float],
    gates: Sequence[Gate],
    destination_m: Sequence[float],
    destination_direction: Sequence[float],
) -> tuple[Waypoint, ...]:
    """The waypoints for a given gate sequence: each GMP with its final direction
    (`gate_final_direction`, from the previous waypoint toward the next), then the destination."""
    points = [tuple(start_position_m), *[g.gmp_m for g in gates], tuple(destination_m)]
    out = [
        Waypoint(g.gmp_m, gate_final_direction(g, points[k], points[k + 2]), g)
        for k, g in enumerate(gates)
    ]
    out.append(Waypoint(tuple(destination_m), tuple(destination_direction)))
    return tuple(out)
