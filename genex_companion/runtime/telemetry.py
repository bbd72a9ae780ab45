"""Telemetry validation: LOCAL_POSITION_NED and HEARTBEAT in, a trusted vehicle state out (pure).

A sample is rejected, and counted by reason, when it comes from another system/component, holds
a NaN or infinity, lies outside the mission's area (its box plus `area_margin_m`), is older than
the last one (the autopilot's time_boot_ms), or jumps: its position or velocity is further from
what the previous sample predicts than the configured bounds (plus what the vehicle's largest
real acceleration explains over the interval). The interval is the *arrival* time (monotonic,
ours): a sender's clock cannot stretch the bound. A jump is never "learned": later samples are
still compared with the last trusted one, so after an estimator reset the state goes stale and
the daemon holds, instead of flying on a new origin. After a reset (a new link) nothing is
trusted until `trust_samples` consecutive samples agree with each other. Time is passed in.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

from genex_companion import frames
from genex_companion.mavlink.autopilot import Autopilot, mode_name
from genex_companion.runtime.config import TelemetryConfig

MAV_MODE_FLAG_SAFETY_ARMED = 128
REJECT_REASONS = (
    "foreign_source",
    "not_finite",
    "outside_area",
    "out_of_order",
    "position_jump",
    "velocity_jump",
    "inconsistent_start",
)


@dataclass(frozen=True, slots=True)
class Area:
    """An axis-aligned box in the math frame (x east, y north, z up) [m]."""

    low_m: tuple[float, float, float]
    high_m: tuple[float, float, float]

    def contains(self, p: tuple[float, float, float]) -> bool:
        return all(lo <= x <= hi for lo, x, hi in zip(self.low_m, p, self.high_m, strict=True))

    def distance_m(self, p: tuple[float, float, float]) -> float:
        """How far p is outside the box (0 inside) [m]."""
        d2 = 0.0
        for lo, x, hi in zip(self.low_m, p, self.high_m, strict=True):
            e = lo - x if x < lo else (x - hi if x > hi else 0.0)
            d2 += e * e
        return math.sqrt(d2) if math.isfinite(d2) else math.inf

    @classmethod
    def around(cls, points, margin_m: float) -> Area:
        """The box of `points` (2 or 3 components each; 2D ones span z from 0) grown by margin_m."""
        lo = [math.inf] * 3
        hi = [-math.inf] * 3
        for p in points:
            q = (p[0], p[1], p[2] if len(p) > 2 else 0.0)
            for k in range(3):
                lo[k], hi[k] = min(lo[k], q[k]), max(hi[k], q[k])
        return cls(
            (lo[0] - margin_m, lo[1] - margin_m, lo[2] - margin_m),
            (hi[0] + margin_m, hi[1] + margin_m, hi[2] + margin_m),
        )


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The vehicle's state in the mission's math frame (x east, y north, z up), from NED.

    position_m, velocity_m_s: 3 components. received_s: monotonic arrival time [s].
    time_boot_ms: the autopilot's sample time.
    """

    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    received_s: float
    time_boot_ms: int

    @property
    def speed_m_s(self) -> float:
        return math.hypot(*self.velocity_m_s)

    @property
    def altitude_m(self) -> float:
        return self.position_m[2]

    def extrapolated(self, now_s: float) -> tuple[float, float, float]:
        """Position predicted at now_s with the sample's velocity [m]."""
        dt = max(0.0, now_s - self.received_s)
        p, v = self.position_m, self.velocity_m_s
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)


