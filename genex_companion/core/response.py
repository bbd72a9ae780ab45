"""Vehicle response models for campaigns: how a vehicle answers an acceleration demand (pure).

Math frame (x east, y north, z up), 3 components, gravity excluded (a demand of 0 hovers).
`step(dt_s, accel_demand_m_s2, wind_m_s)` advances the true state; `position_m`, `velocity_m_s`
read it. Three kinds:

* `Kinematic`: the paper's constant-speed model (eqs 24-29, core.kinematics): only the part of
  the demand normal to the velocity turns it; 2D flights stay at their altitude. No wind.
* `PointMass` with `px4_like()`: a feed-forward acceleration setpoint. The achieved demand
  follows a dead time and a first-order lag (0.14 s + 0.2 s: 50 % of a step at 0.28 s), drag
  is linear in the air-relative velocity (1 m/s² per m/s) and nobody cancels it (the
  companion's speed hold sees it as a speed error), and the horizontal thrust is limited by a
  45 deg tilt.
* `PointMass` with `ardupilot_like()`: a closed-loop autopilot: a short lag (0.05 s), drag
  (0.3 v + 0.03 v|v|) that the autopilot's loops learn and cancel with a 0.1 s lag, a 30 deg
  lean limit and a tilt-rate limit (input shaping) - the structure of the built-in vehicle's
  ArduCopter model (sitl/dynamics.py), re-parameterised here so that refits there do not move
  the campaign's numbers.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from genex_companion.core.kinematics import planar_step, spatial_step

G_M_S2 = 9.80665
Vec3 = tuple[float, float, float]


class Kinematic:
    """Constant speed: |v| stays at the start speed; dim 2 turns in the horizontal plane."""

    name = "kinematic"

    def __init__(self, position_m: Vec3, velocity_m_s: Vec3, dim: int) -> None:
        self.dim = dim
        self._p = tuple(float(x) for x in position_m)
        v = velocity_m_s if dim == 3 else (velocity_m_s[0], velocity_m_s[1], 0.0)
        self.speed = math.hypot(*v)
        if not self.speed > 0.0:
            raise ValueError("the kinematic model needs a non-zero start velocity")
        self._u = tuple(x / self.speed for x in v)
        self._heading = math.atan2(self._u[1], self._u[0])

    @property
    def position_m(self) -> Vec3:
        return self._p  # type: ignore[return-value]

    @property
    def velocity_m_s(self) -> Vec3:
        s = self.speed
        if self.dim == 2:
            return (s * math.cos(self._heading), s * math.sin(self._heading), 0.0)
        return (s * self._u[0], s * self._u[1], s * self._u[2])

    def step(self, dt_s: float, accel_demand_m_s2: Vec3, wind_m_s: Vec3 = (0.0, 0.0, 0.0)) -> None:
        a = accel_demand_m_s2
        if self.dim == 2:
            (x, y), self._heading = planar_step(
                self._p[:2], self._heading, self.speed, (a[0], a[1]), dt_s
            )
            self._p = (x, y, self._p[2])
        else:
            self._p, self._u = spatial_step(self._p, self._u, self.speed, a, dt_s)


@dataclass(frozen=True, slots=True)
class PointMassParams:
    """A multirotor under an autopilot's acceleration setpoint (see the module docstring).

    dead_time_s, lag_s: the achieved demand is the demand dead_time_s ago through a first-order
    lag [s]. drag_linear_per_s, drag_quadratic_per_m: drag = -(k1 v + k2 v|v|), v air-relative.
    drag_compensated: the autopilot cancels the drag it sees, through a lag of
    drag_comp_lag_s [s]. tilt_max_deg: lean limit (horizontal thrust <= lift tan(tilt)).
    tilt_rate_max_rad_s: the lean changes at most this fast (None: at once).
    climb_accel_max_m_s2: vertical thrust headroom above and below hover [m/s²].
    """

    name: str
    dead_time_s: float
    lag_s: float
    drag_linear_per_s: float
    drag_quadratic_per_m: float
    drag_compensated: bool
    drag_comp_lag_s: float
    tilt_max_deg: float
    tilt_rate_max_rad_s: float | None
    climb_accel_max_m_s2: float = 8.0

    def __post_init__(self) -> None:
        for field_name in ("dead_time_s", "lag_s", "drag_linear_per_s", "drag_quadratic_per_m",
                           "drag_comp_lag_s"):  # fmt: skip
            if not getattr(self, field_name) >= 0.0:
                raise ValueError(f"{field_name}: expected a number >= 0")
        if not 0.0 < self.tilt_max_deg < 90.0:
            raise ValueError("tilt_max_deg: expected an angle in (0, 90)")


def px4_like() -> PointMassParams:
    """Feed-forward: 0.14 s dead time + 0.2 s lag (50 % at 0.28 s), 1 /s linear drag, 45 deg."""
    return PointMassParams("px4-like", 0.14, 0.2, 1.0, 0.0, False, 0.0, 45.0, None)


def ardupilot_like() -> PointMassParams:
    """Closed loop: 0.05 s lag, drag 0.3 v + 0.03 v|v| cancelled with a 0.1 s lag, 30 deg lean,
    2 rad/s tilt rate."""
    return PointMassParams("ardupilot-like", 0.0, 0.05, 0.3, 0.03, True, 0.1, 30.0, 2.0)


class PointMass:
    """A point mass following PointMassParams (semi-implicit Euler; call with a fixed dt <=
    0.01 s: the dead time is counted in steps)."""

    def __init__(self, params: PointMassParams, position_m: Vec3, velocity_m_s: Vec3) -> None:
        self.p = params
        self.name = params.name
        self._pos = list(map(float, position_m))
        self._vel = list(map(float, velocity_m_s))
        self._lag = [0.0, 0.0, 0.0]
        self._comp = [0.0, 0.0, 0.0]
        self._thrust_h = (0.0, 0.0)
        self._queue: deque[Vec3] = deque()

    @property
    def position_m(self) -> Vec3:
        return (self._pos[0], self._pos[1], self._pos[2])

    @property
    def velocity_m_s(self) -> Vec3:
        return (self._vel[0], self._vel[1], self._vel[2])

    def _drag(self, v_air: float) -> float:
        return self.p.drag_linear_per_s * v_air + self.p.drag_quadratic_per_m * v_air * abs(v_air)

    def step(self, dt_s: float, accel_demand_m_s2: Vec3, wind_m_s: Vec3 = (0.0, 0.0, 0.0)) -> None:
        p = self.p
        # dead time: the demand of round(dead_time / dt) steps ago (zero before the first)
        delay = round(p.dead_time_s / dt_s)
        self._queue.append(tuple(accel_demand_m_s2))
        while len(self._queue) > delay + 1:
            self._queue.popleft()
        demand = self._queue[0] if len(self._queue) == delay + 1 else (0.0, 0.0, 0.0)
        alpha = min(1.0, dt_s / p.lag_s) if p.lag_s > 0.0 else 1.0
        for i in range(3):
            self._lag[i] += alpha * (demand[i] - self._lag[i])
        drag = [-self._drag(self._vel[i] - wind_m_s[i]) for i in range(3)]
        if p.drag_compensated:
            beta = min(1.0, dt_s / p.drag_comp_lag_s) if p.drag_comp_lag_s > 0.0 else 1.0
            for i in range(3):
                self._comp[i] += beta * (-drag[i] - self._comp[i])
        tz = self._lag[2] + self._comp[2]
        tz = max(-p.climb_accel_max_m_s2, min(p.climb_accel_max_m_s2, tz))
        lift = G_M_S2 + tz
        h_max = lift * math.tan(math.radians(p.tilt_max_deg))
        tx, ty = self._lag[0] + self._comp[0], self._lag[1] + self._comp[1]
        h = math.hypot(tx, ty)
        if h > h_max > 0.0:
            tx, ty = tx * h_max / h, ty * h_max / h
        if p.tilt_rate_max_rad_s is not None:
            px, py = self._thrust_h
            tan_now = math.hypot(px, py) / lift
            step = lift * (1.0 + tan_now * tan_now) * p.tilt_rate_max_rad_s * dt_s
            dx, dy = tx - px, ty - py
            dh = math.hypot(dx, dy)
            if dh > step > 0.0:
                tx, ty = px + dx * step / dh, py + dy * step / dh
        self._thrust_h = (tx, ty)
        net = (tx + drag[0], ty + drag[1], tz + drag[2])
        for i in range(3):
            self._vel[i] += net[i] * dt_s
            self._pos[i] += self._vel[i] * dt_s


@dataclass(frozen=True, slots=True)
class WindParams:
    """Steady wind plus Gauss-Markov gusts per axis (math frame).

    steady_m_s: (east, north, up) [m/s]. gust_sigma_m_s: gust standard deviation (horizontal;
    a third of it vertically) [m/s]. gust_time_s: gust correlation time [s].
    """

    steady_m_s: Vec3 = (0.0, 0.0, 0.0)
    gust_sigma_m_s: float = 0.0
    gust_time_s: float = 2.0


class Wind:
    """Seeded wind: `sample(dt_s)` advances the gusts and returns the wind vector [m/s]."""

    def __init__(self, params: WindParams, rng) -> None:
        self.p = params
        self.rng = rng
        self._g = [0.0, 0.0, 0.0]

    def sample(self, dt_s: float) -> Vec3:
        p = self.p
        if p.gust_sigma_m_s > 0.0:
            phi = math.exp(-dt_s / p.gust_time_s)
            k = math.sqrt(1.0 - phi * phi)
            n = self.rng.standard_normal(3)
            sig = (p.gust_sigma_m_s, p.gust_sigma_m_s, p.gust_sigma_m_s / 3.0)
            for i in range(3):
                self._g[i] = phi * self._g[i] + sig[i] * k * float(n[i])
        s = p.steady_m_s
        return (s[0] + self._g[0], s[1] + self._g[1], s[2] + self._g[2])
