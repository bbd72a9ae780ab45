"""Who commands the vehicle: the companion core's decisions on the autopilot's HEARTBEATs.

The core is driven in memory against the built-in vehicle (tests/runtime/pair.py); a GCS
on the vehicle's second link plays the pilot. The checks are on what the core streams and
commands.
"""

from __future__ import annotations

import asyncio

import pytest

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mission import load_mission
from genex_companion.runtime import companion as core_module
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.daemon import Daemon
from tests.runtime.pair import CorePair, M, companion_config
from tools.loopback import free_port

PX4, ARMED = 12, 128 | 1  # MAV_AUTOPILOT_PX4; SAFETY_ARMED | CUSTOM_MODE_ENABLED
OFFBOARD = 6 << 16


def test_a_vehicle_already_flown_in_offboard_gets_no_stream_and_is_not_taken():
    # GIVEN an operator-mode core ready on PX4, the vehicle armed in OFFBOARD by another
    # program (the GCS streams its setpoints) when the core starts
    p = CorePair(Autopilot.PX4, cfg=companion_config("operator"))
    p.link_up = False  # the core is not running yet
    p.gcs_streams = True
    p.run(2.5)
    p.gcs_set_mode("OFFBOARD")
    p.gcs_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert p.vehicle.mode == "OFFBOARD" and p.vehicle.armed
    p.link_up = True
    assert p.run_until_state("waiting_engage", 10.0)
    p.run(3.0)
    # THEN the core neither streams its velocity-zero hold into it nor takes it
    assert p.state == "waiting_engage" and p.setpoints_sent() == 0
    # WHEN the vehicle leaves OFFBOARD  THEN the hold is streamed (PX4 needs it before a
    # pilot's switch)
    p.gcs_set_mode("POSCTL")
    assert p.run_until_state("waiting_pilot", 2.0)
    t = p.t
    p.run(1.0)
    assert p.setpoints_sent(since_s=t) >= 40
    # WHEN the pilot switches to OFFBOARD  THEN that edge is the engagement
    p.gcs_set_mode("OFFBOARD")
    assert p.run_until_state("taking_off", 2.0)


def test_no_hold_request_once_the_pilot_has_switched_mode():
    # GIVEN a PX4 flight in guidance
    p = CorePair(Autopilot.PX4)
    assert p.run_until_state("guiding", 60.0)
    # WHEN the pilot switches to POSCTL and the telemetry then goes stale
    p.gcs_set_mode("POSCTL")
    t = p.t
    p.drop_to_core.add("LOCAL_POSITION_NED")
    p.run(3.0)
    # THEN the core released the vehicle (mode taken) and sent no DO_SET_MODE: a hold request
    # would take the vehicle back from the pilot
    assert p.core.sup.final.event.value == "mode_taken"
    assert 176 not in p.commands_sent(since_s=t)
    assert p.vehicle.mode == "POSCTL" and p.finished.exit_code == 1


def test_the_hold_is_asked_for_while_the_vehicle_is_still_in_our_mode():
    # GIVEN a PX4 flight in guidance  WHEN the telemetry goes stale
    p = CorePair(Autopilot.PX4)
    assert p.run_until_state("guiding", 60.0)
    t = p.t
    p.drop_to_core.add("LOCAL_POSITION_NED")
    p.run(3.0)
    # THEN it holds: DO_SET_MODE AUTO.LOITER once, accepted, no setpoint after the abort
    assert p.core.sup.final.event.value == "telemetry_stale"
    assert p.commands_sent(since_s=t) == [176]
    assert p.vehicle.mode == "AUTO.LOITER"
    aborted = p.core.sup.final.at_s
    assert p.setpoints_sent(since_s=aborted + 1e-9) == 0


def test_no_command_is_resent_once_the_pilot_takes_the_vehicle_during_takeoff():
    # GIVEN an operator engagement of an ArduPilot vehicle on the ground: the core sends
    # NAV_TAKEOFF and waits for its ACK, which never comes
    p = CorePair(Autopilot.ARDUPILOT, cfg=companion_config("operator"))
    assert p.run_until_state("waiting_pilot", 20.0)
    p.drop_to_core.add("COMMAND_ACK")
    p.gcs_set_mode("GUIDED")
    p.gcs_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    assert p.run_until_state("taking_off", 3.0)
    t = p.t
    p.run(0.1)
    assert p.commands_sent(since_s=t - 1.0).count(22) == 1
    # WHEN, before any ACK, the pilot switches to LOITER
    p.gcs_set_mode("LOITER")
    assert p.run_until_state("aborted", 2.0)
    # THEN the NAV_TAKEOFF is never resent (the command timeout passes)
    p.run(p.cfg.engage.command_timeout_s * 3)
    assert p.commands_sent(since_s=t - 1.0).count(22) == 1
    assert p.core.sup.final.event.value == "mode_taken"


def test_an_exception_in_the_receive_path_ends_the_run(monkeypatch):
    async def scenario():
        # GIVEN a running daemon whose HEARTBEAT handling has a bug
        def broken(*args, **kwargs):
            raise RuntimeError("injected receive fault")

        monkeypatch.setattr(core_module, "authority_event", broken)
        cfg = CompanionConfig().with_overrides(url=f"udpin:127.0.0.1:{free_port()}")
        d = Daemon(load_mission("config/missions/paper-2d-two.yaml"), cfg)
        run = asyncio.create_task(d.run())
        await asyncio.sleep(0.2)
        codec = MavCodec(1, 1)
        hb = codec.encode(codec.heartbeat_encode(2, PX4, ARMED, OFFBOARD, 4))
        # WHEN a HEARTBEAT arrives through the event loop (as a transport delivers it)
        asyncio.get_running_loop().call_soon(d._on_data, hb, None)
        # THEN the run ends (exit 1, internal error) instead of going on blind to mode changes
        code = await asyncio.wait_for(run, 10)
        assert code == 1 and "injected receive fault" in d.internal_error

    asyncio.run(scenario())


@pytest.mark.parametrize("autopilot", [Autopilot.PX4, Autopilot.ARDUPILOT])
def test_a_pilot_switching_mode_mid_flight_is_never_fought(autopilot):
    # GIVEN a flight in guidance
    p = CorePair(autopilot)
    assert p.run_until_state("guiding", 60.0)
    t = p.t
    # WHEN the pilot takes over in the flavor's position mode
    takeover = "POSCTL" if autopilot is Autopilot.PX4 else "LOITER"
    p.gcs_set_mode(takeover)
    p.run(3.0)
    # THEN the core stops at once (mode taken, exit 1), sends no mode command and no setpoint
    assert p.core.sup.final.event.value == "mode_taken" and p.finished.exit_code == 1
    assert p.commands_sent(since_s=t) == []
    assert p.setpoints_sent(since_s=p.core.sup.final.at_s + 1e-9) == 0
    assert p.vehicle.mode == takeover
