"""Offline flight of the guidance against the paper's constant-speed models (fixed-step RK4).

`fly` runs Guidance.step and the kinematic model in lockstep (the command is held over each
step, as the daemon's setpoints are) and returns the sampled flight with its summary numbers.
The loop is compiled (core/kernel.py fly_loop); numpy packs the result and computes the
summary. `fly_stepwise` flies the same flight through the public Guidance.step (the reference).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from genex_companion.core import kernel
from genex_companion.core.geometry import Obstacle, heading_pitch_rad, wrap_angle_rad
from genex_companion.core.guidance import Guidance, GuidanceParams, Waypoint
from genex_companion.core.kernel import flight_summary, fly_loop
from genex_companion.core.kinematics import planar_step, spatial_step

DEFAULT_DT_S = 0.001
DEFAULT_REACH_TOLERANCE_M = 0.5


@dataclass(frozen=True)
class Flight:
    """A simulated flight; row k of every array is the state at t_s[k] and the command computed
    there (held until t_s[k+1]). N rows, D = 2 or 3 components, math frame.

    t_s (N,) [s]; position_m, velocity_m_s (N, D); accel_m_s2 (N, D) saturated command;
    genex_accel_m_s2, barrier_accel_m_s2 (N, D) its parts; accel_horizontal_m_s2 (N,) = a·e_ψ
    (the paper's u / u_h); accel_vertical_m_s2 (N,) = a·e_γ (u_v, zeros in 2D);
    heading_rad, pitch_rad (N,); waypoint_index (N,) waypoint flown to.
    waypoints: what was flown (GMPs then destination); reached_at_s: per waypoint, the time it was
    passed, or None. complete: the sequencer passed the destination. reached: complete and
    miss_distance_m <= reach_tolerance_m. miss_distance_m: closest approach to the destination on
    the last leg [m]. final_*_error_rad: at completion (or at the end), wrapped to (-pi, pi].
    min_clearance_m: smallest distance from the sampled path to any obstacle surface (negative
    inside). peak_accel_m_s2: largest |accel_m_s2|. flight_time_s: time at the last sample.
    """

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    accel_m_s2: np.ndarray
    genex_accel_m_s2: np.ndarray
    barrier_accel_m_s2: np.ndarray
    accel_horizontal_m_s2: np.ndarray
    accel_vertical_m_s2: np.ndarray
    heading_rad: np.ndarray
    pitch_rad: np.ndarray
    waypoint_index: np.ndarray
    waypoints: tuple[Waypoint, ...]
    reached_at_s: tuple[float | None, ...]
    complete: bool
    reached: bool
    miss_distance_m: float
    final_heading_error_rad: float
    final_pitch_error_rad: float
    min_clearance_m: float
    peak_accel_m_s2: float
    flight_time_s: float
    dim: int


def default_t_max_s(start_position_m: Sequence[float], waypoints: Sequence[Waypoint],
                    speed_m_s: float) -> float:
    """fly's default time limit [s]: 10 s plus five times the polyline's length at speed_m_s."""
    length = 0.0
    prev = tuple(start_position_m)
    for wp in waypoints:
        length += math.dist(prev, wp.position_m)
        prev = wp.position_m
    return 10.0 + 5.0 * length / speed_m_s


def fly(
    start_position_m: Sequence[float],
    start_velocity_m_s: Sequence[float],
    waypoints: Sequence[Waypoint],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    dt_s: float = DEFAULT_DT_S,
    t_max_s: float | None = None,
    reach_tolerance_m: float = DEFAULT_REACH_TOLERANCE_M,
) -> Flight:
    """Fly from the start state through `waypoints` at the constant speed |start_velocity_m_s|.

    Stops when the sequencer passes the destination or at t_max_s [s] (default: generous, from
    the route length). dt_s: fixed RK4 step [s]. The loop is core/kernel.fly_loop (compiled);
    `fly_stepwise` is the same flight one Guidance.step at a time.
    """
    guidance, speed, n_steps = _setup(start_position_m, start_velocity_m_s, waypoints,
                                      obstacles, params, dt_s, t_max_s)  # fmt: skip
    dim = len(start_position_m)
    p = [float(x) for x in start_position_m] + [0.0] * (3 - dim)
    u = [float(v) / speed for v in start_velocity_m_s] + [0.0] * (3 - dim)
    rows, idxs, reached, complete = fly_loop(p[0], p[1], p[2], u[0], u[1], u[2], speed, dim,
                                             *guidance.tables, float(dt_s), n_steps)  # fmt: skip
    rows = np.asarray(rows)
    idxs = np.asarray(idxs)
    wps = guidance.waypoints
    dest = [float(x) for x in wps[-1].position_m] + [0.0] * (3 - dim)
    angles, miss, min_clear, peak = flight_summary(
        rows, idxs, dim, len(wps), *dest, _obstacle_table(obstacles), speed * dt_s
    )

    def cols(c: int) -> np.ndarray:
        return np.ascontiguousarray(rows[:, c:c + dim])

    heading, pitch = angles[:, 0].copy(), angles[:, 1].copy()
    fh, fp = heading_pitch_rad(wps[-1].direction)
    return Flight(
        t_s=rows[:, kernel.ROW_T].copy(), position_m=cols(kernel.ROW_P),
        velocity_m_s=cols(kernel.ROW_V), accel_m_s2=cols(kernel.ROW_A),
        genex_accel_m_s2=cols(kernel.ROW_G), barrier_accel_m_s2=cols(kernel.ROW_B),
        accel_horizontal_m_s2=angles[:, 2].copy(), accel_vertical_m_s2=angles[:, 3].copy(),
        heading_rad=heading, pitch_rad=pitch, waypoint_index=idxs, waypoints=wps,
        reached_at_s=tuple(None if math.isnan(x) else float(x) for x in reached),
        complete=bool(complete), reached=bool(complete and miss <= reach_tolerance_m),
        miss_distance_m=float(miss),
        final_heading_error_rad=wrap_angle_rad(float(heading[-1]) - fh),
        final_pitch_error_rad=float(pitch[-1]) - fp if dim == 3 else 0.0,
        min_clearance_m=float(min_clear), peak_accel_m_s2=float(peak),
        flight_time_s=float(rows[-1, kernel.ROW_T]), dim=dim,
    )  # fmt: skip


def _obstacle_table(obstacles: Sequence[Obstacle]) -> np.ndarray:
    """(k, 5) centre x, y, z, z_on, radius: the clearance table of kernel.flight_summary."""
    table = np.zeros((len(obstacles), 5))
    for i, ob in enumerate(obstacles):
        c = ob.center_m
        table[i, : len(c)] = c
        table[i, 3] = 1.0 if len(c) == 3 else 0.0
        table[i, 4] = ob.radius_m
    return table


def fly_stepwise(
    start_position_m: Sequence[float],
    start_velocity_m_s: Sequence[float],
    waypoints: Sequence[Waypoint],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    dt_s: float = DEFAULT_DT_S,
    t_max_s: float | None = None,
    reach_tolerance_m: float = DEFAULT_REACH_TOLERANCE_M,
) -> Flight:
    """`fly` one public Guidance.step and one kinematics step at a time, in Python: the
    daemon's way of calling the law, kept as the reference the compiled loop is checked
    against (tests/core/test_fast_flyout.py). Same arguments and result as `fly`."""
    guidance, speed, n_steps = _setup(start_position_m, start_velocity_m_s, waypoints,
                                      obstacles, params, dt_s, t_max_s)  # fmt: skip
    dim = len(start_position_m)
    wps = guidance.waypoints
    pos = tuple(float(x) for x in start_position_m)
    u_vec = tuple(float(v) / speed for v in start_velocity_m_s)
    heading = math.atan2(u_vec[1], u_vec[0])
    ts: list[float] = []
    ps: list[tuple] = []
    vs: list[tuple] = []
    acc: list[tuple] = []
    gen: list[tuple] = []
    bar: list[tuple] = []
    idxs: list[int] = []
    reached_at: list[float | None] = [None] * len(wps)
    complete = False
    step = guidance.step
    for k in range(n_steps + 1):
        t = k * dt_s
        if dim == 2:
            vel = (speed * math.cos(heading), speed * math.sin(heading))
        else:
            vel = (speed * u_vec[0], speed * u_vec[1], speed * u_vec[2])
        prev_index = guidance.waypoint_index
        cmd = step(t, pos, vel)
        if cmd.switched:
            for i in range(prev_index, min(cmd.waypoint_index, len(wps))):
                reached_at[i] = t
        ts.append(t)
        ps.append(pos)
        vs.append(vel)
        acc.append(cmd.accel_m_s2)
        gen.append(cmd.genex_accel_m_s2)
        bar.append(cmd.barrier_accel_m_s2)
        idxs.append(cmd.waypoint_index)
        if cmd.complete:
            complete = True
            break
        if k == n_steps:
            break
        if dim == 2:
            pos, heading = planar_step(pos, heading, speed, cmd.accel_m_s2, dt_s, t)
        else:
            pos, u_vec = spatial_step(pos, u_vec, speed, cmd.accel_m_s2, dt_s, t)
    return _pack(np.asarray(ts), np.asarray(ps, dtype=float), np.asarray(vs, dtype=float),
                 np.asarray(acc, dtype=float), np.asarray(gen, dtype=float),
                 np.asarray(bar, dtype=float), np.asarray(idxs, dtype=int), tuple(wps),
                 tuple(obstacles), reached_at, complete, reach_tolerance_m, dim)  # fmt: skip


def _setup(start_position_m, start_velocity_m_s, waypoints, obstacles, params, dt_s, t_max_s):
    """Checks shared by fly and fly_stepwise; (guidance, speed [m/s], number of steps)."""
    dim = len(start_position_m)
    if dim not in (2, 3) or len(start_velocity_m_s) != dim:
        raise ValueError("start position and velocity must both have 2 or 3 components")
    speed = math.hypot(*start_velocity_m_s)
    if not speed > 0.0:
        raise ValueError("the start speed must be > 0 (the models are constant-speed)")
    if not dt_s > 0.0:
        raise ValueError("dt_s must be > 0")
    if not all(math.isfinite(x) for x in (*start_position_m, speed)):
        raise ValueError("start position and velocity must be finite")
    guidance = Guidance(waypoints, obstacles, params)
    if t_max_s is None:
        t_max_s = default_t_max_s(start_position_m, guidance.waypoints, speed)
    return guidance, speed, math.ceil(t_max_s / dt_s)


def normal_components(
    velocity_m_s: np.ndarray, accel_m_s2: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Heading, pitch [rad] and the accelerations u_h, u_v [m/s²] along e_psi, e_gamma (§2).

    velocity_m_s, accel_m_s2: shape (N, 2) or (N, 3), math frame. In 2D pitch and u_v are zero.
    """
    v = np.asarray(velocity_m_s, dtype=float)
    a = np.asarray(accel_m_s2, dtype=float)
    heading = np.arctan2(v[:, 1], v[:, 0])
    if v.shape[1] == 3:
        pitch = np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1]))
        e_psi = np.stack([-np.sin(heading), np.cos(heading), np.zeros_like(heading)], axis=1)
        e_gam = np.stack([-np.sin(pitch) * np.cos(heading), -np.sin(pitch) * np.sin(heading),
                          np.cos(pitch)], axis=1)  # fmt: skip
        return heading, pitch, np.einsum("ij,ij->i", a, e_psi), np.einsum("ij,ij->i", a, e_gam)
    zero = np.zeros_like(heading)
    return heading, zero, -np.sin(heading) * a[:, 0] + np.cos(heading) * a[:, 1], zero


