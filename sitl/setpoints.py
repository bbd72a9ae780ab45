"""SET_POSITION_TARGET_LOCAL_NED on the built-in vehicle: which type_mask and frame each flavor
uses or rejects, and the acceleration demand a setpoint becomes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    ACC_IGNORE_BITS,
    FORCE_SET_BIT,
    POS_IGNORE_BITS,
    VEL_IGNORE_BITS,
    YAW_IGNORE_BIT,
    YAW_RATE_IGNORE_BIT,
)

from . import control
from .modes import Ctrl

M = mavlink2
Msg = mavlink2.MAVLink_message


@dataclass(frozen=True)
class Setpoint:
    """A parsed SET_POSITION_TARGET_LOCAL_NED in absolute local NED (None: group ignored)."""

    pos_ned_m: tuple[float, float, float] | None
    vel_ned_m_s: tuple[float, float, float] | None
    acc_ned_m_s2: tuple[float, float, float] | None
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    received_s: float


class Setpoints:
    """Setpoint parsing and the setpoint controller (mixed into Vehicle)."""

    def _offboard_signal(self, now_s: float) -> bool:
        """A setpoint younger than the flavor's loss timeout (PX4 COM_OF_LOSS_T) arrived."""
        loss_s = self._p(self.flavor.policy.setpoint_loss_param)
        return now_s - self.last_setpoint_s < loss_s

    def _offboard_available(self, now_s: float) -> bool:
        """PX4 Commander's offboard check: one fresh setpoint is enough (recording 3; PX4
        offboardCheck.cpp). `offboard_min_stream_s` > 0 adds the stricter rule of the PX4 docs
        (setpoints at > 2 Hz for that long)."""
        if not self._offboard_signal(now_s):
            return False
        return now_s - self.stream_start_s >= self.fcfg.offboard_min_stream_s

    def _setpoint_demand(self, now_s, lim, pos, vel):
        sp = self.setpoint
        assert sp is not None
        if self.pid is not None and (sp.pos_ned_m is not None or sp.vel_ned_m_s is not None):
            # PX4: position P + velocity PID with the setpoint's velocity and accel fed forward.
            if self.cspeed_active:
                self._stop_cspeed()
            return self.pid.demand(
                sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2, pos, vel, None, lim, self.dt_s
            )
        if sp.pos_ned_m is not None:
            if self.cspeed_active:
                self._stop_cspeed()
            return control.position_demand(
                sp.pos_ned_m,
                sp.vel_ned_m_s,
                pos,
                vel,
                lim,
                self.prev_demand,
                self.dt_s,
                accel_ff=sp.acc_ned_m_s2,
            )
        if sp.vel_ned_m_s is not None:
            if self.cspeed_active:
                self._stop_cspeed()
            return control.velocity_demand(
                sp.vel_ned_m_s, sp.acc_ned_m_s2, vel, lim, self.prev_demand, self.dt_s
            )
        acc = sp.acc_ned_m_s2 or (0.0, 0.0, 0.0)
        if self.cspeed is not None and not self.cspeed_active and self.airborne:
            self.cspeed.start()
            self.cspeed_active = True
        if self.flavor.jerk_limits_accel_setpoints:
            # ArduCopter shapes accel targets with PSC_JERK_XY (trace: 27 deg of tilt in 0.96 s).
            acc = control.slew(acc, self.prev_demand, lim.jerk_m_s3 * self.dt_s)
        return acc

    def _stop_cspeed(self) -> None:
        self.cspeed_active = False
        s = self.body
        self.model.reset_lag((0.0, 0.0, 0.0))
        s.on_ground = s.down_m >= 0.0

    def _on_set_position_target_local_ned(self, msg, now_s, link, out) -> None:
        if msg.target_system not in (0, self.system_id):
            return  # another vehicle's: ignored, and it does not keep offboard alive
        f = self.flavor
        sp, refusal = self._parse_setpoint(msg, now_s)
        if sp is None:
            self.setpoints_dropped += 1
            if refusal is not None:  # PX4: one STATUSTEXT per rejected message
                self._text(M.MAV_SEVERITY_CRITICAL, refusal)
            if (
                f.bad_setpoint_stops
                and self.mode == f.offboard_mode
                and self.airborne
                and self.armed
            ):
                self._start_hold()  # ArduPilot: GUIDED re-inits to a stop; no ACK (trace)
            return
        if now_s - self.last_setpoint_s > 0.5:
            self.stream_start_s = now_s
        self.last_setpoint_s = now_s
        if self.mode != f.offboard_mode or not self.armed:
            if f.keeps_setpoint_outside_offboard:
                self.setpoint = sp  # PX4 keeps the latest for when OFFBOARD engages
            return
        if f.setpoints_need_airborne and not self.airborne:
            return  # ArduPilot: ignored on the ground (use NAV_TAKEOFF)
        prev, self.setpoint = self.setpoint, sp
        if self.ctrl.kind != "setpoint":
            self.ctrl = Ctrl(kind="setpoint")
        if prev is None or _kind(prev) != _kind(sp):
            self.prev_demand = (0.0, 0.0, 0.0)  # a new sub-mode starts its shaping afresh

    def _parse_setpoint(self, msg, now_s: float) -> tuple[Setpoint | None, str | None]:
        """Apply the flavor's frame and type_mask rules: the setpoint, or None and the
        flavor's STATUSTEXT for the rejection (None: rejected silently)."""
        f, mask, frame = self.flavor, msg.type_mask, msg.coordinate_frame
        t = f.texts
        if frame not in f.accepted_frames:
            text = t.setpoint_frame_rejected
            return None, None if text is None else text.format(frame=frame)
        if mask & FORCE_SET_BIT:
            return None, t.setpoint_force_rejected
        groups = []
        partial = False
        for bits, vals in (
            (POS_IGNORE_BITS, (msg.x, msg.y, msg.z)),
            (VEL_IGNORE_BITS, (msg.vx, msg.vy, msg.vz)),
            (ACC_IGNORE_BITS, (msg.afx, msg.afy, msg.afz)),
        ):
            used = mask & bits
            if used == bits:
                groups.append(None)
            elif used == 0:
                if not all(math.isfinite(v) for v in vals):
                    return None, None  # NaN in a used field: never a wrong setpoint
                groups.append(tuple(float(v) for v in vals))
            else:
                partial = True  # ArduPilot drops the group; PX4 holds (below)
                groups.append(None)
        pos, vel, acc = groups
        if partial and f.partial_group == "hold":
            # PX4 (recording 1, mask 3391): the setpoint is not followed, but it still counts
            # as one; the controller holds velocity zero (echo type_mask 7), no STATUSTEXT.
            pos, vel, acc = None, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if pos is None and vel is None and acc is None:
            return None, None
        s = self.body
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
            rot = lambda v: (v[0] * cy - v[1] * sy, v[0] * sy + v[1] * cy, v[2])  # noqa: E731
            vel = rot(vel) if vel else None
            acc = rot(acc) if acc else None
            if pos:
                r = rot(pos)
                pos = (s.north_m + r[0], s.east_m + r[1], s.down_m + r[2])
        elif frame == M.MAV_FRAME_LOCAL_OFFSET_NED and pos:
            pos = (s.north_m + pos[0], s.east_m + pos[1], s.down_m + pos[2])
        yaw = None if mask & YAW_IGNORE_BIT or not math.isfinite(msg.yaw) else float(msg.yaw)
        yaw_rate = (
            None
            if mask & YAW_RATE_IGNORE_BIT or not math.isfinite(msg.yaw_rate)
            else float(msg.yaw_rate)
        )
        return Setpoint(pos, vel, acc, yaw, yaw_rate, now_s), None


def _kind(sp: Setpoint) -> str:
    if sp.pos_ned_m is not None:
        return "pos"
    return "vel" if sp.vel_ned_m_s is not None else "acc"
