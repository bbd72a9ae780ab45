"""Telemetry validation: LOCAL_POSITION_NED and HEARTBEAT in, a trusted vehicle state out (pure).

A sample is rejected, and counted by reason, when it comes from another system/component, holds
a NaN or infinity, is older than the last one, or jumps: its position or velocity is further
from what the previous sample predicts than the configured bounds (plus what the vehicle's
largest real acceleration explains over the interval). A jump is never "learned": later samples
are still compared with the last trusted one, so after an estimator reset the state goes stale
and the daemon holds, instead of flying on a new origin. Time is passed in.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from genex_companion import frames
from genex_companion.mavlink.autopilot import Autopilot, mode_name
from genex_companion.runtime.config import TelemetryConfig

MAV_MODE_FLAG_SAFETY_ARMED = 128
REJECT_REASONS = ("foreign_source", "not_finite", "out_of_order", "position_jump", "velocity_jump")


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

    def __init__(self, cfg: TelemetryConfig, system_id: int, component_id: int) -> None:
        self.cfg = cfg
        self.system_id = system_id
        self.component_id = component_id
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self.last: VehicleState | None = None

    def reset(self) -> None:
        """Forget the last trusted sample (a new link: the autopilot may have rebooted)."""
        self.last = None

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
        pos = frames.ned_to_enu(np.asarray(position_ned_m, dtype=float))
        vel = frames.ned_to_enu(np.asarray(velocity_ned_m_s, dtype=float))
        state = VehicleState(
            (float(pos[0]), float(pos[1]), float(pos[2])),
            (float(vel[0]), float(vel[1]), float(vel[2])),
            now_s,
            int(time_boot_ms),
        )
        last = self.last
        if last is not None:
            dt = (state.time_boot_ms - last.time_boot_ms) / 1000.0
            if dt <= 0.0:
                # An older or repeated sample (a reordered datagram): the newer one stays.
                return self._reject("out_of_order")
            a = self.cfg.max_accel_m_s2
            pred = [p + v * dt for p, v in zip(last.position_m, last.velocity_m_s, strict=True)]
            pos_err = math.dist(pred, state.position_m)
            if pos_err > self.cfg.max_position_jump_m + 0.5 * a * dt * dt:
                return self._reject("position_jump")
            vel_err = math.dist(last.velocity_m_s, state.velocity_m_s)
            if vel_err > self.cfg.max_velocity_jump_m_s + a * dt:
                return self._reject("velocity_jump")
        self.last = state
        self.accepted += 1
        return state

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
