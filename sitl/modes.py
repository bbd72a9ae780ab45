"""The built-in vehicle's modes, arming and the controller each mode runs (hold, take-off,
land, RTL, the pilot's stick modes), and the physics step that follows their demand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from . import control
from .dynamics import (
    G_M_S2,
    wrap_pi,
)
from .outgoing import Out

M = mavlink2
Msg = mavlink2.MAVLink_message

# Heading error -> yaw rate (trace: a 90 deg turn in 1.7 s at <= 71 deg/s).
YAW_GAIN_PER_S = 3.5


@dataclass
class Ctrl:
    """What the autopilot's controllers are doing."""

    kind: str = "idle"  # idle, hold, setpoint, takeoff, land, rtl, manual
    hold_pos: tuple[float, float, float] | None = None  # None while braking
    takeoff_alt_m: float = 0.0
    takeoff_cmd_s: float = 0.0
    takeoff_xy: tuple[float, float] = (0.0, 0.0)
    phase: str = ""
    yaw_target_rad: float | None = None


class Modes:
    """Mode changes, arming, and the per-mode controllers (mixed into Vehicle)."""

    def _armable_now(self, now_s: float, mode: str | None = None) -> bool:
        return self._arm_refusal(now_s, mode or self.mode) is None

    def _arm_refusal(self, now_s: float, mode: str) -> str | None:
        """The STATUSTEXT of the first failing arming check, or None when arming is allowed."""
        f, t, up_s = self.flavor, self.flavor.texts, now_s - self.boot_s
        if f.arming_check_param is not None and self._p(f.arming_check_param) == 0:
            return None
        if up_s < self.fcfg.attitude_ready_s:
            return t.arm_not_ready
        if not f.mode_allows_arming(mode):
            return t.arm_mode_not_armable
        if f.needs_position(mode) and not self.ekf_ready:
            return t.arm_no_position
        if (
            mode == f.offboard_mode
            and f.offboard_entry == "fresh_setpoint_when_armed"
            and not self._offboard_available(now_s)
        ):
            return t.arm_no_offboard  # PX4 recording 3: the health text, TEMPORARILY_REJECTED
        return None

    def _physics(self, now_s: float) -> None:
        lim = self.limits()
        if self.pid is not None:
            s = self.body
            self.pid.measured_acc = (s.an_m_s2, s.ae_m_s2, s.ad_m_s2)
            if s.on_ground or not self.armed:
                self.pid.reset()  # PX4 resets its integrators while landed
        demand, yaw_rate, motors = self._demand(now_s, lim)
        if self.cspeed is not None and self.cspeed_active:
            self.cspeed.step(self.dt_s, demand)
            self.prev_demand = demand
            return
        self.model.step(
            self.dt_s,
            demand,
            yaw_rate,
            motors_on=motors,
            tilt_max_rad=lim.tilt_max_rad,
            wind_ned_m_s=self.cfg.wind_ned_m_s,
        )
        # Controllers slew from their last demand clipped to what the tilt limit can deliver,
        # so leaving a saturated accel setpoint does not wind the jerk limiter up.
        h_max = (G_M_S2 - demand[2]) * math.tan(lim.tilt_max_rad)
        h = math.hypot(demand[0], demand[1])
        k = h_max / h if h > h_max > 0 else 1.0
        self.prev_demand = (demand[0] * k, demand[1] * k, demand[2]) if motors else (0.0, 0.0, 0.0)

    def _demand(
        self, now_s: float, lim: control.Limits
    ) -> tuple[tuple[float, float, float], float, bool]:
        """The autopilot's acceleration demand (NED, gravity excluded), yaw rate, motors on."""
        s, c = self.body, self.ctrl
        if not self.armed:
            return (0.0, 0.0, 0.0), 0.0, False
        pos = (s.north_m, s.east_m, s.down_m)
        vel = (s.vn_m_s, s.ve_m_s, s.vd_m_s)
        if c.kind == "setpoint" and self.setpoint is not None:
            demand = self._setpoint_demand(now_s, lim, pos, vel)
        elif c.kind == "takeoff":
            if now_s < c.takeoff_cmd_s + self.fcfg.takeoff_spool_s:
                return (0.0, 0.0, 0.0), 0.0, True
            target = (c.takeoff_xy[0], c.takeoff_xy[1], -c.takeoff_alt_m)
            up = self._named(self.flavor.names.takeoff_speed)
            demand = control.position_demand(
                target,
                None,
                pos,
                vel,
                lim,
                self.prev_demand,
                self.dt_s,
                speed_up_m_s=up,
                pid=self.pid,
            )
            if -s.down_m >= c.takeoff_alt_m - 0.1:
                self._takeoff_done(now_s)
        elif c.kind == "land" or (c.kind == "rtl" and c.phase == "land"):
            demand = self._land_demand(lim, pos, vel)
        elif c.kind == "rtl":
            demand = self._rtl_demand(now_s, lim, pos, vel)
        elif c.kind == "hold":
            if c.hold_pos is None:
                demand = control.velocity_demand(
                    (0.0, 0.0, 0.0), None, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
                )
                if math.hypot(vel[0], vel[1]) < 0.2 and abs(vel[2]) < 0.3:
                    c.hold_pos = pos
            else:
                demand = control.position_demand(
                    c.hold_pos, None, pos, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
                )
            if self._throttle_low() and self.mode in self.flavor.sticks_low_modes:
                # SITL default RC: throttle stick low, LOITER descends at the pilot's rate.
                demand = (demand[0], demand[1], self._pilot_vertical(vel, s.on_ground))
                if c.hold_pos is not None:
                    c.hold_pos = (c.hold_pos[0], c.hold_pos[1], pos[2])
        elif c.kind == "manual":
            demand = (0.0, 0.0, self._pilot_vertical(vel, s.on_ground))
        elif c.kind == "descend":
            # PX4's offboard-loss POSCTL with no RC: the flight task cannot run, mc_pos_control's
            # failsafe setpoint is velocity (0, 0, MPC_LAND_SPEED): no position hold, it drifts
            # down and lands (recording 1: 0.53-0.67 m/s, landed 19 s after the last setpoint).
            param = self.flavor.descend_speed_param
            speed = self._p(param) if param else self.flavor.land_speed(self.params, -pos[2])
            demand = control.velocity_demand(
                (0.0, 0.0, speed), None, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
            )
        else:
            demand = (0.0, 0.0, 0.0)
        return demand, self._yaw_rate(lim, vel), True

    def _yaw_rate(self, lim: control.Limits, vel: tuple[float, float, float]) -> float:
        """Yaw rate demand: a yaw or yaw-rate setpoint if one is obeyed, else the auto yaw."""
        sp = self.setpoint if self.ctrl.kind == "setpoint" else None
        max_rate = lim.yaw_rate_max_rad_s
        if sp is not None and sp.yaw_rad is not None:
            err = wrap_pi(sp.yaw_rad - self.body.yaw_rad)
            return control.clamp(YAW_GAIN_PER_S * err, -max_rate, max_rate)
        if sp is not None and sp.yaw_rate_rad_s is not None:
            return control.clamp(sp.yaw_rate_rad_s, -max_rate, max_rate)
        return self._auto_yaw(lim, vel)

    def _throttle_low(self) -> bool:
        return self.flavor.models_rc_throttle and self.fcfg.rc_throttle == "low"

    def _pilot_vertical(self, vel: tuple[float, float, float], on_ground: bool) -> float:
        """Vertical accel demand of a manual-throttle mode: hold, or sink with the stick low."""
        if on_ground and self._throttle_low():
            return 0.0
        vz = self.flavor.pilot_speed_dn(self.params) if self._throttle_low() else 0.0
        a_max = self._named(self.flavor.names.pilot_accel_z)
        return control.clamp(control.VEL_GAIN_Z_PER_S * (vz - vel[2]), -a_max, a_max)

    def _auto_yaw(self, lim: control.Limits, vel: tuple[float, float, float]) -> float:
        """ArduPilot WP_YAW_BEHAVIOR 2: face the direction of travel; PX4 holds its heading."""
        param = self.flavor.auto_yaw_param
        if param is None or self._p(param) == 0 or self.body.on_ground:
            return 0.0
        if math.hypot(vel[0], vel[1]) < 1.0:
            return 0.0
        err = wrap_pi(math.atan2(vel[1], vel[0]) - self.body.yaw_rad)
        return max(-lim.yaw_rate_max_rad_s, min(lim.yaw_rate_max_rad_s, YAW_GAIN_PER_S * err))

    def _land_demand(self, lim, pos, vel):
        c = self.ctrl
        if c.hold_pos is None:
            c.hold_pos = pos
        speed = self.flavor.land_speed(self.params, -pos[2])
        if self.pid is not None:
            # PX4: the descent speed is a velocity setpoint of its PID loop (drag is not
            # compensated by the dynamics, the integrator does it).
            g = self.pid.g
            vn, ve = g.xy_p * (c.hold_pos[0] - pos[0]), g.xy_p * (c.hold_pos[1] - pos[1])
            return self.pid.demand(None, (vn, ve, speed), None, pos, vel, None, lim, self.dt_s)
        h = control.position_demand(
            (c.hold_pos[0], c.hold_pos[1], pos[2]),
            None,
            pos,
            vel,
            lim,
            self.prev_demand,
            self.dt_s,
        )
        az = control.clamp(2.0 * (speed - vel[2]), -lim.accel_z_m_s2, lim.accel_z_m_s2)
        return (h[0], h[1], az)

    def _rtl_demand(self, now_s, lim, pos, vel):
        c = self.ctrl
        rtl_alt = self._named(self.flavor.names.rtl_alt)
        alt = max(rtl_alt, c.takeoff_alt_m)
        hn, he, _ = self.home_local
        if c.phase == "climb":
            target = (
                pos[0] if c.hold_pos is None else c.hold_pos[0],
                pos[1] if c.hold_pos is None else c.hold_pos[1],
                -alt,
            )
            if c.hold_pos is None:
                c.hold_pos = pos
            if -pos[2] >= alt - 0.3:
                c.phase = "return"
        else:
            target = (hn, he, -alt)
            if math.hypot(pos[0] - hn, pos[1] - he) < 1.0 and math.hypot(vel[0], vel[1]) < 0.5:
                c.phase, c.hold_pos = "land", (hn, he, pos[2])
                self.landed_state = M.MAV_LANDED_STATE_LANDING
        return control.position_demand(
            target, None, pos, vel, lim, self.prev_demand, self.dt_s, pid=self.pid
        )

    def _takeoff_done(self, now_s: float) -> None:
        c = self.ctrl
        target = (c.takeoff_xy[0], c.takeoff_xy[1], -c.takeoff_alt_m)
        self.landed_state = M.MAV_LANDED_STATE_IN_AIR
        if self.flavor.takeoff_mode is not None and self.mode == self.flavor.takeoff_mode:
            self._enter_mode(self.flavor.hold_mode, now_s)  # PX4: AUTO.TAKEOFF -> AUTO.LOITER
        else:
            self.ctrl = Ctrl(kind="hold", hold_pos=target)
        if self.ctrl.kind == "hold":
            self.ctrl.hold_pos = target

    def _start_hold(self) -> None:
        self.ctrl = Ctrl(kind="hold")
        if self.cspeed_active:
            self._stop_cspeed()

    def _enter_mode(self, mode: str, now_s: float) -> None:
        """Switch mode (already validated) and set up its controller."""
        prev = self.mode
        self.mode = mode
        f = self.flavor
        if f.position_controlled(mode):
            # GUIDED_ENABLED shows at once on entering a position mode; it clears ~1 s late.
            self.last_pos_ctrl_s = now_s
        kind = f.controller(mode)
        if kind == "offboard":  # ArduPilot holds until a setpoint; PX4 flies the last one
            if f.keeps_setpoint_outside_offboard:
                self._set_ctrl("setpoint")
            elif self.airborne:
                self._start_hold()
            else:
                self._set_ctrl("idle")
        elif kind == "takeoff":
            self._start_takeoff(now_s, self._p("MIS_TAKEOFF_ALT"))
        elif kind == "hold":
            self._start_hold()
        else:
            self._set_ctrl(kind)
            self.ctrl.phase = "climb" if kind == "rtl" else ""
        if mode != prev:
            self.events.append(f"mode {prev} -> {mode}")
            if f.extra_heartbeat_on_mode_change:
                self.pending.append(Out(self._heartbeat(now_s)))

    def _set_ctrl(self, kind: str) -> None:
        self.ctrl = Ctrl(kind=kind)
        if kind != "setpoint" and self.cspeed_active:
            self._stop_cspeed()

    def _start_takeoff(self, now_s: float, alt_m: float) -> None:
        s = self.body
        self.ctrl = Ctrl(
            kind="takeoff",
            takeoff_alt_m=max(alt_m, 0.5),
            takeoff_cmd_s=now_s,
            takeoff_xy=(s.north_m, s.east_m),
        )
        if self.airborne:
            self.ctrl.takeoff_cmd_s = now_s - self.fcfg.takeoff_spool_s

    def _request_mode(self, mode: str, now_s: float) -> tuple[int, str | None]:
        """Validate and enter a mode a user (GCS, companion) asked for.

        Returns the COMMAND_ACK result and the refusal STATUSTEXT (None when the mode changed).
        PX4 lets any mode be chosen while disarmed (UserModeIntention); armed, OFFBOARD needs a
        setpoint younger than COM_OF_LOSS_T (recording 3).
        """
        f, t = self.flavor, self.flavor.texts
        if self.armed and f.needs_position(mode) and not self.ekf_ready:
            return f.mode_refused_result, t.mode_needs_position.format(mode=mode)
        if (
            mode == f.offboard_mode
            and self.armed
            and f.offboard_entry == "fresh_setpoint_when_armed"
            and not self._offboard_available(now_s)
        ):
            return f.mode_refused_result, t.mode_unavailable.format(mode="Offboard")
        if mode in f.mission_modes and self.armed:
            return f.mode_refused_result, t.mode_no_mission.format(mode=mode)
        self._user_mode_change(mode)
        self._enter_mode(mode, now_s)
        return M.MAV_RESULT_ACCEPTED, None

    def _user_mode_change(self, mode: str) -> None:
        """Remember what the user wants (PX4 shows it again after a failsafe or a landing)."""
        f = self.flavor
        self.failsafe = False
        if mode in f.revert_after_disarm:
            if self.user_mode not in f.revert_after_disarm:
                self.mode_after_disarm = self.user_mode
        else:
            self.mode_after_disarm = None
        self.user_mode = mode

    def _arm(self, now_s: float, force: bool) -> tuple[int, str | None]:
        if self.armed:
            return M.MAV_RESULT_ACCEPTED, None
        refusal = None if force else self._arm_refusal(now_s, self.mode)
        if refusal is not None:
            return self.flavor.arm_refused_result, refusal
        self.armed = True
        self.flown = False
        self.ground_since_s = now_s
        self.touchdown_s = None
        self.events.append("armed")
        self._text(M.MAV_SEVERITY_INFO, self.flavor.texts.armed)
        if self.ekf_ready:  # home is reset at arming (both autopilots)
            s = self.body
            lat, lon = self._latlon(s.north_m, s.east_m)
            self.home = (lat, lon, self.origin[2] - s.down_m)
            self.home_local = (s.north_m, s.east_m, s.down_m)
            self._home_set(now_s, text=None)
        self._enter_mode(self.mode, now_s)  # re-initialise the mode's controller
        return M.MAV_RESULT_ACCEPTED, None

    def _disarm(self, now_s: float, reason: str) -> None:
        """Disarm; `reason` is "command", "land" (the land detector) or "preflight"."""
        t = self.flavor.texts
        self.armed = False
        if self.failsafe or self.mode_after_disarm is not None:
            # PX4: the failsafe ends with the disarm and the HEARTBEAT shows the user's mode
            # again (recording 1: OFFBOARD after the offboard-loss landing)
            self.mode = self.mode_after_disarm or self.user_mode
            self.user_mode, self.mode_after_disarm = self.mode, None
        self.failsafe = False
        self.ctrl = Ctrl()
        if self.cspeed_active:
            self._stop_cspeed()
        self.events.append(f"disarmed ({reason})")
        text = {
            "command": t.disarmed_by_command,
            "land": t.disarmed_on_land,
            "preflight": t.disarmed_preflight,
        }[reason]
        self._text(M.MAV_SEVERITY_INFO, text)
