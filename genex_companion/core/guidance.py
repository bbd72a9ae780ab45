"""GENEX + barrier + waypoint sequencing: one guidance command from the current state.

`Guidance.step(t_s, position_m, velocity_m_s)` is the hot path (the daemon calls it at 50-200 Hz):
the compiled kernel (core/kernel.py) does the arithmetic; the only state is the waypoint index;
time is passed in. Vectors are in the mission's math frame (x east,
y north, z up), 2 components for 2D missions and 3 for 3D ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core import kernel
from genex_companion.core.gates import Gate, gate_final_direction
from genex_companion.core.genex import T_GO_MODES, gains
from genex_companion.core.geometry import Obstacle
from genex_companion.core.kernel import step as _kernel_step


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

    The step itself is `core/kernel.step` (compiled): this class checks the input, holds the
    waypoint index and the tables the kernel reads, and packs its answer.
    """

    __slots__ = ("_bar", "_dim", "_index", "_obstacles", "_params", "_prm", "_waypoints", "_wp",
                 "_zero")  # fmt: skip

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
        self._index = 0
        self._zero = (0.0,) * dim
        self._prm = kernel_params(params, dim)
        pad = (0.0,) if dim == 2 else ()
        self._wp = _table([(*wp.position_m, *pad, *wp.direction, *pad)
                           for wp in self._waypoints], 6)  # fmt: skip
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
        self._bar = _table(bar, 7)

    @property
    def waypoints(self) -> tuple[Waypoint, ...]:
        return self._waypoints

    @property
    def waypoint_index(self) -> int:
        return self._index

    @property
    def complete(self) -> bool:
        return self._index >= len(self._waypoints)

    @property
    def tables(self) -> tuple:
        """(waypoints, barrier obstacles, parameters) as core/kernel reads them."""
        return self._wp, self._bar, self._prm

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
        (idx, switched, complete, low_speed, saturated, tie, t, rng,
         tx, ty, tz, gx, gy, gz, bx, by, bz) = _kernel_step(
            px, py, pz, vx, vy, vz, self._index,
            self._wp, self._bar, self._prm,
        )  # fmt: skip
        self._index = idx
        if low_speed or complete:
            zero = self._zero
            return GuidanceCommand(zero, zero, zero, idx, t, rng, switched, complete,
                                   low_speed=low_speed)  # fmt: skip
        if dim == 2:
            return GuidanceCommand((tx, ty), (gx, gy), (bx, by), idx, t, rng, switched, False,
                                   saturated, tie)  # fmt: skip
        return GuidanceCommand((tx, ty, tz), (gx, gy, gz), (bx, by, bz), idx, t, rng, switched,
                               False, saturated, tie)  # fmt: skip


def faded_command(cmd: GuidanceCommand, fade_s: float) -> tuple[tuple[float, ...], bool]:
    """The command, faded linearly to zero over its last fade_s [s] of time-to-go; and whether
    it was faded (the daemon's terminal fade on the final leg, control.terminal_fade_s).

    GENEX's gains grow as 1/t_go² (K1) and 1/t_go (K2): in the last fraction of a second a few
    centimetres of telemetry noise become metres per second² (measured with the built-in
    vehicle's 5 cm / 5 cm/s noise: saturation in the last ticks, 6° of final heading error).
    The fade also drops what the noise-free law still turns there: a route accepted by a
    fly-out without it can arrive off (runtime/flightplan checks the end-game as flown).
    """
    a = cmd.accel_m_s2
    if fade_s <= 0.0 or not cmd.t_go_s < fade_s:
        return a, False
    k = max(0.0, cmd.t_go_s / fade_s)
    return tuple(k * x for x in a), True


def kernel_params(params: GuidanceParams, dim: int):
    """GuidanceParams as the parameter vector of core/kernel (indices kernel.P_*)."""
    n = params.n
    k1, k2 = gains(n)
    # path_length_factor(n, θ0, θf, cos φ) = 1 + pf1 θ0² - pf2 θ0 θf cos φ + pf3 θf²
    den = 2.0 * (2.0 * n + 3.0) * (2.0 * n + 5.0)
    v_ref = params.barrier_reference_speed_m_s
    values = [0.0] * kernel.P_COUNT
    for i, v in (
        (kernel.P_K1, k1), (kernel.P_K2, k2), (kernel.P_PF1, (n + 2.0) / den),
        (kernel.P_PF2, (n + 1.0) / den), (kernel.P_PF3, (n + 1.0) ** 2 * (n + 2.0) / den),
        (kernel.P_PATH_CORRECTED, float(params.t_go_mode == "path_corrected")),
        (kernel.P_T_FLOOR, params.t_go_floor_s), (kernel.P_LIMIT, params.accel_limit_m_s2),
        (kernel.P_T_SWITCH, params.t_switch_s), (kernel.P_CAPTURE, params.capture_radius_m),
        (kernel.P_SWITCH_R, params.switch_radius_m), (kernel.P_MIN_SPEED, params.min_speed_m_s),
        (kernel.P_BARRIER, float(params.barrier_enabled)),
        (kernel.P_LITERAL, float(params.literal_eq22)), (kernel.P_D_MIN, params.barrier_d_min_m),
        (kernel.P_CLOSING, float(params.barrier_closing_weight)),
        (kernel.P_RAMP, params.barrier_closing_ramp),
        (kernel.P_V_REF, 0.0 if v_ref is None else v_ref),  # 0: not speed-scaled
        (kernel.P_TIE_SIN, params.barrier_tie_sin), (kernel.P_DIM, float(dim)),
    ):  # fmt: skip
        values[i] = float(v)
    return np.array(values) if kernel.JIT else tuple(values)


def _table(rows: list[tuple[float, ...]], cols: int):
    """A kernel table: a C-contiguous float array when compiled; tuples in plain Python, where
    indexing them is faster than indexing an array."""
    if kernel.JIT:
        return np.array(rows, dtype=float).reshape(len(rows), cols)
    return tuple(tuple(float(x) for x in r) for r in rows)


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
