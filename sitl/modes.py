"""The built-in vehicle's modes, arming and the controller each mode runs (hold, take-off,
land, RTL, the pilot's stick modes), and the physics step that follows their demand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    Autopilot,
)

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
        f, up_s = self.flavor, now_s - self.boot_s
        ap = self.autopilot is Autopilot.ARDUPILOT
        if ap and self._p("ARMING_CHECK") == 0:
            return None
        if up_s < self.fcfg.attitude_ready_s:
            return (
                "Arm: AHRS: EKF3 still initialising"
                if ap
                else ("Arming denied: Resolve system health failures first")
            )
        if not f.mode_allows_arming(mode):
            return "Arm: Mode not armable" if ap else "Arming denied: mode not armable"
        if f.needs_position(mode) and not self.ekf_ready:
            return (
                "Arm: Need Position Estimate"
                if ap
                else ("Preflight Fail: No valid global position")
            )
        if not ap and mode == "OFFBOARD" and not self._offboard_available(now_s):
            return "Arming denied: offboard signal lost"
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
            up = lim.speed_up_m_s if self._ap else self._p("MPC_TKO_SPEED")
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
            if self._throttle_low() and self.mode in ("LOITER", "POSHOLD"):
                # SITL default RC: throttle stick low, LOITER descends at the pilot's rate.
                demand = (demand[0], demand[1], self._pilot_vertical(vel, s.on_ground))
                if c.hold_pos is not None:
                    c.hold_pos = (c.hold_pos[0], c.hold_pos[1], pos[2])
        elif c.kind == "manual":
            demand = (0.0, 0.0, self._pilot_vertical(vel, s.on_ground))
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
        return self._ap and self.fcfg.rc_throttle == "low"

    def _pilot_vertical(self, vel: tuple[float, float, float], on_ground: bool) -> float:
        """Vertical accel demand of a manual-throttle mode: hold, or sink with the stick low."""
        if on_ground and self._throttle_low():
            return 0.0
        vz = self._pilot_dn() if self._throttle_low() else 0.0
        a_max = self._p("PILOT_ACCEL_Z") / 100.0 if self._ap else self._p("MPC_ACC_DOWN_MAX")
        return control.clamp(control.VEL_GAIN_Z_PER_S * (vz - vel[2]), -a_max, a_max)

    def _pilot_dn(self) -> float:
        if not self._ap:
            return self._p("MPC_Z_VEL_MAX_DN")
        dn = self._p("PILOT_SPEED_DN") or self._p("PILOT_SPEED_UP")
        return dn / 100.0

    def _auto_yaw(self, lim: control.Limits, vel: tuple[float, float, float]) -> float:
        """ArduPilot WP_YAW_BEHAVIOR 2: face the direction of travel; PX4 holds its heading."""
        if not self._ap or self._p("WP_YAW_BEHAVIOR") == 0 or self.body.on_ground:
            return 0.0
        if math.hypot(vel[0], vel[1]) < 1.0:
            return 0.0
        err = wrap_pi(math.atan2(vel[1], vel[0]) - self.body.yaw_rad)
        return max(-lim.yaw_rate_max_rad_s, min(lim.yaw_rate_max_rad_s, YAW_GAIN_PER_S * err))

    def _land_demand(self, lim, pos, vel):
        c = self.ctrl
        if c.hold_pos is None:
            c.hold_pos = pos
        alt = -pos[2]
        if self._ap:
            if alt > self._p("LAND_ALT_LOW") / 100.0:
                speed = (self._p("LAND_SPEED_HIGH") or self._p("WPNAV_SPEED_DN")) / 100.0
            else:
                speed = self._p("LAND_SPEED") / 100.0
        else:
            speed = self._p("MPC_LAND_SPEED")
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
        rtl_alt = (self._p("RTL_ALT") / 100.0) if self._ap else self._p("RTL_RETURN_ALT")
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
            if not self._ap:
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

    def _request_mode(self, mode: str, now_s: float) -> str | None:
        """Validate and enter a mode; returns the refusal text or None when done."""
        ap = self._ap
        if self.armed and self.flavor.needs_position(mode) and not self.ekf_ready:
            return (
                f"Mode change to {mode} failed: requires position"
                if ap
                else (f"Switching to {mode} is currently not available")
            )
        if not ap and mode == "OFFBOARD" and not self._offboard_available(now_s):
            return "Switching to Offboard is currently not available"
        if not ap and mode in ("AUTO.MISSION",):
            return "Switching to Mission is currently not available"
        if ap and mode in ("AUTO", "SMART_RTL") and self.armed:
            return f"Mode change to {mode} failed: no mission"
        self.failsafe = False
        self._enter_mode(mode, now_s)
        return None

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
        self._text(
            M.MAV_SEVERITY_INFO, "Arming motors" if self._ap else "Armed by external command"
        )
        if self.ekf_ready:  # home is reset at arming (both autopilots)
            s = self.body
            lat, lon = self._latlon(s.north_m, s.east_m)
            self.home = (lat, lon, self.origin[2] - s.down_m)
            self.home_local = (s.north_m, s.east_m, s.down_m)
            self._home_set(now_s, text=None)
        self._enter_mode(self.mode, now_s)  # re-initialise the mode's controller
        return M.MAV_RESULT_ACCEPTED, None

    def _disarm(self, now_s: float, reason: str) -> None:
        self.armed = False
        self.failsafe = False
        self.ctrl = Ctrl()
        if self.cspeed_active:
            self._stop_cspeed()
        self.events.append(f"disarmed ({reason})")
        self._text(
            M.MAV_SEVERITY_INFO,
            "Disarming motors"
            if self._ap
            else (
                "Disarmed by auto-disarm on land"
                if reason == "auto"
                else "Disarmed by external command"
            ),
        )
