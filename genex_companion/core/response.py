"""Campaign vehicles and weather that need no autopilot (pure): the paper's kinematic model and
the wind.

Math frame (x east, y north, z up), 3 components.

* `Kinematic`: the paper's constant-speed model (eqs 24-29, core.kinematics): only the part of
  the acceleration demand normal to the velocity turns it; 2D flights stay at their altitude.
  `step(dt_s, accel_demand_m_s2, wind_m_s)` advances the true state (no wind: it flies in the
  air mass of the paper); `position_m`, `velocity_m_s` read it.
* `Wind`: steady wind plus Gauss-Markov gusts, seeded.

The PX4-like and ArduPilot-like vehicles are the built-in vehicle's autopilot loops and fitted
dynamics (genex_sitl), driven by the daemon's setpoints: commands/campaign_vehicles.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from genex_companion.core.kinematics import planar_step, spatial_step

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