def _pack(t, p, v, a, gen, bar, idx, wps, obstacles, reached_at, complete, tol, dim):
    heading, pitch, a_h, a_v = normal_components(v, a)

    dest = wps[-1]
    last_leg = idx >= len(wps) - 1
    first = int(np.argmax(last_leg)) if last_leg.any() else len(t) - 1
    miss = float(_min_distance_to_polyline(np.asarray(dest.position_m), p[max(first - 1, 0):]))
    fh, fp = heading_pitch_rad(dest.direction)
    final_heading_error = wrap_angle_rad(float(heading[-1]) - fh)
    final_pitch_error = float(pitch[-1]) - fp if dim == 3 else 0.0
    return Flight(
        t_s=t, position_m=p, velocity_m_s=v, accel_m_s2=a,
        genex_accel_m_s2=gen,
        barrier_accel_m_s2=bar,
        accel_horizontal_m_s2=a_h, accel_vertical_m_s2=a_v,
        heading_rad=heading, pitch_rad=pitch, waypoint_index=idx,
        waypoints=wps, reached_at_s=tuple(reached_at), complete=complete,
        reached=bool(complete and miss <= tol), miss_distance_m=miss,
        final_heading_error_rad=final_heading_error, final_pitch_error_rad=final_pitch_error,
        min_clearance_m=min_clearance_along(p, obstacles),
        peak_accel_m_s2=float(np.max(np.hypot.reduce(a, axis=1))) if len(a) else 0.0,
        flight_time_s=float(t[-1]), dim=dim,
    )  # fmt: skip


