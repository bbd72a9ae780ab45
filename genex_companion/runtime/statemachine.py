"""The daemon's safety state machine: every state, event and transition, in one table (pure).

Read TRANSITIONS top to bottom: it is the whole behaviour (docs/daemon.md and docs/safety.md
point here instead of copying it). An event that has no row for the
current state is ignored (and reported as such by `Supervisor.handle`). Each transition carries
an action for the runtime:

    RELEASE  stop streaming setpoints and send nothing else (never fight a pilot who took over;
             nothing can be commanded over a lost link)
    HOLD     stop streaming and ask the autopilot for its hold mode (PX4 AUTO.LOITER,
             ArduPilot BRAKE): the vehicle holds on its own estimator
    NONE     nothing beyond what the new state streams

The states that command the vehicle (ENGAGED) are left at once on a stale state, a mode change
by someone else, a disarm, a landing, a rejected command, a guidance exception, a lost link or
a shutdown. Nothing leads back into them except a new engagement from WAITING_ENGAGE or
WAITING_PILOT.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class State(enum.Enum):
    CONNECTING = "connecting"  # waiting for the autopilot and trusted telemetry in the area
    PLANNING = "planning"  # keep-out zones and the route from the live state (with a deadline)
    WAITING_ENGAGE = "waiting_engage"  # ready; auto starts at once, operator waits for the pilot
    WAITING_PILOT = "waiting_pilot"  # operator: the vehicle was seen not armed in our mode
    ENGAGING = "engaging"  # auto: arming and switching mode (PX4: after the setpoint prestream)
    TAKING_OFF = "taking_off"  # climbing to the mission altitude
    ACCELERATING = "accelerating"  # from hover to cruise speed along the start direction
    GUIDING = "guiding"  # GENEX + barrier through the gates
    BRAKING = "braking"  # at the destination: velocity-zero setpoints until at rest
    LINK_LOST = "link_lost"  # reconnecting; a mission never resumes from here
    COMPLETE = "complete"  # terminal: destination reached, vehicle holding (exit 0)
    ABORTED = "aborted"  # terminal: stopped for a reason (exit 1; 2 for a mission that cannot fly)
    STOPPED = "stopped"  # terminal: SIGTERM/SIGINT/SIGHUP/SIGQUIT (exit 0)


class Event(enum.Enum):
    PLAN_START = "plan_start"  # autopilot heard, telemetry trusted and inside the mission area
    READY = "ready"  # route planned from the live state, telemetry fresh
    START_AUTO = "start_auto"  # engage: auto, first engagement of this process
    PILOT_CLEAR = "pilot_clear"  # operator: the vehicle seen not (armed and in offboard/guided)
    PILOT_ENGAGED = "pilot_engaged"  # operator armed and switched to offboard/guided
    ENGAGED = "engaged"  # auto sequence done: armed, in offboard/guided (ArduPilot: taking off)
    AIRBORNE = "airborne"  # at the mission altitude
    AT_SPEED = "at_speed"  # handover to GENEX finished
    ARRIVED = "arrived"  # the sequencer passed the destination
    AT_REST = "at_rest"  # braked to a stop
    ARRIVED_OFF = "arrived_off"  # braked to a stop, but the pass missed a bound (miss, heading)
    PLAN_FAILED = "plan_failed"  # no route, or the mission does not fit the limits (refuse)
    PLAN_TIMEOUT = "plan_timeout"  # planning overran planning.timeout_s (cancelled)
    TELEMETRY_IMPLAUSIBLE = "telemetry_implausible"  # no trusted sample in the area in time
    TELEMETRY_STALE = "telemetry_stale"
    MODE_TAKEN = "mode_taken"  # someone else changed the mode (pilot, GCS, failsafe)
    DISARMED = "disarmed"
    LANDED = "landed"
    COMMAND_REJECTED = "command_rejected"  # a COMMAND_ACK refused, or no ACK after retries
    ENGAGE_TIMEOUT = "engage_timeout"
    GUIDANCE_ERROR = "guidance_error"  # an exception in the per-tick computation
    OBSTACLE_NEAR = "obstacle_near"  # a tracked (live) obstacle within the clearance margin
    PHASE_LIMIT = "phase_limit"  # take-off, speed-up or GENEX phase beyond its time/distance
    TRACKING_LOST = "tracking_lost"  # the vehicle left the planned path's bound
    CLEARANCE_BREACH = "clearance_breach"  # inside the margin of an obstacle, now or predicted
    LINK_LOST = "link_lost"
    LINK_UP = "link_up"
    SHUTDOWN = "shutdown"  # SIGTERM / SIGINT / SIGHUP / SIGQUIT


class Action(enum.Enum):
    NONE = "none"
    RELEASE = "release"
    HOLD = "hold"


S, E, A = State, Event, Action
ENGAGED = frozenset({S.ENGAGING, S.TAKING_OFF, S.ACCELERATING, S.GUIDING, S.BRAKING})
FLYING = frozenset({S.ACCELERATING, S.GUIDING, S.BRAKING})
WAITING = frozenset({S.WAITING_ENGAGE, S.WAITING_PILOT})
IDLE = frozenset({S.CONNECTING, S.PLANNING, S.LINK_LOST}) | WAITING
TERMINAL = frozenset({S.COMPLETE, S.ABORTED, S.STOPPED})

# (from states, event) -> (to state, action). The whole behaviour, top to bottom.
TRANSITIONS: tuple[tuple[frozenset[State], Event, State, Action], ...] = (
    # the normal flight
    (frozenset({S.CONNECTING}), E.PLAN_START, S.PLANNING, A.NONE),
    (frozenset({S.PLANNING}), E.READY, S.WAITING_ENGAGE, A.NONE),
    (frozenset({S.WAITING_ENGAGE}), E.START_AUTO, S.ENGAGING, A.NONE),
    (frozenset({S.WAITING_ENGAGE}), E.PILOT_CLEAR, S.WAITING_PILOT, A.NONE),
    (frozenset({S.WAITING_PILOT}), E.PILOT_ENGAGED, S.TAKING_OFF, A.NONE),
    (frozenset({S.ENGAGING}), E.ENGAGED, S.TAKING_OFF, A.NONE),
    (frozenset({S.TAKING_OFF}), E.AIRBORNE, S.ACCELERATING, A.NONE),
    (frozenset({S.ACCELERATING}), E.AT_SPEED, S.GUIDING, A.NONE),
    (frozenset({S.ACCELERATING, S.GUIDING}), E.ARRIVED, S.BRAKING, A.NONE),
    (frozenset({S.BRAKING}), E.AT_REST, S.COMPLETE, A.HOLD),
    (frozenset({S.BRAKING}), E.ARRIVED_OFF, S.ABORTED, A.HOLD),
    # refusing to start
    (frozenset({S.PLANNING}), E.PLAN_FAILED, S.ABORTED, A.RELEASE),
    (frozenset({S.PLANNING}), E.PLAN_TIMEOUT, S.ABORTED, A.RELEASE),
    (frozenset({S.CONNECTING, S.PLANNING}), E.TELEMETRY_IMPLAUSIBLE, S.ABORTED, A.RELEASE),
    # faults while commanding the vehicle
    (ENGAGED, E.TELEMETRY_STALE, S.ABORTED, A.HOLD),
    (ENGAGED, E.GUIDANCE_ERROR, S.ABORTED, A.HOLD),
    (ENGAGED, E.OBSTACLE_NEAR, S.ABORTED, A.HOLD),
    (ENGAGED, E.ENGAGE_TIMEOUT, S.ABORTED, A.HOLD),
    (ENGAGED, E.MODE_TAKEN, S.ABORTED, A.RELEASE),
    (ENGAGED, E.DISARMED, S.ABORTED, A.RELEASE),
    (ENGAGED, E.LANDED, S.ABORTED, A.RELEASE),
    (ENGAGED, E.COMMAND_REJECTED, S.ABORTED, A.HOLD),
    # the flight's own bounds (control.py, core/monitor.py): brake and hold
    (ENGAGED, E.PHASE_LIMIT, S.ABORTED, A.HOLD),
    (ENGAGED, E.TRACKING_LOST, S.ABORTED, A.HOLD),
    (ENGAGED, E.CLEARANCE_BREACH, S.ABORTED, A.HOLD),
    # the link
    (ENGAGED | WAITING | {S.CONNECTING, S.PLANNING}, E.LINK_LOST, S.LINK_LOST, A.RELEASE),
    (frozenset({S.LINK_LOST}), E.LINK_UP, S.CONNECTING, A.NONE),
    # shutdown
    (ENGAGED, E.SHUTDOWN, S.STOPPED, A.HOLD),
    (IDLE, E.SHUTDOWN, S.STOPPED, A.RELEASE),
)

_TABLE: dict[tuple[State, Event], tuple[State, Action]] = {}
for _froms, _event, _to, _action in TRANSITIONS:
    for _s in _froms:
        assert (_s, _event) not in _TABLE, f"duplicate transition {_s} {_event}"
        _TABLE[(_s, _event)] = (_to, _action)


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change: why (event + free-text reason), when (monotonic s), what to do."""

    source: State
    target: State
    event: Event
    action: Action
    reason: str
    at_s: float


