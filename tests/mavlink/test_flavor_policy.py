"""The flavor policy table: one row per autopilot, and no other flavor's numbers for a stranger."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    POLICIES,
    Autopilot,
    EngageStep,
    UnknownModeError,
)


@pytest.mark.parametrize("autopilot", list(Autopilot))
def test_every_mode_round_trips_through_heartbeat_and_set_mode(autopilot):
    # GIVEN a flavor's policy row
    policy = POLICIES[autopilot]
    for mode in policy.modes:
        # WHEN a mode is encoded as a HEARTBEAT custom_mode and as DO_SET_MODE params
        custom = policy.custom_mode(mode)
        p = policy.set_mode_params(mode, armed=True)
        # THEN both decode back to the same mode name
        assert policy.mode_name(custom) == mode
        assert policy.mode_from_set_mode_params(p[0], p[1], p[2]) == mode


@pytest.mark.parametrize(
    "mav_autopilot",
    [mavlink2.MAV_AUTOPILOT_GENERIC, mavlink2.MAV_AUTOPILOT_INVALID, mavlink2.MAV_AUTOPILOT_SLUGS],
)
def test_an_unknown_autopilot_type_gets_no_flavor(mav_autopilot):
    # GIVEN a HEARTBEAT from an autopilot type with no policy row
    # WHEN the flavor is looked up THEN there is none (never another flavor's mode numbers)
    assert Autopilot.from_heartbeat(mav_autopilot) is None


def test_known_autopilot_types_map_to_their_rows():
    assert Autopilot.from_heartbeat(mavlink2.MAV_AUTOPILOT_PX4) is Autopilot.PX4
    assert Autopilot.from_heartbeat(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA) is Autopilot.ARDUPILOT


def test_px4_instance_ports_and_system_id_follow_the_stock_startup():
    # GIVEN PX4 SITL instance 2 THEN it sends from 14582 to 14542 as system id 3
    px4 = POLICIES[Autopilot.PX4]
    assert (px4.sitl_port(2), px4.sitl_source_port(2), px4.sitl_system_id(2)) == (14542, 14582, 3)
    ap = POLICIES[Autopilot.ARDUPILOT]
    assert (ap.sitl_port(1), ap.sitl_system_id(1)) == (5770, 1)


def test_engagement_steps_differ_where_the_autopilots_do():
    # ArduPilot takes off by command in GUIDED; PX4 climbs with setpoints after a prestream.
    assert POLICIES[Autopilot.ARDUPILOT].engage_steps[-1] is EngageStep.TAKEOFF_COMMAND
    assert POLICIES[Autopilot.PX4].engage_steps[0] is EngageStep.PRESTREAM
    assert math.isnan(POLICIES[Autopilot.PX4].unused_command_param)


def test_an_unknown_mode_name_is_refused():
    with pytest.raises(UnknownModeError, match="px4 has no mode 'GUIDED'"):
        POLICIES[Autopilot.PX4].set_mode_params("GUIDED", armed=False)
