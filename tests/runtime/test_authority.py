"""Who commands the vehicle: the daemon's decisions on the autopilot's HEARTBEATs (in process).

The daemon is built for real (codec, filter, state machine) and fed HEARTBEAT contents directly;
nothing is sent over a link, so the checks are on what it decides to stream and to command.
"""

from __future__ import annotations

import asyncio

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.daemon import Daemon
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import Action, Event, State
from genex_companion.runtime.telemetry import status_from_heartbeat
from tools.loopback import free_port

PX4, ARMED = 12, 128 | 1  # MAV_AUTOPILOT_PX4; SAFETY_ARMED | CUSTOM_MODE_ENABLED
OFFBOARD, POSCTL = 6 << 16, 3 << 16


def _daemon(engage: str = "operator", url: str = "udpin:127.0.0.1:9") -> Daemon:
    cfg = CompanionConfig().with_overrides(url=url, engage=engage)
    mission = load_mission("config/missions/paper-2d-two.yaml")
    d = Daemon(mission, cfg)
    d.flavor = Autopilot.PX4
    d.plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    return d


def _heartbeat(d: Daemon, custom_mode: int, armed: bool, autopilot: int = PX4) -> None:
    d.status = status_from_heartbeat(autopilot, ARMED if armed else 1, custom_mode, 4, d.clock())
    d._check_authority(d.status)


def test_a_vehicle_already_flown_in_offboard_gets_no_stream_and_is_not_taken():
    async def scenario():
        # GIVEN an operator-mode daemon ready on PX4, the vehicle armed in OFFBOARD by another
        # program when the daemon starts
        d = _daemon()
        d.sup.handle(Event.READY, "test", d.clock())
        _heartbeat(d, OFFBOARD, armed=True)
        # THEN it neither streams its velocity-zero hold into it nor takes it
        assert not d._streams(State.WAITING_ENGAGE)
        assert d.sup.state is State.WAITING_ENGAGE
        # WHEN the vehicle leaves OFFBOARD  THEN the hold is streamed (PX4 needs it before a
        # pilot's switch)
        _heartbeat(d, POSCTL, armed=True)
        assert d._streams(State.WAITING_ENGAGE)
        # WHEN the pilot switches to OFFBOARD  THEN that edge is the engagement
        _heartbeat(d, OFFBOARD, armed=True)
        assert d.sup.state is State.TAKING_OFF
        d._engage_task.cancel()

    asyncio.run(scenario())


def test_no_hold_request_once_the_pilot_has_switched_mode():
    async def scenario():
        # GIVEN a daemon that aborted with HOLD (stale telemetry) while the pilot has
        # meanwhile switched to POSCTL
        d = _daemon()
        d.link_up = True
        sent: list[int] = []
        d._send_command = lambda command, *p, confirmation=0: sent.append(command)
        _heartbeat(d, POSCTL, armed=True)
        d._final_action = Action.HOLD
        # WHEN it carries out the final action
        await asyncio.wait_for(d._finish(), 5)
        # THEN no DO_SET_MODE is sent (it would take the vehicle back from the pilot)
        assert sent == []
        # AND while the vehicle is still in OFFBOARD the hold is asked for
        _heartbeat(d, OFFBOARD, armed=True)
        task = asyncio.create_task(d._finish())
        await asyncio.sleep(0.05)
        assert sent == [176]
        task.cancel()

    asyncio.run(scenario())


def test_no_command_is_resent_once_the_pilot_takes_the_vehicle_during_takeoff():
    async def scenario():
        # GIVEN an operator engagement of an ArduPilot vehicle on the ground: the daemon sends
        # NAV_TAKEOFF and waits for its ACK (resending after command_timeout_s)
        d = _daemon()
        d.flavor = Autopilot.ARDUPILOT
        d.link_up = True
        sent: list[int] = []
        d._send_command = lambda command, *p, confirmation=0: sent.append(command)
        d.sup.handle(Event.READY, "test", d.clock())
        _heartbeat(d, 0, armed=True, autopilot=3)  # STABILIZE
        _heartbeat(d, 4, armed=True, autopilot=3)  # the pilot: GUIDED
        assert d.sup.state is State.TAKING_OFF
        await asyncio.sleep(0.05)
        assert sent == [22]
        # WHEN, before any ACK, the pilot switches to LOITER
        _heartbeat(d, 5, armed=True, autopilot=3)
        assert d.sup.state is State.ABORTED
        # THEN the NAV_TAKEOFF is never resent (the command timeout passes)
        await asyncio.sleep(d.cfg.engage.command_timeout_s * 1.5)
        assert sent == [22]

    asyncio.run(scenario())


def test_an_exception_in_the_receive_callback_ends_the_run():
    async def scenario():
        # GIVEN a running daemon whose HEARTBEAT handling has a bug
        d = _daemon(url=f"udpin:127.0.0.1:{free_port()}")
        run = asyncio.create_task(d.run())
        await asyncio.sleep(0.2)

        def broken(st):
            raise RuntimeError("injected receive fault")

        d._check_authority = broken
        codec = MavCodec(1, 1)
        hb = codec.encode(codec.heartbeat_encode(2, PX4, ARMED, OFFBOARD, 4))
        # WHEN a HEARTBEAT arrives through the event loop (as a transport delivers it)
        asyncio.get_running_loop().call_soon(d._on_data, hb, None)
        # THEN the run ends (exit 1, internal error) instead of going on blind to mode changes
        code = await asyncio.wait_for(run, 10)
        assert code == 1 and "injected receive fault" in d.internal_error

    asyncio.run(scenario())
