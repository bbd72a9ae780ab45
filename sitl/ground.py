"""The built-in vehicle's per-step rules: position estimate, setpoint-loss failsafes, the land
detector and the auto-disarms.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from . import telemetry
from .outgoing import Out
from .setpoints import Setpoint

M = mavlink2
Msg = mavlink2.MAVLink_message


class GroundAndFailsafes:
    """Rules evaluated every physics step (mixed into Vehicle)."""

    def _rules(self, now_s: float) -> None:
        f = self.flavor
        if f.position_controlled(self.mode):
            self.last_pos_ctrl_s = now_s  # HEARTBEAT GUIDED_ENABLED lags a mode change (trace)
        if not self.ekf_ready and now_s - self.boot_s >= self.fcfg.ekf_ready_s:
            self.ekf_ready = True
            self._home_set(now_s, text=f.texts.estimate_ready)
        if self.armed and self.mode == f.offboard_mode:
            self._setpoint_loss(now_s)
        self._ground_rules(now_s)

    def _home_set(self, now_s: float, text: str | None) -> None:
        if text:
            self._text(M.MAV_SEVERITY_INFO, text)
        for mid in self.flavor.home_messages:
            m = telemetry.build(self, mid, now_s)
            if m is not None:
                self.pending.append(Out(m))

    def _setpoint_loss(self, now_s: float) -> None:
        f = self.flavor
        timeout_s = self._p(f.policy.setpoint_loss_param)
        if f.loss_brakes_in_mode:
            sp = self.setpoint
            if (
                self.ctrl.kind == "setpoint"
                and sp is not None
                and now_s - sp.received_s > timeout_s
                and (sp.vel_ned_m_s is not None or sp.acc_ned_m_s2 is not None)
            ):
                if sp.pos_ned_m is None:
                    self._start_hold()  # GUIDED stays; velocity/accel targets zeroed: brake
                else:
                    self.setpoint = Setpoint(sp.pos_ned_m, None, None, sp.yaw_rad, None, now_s)
                self.events.append(
                    f"{f.policy.setpoint_loss_param}: stopping at t={now_s - self.boot_s:.3f}s, "
                    f"last setpoint t={sp.received_s - self.boot_s:.3f}s"
                )
        elif now_s - self.last_setpoint_s > timeout_s + f.setpoint_loss_latency_s:
            # PX4 (COM_OBL_RC_ACT 0): POSCTL, which with no RC cannot run: it descends and lands
            # without holding position. The user's mode stays OFFBOARD (shown after the disarm).
            self.failsafe = True
            self.mode = f.failsafe_mode
            self._set_ctrl("descend")
            self._text(M.MAV_SEVERITY_CRITICAL, f.texts.setpoint_loss)
            self.events.append(
                f"offboard loss: failsafe to {f.failsafe_mode} at t={now_s - self.boot_s:.3f}s, "
                f"last setpoint t={self.last_setpoint_s - self.boot_s:.3f}s"
            )

    def _ground_rules(self, now_s: float) -> None:
        s, f = self.body, self.flavor
        if not self.armed:
            self.landed_state = (
                M.MAV_LANDED_STATE_ON_GROUND if s.on_ground else M.MAV_LANDED_STATE_IN_AIR
            )
            return
        if not s.on_ground:
            if not self.flown and f.texts.takeoff_detected:
                self._text(M.MAV_SEVERITY_INFO, f.texts.takeoff_detected)
            self.flown = True
            self.ground_since_s = now_s
            self.touchdown_s = None
            self.land_detected = False
            if self.ctrl.kind in ("land", "descend") or (
                self.ctrl.kind == "rtl" and self.ctrl.phase == "land"
            ):
                self.landed_state = M.MAV_LANDED_STATE_LANDING
            elif self.ctrl.kind == "takeoff":
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            else:
                self.landed_state = M.MAV_LANDED_STATE_IN_AIR
            return
        # On the ground and armed.
        if self.touchdown_s is None and self.flown:
            self.touchdown_s = now_s
            if f.texts.hit_ground:
                speed = s.touchdown_speed_m_s
                self._text(M.MAV_SEVERITY_INFO, f.texts.hit_ground.format(speed=speed))
        if self.ctrl.kind == "takeoff":
            spool_end = self.ctrl.takeoff_cmd_s + self.fcfg.takeoff_spool_s
            if now_s >= spool_end - 0.1:
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            return
        landing = self.ctrl.kind == "land" or (
            self.ctrl.kind == "rtl" and self.ctrl.phase == "land"
        )
        if self.touchdown_s is None:  # armed and never flown: the pre-flight auto-disarm
            delay = self._p(f.names.preflight_disarm_s)
            if delay > 0 and now_s - self.ground_since_s >= delay:
                self._disarm(now_s, reason="preflight")
            return
        # Landed after a flight: the land detector needs a moment, then the flavor's disarm.
        if now_s - self.touchdown_s < f.land_detect_s:
            return
        self.landed_state = M.MAV_LANDED_STATE_ON_GROUND
        if not self.land_detected:
            self.land_detected = True
            if f.texts.landing_detected:
                self._text(M.MAV_SEVERITY_INFO, f.texts.landing_detected)
        delay: float | None = self._p(f.names.land_disarm_s)
        if landing and f.land_mode_disarms_at_once:
            delay = 0.0
        elif f.land_delay_zero_never and delay == 0:
            delay = None  # ArduPilot DISARM_DELAY 0: never
        elif delay is not None and delay < 0:
            delay = None  # PX4 COM_DISARM_LAND negative: never
        if delay is not None and now_s - self.touchdown_s - f.land_detect_s >= delay:
            self._disarm(now_s, reason="land")
