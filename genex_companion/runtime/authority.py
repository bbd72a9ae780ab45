"""Who is flying: what an autopilot HEARTBEAT means for the companion's authority (pure).

One function, one rule per state:
- WAITING_ENGAGE (operator engagement): the vehicle seen *not* armed in our mode -> PILOT_CLEAR.
  A vehicle already armed in OFFBOARD/GUIDED when we start belongs to someone else: we neither
  stream into it nor take it until it has left that mode once.
- WAITING_PILOT: armed in our mode -> PILOT_ENGAGED (the pilot's switch is the engagement).
- engaged states: our mode left -> MODE_TAKEN, disarmed -> DISARMED, each only once the
  engagement has seen that mode / the armed state (an auto engagement is still switching
  before that). Never fight whoever took over: both events release the vehicle.
"""

from __future__ import annotations

from genex_companion.mavlink.autopilot import FlavorPolicy
from genex_companion.runtime.statemachine import ENGAGED, Event, State
from genex_companion.runtime.telemetry import AutopilotStatus


def authority_event(
    state: State,
    status: AutopilotStatus,
    policy: FlavorPolicy,
    *,
    operator: bool,
    mode_confirmed: bool,
    armed_confirmed: bool,
) -> tuple[Event, str] | None:
    """The event this HEARTBEAT status raises in `state`, with its reason, or None.

    operator: engagement is the pilot's (engage: operator, or auto already used once).
    mode_confirmed / armed_confirmed: the engagement has seen our mode / the vehicle armed
    (always true after ENGAGING).
    """
    offboard = policy.offboard_mode
    in_offboard = status.mode == offboard
    ours = status.armed and in_offboard
    if state is State.WAITING_ENGAGE:
        if operator and not ours:
            return Event.PILOT_CLEAR, f"the vehicle is {_describe(status)}: waiting for the pilot"
        return None
    if state is State.WAITING_PILOT:
        if ours:
            return Event.PILOT_ENGAGED, f"operator armed and switched to {offboard}"
        return None
    if state not in ENGAGED:
        return None
    if not in_offboard and mode_confirmed:
        return (
            Event.MODE_TAKEN,
            f"mode changed to {status.mode} by someone else (pilot, GCS "
            "or the autopilot's failsafe); not commanding any more",
        )
    if not status.armed and armed_confirmed:
        return Event.DISARMED, "the vehicle disarmed"
    return None


def _describe(status: AutopilotStatus) -> str:
    return f"{'armed' if status.armed else 'disarmed'} in {status.mode}"
