"""The compiled hot path: one GENEX + barrier + switching step, RK4 of the paper's models, and
the kinematic fly-out loop with its summary, in plain float arithmetic. The law (GENEX, the
barrier, the switching rule, the saturation) is written here only: Guidance.step (the daemon),
simulator.fly (the planner, the pre-flight check) and barrier.barrier_accel all run it.

Everything here is compiled by numba (`@njit`, explicit signatures: compiled, or loaded from
numba's on-disk cache, when this module is imported, never in the middle of a flight). Without
numba, or with NUMBA_DISABLE_JIT=1, the same functions run as plain Python: the law exists once.
Every function that calls another one is in this file, because numba's cache is keyed on the
file of the cached function only (an edited callee in another module would leave a stale
caller in the cache).

Vectors are written out as scalars with 3 components (2D: z = 0, 2D obstacles are vertical
cylinders). The tables the callers build (core/guidance.py `Guidance`):

- waypoints `wp` (n, 6): x, y, z, final direction x, y, z;
- barrier obstacles `bar` (m, 7): centre x, y, z, z_on (0: vertical cylinder), radius [m],
  safety radius [m], mu * rho [m²/s²];
- parameters `prm` (P_COUNT,): indices P_* below.

Numbers: docs/benchmarks.md (Core) and docs/guidance.md (Speed of the fly-out).
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

# prm indices (core/guidance.py GuidanceParams -> Guidance._prm)
P_K1, P_K2, P_PF1, P_PF2, P_PF3, P_PATH_CORRECTED, P_T_FLOOR, P_LIMIT = range(8)
P_T_SWITCH, P_CAPTURE, P_SWITCH_R, P_MIN_SPEED, P_BARRIER, P_LITERAL = range(8, 14)
P_D_MIN, P_CLOSING, P_RAMP, P_V_REF, P_TIE_SIN, P_DIM = range(14, 20)
P_COUNT = 20

# Flight rows written by fly_loop: t, position x y z, velocity x y z, command x y z,
# GENEX part x y z, barrier part x y z.
ROW_T, ROW_P, ROW_V, ROW_A, ROW_G, ROW_B, ROW_COLS = 0, 1, 4, 7, 10, 13, 16
# fly_loop cuts the barrier table to the obstacles within reach above this many, every
# CULL_TRAVEL_M of path [m].
CULL_MIN_OBSTACLES = 16
CULL_TRAVEL_M = 4.0


def _cache_usable() -> bool:
    """Whether numba can write its cache: NUMBA_CACHE_DIR, else the __pycache__ beside this
    file, else the user's cache directory. A service under systemd's ProtectSystem=strict with
    DynamicUser has none of them: then a per-user directory in the temporary directory is used
    (PrivateTmp: compiled once per start), and failing that nothing is cached."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    probe = here if os.path.isdir(here) else os.path.dirname(here)
    if os.access(probe, os.W_OK):
        return True
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    if os.access(base if os.path.isdir(base) else os.path.dirname(base), os.W_OK):
        return True
    fallback = os.path.join(tempfile.gettempdir(), f"genex-companion-numba-{os.getuid()}")
    try:
        os.makedirs(fallback, mode=0o700, exist_ok=True)
    except OSError:
        return False
    if not os.access(fallback, os.W_OK):
        return False
    os.environ["NUMBA_CACHE_DIR"] = fallback  # read by numba.config at its import, below
    return True


try:
    _CACHE = _cache_usable()
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; plain Python still works
    numba = None

JIT = numba is not None and not numba.config.DISABLE_JIT


def _jit(signature: str):
    """Compile with numba now (eagerly, for `signature`), or leave the function plain Python."""

    def wrap(fn):
        if not JIT:
            return fn
        # error_model numpy: no zero-division checks (every division here is guarded)
        options = {"nogil": True, "error_model": "numpy"}
        try:
            return numba.njit(signature, cache=_CACHE, **options)(fn)
        except RuntimeError:  # numba found no writable cache location after all
            return numba.njit(signature, cache=False, **options)(fn)

    return wrap