class TelemetryFilter:
    """Accept or reject LOCAL_POSITION_NED samples of one autopilot; counts rejections."""

    def __init__(
        self,
        cfg: TelemetryConfig,
        system_id: int,
        component_id: int,
        area: Area | None = None,
    ) -> None:
        self.cfg = cfg
        self.system_id = system_id
        self.component_id = component_id
        self.area = area  # None: no bound (a geodetic mission before it is placed)
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.last: VehicleState | None = None
        self.last_rejected: VehicleState | None = None  # for the operator: what was refused
        self._candidates: list[VehicleState] = []

    def reset(self) -> None:
        """Forget the trusted state (a new link: the autopilot may have rebooted); the next
        `trust_samples` consistent samples are needed before one is trusted again."""
        self.last = None
        self._candidates = []

    def offer(
        self,
        src_system: int,
        src_component: int,
        time_boot_ms: int,
        position_ned_m: tuple[float, float, float],
        velocity_ned_m_s: tuple[float, float, float],
        now_s: float,
    ) -> VehicleState | None:
        """The new trusted state, or None when the sample is rejected (reason counted)."""
        if src_system != self.system_id or src_component != self.component_id:
            return self._reject("foreign_source")
        values = (*position_ned_m, *velocity_ned_m_s)
        if not all(math.isfinite(x) for x in values):
            return self._reject("not_finite")
        px, py, pz = position_ned_m
        vx, vy, vz = velocity_ned_m_s
        state = VehicleState(
            frames.ned_to_enu_xyz(px, py, pz),
            frames.ned_to_enu_xyz(vx, vy, vz),
            now_s,
            int(time_boot_ms),
        )
        if self.area is not None and not self.area.contains(state.position_m):
            self.last_rejected = state
            return self._reject("outside_area")
        last = self.last
        if last is None:
            return self._confirm(state)
        reason = self._inconsistent(last, state)
        if reason is not None:
            self.last_rejected = state
            return self._reject(reason)
        self.last = state
        self.accepted += 1
        return state

    def _inconsistent(self, last: VehicleState, state: VehicleState) -> str | None:
        """Why `state` does not follow from `last` (None when it does)."""
        if state.time_boot_ms <= last.time_boot_ms:
            # An older or repeated sample (a reordered datagram): the newer one stays.
            return "out_of_order"
        dt = max(0.0, state.received_s - last.received_s)
        a = self.cfg.max_accel_m_s2
        pred = [p + v * dt for p, v in zip(last.position_m, last.velocity_m_s, strict=True)]
        if math.dist(pred, state.position_m) > self.cfg.max_position_jump_m + 0.5 * a * dt * dt:
            return "position_jump"
        vel_err = math.dist(last.velocity_m_s, state.velocity_m_s)
        if vel_err > self.cfg.max_velocity_jump_m_s + a * dt:
            return "velocity_jump"
        return None

    def _confirm(self, state: VehicleState) -> VehicleState | None:
        """Nothing trusted yet: trust once `trust_samples` consecutive samples agree."""
        chain = self._candidates
        if chain and self._inconsistent(chain[-1], state) is not None:
            self.rejected["inconsistent_start"] += 1
            self.last_rejected = chain[-1]
            chain.clear()
        chain.append(state)
        if len(chain) < self.cfg.trust_samples:
            return None
        chain.clear()
        self.last = state
        self.accepted += 1
        return state

    @property
    def confirming(self) -> int:
        """Samples gathered towards the first trusted one (0 once trusted)."""
        return len(self._candidates)

    def fresh(self, now_s: float) -> VehicleState | None:
        """The last trusted state if it is younger than stale_s, else None."""
        last = self.last
        if last is None or now_s - last.received_s > self.cfg.stale_s:
            return None
        return last

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1
        return None


@dataclass(frozen=True, slots=True)
class AutopilotStatus:
    """What the autopilot's last HEARTBEAT said."""

    autopilot: Autopilot
    custom_mode: int
    mode: str
    armed: bool
    system_status: int
    received_s: float


def status_from_heartbeat(
    mav_autopilot: int, base_mode: int, custom_mode: int, system_status: int, now_s: float
) -> AutopilotStatus | None:
    """The autopilot status a HEARTBEAT announces, or None when it is not PX4 / ArduPilot."""
    ap = Autopilot.from_heartbeat(mav_autopilot)
    if ap is None:
        return None
    return AutopilotStatus(
        autopilot=ap,
        custom_mode=custom_mode,
        mode=mode_name(ap, custom_mode),
        armed=bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
        system_status=system_status,
        received_s=now_s,
    )