def _min_distance_to_polyline(point: np.ndarray, path: np.ndarray) -> float:
    """Smallest distance from `point` to the polyline through the rows of `path`."""
    if len(path) == 1:
        return float(np.linalg.norm(path[0] - point))
    a, b = path[:-1], path[1:]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    s = np.clip(np.einsum("ij,ij->i", point - a, ab) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    closest = a + s[:, None] * ab
    return float(np.min(np.linalg.norm(closest - point, axis=1)))


def clearance_along(path_m: np.ndarray, obstacles: Sequence[Obstacle]) -> np.ndarray:
    """Per-sample clearance [m] of an (N, D) path: distance to the nearest obstacle surface
    (2D obstacles are vertical cylinders for 3D points); +inf without obstacles."""
    path_m = np.asarray(path_m, dtype=float)
    out = np.full(len(path_m), np.inf)
    for ob in obstacles:
        c = np.asarray(ob.center_m, dtype=float)
        k = len(c)
        d = np.linalg.norm(path_m[:, :k] - c, axis=1) - ob.radius_m
        np.minimum(out, d, out=out)
    return out


def min_clearance_along(path_m: np.ndarray, obstacles: Sequence[Obstacle]) -> float:
    """Smallest clearance [m] along a sampled path (negative: it went inside an obstacle)."""
    if not len(obstacles) or not len(path_m):
        return math.inf
    return float(np.min(clearance_along(path_m, obstacles)))


def scaled_speed_m_s(speed_m_s: float, peak_m_s2: float, limit_m_s2: float) -> float:
    """The speed [m/s] at which a fly-out that peaked at peak_m_s2 at speed_m_s peaks at
    limit_m_s2 (the unsaturated command scales with V²); inf when nothing is commanded."""
    if not peak_m_s2 > 0.0:
        return math.inf
    return speed_m_s * math.sqrt(limit_m_s2 / peak_m_s2)


def speed_for_accel_limit(
    start_position_m: Sequence[float],
    start_velocity_m_s: Sequence[float],
    waypoints: Sequence[Waypoint],
    obstacles: Sequence[Obstacle],
    params: GuidanceParams,
    accel_limit_m_s2: float | None = None,
    dt_s: float = 0.005,
    iterations: int = 4,
) -> float:
    """Cruise speed [m/s] at which the route's peak command fits `accel_limit_m_s2`
    (default: params.accel_limit_m_s2), flying from the direction of start_velocity_m_s.

    With T = R/V (and the path-corrected T, whose factor depends on angles only) the GENEX path
    does not depend on V and the command scales with V²; the barrier is speed-scaled the same way
    (GuidanceParams.barrier_reference_speed_m_s). So V = V0 sqrt(limit / peak(V0)), with the
    command unsaturated. The T floor, the switching thresholds and an unscaled barrier break the
    scaling a little, so the estimate is refined by re-flying (at most `iterations` fly-outs);
    the returned speed's fly-out peak is <= the limit (within 0.5 %).
    """
    limit = params.accel_limit_m_s2 if accel_limit_m_s2 is None else accel_limit_m_s2
    if not limit > 0.0:
        raise ValueError("accel_limit_m_s2 must be > 0")
    v0 = math.hypot(*start_velocity_m_s)
    if not v0 > 0.0:
        raise ValueError("start_velocity_m_s must be non-zero (it gives the start direction)")
    unsat = dataclasses.replace(params, accel_limit_m_s2=math.inf)
    direction = tuple(v / v0 for v in start_velocity_m_s)

    def peak_at(speed: float) -> float:
        f = fly(start_position_m, tuple(speed * d for d in direction), waypoints, obstacles,
                unsat, dt_s=dt_s * v0 / speed)  # fmt: skip
        return f.peak_accel_m_s2

    speed = v0
    best_fit = 0.0
    for _ in range(max(1, iterations)):
        peak = peak_at(speed)
        if peak <= limit * 1.005:
            best_fit = max(best_fit, speed)
        if peak <= 0.0:
            return math.inf
        nxt = scaled_speed_m_s(speed, peak, limit)
        if abs(nxt - speed) <= 1e-3 * speed and best_fit > 0.0:
            break
        speed = nxt
    if best_fit == 0.0:
        best_fit = speed * 0.95  # did not converge from above: step a little below
    return best_fit