@_jit("UniTuple(float64, 3)(float64, float64, float64)")
def left_normal(ux: float, uy: float, uz: float) -> tuple[float, float, float]:
    """A deterministic unit normal to the unit vector u: the horizontal left one
    (counter-clockwise seen from above); for a vertical u, +x made normal to u."""
    h = math.sqrt(ux * ux + uy * uy)
    if h > 1e-6:
        return (-uy / h, ux / h, 0.0)
    qx, qy, qz = 1.0 - ux * ux, -ux * uy, -ux * uz
    m = math.sqrt(qx * qx + qy * qy + qz * qz)
    return (qx / m, qy / m, qz / m)


@_jit("float64(float64, float64, float64, float64, float64, float64, float64, float64, "
      "float64, float64, float64, float64)")  # fmt: skip
def path_factor(
    pf1: float, pf2: float, pf3: float,
    lx: float, ly: float, lz: float, ux: float, uy: float, uz: float,
    fx: float, fy: float, fz: float,
) -> float:  # fmt: skip
    """Path-length factor of T = R/V (reference note §1), 1 + pf1 θ0² - pf2 θ0 θf cos φ +
    pf3 θf², from the unit LOS l, velocity u and final direction f (genex.path_length_factor
    and genex.los_angles are the vector reference forms)."""
    c0 = ux * lx + uy * ly + uz * lz
    cf = fx * lx + fy * ly + fz * lz
    d0x, d0y, d0z = ux - c0 * lx, uy - c0 * ly, uz - c0 * lz
    dfx, dfy, dfz = fx - cf * lx, fy - cf * ly, fz - cf * lz
    n0 = math.sqrt(d0x * d0x + d0y * d0y + d0z * d0z)
    nf = math.sqrt(dfx * dfx + dfy * dfy + dfz * dfz)
    th0 = math.atan2(n0, c0)
    thf = math.atan2(nf, cf)
    den = n0 * nf
    cphi = (d0x * dfx + d0y * dfy + d0z * dfz) / den if den > 1e-18 else 0.0
    return 1.0 + (pf1 * th0 * th0 - pf2 * th0 * thf * cphi + pf3 * thf * thf)


@_jit("float64(float64, float64, float64, float64, float64, float64, float64, float64, "
      "float64, float64, boolean, float64)")  # fmt: skip
def barrier_push(
    dx: float, dy: float, dz: float, radius: float, rs: float, gain: float, d_min: float,
    ux: float, uy: float, uz: float, closing_weight: bool, ramp: float,
) -> float:  # fmt: skip
    """The corrected barrier of one obstacle (core/barrier.py): the factor k with push
    k (dx, dy, dz), where (dx, dy, dz) = p - C [m] and u the unit velocity (zero vector: not
    moving). 0 outside the safety radius rs, at the centre, or (closing_weight) not closing."""
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    d = dist - radius
    if d >= rs or dist < 1e-12:
        return 0.0
    mag = gain * math.log(rs / (d if d > d_min else d_min)) / dist
    if closing_weight:
        w = -(dx * ux + dy * uy + dz * uz) / dist
        if w <= 0.0:
            return 0.0
        if w < ramp:
            mag *= w / ramp
    return mag


@_jit("UniTuple(float64, 3)(float64, float64, float64, float64, float64, float64, float64)")
def literal_push(dx, dy, dz, radius, rs, gain, d_min):
    """The paper's eq. 22 as printed for one obstacle, per axis (comparison only: broken, see
    core/barrier.py); (dx, dy, dz) = p - C [m]. Zeros outside rs or at the centre."""
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist - radius >= rs or dist < 1e-12:
        return (0.0, 0.0, 0.0)
    # Δ = vector from the vehicle to the nearest surface point, = -(p-C)(1 - R/|p-C|)
    f = -(1.0 - radius / dist)
    return (gain * math.log(rs / max(abs(dx * f), d_min)),
            gain * math.log(rs / max(abs(dy * f), d_min)),
            gain * math.log(rs / max(abs(dz * f), d_min)))  # fmt: skip


