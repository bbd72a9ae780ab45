"""The built-in vehicle's per-step rules: position estimate, setpoint-loss failsafes, the land
detector and the auto-disarms.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    Autopilot,
)

from . import telemetry
from .flavors import (
    GPS_GLOBAL_ORIGIN,
    HOME_POSITION,
)
from .outgoing import Out
from .setpoints import Setpoint

M = mavlink2
Msg = mavlink2.MAVLink_message

# Touchdown to "landed" (ArduCopter trace: ground hit at 20.4 s, disarmed in LAND at 22.5 s).
LAND_DETECT_S = {Autopilot.ARDUPILOT: 2.1, Autopilot.PX4: 1.0}


class GroundAndFailsafes:
    """Rules evaluated every physics step (mixed into Vehicle)."""

    def _rules(self, now_s: float) -> None:
        if self.flavor.position_controlled(self.mode):
            self.last_pos_ctrl_s = now_s  # HEARTBEAT GUIDED_ENABLED lags a mode change (trace)
        if not self.ekf_ready and now_s - self.boot_s >= self.fcfg.ekf_ready_s:
            self.ekf_ready = True
            self._home_set(now_s, text="EKF3 IMU0 is using GPS" if self._ap else None)
        if self.armed and self.mode == self.flavor.offboard_mode:
            self._setpoint_loss(now_s)
        self._ground_rules(now_s)

    def _home_set(self, now_s: float, text: str | None) -> None:
        if text:
            self._text(M.MAV_SEVERITY_INFO, text)
        for mid in (HOME_POSITION, GPS_GLOBAL_ORIGIN) if self._ap else (HOME_POSITION,):
            m = telemetry.build(self, mid, now_s)
            if m is not None:
                self.pending.append(Out(m))

    def _setpoint_loss(self, now_s: float) -> None:
        if self._ap:
            sp = self.setpoint
            if (
                self.ctrl.kind == "setpoint"
                and sp is not None
                and now_s - sp.received_s > self._p("GUID_TIMEOUT")
                and (sp.vel_ned_m_s is not None or sp.acc_ned_m_s2 is not None)
            ):
                if sp.pos_ned_m is None:
                    self._start_hold()  # GUIDED stays; velocity/accel targets zeroed: brake
                else:
                    self.setpoint = Setpoint(sp.pos_ned_m, None, None, sp.yaw_rad, None, now_s)
                self.events.append(
                    f"GUID_TIMEOUT: stopping at t={now_s - self.boot_s:.3f}s, "
                    f"last setpoint t={sp.received_s - self.boot_s:.3f}s"
                )
        elif now_s - self.last_setpoint_s > self._p("COM_OF_LOSS_T"):
            self.failsafe = True
            self._enter_mode(self.flavor.hold_mode, now_s)
            self._text(M.MAV_SEVERITY_CRITICAL, "Failsafe activated")
            self.events.append(
                f"offboard loss: failsafe to AUTO.LOITER at t={now_s - self.boot_s:.3f}s, "
                f"last setpoint t={self.last_setpoint_s - self.boot_s:.3f}s"
            )

    def _ground_rules(self, now_s: float) -> None:
        s = self.body
        if not self.armed:
            self.landed_state = (
                M.MAV_LANDED_STATE_ON_GROUND if s.on_ground else M.MAV_LANDED_STATE_IN_AIR
            )
            return
        if not s.on_ground:
            self.flown = True
            self.ground_since_s = now_s
            self.touchdown_s = None
            if self.ctrl.kind == "land" or (self.ctrl.kind == "rtl" and self.ctrl.phase == "land"):
                self.landed_state = M.MAV_LANDED_STATE_LANDING
            elif self.ctrl.kind == "takeoff":
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            else:
                self.landed_state = M.MAV_LANDED_STATE_IN_AIR
            return
        # On the ground and armed.
        if self.touchdown_s is None and self.flown:
            self.touchdown_s = now_s
            if self._ap:
                speed = s.touchdown_speed_m_s
                self._text(M.MAV_SEVERITY_INFO, f"SIM Hit ground at {speed:.6f} m/s")
        if self.ctrl.kind == "takeoff":
            spool_end = self.ctrl.takeoff_cmd_s + self.fcfg.takeoff_spool_s
            if now_s >= spool_end - 0.1:
                self.landed_state = M.MAV_LANDED_STATE_TAKEOFF
            return
        landing = self.ctrl.kind == "land" or (
            self.ctrl.kind == "rtl" and self.ctrl.phase == "land"
        )
        if self.touchdown_s is None:  # armed and never flown: the pre-flight auto-disarm
            delay = self._p("DISARM_DELAY") if self._ap else self._p("COM_DISARM_PRFLT")
            if delay > 0 and now_s - self.ground_since_s >= delay:
                self._disarm(now_s, reason="auto")
            return
        # Landed after a flight: the land detector needs a moment, then the flavor's disarm.
        detect_s = LAND_DETECT_S[self.autopilot]
        if now_s - self.touchdown_s < detect_s:
            return
        self.landed_state = M.MAV_LANDED_STATE_ON_GROUND
        if self._ap:  # LAND disarms at once; elsewhere DISARM_DELAY (0: never)
            delay = 0.0 if landing else (self._p("DISARM_DELAY") or None)
        else:  # COM_DISARM_LAND (negative: never)
            delay = self._p("COM_DISARM_LAND") if self._p("COM_DISARM_LAND") >= 0 else None
        if delay is not None and now_s - self.touchdown_s - detect_s >= delay:
            self._disarm(now_s, reason="auto")