def next_state(state: State, event: Event) -> tuple[State, Action] | None:
    """The table lookup: (new state, action), or None when the event does not apply."""
    return _TABLE.get((state, event))


class Supervisor:
    """Holds the current state and applies events through the table (time passed in)."""

    def __init__(self, state: State = State.CONNECTING, now_s: float = 0.0) -> None:
        self.state = state
        self.entered_s = now_s
        self.history: list[Transition] = []
        self.ignored = 0

    @property
    def terminal(self) -> bool:
        return self.state in TERMINAL

    @property
    def engaged(self) -> bool:
        return self.state in ENGAGED

    @property
    def final(self) -> Transition | None:
        """The transition into the terminal state (its reason is the exit reason)."""
        if self.history and self.history[-1].target in TERMINAL:
            return self.history[-1]
        return None

    def handle(self, event: Event, reason: str, now_s: float) -> Transition | None:
        """Apply an event; the Transition made, or None when the current state ignores it."""
        found = next_state(self.state, event)
        if found is None:
            self.ignored += 1
            return None
        target, action = found
        tr = Transition(self.state, target, event, action, reason, now_s)
        self.state = target
        self.entered_s = now_s
        self.history.append(tr)
        return tr

    def time_in_state_s(self, now_s: float) -> float:
        return now_s - self.entered_s