_STEP_SIG = (
    "Tuple((int64, boolean, boolean, boolean, boolean, boolean, float64, float64, float64, "
    "float64, float64, float64, float64, float64, float64, float64, float64))"
    "(float64, float64, float64, float64, float64, float64, int64, "
    "float64[:, ::1], float64[:, ::1], float64[::1])"
)


@_jit(_STEP_SIG)
def step(px, py, pz, vx, vy, vz, idx, wp, bar, prm):
    """One guidance command (docs/guidance.md): switching, GENEX (eq. 1) projected on the
    velocity normal, barrier, saturation. Inputs finite (the caller checks).

    Returns (index, switched, complete, low_speed, saturated, tie_break, t_go_s, range_m,
    command x y z, GENEX part x y z, barrier part x y z) [m/s²].
    """
    sqrt = math.sqrt
    n_wp = len(wp)
    speed = sqrt(vx * vx + vy * vy + vz * vz)
    if speed < prm[P_MIN_SPEED]:
        rng = 0.0
        if idx < n_wp:
            w = wp[idx]
            rng = sqrt((w[0] - px) ** 2 + (w[1] - py) ** 2 + (w[2] - pz) ** 2)
        return (idx, False, idx >= n_wp, True, False, False, math.inf, rng,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # fmt: skip
    inv_v = 1.0 / speed
    ux, uy, uz = vx * inv_v, vy * inv_v, vz * inv_v

    # --- switching (Algorithm 1 with the non-hanging rule; core/sequencer.py) ---
    switched = False
    rx = ry = rz = fx = fy = fz = rng = 0.0
    cap, t_sw, sw_r = prm[P_CAPTURE], prm[P_T_SWITCH], prm[P_SWITCH_R]
    limit = prm[P_LIMIT]
    # sequencer.overshoot_radius_m: within the tightest turn radius a passed closest
    # approach cannot be recovered without a loop (saturated, it would orbit)
    ov_r = speed * speed / limit
    if ov_r < sw_r:
        ov_r = sw_r
    while idx < n_wp:
        w = wp[idx]
        fx, fy, fz = w[3], w[4], w[5]
        rx, ry, rz = w[0] - px, w[1] - py, w[2] - pz
        rng = sqrt(rx * rx + ry * ry + rz * rz)
        if (
            rng > cap
            and rng * inv_v > t_sw
            and (rng > ov_r or (rx * vx + ry * vy + rz * vz) > 0.0)
            and (rng > sw_r or (rx * fx + ry * fy + rz * fz) > 0.0)
        ):
            break  # sequencer.switch_reason(...) is None
        idx += 1
        switched = True
    if idx >= n_wp:
        return (idx, switched, True, False, False, False, 0.0, rng,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # fmt: skip

    # --- GENEX (eq. 1), projected on the velocity normal (note §2) ---
    t_go = rng * inv_v
    if prm[P_PATH_CORRECTED] != 0.0:
        inv_r = 1.0 / rng
        t_go *= path_factor(prm[P_PF1], prm[P_PF2], prm[P_PF3], rx * inv_r, ry * inv_r,
                            rz * inv_r, ux, uy, uz, fx, fy, fz)  # fmt: skip
    t = t_go if t_go > prm[P_T_FLOOR] else prm[P_T_FLOOR]
    k1, k2 = prm[P_K1], prm[P_K2]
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
        ex, ey, ez = left_normal(ux, uy, uz)
        gx, gy, gz = scale * ex, scale * ey, scale * ez
        gen_mag = scale
        tie = True

    # --- barrier (eq. 22, corrected form; core/barrier.py), on the velocity normal ---
    bx = by = bz = 0.0
    n_bar = len(bar)
    if prm[P_BARRIER] != 0.0 and n_bar > 0:
        literal = prm[P_LITERAL] != 0.0
        d_min = prm[P_D_MIN]
        if literal:
            for i in range(n_bar):
                o = bar[i]
                lx, ly, lz = literal_push(px - o[0], py - o[1], (pz - o[2]) * o[3], o[4], o[5],
                                          o[6], d_min)  # fmt: skip
                bx += lx
                by += ly
                if prm[P_DIM] == 3.0:
                    bz += lz
        else:
            weight = prm[P_CLOSING] != 0.0
            ramp = prm[P_RAMP]
            for i in range(n_bar):
                o = bar[i]
                dx, dy, dz = px - o[0], py - o[1], (pz - o[2]) * o[3]
                k = barrier_push(dx, dy, dz, o[4], o[5], o[6], d_min, ux, uy, uz, weight, ramp)
                if k != 0.0:
                    bx += k * dx
                    by += k * dy
                    bz += k * dz
            v_ref = prm[P_V_REF]
            if v_ref > 0.0:
                k = (speed / v_ref) ** 2  # same path bend at any speed (GuidanceParams)
                bx, by, bz = bx * k, by * k, bz * k
        b_mag = sqrt(bx * bx + by * by + bz * bz)
        if b_mag > 0.0:
            sb = bx * ux + by * uy + bz * uz
            bx, by, bz = bx - sb * ux, by - sb * uy, bz - sb * uz
            bp_mag = sqrt(bx * bx + by * by + bz * bz)
            floor = prm[P_TIE_SIN] * b_mag
            if not literal and bp_mag < floor and sb < 0.0:
                # obstacle (nearly) dead ahead: the projection alone vanishes; turn, on the
                # side it already pushes to, else the side GENEX turns to, else left.
                if bp_mag > 1e-9 * b_mag:
                    k = floor / bp_mag
                    bx, by, bz = bx * k, by * k, bz * k
                elif gen_mag > 0.0:
                    k = floor / gen_mag
                    bx, by, bz = gx * k, gy * k, gz * k
                else:
                    ex, ey, ez = left_normal(ux, uy, uz)
                    bx, by, bz = floor * ex, floor * ey, floor * ez
                tie = True

    # --- sum and saturation ---
    tx, ty, tz = gx + bx, gy + by, gz + bz
    mag = sqrt(tx * tx + ty * ty + tz * tz)
    saturated = mag > limit
    if saturated:
        k = limit / mag
        tx, ty, tz = tx * k, ty * k, tz * k
    return (idx, switched, False, False, saturated, tie, t, rng, tx, ty, tz, gx, gy, gz,
            bx, by, bz)  # fmt: skip


@_jit("UniTuple(float64, 3)(float64, float64, float64, float64, float64, float64, float64)")
def planar_rk4(x, y, psi, speed, ax, ay, dt):
    """One RK4 step of eqs 24-26 under the inertial command (ax, ay), its normal part held as u
    over the step. Returns (x, y, heading) [m, m, rad]. The same arithmetic as
    kinematics.planar_step, which stays plain Python so that the built-in vehicle does not load
    numba; tests/core/test_fast_flyout.py holds the two to the same flight."""
    cos, sin = math.cos, math.sin
    u = -sin(psi) * ax + cos(psi) * ay
    w = u / speed
    h2 = 0.5 * dt
    c1, s1 = cos(psi), sin(psi)
    c2, s2 = cos(psi + h2 * w), sin(psi + h2 * w)
    c4, s4 = cos(psi + dt * w), sin(psi + dt * w)
    k = speed * dt / 6.0
    return (x + k * (c1 + 4.0 * c2 + c4), y + k * (s1 + 4.0 * s2 + s4), psi + dt * w)


@_jit("UniTuple(float64, 3)(float64, float64, float64, float64, float64, float64, float64)")
def _unit_rate(ux, uy, uz, ax, ay, az, inv_v):
    s = ax * ux + ay * uy + az * uz
    return (ax - s * ux) * inv_v, (ay - s * uy) * inv_v, (az - s * uz) * inv_v


@_jit("UniTuple(float64, 6)(float64, float64, float64, float64, float64, float64, float64, "
      "float64, float64, float64, float64)")  # fmt: skip
def spatial_rk4(x, y, z, ux, uy, uz, speed, ax, ay, az, dt):
    """One RK4 step of eqs 27-29 on the unit velocity (renormalised after the step).
    Returns (x, y, z [m], ux, uy, uz). The same arithmetic as kinematics.spatial_step."""
    inv_v = 1.0 / speed
    h2 = 0.5 * dt
    d1x, d1y, d1z = _unit_rate(ux, uy, uz, ax, ay, az, inv_v)
    u2x, u2y, u2z = ux + h2 * d1x, uy + h2 * d1y, uz + h2 * d1z
    d2x, d2y, d2z = _unit_rate(u2x, u2y, u2z, ax, ay, az, inv_v)
    u3x, u3y, u3z = ux + h2 * d2x, uy + h2 * d2y, uz + h2 * d2z
    d3x, d3y, d3z = _unit_rate(u3x, u3y, u3z, ax, ay, az, inv_v)
    u4x, u4y, u4z = ux + dt * d3x, uy + dt * d3y, uz + dt * d3z
    d4x, d4y, d4z = _unit_rate(u4x, u4y, u4z, ax, ay, az, inv_v)
    kp = speed * dt / 6.0
    nx_ = x + kp * (ux + 2.0 * u2x + 2.0 * u3x + u4x)
    ny_ = y + kp * (uy + 2.0 * u2y + 2.0 * u3y + u4y)
    nz_ = z + kp * (uz + 2.0 * u2z + 2.0 * u3z + u4z)
    ku = dt / 6.0
    nx = ux + ku * (d1x + 2.0 * d2x + 2.0 * d3x + d4x)
    ny = uy + ku * (d1y + 2.0 * d2y + 2.0 * d3y + d4y)
    nz = uz + ku * (d1z + 2.0 * d2z + 2.0 * d3z + d4z)
    n = math.sqrt(nx * nx + ny * ny + nz * nz)
    return (nx_, ny_, nz_, nx / n, ny / n, nz / n)


_FLY_SIG = (
    "Tuple((float64[:, ::1], int64[::1], float64[::1], boolean))"
    "(float64, float64, float64, float64, float64, float64, float64, int64, "
    "float64[:, ::1], float64[:, ::1], float64[::1], float64, int64)"
)


@_jit(_FLY_SIG)
def fly_loop(px, py, pz, ux, uy, uz, speed, dim, wp, bar, prm, dt, n_steps):
    """The fly-out (core/simulator.fly): `step` and the kinematic model in lockstep, the command
    held over each RK4 step, from the unit start direction u at `speed` [m/s], for at most
    n_steps steps of dt [s], stopping when the destination is passed.

    Returns (rows (N, ROW_COLS), waypoint index per row (N,), time each waypoint was passed
    (nan: never), complete).
    """
    cap = n_steps + 1 if n_steps + 1 < 4096 else 4096
    rows = np.empty((cap, ROW_COLS))
    # Many obstacles: every `every` steps the barrier table is cut to those whose zone can be
    # reached before the next cut (the path is at most `reach` long meanwhile); the others
    # push exactly 0 until then, so the flight is the same, bit for bit.
    n_bar = len(bar)
    cull = n_bar > CULL_MIN_OBSTACLES
    every = max(1, int(CULL_TRAVEL_M / (speed * dt)))
    reach = every * speed * dt + 1e-9
    near = np.empty((n_bar if cull else 0, 7))
    n_near = 0
    next_cut = 0
    idxs = np.empty(cap, dtype=np.int64)
    reached = np.full(len(wp), np.nan)
    heading = math.atan2(uy, ux)
    idx = 0
    complete = False
    k = 0
    while True:
        t = k * dt
        if dim == 2:
            vx, vy, vz = speed * math.cos(heading), speed * math.sin(heading), 0.0
        else:
            vx, vy, vz = speed * ux, speed * uy, speed * uz
        prev = idx
        if cull:
            if k >= next_cut:
                n_near = 0
                for i in range(n_bar):
                    o = bar[i]
                    dz = (pz - o[2]) * o[3]
                    dist = math.sqrt((px - o[0]) ** 2 + (py - o[1]) ** 2 + dz * dz)
                    if dist - o[4] - o[5] < reach:
                        for j in range(7):
                            near[n_near, j] = o[j]
                        n_near += 1
                next_cut = k + every
            r = step(px, py, pz, vx, vy, vz, idx, wp, near[:n_near], prm)
        else:
            r = step(px, py, pz, vx, vy, vz, idx, wp, bar, prm)
        idx = r[0]
        if r[1]:
            for i in range(prev, min(idx, len(wp))):
                reached[i] = t
        if k == cap:
            cap *= 2
            grown = np.empty((cap, ROW_COLS))
            grown[:k] = rows
            rows = grown
            grown_i = np.empty(cap, dtype=np.int64)
            grown_i[:k] = idxs
            idxs = grown_i
        row = rows[k]
        row[0] = t
        row[1], row[2], row[3] = px, py, pz
        row[4], row[5], row[6] = vx, vy, vz
        row[7], row[8], row[9] = r[8], r[9], r[10]
        row[10], row[11], row[12] = r[11], r[12], r[13]
        row[13], row[14], row[15] = r[14], r[15], r[16]
        idxs[k] = idx
        if r[2]:
            complete = True
            break
        if k == n_steps:
            break
        if dim == 2:
            px, py, heading = planar_rk4(px, py, heading, speed, r[8], r[9], dt)
        else:
            px, py, pz, ux, uy, uz = spatial_rk4(px, py, pz, ux, uy, uz, speed, r[8], r[9],
                                                 r[10], dt)  # fmt: skip
        k += 1
    return rows[: k + 1], idxs[: k + 1], reached, complete


@_jit("Tuple((float64[::1], int64[::1]))(float64[:, :], float64[:, ::1], float64)")
def path_clearance(points, obs, step_m):
    """Per point of a sampled path (N, 3): the distance to the nearest obstacle surface [m]
    (negative inside; inf without obstacles) and that obstacle's index (-1 without).
    obs (k, 5): centre x, y, z, z_on (0: vertical cylinder), radius [m]; step_m: the most the
    path advances between two points [m]. Exact: every `every` points (at most `span` metres
    of path) the surface distances are taken once, and an obstacle farther than the nearest
    by more than 2 span cannot become the nearest before the next refresh."""
    n = points.shape[0]
    n_obs = obs.shape[0]
    clear = np.full(n, np.inf)
    which = np.full(n, -1, dtype=np.int64)
    if n_obs == 0:
        return clear, which
    every = max(1, int(CULL_TRAVEL_M / step_m)) if step_m > 0.0 else 1
    span = every * step_m + 1e-9
    dist = np.empty(n_obs)
    cand = np.empty(n_obs, dtype=np.int64)
    n_cand = 0
    for k in range(n):
        px, py, pz = points[k, 0], points[k, 1], points[k, 2]
        if k % every == 0:
            best = math.inf
            for i in range(n_obs):
                o = obs[i]
                dz = (pz - o[2]) * o[3]
                dist[i] = math.sqrt((px - o[0]) ** 2 + (py - o[1]) ** 2 + dz * dz) - o[4]
                if dist[i] < best:
                    best = dist[i]
            n_cand = 0
            for i in range(n_obs):
                if dist[i] < best + 2.0 * span:
                    cand[n_cand] = i
                    n_cand += 1
        for j in range(n_cand):
            o = obs[cand[j]]
            dz = (pz - o[2]) * o[3]
            c = math.sqrt((px - o[0]) ** 2 + (py - o[1]) ** 2 + dz * dz) - o[4]
            if c < clear[k]:
                clear[k] = c
                which[k] = cand[j]
    return clear, which


_SUMMARY_SIG = (
    "Tuple((float64[:, ::1], float64, float64, float64))"
    "(float64[:, ::1], int64[::1], int64, int64, float64, float64, float64, float64[:, ::1], "
    "float64)"
)


@_jit("float64(float64[:, ::1], int64, float64, float64, float64)")
def last_leg_miss_m(rows, first, dest_x, dest_y, dest_z):
    """The closest approach [m] to the destination along the polyline of the samples from row
    `first` on (fly_loop's row layout: position in columns 1-3)."""
    n = rows.shape[0]
    miss = math.sqrt(
        (dest_x - rows[first, 1]) ** 2 + (dest_y - rows[first, 2]) ** 2
        + (dest_z - rows[first, 3]) ** 2
    )  # fmt: skip
    for k in range(first, n - 1):
        ax, ay, az = rows[k, 1], rows[k, 2], rows[k, 3]
        ex, ey, ez = rows[k + 1, 1] - ax, rows[k + 1, 2] - ay, rows[k + 1, 3] - az
        wx, wy, wz = dest_x - ax, dest_y - ay, dest_z - az
        den = ex * ex + ey * ey + ez * ez
        s = (wx * ex + wy * ey + wz * ez) / den if den > 0.0 else 0.0
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else s)
        cx, cy, cz = wx - s * ex, wy - s * ey, wz - s * ez
        d = math.sqrt(cx * cx + cy * cy + cz * cz)
        if d < miss:
            miss = d
    return miss


@_jit(_SUMMARY_SIG)
def flight_summary(rows, idxs, dim, n_wp, dest_x, dest_y, dest_z, obs, step_m):
    """What core/simulator.Flight reports about the rows of fly_loop (simulator.normal_components,
    _min_distance_to_polyline and min_clearance_along are the numpy reference forms).

    obs (k, 5): see path_clearance; step_m: the most the path advances from one row to the
    next [m] (V dt). Returns (per row: heading, pitch [rad], u_h = a·e_ψ, u_v = a·e_γ [m/s²]
    as (N, 4); miss distance to the destination on the last leg [m]; min clearance [m] (inf
    without obstacles); peak |command| [m/s²]).
    """
    n = rows.shape[0]
    out = np.empty((n, 4))
    peak = 0.0
    first = -1
    clear_k, _ = path_clearance(rows[:, 1:4], obs, step_m)
    clear = math.inf
    for k in range(n):
        if clear_k[k] < clear:
            clear = clear_k[k]
        r = rows[k]
        vx, vy, vz = r[4], r[5], r[6]
        ax, ay, az = r[7], r[8], r[9]
        h = math.atan2(vy, vx)
        ch, sh = math.cos(h), math.sin(h)
        if dim == 3:
            p = math.atan2(vz, math.hypot(vx, vy))
            cp, sp = math.cos(p), math.sin(p)
            out[k, 1] = p
            out[k, 3] = -sp * ch * ax - sp * sh * ay + cp * az
        else:
            out[k, 1] = 0.0
            out[k, 3] = 0.0
        out[k, 0] = h
        out[k, 2] = -sh * ax + ch * ay
        m = math.sqrt(ax * ax + ay * ay + az * az)
        if m > peak:
            peak = m
        if first < 0 and idxs[k] >= n_wp - 1:
            first = k
    if first < 0:
        first = n - 1
    first = first - 1 if first > 0 else 0
    miss = last_leg_miss_m(rows, first, dest_x, dest_y, dest_z)
    return out, miss, clear, peak
