"""What the autopilot does when the companion's setpoints stop (a crash, a kill -9), asked at
start-up (pure, time passed in).

The flavor's row names the parameters (POLICIES: ArduPilot GUID_TIMEOUT; PX4 COM_OF_LOSS_T and
COM_OBL_RC_ACT). They are read with PARAM_REQUEST_READ (resent until a PARAM_VALUE answers), or
the timeout is first set with PARAM_SET when `connection.setpoint_loss_timeout_s` asks for it.
Once the values and the planned speed are known, `report` says what a companion crash would
cause: the vehicle flies on for the timeout, then stops; the distance travelled before it
stands is about v·T + v²/(2·a_brake) at the planned speed v.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from genex_companion.mavlink.autopilot import FlavorPolicy
from genex_companion.runtime.outputs import Log

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
RESEND_S = 1.0
TRIES = 3
# PX4 COM_OBL_RC_ACT (offboard loss with RC, and without RC the position failsafe after it)
PX4_LOSS_ACTIONS = {
    -1: "disabled",
    0: "position mode (hold)",
    1: "altitude mode",
    2: "manual",
    3: "return",
    4: "land",
    5: "hold",
    6: "terminate",
    7: "disarm",
}


@dataclass(frozen=True, slots=True)
class ParamRead:
    """PARAM_REQUEST_READ of `name` (by name: index -1)."""

    name: str


@dataclass(frozen=True, slots=True)
class ParamWrite:
    """PARAM_SET of `name` to a REAL32 `value`."""

    name: str
    value: float


class LossBehaviour:
    """The setpoint-loss parameters of one autopilot; their values and the report."""

    def __init__(self, policy: FlavorPolicy, set_timeout_s: float | None) -> None:
        self.policy = policy
        self.set_timeout_s = set_timeout_s
        self.names = [policy.setpoint_loss_param]
        if policy.loss_action_param:
            self.names.append(policy.loss_action_param)
        self.values: dict[str, float] = {}
        self._tries: dict[str, int] = {}
        self._next_s = math.inf
        self.reported = False

    @property
    def known(self) -> bool:
        return all(n in self.values for n in self.names)

    def start(self, now_s: float) -> list:
        self._next_s = now_s + RESEND_S
        return [self._ask(n) for n in self.names]

    def _ask(self, name: str):
        self._tries[name] = self._tries.get(name, 0) + 1
        if name == self.policy.setpoint_loss_param and self.set_timeout_s is not None:
            return ParamWrite(name, self.set_timeout_s)
        return ParamRead(name)

    def poll(self, now_s: float) -> list:
        """Resends due now; a Log when a parameter never answered."""
        if now_s < self._next_s:
            return []
        self._next_s = now_s + RESEND_S
        out: list = []
        for name in self.names:
            if name in self.values:
                continue
            if self._tries.get(name, 0) >= TRIES:
                out.append(
                    Log(
                        "autopilot_loss_behaviour_unknown",
                        {"param": name, "reason": f"no PARAM_VALUE after {TRIES} requests"},
                        "warning",
                    )
                )
                self.values[name] = math.nan
            else:
                out.append(self._ask(name))
        return out

    def handle(self, param_id: str, value: float, param_type: int) -> list:
        """A PARAM_VALUE; a Log when it is one of ours (and the set value did not stick)."""
        name = param_id.rstrip("\x00")
        if name not in self.names:
            return []
        if param_type == MAV_PARAM_TYPE_INT32 and self.policy.params_bytewise:
            value = float(struct.unpack("<i", struct.pack("<f", value))[0])
        self.values[name] = float(value)
        want = self.set_timeout_s
        if name == self.policy.setpoint_loss_param and want is not None:
            if abs(value - want) > 1e-3:
                return [
                    Log(
                        "setpoint_loss_timeout_not_set",
                        {"param": name, "asked_s": want, "autopilot_s": round(value, 3)},
                        "warning",
                    )
                ]
            return [Log("setpoint_loss_timeout_set", {"param": name, "value_s": want})]
        return []

    def report(self, speed_m_s: float, brake_m_s2: float) -> Log | None:
        """What a companion crash at `speed_m_s` would cause (once, when the values are in)."""
        if self.reported or not self.known:
            return None
        self.reported = True
        p = self.policy
        timeout_s = self.values[p.setpoint_loss_param]
        fields: dict = {"param": p.setpoint_loss_param, "timeout_s": _r(timeout_s)}
        if p.loss_action_param:
            code = self.values[p.loss_action_param]
            action = PX4_LOSS_ACTIONS.get(int(code), f"unknown ({code})") if code == code else "?"
            fields["action"] = action
            fields["action_param"] = p.loss_action_param
        else:
            fields["action"] = "brake to a stop"
        if math.isfinite(timeout_s):
            d = speed_m_s * timeout_s + speed_m_s * speed_m_s / (2.0 * brake_m_s2)
            fields["speed_m_s"] = round(speed_m_s, 2)
            fields["distance_before_stop_m"] = round(d, 1)
            fields["meaning"] = (
                f"if the companion dies at {speed_m_s:.1f} m/s the vehicle flies on for "
                f"{timeout_s:g} s and travels about {d:.1f} m before it stands"
            )
        return Log(
            "autopilot_loss_behaviour",
            fields,
            "warning" if not math.isfinite(timeout_s) else "info",
        )


def _r(x: float) -> float | None:
    return round(x, 3) if math.isfinite(x) else None
