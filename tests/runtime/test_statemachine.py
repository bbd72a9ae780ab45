"""The safety state machine's table: what each fault does from each state (in memory)."""

from __future__ import annotations

import pytest

from genex_companion.runtime.statemachine import (
    ENGAGED,
    TERMINAL,
    TRANSITIONS,
    Action,
    Event,
    State,
    Supervisor,
    next_state,
)

NORMAL_FLIGHT = [
    (Event.PLAN_START, State.PLANNING),
    (Event.READY, State.WAITING_ENGAGE),
    (Event.START_AUTO, State.ENGAGING),
    (Event.ENGAGED, State.TAKING_OFF),
    (Event.AIRBORNE, State.ACCELERATING),
    (Event.AT_SPEED, State.GUIDING),
    (Event.ARRIVED, State.BRAKING),
    (Event.AT_REST, State.COMPLETE),
]


def test_normal_flight_runs_through_the_table_and_ends_holding():
    # GIVEN a supervisor waiting for the autopilot
    sup = Supervisor()
    # WHEN the events of a normal flight arrive in order
    for k, (event, expected) in enumerate(NORMAL_FLIGHT):
        tr = sup.handle(event, "why", float(k))
        # THEN each one moves to the next state, with its reason and time
        assert tr is not None and tr.target is expected and tr.reason == "why" and tr.at_s == k
    assert sup.terminal and sup.final.action is Action.HOLD


@pytest.mark.parametrize("state", sorted(ENGAGED, key=lambda s: s.value))
@pytest.mark.parametrize(
    ("event", "target", "action"),
    [
        (Event.TELEMETRY_STALE, State.ABORTED, Action.HOLD),
        (Event.GUIDANCE_ERROR, State.ABORTED, Action.HOLD),
        (Event.MODE_TAKEN, State.ABORTED, Action.RELEASE),
        (Event.DISARMED, State.ABORTED, Action.RELEASE),
        (Event.LANDED, State.ABORTED, Action.RELEASE),
        (Event.COMMAND_REJECTED, State.ABORTED, Action.HOLD),
        (Event.LINK_LOST, State.LINK_LOST, Action.RELEASE),
        (Event.SHUTDOWN, State.STOPPED, Action.HOLD),
    ],
)
def test_every_fault_stops_commanding_from_every_engaged_state(state, event, target, action):
    # GIVEN a state that commands the vehicle  WHEN a fault arrives
    # THEN it leaves at once: hold for what the daemon can no longer judge, release when someone
    # else took over (never fight the pilot), nothing to command over a lost link
    assert next_state(state, event) == (target, action)


def test_nothing_leads_back_into_commanding_except_a_new_engagement():
    # GIVEN the whole table  THEN rows entering an engaged state start from WAITING_ENGAGE or
    # WAITING_PILOT (a new engagement) or from another engaged state; a lost link only ever
    # leads to CONNECTING
    for sources, event, target, _ in TRANSITIONS:
        if target in ENGAGED:
            assert sources <= ENGAGED | {State.WAITING_ENGAGE, State.WAITING_PILOT}, (
                sources,
                event,
            )
        if State.LINK_LOST in sources and event is not Event.SHUTDOWN:
            assert target is State.CONNECTING


def test_terminal_states_have_no_way_out():
    for sources, event, _, _ in TRANSITIONS:
        assert not (sources & TERMINAL), (sources, event)


def test_a_mode_change_while_waiting_is_ignored_and_counted():
    # GIVEN a supervisor waiting for an engagement
    sup = Supervisor(State.WAITING_ENGAGE)
    # WHEN an event without a row arrives  THEN the state stays and the event is counted
    assert sup.handle(Event.MODE_TAKEN, "pilot flying", 1.0) is None
    assert sup.state is State.WAITING_ENGAGE and sup.ignored == 1


def test_link_loss_then_reconnect_goes_back_to_connecting_not_to_flying():
    sup = Supervisor(State.GUIDING)
    sup.handle(Event.LINK_LOST, "no heartbeat", 1.0)
    sup.handle(Event.LINK_UP, "heartbeat", 2.0)
    assert sup.state is State.CONNECTING
    assert sup.handle(Event.AT_SPEED, "stale event", 3.0) is None


@pytest.mark.parametrize("event", [Event.PHASE_LIMIT, Event.TRACKING_LOST, Event.CLEARANCE_BREACH])
@pytest.mark.parametrize("state", sorted(ENGAGED, key=lambda s: s.value))
def test_the_flights_own_bounds_abort_with_a_hold_from_every_commanding_state(state, event):
    # GIVEN a commanding state WHEN a phase limit, a lost track or a clearance breach arrives
    found = next_state(state, event)
    # THEN the flight aborts and the vehicle is told to hold (exit 1, never "complete")
    assert found == (State.ABORTED, Action.HOLD)


@pytest.mark.parametrize("event", [Event.PHASE_LIMIT, Event.TRACKING_LOST, Event.CLEARANCE_BREACH])
def test_the_flights_own_bounds_mean_nothing_outside_a_flight(event):
    # GIVEN the idle and terminal states THEN these events are ignored (nothing is commanded)
    for state in (State.CONNECTING, State.WAITING_ENGAGE, State.LINK_LOST, *TERMINAL):
        assert next_state(state, event) is None
