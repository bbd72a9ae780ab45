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
from genex_companion.core.genex import T_GO_MODES, gains, los_angles, path_length_factor
from genex_companion.core.geometry import Obstacle
from genex_companion.core.sequencer import switch_reason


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
    literal_eq22: use the paper's eq. 22 as printed (comparison only; broken, see barrier.py).
    """

    n: float = 1.0
    t_go_mode: str = "range_over_speed"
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
    barrier_tie_sin: float = 0.25
    literal_eq22: bool = False

    def __post_init__(self) -> None:
        checks = (
            ("n", self.n >= 0.0, "a number >= 0"),
            ("t_go_mode", self.t_go_mode in T_GO_MODES, f"one of {', '.join(T_GO_MODES)}"),
            ("t_go_floor_s", self.t_go_floor_s > 0.0, "a number > 0"),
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


def _left_normal(vu: tuple[float, ...]) -> tuple[float, ...]:
    """A deterministic unit normal to unit vector vu: the left one (counter-clockwise seen from
    above); for a vertical vu, the one toward +x."""
    if len(vu) == 2:
        return (-vu[1], vu[0])
    h = math.hypot(vu[0], vu[1])
    if h > 1e-6:
        return (-vu[1] / h, vu[0] / h, 0.0)
    # vertical velocity: +x made normal to vu
    px, py, pz = 1.0 - vu[0] * vu[0], -vu[0] * vu[1], -vu[0] * vu[2]
    m = math.sqrt(px * px + py * py + pz * pz)
    return (px / m, py / m, pz / m)


class Guidance:
    """Sequenced GENEX guidance through `waypoints` (GMPs, then the destination)."""

    __slots__ = ("_dim", "_index", "_k1", "_k2", "_obstacles", "_params", "_waypoints", "_zero")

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
        self._index = 0
        self._zero = (0.0,) * dim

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
        isfinite = math.isfinite
        for x in (*position_m, *velocity_m_s):
            if not isfinite(x):
                raise ValueError("non-finite position or velocity")
        p = self._params
        zero = self._zero
        speed = math.hypot(*velocity_m_s)
        wps = self._waypoints
        n_wp = len(wps)
        idx = self._index
        if speed < p.min_speed_m_s:
            rng = math.dist(wps[idx].position_m, position_m) if idx < n_wp else 0.0
            return GuidanceCommand(
                zero, zero, zero, idx, math.inf, rng, False, idx >= n_wp, low_speed=True
            )
        inv_v = 1.0 / speed
        vu = tuple(v * inv_v for v in velocity_m_s)

        # --- sequencing (Algorithm 1, with the non-hanging switch rule) ---
        switched = False
        rel: tuple[float, ...] = zero
        rng = 0.0
        while idx < n_wp:
            wp = wps[idx]
            rel = tuple(a - b for a, b in zip(wp.position_m, position_m, strict=True))
            rng = math.hypot(*rel)
            dot_rv = sum(a * b for a, b in zip(rel, velocity_m_s, strict=True))
            closing = dot_rv / rng if rng > 0.0 else 0.0
            past = -sum(a * b for a, b in zip(rel, wp.direction, strict=True))
            reason = switch_reason(
                rng, closing, rng * inv_v, past,
                p.capture_radius_m, p.t_switch_s, p.switch_radius_m,
            )  # fmt: skip
            if reason is None:
                break
            idx += 1
            switched = True
        self._index = idx
        if idx >= n_wp:
            return GuidanceCommand(zero, zero, zero, idx, 0.0, rng, switched, True)

        # --- GENEX (eq. 1), projected on the velocity normal (note §2) ---
        wp = wps[idx]
        fd = wp.direction
        t_go = rng * inv_v
        if p.t_go_mode == "path_corrected":
            los = tuple(r / rng for r in rel)
            t_go *= path_length_factor(p.n, *los_angles(los, vu, fd))
        t = t_go if t_go > p.t_go_floor_s else p.t_go_floor_s
        k1, k2 = self._k1, self._k2
        inv_t2 = 1.0 / (t * t)
        a = [
            (k1 * (dr - v * t) + k2 * (speed * f - v) * t) * inv_t2
            for dr, v, f in zip(rel, velocity_m_s, fd, strict=True)
        ]
        s = sum(x * u for x, u in zip(a, vu, strict=True))
        gen = tuple(x - s * u for x, u in zip(a, vu, strict=True))
        gen_mag = math.hypot(*gen)
        tie = False
        scale = -k2 * speed / t  # what a 90° velocity error would command
        if gen_mag <= 1e-9 * scale:
            behind = sum(r * u for r, u in zip(rel, vu, strict=True)) < 0.0
            reversed_ = sum(f * u for f, u in zip(fd, vu, strict=True)) < 0.0
            if behind or reversed_:
                # head-on tie (note §2): LOS along v̂ with v̂_f = -v̂ (or target dead astern)
                # gives no normal command at all; pick the left turn explicitly.
                gen = tuple(scale * e for e in _left_normal(vu))
                gen_mag = scale
                tie = True

        # --- barrier (eq. 22, corrected form), projected on the velocity normal ---
        bar = zero
        if p.barrier_enabled and self._obstacles:
            b = barrier_accel(
                position_m, velocity_m_s, self._obstacles,
                p.barrier_rho, p.barrier_safety_radius_m, p.barrier_mu, p.barrier_d_min_m,
                p.barrier_closing_weight, p.barrier_closing_ramp, p.literal_eq22,
            )  # fmt: skip
            b_mag = math.hypot(*b)
            if b_mag > 0.0:
                sb = sum(x * u for x, u in zip(b, vu, strict=True))
                bar = tuple(x - sb * u for x, u in zip(b, vu, strict=True))
                bp_mag = math.hypot(*bar)
                floor = p.barrier_tie_sin * b_mag
                if not p.literal_eq22 and bp_mag < floor and sb < 0.0:
                    # obstacle (nearly) dead ahead: turn, on the side it already pushes to,
                    # else the side GENEX turns to, else left.
                    if bp_mag > 1e-9 * b_mag:
                        e = tuple(x / bp_mag for x in bar)
                    elif gen_mag > 0.0:
                        e = tuple(x / gen_mag for x in gen)
                    else:
                        e = _left_normal(vu)
                    bar = tuple(floor * x for x in e)
                    tie = True

        # --- sum and saturation ---
        total = tuple(g + c for g, c in zip(gen, bar, strict=True))
        mag = math.hypot(*total)
        saturated = mag > p.accel_limit_m_s2
        if saturated:
            k = p.accel_limit_m_s2 / mag
            total = tuple(x * k for x in total)
        return GuidanceCommand(total, gen, bar, idx, t, rng, switched, False, saturated, tie)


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
